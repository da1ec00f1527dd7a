"""The project's errors: one base class and a few domain errors.

The command line turns any :class:`LexlcmError` into one line on stderr and exit
status 2 (see :mod:`lexlcm.cli`); everything else is a bug and keeps its traceback.
Always chain with ``raise ... from e`` so the cause stays available to ``--debug``.
"""

from __future__ import annotations

import reprlib
from typing import Any

#: Characters of a value an error message echoes: a hostile value stays one short line.
SHOWN_CHARS = 40
_SHORT_REPR = reprlib.Repr()  # (keyword arguments only from Python 3.12)
_SHORT_REPR.maxlevel = 3
_SHORT_REPR.maxlist = _SHORT_REPR.maxtuple = _SHORT_REPR.maxdict = _SHORT_REPR.maxset = 6
_SHORT_REPR.maxstring = _SHORT_REPR.maxother = _SHORT_REPR.maxlong = SHOWN_CHARS


def shown(value: Any, limit: int = SHOWN_CHARS) -> str:
    """``repr(value)`` cut to ``limit`` characters, for error messages that echo input.

    Built by :mod:`reprlib`, which stops at a few items and levels, so a huge value
    (a list of millions from a YAML alias) costs no more than a small one.
    """
    text = repr(value[: limit + 1]) if isinstance(value, str) else _SHORT_REPR.repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


class LexlcmError(Exception):
    """Base class of every error that the command line reports as one line."""

    exit_code = 2


class ConfigError(LexlcmError):
    """A configuration value is missing, unknown, ill-typed or out of range.

    Args:
        message: what was wrong and what was expected.
        source: the file (or ``--set``/``<defaults>``) the value came from.
        key_path: dotted path of the offending key, e.g. ``learner.behavior.gamma``.
        line: 1-based line in ``source`` where known (YAML syntax errors).
    """

    def __init__(self, message: str, *, source: str | None = None,
                 key_path: str | None = None, line: int | None = None):
        self.message = message
        self.source = source
        self.key_path = key_path
        self.line = line
        super().__init__(self.__str__())

    def __str__(self) -> str:  # one line: "file:line: key.path: message"
        where = []
        if self.source:
            where.append(self.source if self.line is None else f"{self.source}:{self.line}")
        if self.key_path:
            where.append(self.key_path)
        return ": ".join(where + [self.message])


class PluginError(ConfigError):
    """An unknown plugin name, or a duplicate registration."""


class TransportError(LexlcmError):
    """LCM could not be opened, or a request got no reply after its retries."""


class CheckpointError(LexlcmError):
    """A checkpoint on disk is missing, truncated or inconsistent."""


class MessageError(LexlcmError):
    """A message on a channel could not be decoded (counted and dropped by nodes)."""


class HardwareError(LexlcmError):
    """A camera or kicker could not be opened or stopped answering."""
