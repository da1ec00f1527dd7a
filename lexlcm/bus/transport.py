"""The LCM transport layer under :mod:`lexlcm.bus.node`: URLs, opening, strict decoding, the publish seam.

Everything here is small and stateless so that it can be tested on its own:

* :func:`resolve_url` picks the LCM provider URL (explicit value > environment
  ``LCM_DEFAULT_URL`` > :data:`DEFAULT_URL`). Node code never hard-codes a provider;
  ``memq://`` serves unit tests, ``udpm://...?ttl=0`` one host, ``file://`` replay.
* :func:`decode_exact` decodes a payload with the generated ``decode()`` but
  refuses what that code lets through: it reads through a :class:`_StrictReader`
  that raises on any short read (the generated code returns a short ``byte[]``
  or string instead of failing on some truncated buffers) and it requires the
  whole payload to be consumed. Failures are classified (:class:`DecodeFailure`)
  so that nodes can count them per channel.
* :data:`PublishFn` / :data:`PublishWrapper` are the seam for fault injection:
  a node sends every payload through ``wrapper(inner_publish)``, so a test can
  drop, delay or duplicate a seeded fraction of messages without touching LCM.
"""

from __future__ import annotations

import enum
import os
from collections.abc import Callable, Iterable, Mapping
from typing import Any

from lexlcm.errors import MessageError, TransportError

#: Multicast on this host only (``ttl=0``), with a 2 MB receive buffer: with the
#: kernel's default buffer a 230 KB camera frame never arrived (facts.md).
DEFAULT_URL = "udpm://239.255.76.67:7667?ttl=0&recv_buf_size=2097152"
#: Environment variable LCM itself reads; honoured when no URL is configured.
URL_ENV_VAR = "LCM_DEFAULT_URL"
#: The channel of LCM's start-up self-test (13 bytes; never ours).
SELF_TEST_CHANNEL = "LCM_SELF_TEST"
#: Length of the fingerprint that starts every encoded LCM message.
FINGERPRINT_BYTES = 8

#: ``publish(full_channel, payload)``.
PublishFn = Callable[[str, bytes], None]
#: Takes the inner publish function, returns the one the node will call.
PublishWrapper = Callable[[PublishFn], PublishFn]


def resolve_url(url: str | None = None, *, environ: Mapping[str, str] | None = None) -> str:
    """Return the LCM provider URL to open.

    Args:
        url: an explicit or configured URL; wins when non-empty.
        environ: environment to read ``LCM_DEFAULT_URL`` from (default ``os.environ``).

    Returns:
        ``url`` if given, else ``$LCM_DEFAULT_URL`` if set and non-empty, else
        :data:`DEFAULT_URL`.
    """
    if url:
        return url
    env = os.environ if environ is None else environ
    from_env = env.get(URL_ENV_VAR, "")
    return from_env if from_env else DEFAULT_URL


def url_options(url: str) -> dict[str, str]:
    """The ``?key=value&...`` options of an LCM URL as LCM reads them: a key given twice
    takes its last value (LCM keeps them in a hash table, the later insert wins)."""
    _, _, query = url.partition("?")
    options: dict[str, str] = {}
    for item in query.split("&"):
        key, sep, value = item.partition("=")
        if key and sep:
            options[key] = value
    return options


def _c_strtol(text: str) -> int | None:
    """C's ``strtol(text, &end, 0)``: leading space, a sign, ``0x`` hex or ``0`` octal,
    digits up to the first that does not fit; None when no digit was read."""
    text = text.lstrip(" \t\n\r\f\v")
    sign = -1 if text[:1] == "-" else 1
    text = text[1:] if text[:1] in "+-" else text
    base = 10
    if text[:2].lower() == "0x" and text[2:3] and text[2:3] in "0123456789abcdefABCDEF":
        base, text = 16, text[2:]
    elif text[:1] == "0":
        base = 8
    digits = ""
    for c in text:
        if c.isascii() and c.isalnum() and int(c, 36) < base:
            digits += c
        else:
            break
    if not digits:
        return None
    value = sign * int(digits, base)
    return max(-(2**63), min(2**63 - 1, value))  # strtol saturates at LONG_MIN/LONG_MAX


def udpm_ttl(url: str) -> int:
    """The multicast TTL LCM's udpm provider uses for ``url`` (0: the host only).

    LCM reads ``ttl`` with ``strtol(value, NULL, 0)`` into a ``uint8_t``, so ``ttl=0x1``,
    ``ttl=+1``, ``ttl=257`` and ``ttl=0&ttl=1`` all mean 1; a value with no digits leaves
    the default 0.
    """
    value = url_options(url).get("ttl")
    parsed = None if value is None else _c_strtol(value)
    return 0 if parsed is None else parsed % 256


def open_lcm(url: str) -> Any:
    """Open an ``lcm.LCM`` instance for ``url``.

    Raises:
        TransportError: LCM refused the URL (bad provider, no multicast route, ...).
    """
    import lcm  # imported here so that importing this module stays cheap and lcm-free

    try:
        return lcm.LCM(url)
    except (OSError, RuntimeError, ValueError) as e:
        raise TransportError(f"cannot open LCM at {url!r}: {e}") from e


class DecodeFailure(enum.Enum):
    """Why a payload was refused; the value is the node counter it increments."""

    DECODE_ERROR = "decode_errors"
    TRUNCATED = "truncated"
    WRONG_TYPE = "wrong_type"


class MessageDecodeError(MessageError):
    """A payload could not be decoded as the expected type.

    Attributes:
        failure: the :class:`DecodeFailure` class of the problem.
        detail: what exactly was wrong, for the log.
    """

    def __init__(self, failure: DecodeFailure, detail: str):
        self.failure = failure
        self.detail = detail
        super().__init__(f"{failure.value}: {detail}")


class _Truncated(Exception):
    """A read ran past the end of the payload."""


class _StrictReader:
    """The ``read(n)`` interface the generated decoders use, refusing short reads."""

    __slots__ = ("_view", "pos")

    def __init__(self, data: bytes):
        self._view = memoryview(data)
        self.pos = 0

    def read(self, n: int = -1) -> bytes:
        if n is None or n < 0:
            # Generated code passes a decoded length straight to read(); a negative
            # one would make io.BytesIO read "everything" and decode garbage.
            raise ValueError(f"negative length {n} at byte {self.pos}")
        end = self.pos + n
        if end > len(self._view):
            raise _Truncated(f"needed {n} bytes at byte {self.pos}, "
                             f"only {len(self._view) - self.pos} left")
        chunk = bytes(self._view[self.pos:end])
        self.pos = end
        return chunk

    @property
    def remaining(self) -> int:
        return len(self._view) - self.pos


def fingerprint_of(msg_type: type) -> bytes:
    """The 8-byte packed fingerprint an encoded ``msg_type`` starts with."""
    return msg_type._get_packed_fingerprint()


def known_message_types() -> list[type]:
    """Every message type of :mod:`lexlcm.msgs`, in name order."""
    from lexlcm import msgs

    return [getattr(msgs, name) for name in sorted(dir(msgs))
            if name.endswith("_t") and isinstance(getattr(msgs, name), type)]


_KNOWN_FINGERPRINTS: dict[bytes, str] | None = None


def _known_fingerprints() -> dict[bytes, str]:
    global _KNOWN_FINGERPRINTS
    if _KNOWN_FINGERPRINTS is None:
        _KNOWN_FINGERPRINTS = {fingerprint_of(t): t.__name__ for t in known_message_types()}
    return _KNOWN_FINGERPRINTS


def decode_exact(msg_type: type, data: bytes,
                 *, other_types: Iterable[type] | None = None, check_values: bool = False) -> Any:
    """Decode ``data`` as ``msg_type``, refusing anything but an exact, complete encoding.

    Args:
        msg_type: a generated LCM message class.
        data: the payload as received.
        other_types: types whose fingerprint marks a *wrong type* rather than a
            decode error; default: every type of :mod:`lexlcm.msgs`.
        check_values: also refuse values the encoding allows but the protocol does not
            (:func:`lexlcm.bus.conversions.value_problem`: NaN, negative counts, enums
            out of range, frames whose sizes disagree, empty words) as ``DECODE_ERROR``.
            Nodes check; tools that show what was sent (spy, logs) do not.

    Returns:
        The decoded message.

    Raises:
        MessageDecodeError: ``failure`` is ``WRONG_TYPE`` when the fingerprint is
            that of another known type, ``TRUNCATED`` when the payload ends early
            (including a cut-off fingerprint), ``DECODE_ERROR`` for anything else
            (unknown fingerprint, bad lengths, trailing bytes, and with
            ``check_values`` a value out of the protocol's range).
    """
    expected = fingerprint_of(msg_type)
    head = bytes(data[:FINGERPRINT_BYTES])
    if len(head) < FINGERPRINT_BYTES:
        if head and expected.startswith(head):
            raise MessageDecodeError(DecodeFailure.TRUNCATED,
                                     f"{len(data)} bytes, shorter than the fingerprint")
        raise MessageDecodeError(DecodeFailure.DECODE_ERROR,
                                 f"{len(data)} bytes, shorter than the fingerprint")
    if head != expected:
        if other_types is None:
            known = _known_fingerprints()
        else:
            known = {fingerprint_of(t): t.__name__ for t in other_types}
        if head in known:
            raise MessageDecodeError(DecodeFailure.WRONG_TYPE,
                                     f"got {known[head]}, expected {msg_type.__name__}")
        raise MessageDecodeError(DecodeFailure.DECODE_ERROR,
                                 f"unknown fingerprint {head.hex()}, "
                                 f"expected {msg_type.__name__} ({expected.hex()})")
    reader = _StrictReader(data)
    try:
        msg = msg_type.decode(reader)
    except _Truncated as e:
        raise MessageDecodeError(DecodeFailure.TRUNCATED,
                                 f"{msg_type.__name__}: {e} ({len(data)} bytes)") from e
    except Exception as e:  # ValueError, struct.error, ...: whatever the generated code raises
        raise MessageDecodeError(DecodeFailure.DECODE_ERROR,
                                 f"{msg_type.__name__}: {type(e).__name__}: {e}") from e
    if reader.remaining:
        raise MessageDecodeError(DecodeFailure.DECODE_ERROR,
                                 f"{msg_type.__name__}: {reader.remaining} trailing bytes "
                                 f"after {reader.pos} ({len(data)} bytes)")
    if check_values:
        # imported here: conversions imports the message types, which import nothing of ours
        from lexlcm.bus.conversions import value_problem

        problem = value_problem(msg)
        if problem:
            raise MessageDecodeError(DecodeFailure.DECODE_ERROR,
                                     f"{msg_type.__name__}: {problem}")
    return msg
