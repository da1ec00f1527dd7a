"""Headless tools for the LCM bus (``lexlcm spy|record|replay|log|pub|export|foxglove``).

Modules:

* :mod:`lexlcm.tools.spy` - channel table (type, rate, jitter, bandwidth, sizes,
  age, sequence gaps, decode errors), ``--echo`` and ``--nodes``, live or from a log;
* :mod:`lexlcm.tools.logtools` - standard LCM logs: :func:`~lexlcm.tools.logtools.record`,
  :func:`~lexlcm.tools.logtools.replay`, :func:`~lexlcm.tools.logtools.replay_into`,
  :func:`~lexlcm.tools.logtools.iter_log`;
* :mod:`lexlcm.tools.channels` - run prefixes: ``--prefix``, auto-detection, "did you mean";
* :mod:`lexlcm.tools.loginfo` - ``lexlcm log info`` (a log's summary) and ``log frames`` (PNGs);
* :mod:`lexlcm.tools.pub` - ``lexlcm pub``: a typed message from YAML;
* :mod:`lexlcm.tools.foxglove_bridge` - ``lexlcm export`` (MCAP) and ``lexlcm foxglove``
  (live WebSocket server), through the optional foxglove-sdk;
* :mod:`lexlcm.tools.msgtypes` - what the tools read from the generated classes
  (fingerprints, sequence-field offsets, enum names, field-by-field flattening);
* :mod:`lexlcm.tools.traffic` - sample messages of every type and a paced publisher.

Usage and the JSON schema: ``docs/tools.md``.
"""
