"""Process lineage: a child that must not outlive the process that started it (Linux).

Imports nothing of lexlcm, so every ``lexlcm`` command may call :func:`die_with_run`
before it parses its arguments.
"""

from __future__ import annotations

import os
import signal
import sys

#: prctl option: the signal a process gets when its parent dies.
_PR_SET_PDEATHSIG = 1

#: Set by ``lexlcm run`` in its children's environment: the pid of the run.
RUN_PID_ENV = "LEXLCM_RUN_PID"


def die_with_parent(signum: int) -> None:
    """Have the kernel send this process ``signum`` when its parent dies (Linux; elsewhere
    nothing): for a child that must not outlive the process that started it."""
    if sys.platform.startswith("linux"):
        import ctypes

        ctypes.CDLL(None).prctl(_PR_SET_PDEATHSIG, int(signum))


def die_with_run() -> None:
    """In a child of ``lexlcm run`` (its parent's pid in :data:`RUN_PID_ENV`), die with
    the run: SIGTERM, as when the run stops it, so that no world, learner, caregiver or
    recorder outlives a run that was killed. Elsewhere (started by hand, or by another
    process) nothing. Exits at once if the run has died already."""
    parent = os.environ.get(RUN_PID_ENV, "")
    if not parent.isdigit() or os.getppid() != int(parent):
        return
    die_with_parent(signal.SIGTERM)
    if os.getppid() != int(parent):  # the run died before the kernel was told
        sys.exit(1)
