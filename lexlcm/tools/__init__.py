"""Headless tools for the LCM bus: spy, record, replay (``lexlcm spy|record|replay``).

Modules:

* :mod:`lexlcm.tools.spy` - channel table (type, rate, jitter, bandwidth, sizes,
  age, sequence gaps, decode errors) and ``--echo``, live or from a log;
* :mod:`lexlcm.tools.logtools` - standard LCM logs: :func:`~lexlcm.tools.logtools.record`,
  :func:`~lexlcm.tools.logtools.replay`, :func:`~lexlcm.tools.logtools.replay_into`,
  :func:`~lexlcm.tools.logtools.iter_log`;
* :mod:`lexlcm.tools.msgtypes` - what the tools read from the generated classes
  (fingerprints, sequence-field offsets, field-by-field flattening);
* :mod:`lexlcm.tools.traffic` - sample messages of every type and a paced publisher.

Usage and the JSON schema: ``docs/tools.md``.
"""
