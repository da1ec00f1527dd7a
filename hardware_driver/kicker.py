"""The kicker/base microcontroller: its line protocol and :class:`KickerLink`, the host side over pyserial.

The robot's kicking device (two arms in front, section 3.2.1) and its
omni-directional base hang off one microcontroller on a serial line. The
protocol (documented for firmware writers in docs/hardware.md) is ASCII, one
command or reply per line::

    <VERB> <seq> [<arg> ...]*<HH>\\n

``HH`` is the XOR of every byte before the ``*``, as two upper-case hex digits
(the NMEA 0183 checksum). ``seq`` is a decimal 1..65535 chosen by the host, +1
per new command (wrapping to 1); a resend repeats the line byte for byte.

Host -> firmware: ``P`` ping, ``K`` kick, ``R`` circle about the point ahead,
``M`` base move, ``S`` stop, ``H`` heartbeat and status query, ``E`` emergency
stop, ``X`` clear the emergency stop. Firmware -> host: ``OK <seq>``
(accepted, motion started; for ``P`` and ``H`` with the answer),
``DONE <seq>`` (motion finished), ``ERR <seq> <REASON>`` (refused or failed;
``ERR - CHECKSUM`` when the seq itself could not be trusted).

Reliability. The host resends an unanswered command after ``ack_timeout_s``,
at most ``retries`` times, with the same seq; the firmware remembers its last
command and answers a byte-identical repeat from memory (it re-sends the
``OK``, and the ``DONE`` if the motion has finished) without moving again. So
a lost reply never makes the robot kick twice. ``P`` also clears that memory,
so a restarted host that reuses seqs is never answered from a previous life.
Once a motion is accepted the host waits for its ``DONE`` for up to
``motion_timeout_s``; a line it could not read meanwhile (it may have been the
``DONE``) is answered by a status query ``H``, which says how the motion
stands, so a lost ``DONE`` costs one exchange, not the whole timeout.
Every failure becomes a :class:`~lexlcm.errors.HardwareError` naming the port.

Safety (the firmware side, which must hold whatever the host does). ``P``
answers ``OK <seq> LEXKICK 2 <T_ms> <cap_ms> <READY|ESTOP>``: the watchdog
period T and the motion time cap. While a motion runs the host sends ``H`` at
least every T; after 2T without a readable line the firmware stops the
wheels, disarms the kicker (until the next ``P``) and ends the motion with
``ERR <seq> WATCHDOG``, so a dead host never leaves the robot driving. No
motion runs longer than the cap (``ERR <seq> TIMECAP``). ``E`` (or the
robot's e-stop button) stops everything and latches: every motion is refused
with ``ERR <seq> ESTOP``, across reconnects, until an explicit ``X``.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from lexlcm.errors import HardwareError

log = logging.getLogger(__name__)

__all__ = ["PROTOCOL_NAME", "PROTOCOL_VERSION", "MAX_LINE_BYTES", "MAX_SEQ", "Line",
           "ProtocolError", "checksum", "encode_line", "parse_line", "KickerLink",
           "KickerRefused", "KickerStatus"]

#: What the firmware names itself in its answer to ``P``.
PROTOCOL_NAME = "LEXKICK"
#: Protocol version this host speaks; the firmware must answer ``P`` with it.
PROTOCOL_VERSION = 2
#: Longest line either side may send, newline included (firmware buffers are small).
MAX_LINE_BYTES = 64
#: Largest seq; after it the host wraps to 1 (0 is never used).
MAX_SEQ = 65535

#: Command verbs (host -> firmware) and reply verbs (firmware -> host).
PING, KICK, CIRCLE, MOVE, STOP = "P", "K", "R", "M", "S"
HEARTBEAT, ESTOP, CLEAR_ESTOP = "H", "E", "X"
OK, DONE, ERR = "OK", "DONE", "ERR"
COMMAND_VERBS = (PING, KICK, CIRCLE, MOVE, STOP, HEARTBEAT, ESTOP, CLEAR_ESTOP)
MOTION_VERBS = (KICK, CIRCLE, MOVE)
REPLY_VERBS = (OK, DONE, ERR)
#: ``ERR`` reasons the firmware may give. WATCHDOG: the host fell silent for 2T;
#: TIMECAP: the motion reached the time cap; ESTOP: the emergency stop is latched;
#: DISARMED: a kick after a watchdog stop, before the next ``P``.
ERR_REASONS = ("CHECKSUM", "SYNTAX", "RANGE", "BUSY", "STOPPED", "STALL", "WATCHDOG",
               "TIMECAP", "ESTOP", "DISARMED")
#: Firmware states in the answers to ``P`` and ``H``.
STATE_READY, STATE_IDLE, STATE_MOVING, STATE_ESTOP = "READY", "IDLE", "MOVING", "ESTOP"
#: The outcome token of a running motion in a status answer (else DONE or an ERR reason).
OUTCOME_RUNNING = "RUN"


class ProtocolError(ValueError):
    """A line that is not a well-formed protocol line (bad checksum, syntax, length)."""


@dataclass(frozen=True)
class Line:
    """One parsed protocol line.

    Attributes:
        verb: ``P``, ``K``, ``R``, ``M``, ``S``, ``OK``, ``DONE`` or ``ERR``.
        seq: the sequence number; None for ``-`` (``ERR - CHECKSUM``).
        args: the remaining tokens, as strings.
    """

    verb: str
    seq: int | None
    args: tuple[str, ...] = ()


def checksum(body: bytes) -> str:
    """XOR of every byte of ``body``, as two upper-case hex digits (NMEA 0183 style)."""
    value = 0
    for byte in body:
        value ^= byte
    return f"{value:02X}"


def encode_line(verb: str, seq: int | None, *args: Any) -> bytes:
    """``<verb> <seq> <args...>*<HH>\\n`` as ASCII bytes (``seq`` None is written ``-``).

    Raises:
        ValueError: a token with a space, ``*`` or non-ASCII character, or a line
            longer than :data:`MAX_LINE_BYTES`.
    """
    tokens = [verb, "-" if seq is None else str(int(seq)), *(str(a) for a in args)]
    for token in tokens:
        if not token or any(c in token for c in " *\r\n") or not token.isascii():
            raise ValueError(f"bad protocol token {token!r}")
    body = " ".join(tokens).encode("ascii")
    line = body + b"*" + checksum(body).encode("ascii") + b"\n"
    if len(line) > MAX_LINE_BYTES:
        raise ValueError(f"protocol line of {len(line)} bytes exceeds {MAX_LINE_BYTES}: {line!r}")
    return line


def parse_line(raw: bytes) -> Line:
    """Parse one line (with or without its ``\\n``; a trailing ``\\r`` is tolerated).

    Raises:
        ProtocolError: not ASCII, too long, no ``*HH``, checksum mismatch, fewer
            than two tokens, or a seq that is neither a number nor ``-``.
    """
    line = raw.rstrip(b"\n").rstrip(b"\r")
    if len(line) + 1 > MAX_LINE_BYTES:
        raise ProtocolError(f"line of {len(line) + 1} bytes exceeds {MAX_LINE_BYTES}")
    body, star, given = line.rpartition(b"*")
    if not star or len(given) != 2:
        raise ProtocolError(f"no '*HH' checksum in {raw!r}")
    try:
        expected = checksum(body)
        if given.decode("ascii").upper() != expected:
            raise ProtocolError(f"checksum {given.decode('ascii')} != {expected} in {raw!r}")
        tokens = body.decode("ascii").split(" ")
    except UnicodeDecodeError as e:
        raise ProtocolError(f"non-ASCII bytes in {raw!r}") from e
    if len(tokens) < 2 or not tokens[0]:
        raise ProtocolError(f"expected '<VERB> <seq> ...', got {raw!r}")
    seq_text = tokens[1]
    if seq_text == "-":
        seq = None
    elif seq_text.isdigit():
        seq = int(seq_text)
    else:
        raise ProtocolError(f"bad seq {seq_text!r} in {raw!r}")
    return Line(tokens[0], seq, tuple(tokens[2:]))


class KickerRefused(HardwareError):
    """The firmware answered ``ERR`` to a command (busy, out of range, stalled, e-stopped, ...).

    Attributes:
        reason: the firmware's reason token (e.g. ``BUSY``, ``ESTOP``).
    """

    def __init__(self, message: str, reason: str):
        super().__init__(message)
        self.reason = reason


@dataclass(frozen=True)
class KickerStatus:
    """The firmware's answer to ``H``.

    Attributes:
        state: ``IDLE``, ``MOVING`` or ``ESTOP``.
        motion_seq: seq of the last motion it accepted (0: none since ``P``).
        outcome: ``RUN`` while that motion runs, then ``DONE`` or its ``ERR`` reason.
    """

    state: str
    motion_seq: int
    outcome: str


def _open_serial(port: str, baud: int, poll_s: float) -> Any:
    import serial  # pyserial; imported here so that the protocol functions need none

    try:
        # serial_for_url takes plain device paths as well as URLs (loop://, rfc2217://, ...)
        return serial.serial_for_url(port, baudrate=baud, timeout=poll_s, write_timeout=1.0)
    except (serial.SerialException, OSError, ValueError) as e:
        raise HardwareError(f"cannot open the kicker serial port {port!r}: {e}") from e


class KickerLink:
    """The host side of the kicker protocol over one serial port.

    Life cycle: ``open()`` (opens the port and checks the firmware with ``P``),
    any number of ``kick`` / ``circle`` / ``move`` / ``stop`` / ``status`` /
    ``estop`` / ``clear_estop``, ``close()``. Every motion call blocks until
    the firmware reports ``DONE``; while it waits it sends the watchdog
    heartbeat ``H`` every half period and calls ``idle()`` between reads, so a
    single-threaded driver keeps publishing camera frames during a kick (and
    ``idle`` may raise to abandon the wait; the motion then goes on until
    ``stop()`` or the firmware's watchdog).

    Args:
        port: device path (``/dev/ttyUSB0``) or pyserial URL.
        baud: baud rate.
        ack_timeout_s: wait for ``OK``/``ERR`` before resending the same line.
        retries: resends after the first attempt before giving up.
        motion_timeout_s: wait for ``DONE`` after ``OK``.
        poll_s: serial read timeout between ``idle()`` calls.
        clock: monotonic seconds (injected by tests).
        serial_port: an already open pyserial-like object (``read``, ``write``,
            ``in_waiting``, ``close``) to use instead of opening ``port``.

    Attributes:
        stats: counters: ``commands``, ``resends``, ``bad_lines`` (checksum or
            syntax errors received), ``stale_replies`` (answers to other seqs),
            ``timeouts``, ``errors`` (``ERR`` answers), ``status_queries``
            (``H`` sent to ask for a lost ``DONE``), ``heartbeats``.
        firmware: ``"LEXKICK 2"`` once open.
        watchdog_s: the firmware's watchdog period T (from its ``P`` answer).
        motion_cap_s: the firmware's longest motion (from its ``P`` answer).
        estopped: the firmware's emergency stop is latched (as last reported).
    """

    def __init__(self, port: str, *, baud: int = 115200, ack_timeout_s: float = 0.3,
                 retries: int = 3, motion_timeout_s: float = 10.0, poll_s: float = 0.01,
                 clock: Callable[[], float] = time.monotonic, serial_port: Any = None):
        if ack_timeout_s <= 0 or motion_timeout_s <= 0 or poll_s <= 0:
            raise ValueError("timeouts must be > 0")
        if retries < 0:
            raise ValueError(f"retries must be >= 0, got {retries}")
        self.port = port
        self.baud = baud
        self.ack_timeout_s = ack_timeout_s
        self.retries = retries
        self.motion_timeout_s = motion_timeout_s
        self.poll_s = poll_s
        self.clock = clock
        self.firmware: str | None = None
        self.watchdog_s: float | None = None
        self.motion_cap_s: float | None = None
        self.estopped = False
        self.stats = {"commands": 0, "resends": 0, "bad_lines": 0, "stale_replies": 0,
                      "timeouts": 0, "errors": 0, "status_queries": 0, "heartbeats": 0}
        self._serial = serial_port
        self._buffer = b""
        self._seq = 0

    # ------------------------------------------------------------------ life cycle

    def open(self) -> str:
        """Open the port and check the firmware; returns ``"LEXKICK 2"``.

        Raises:
            HardwareError: the port cannot be opened, the firmware does not answer,
                or it speaks another protocol (version).
        """
        if self._serial is None:
            self._serial = _open_serial(self.port, self.baud, self.poll_s)
        try:
            self._serial.reset_input_buffer()
        except Exception:  # not every pyserial-like object has it; stale bytes are parsed away
            pass
        self._buffer = b""
        reply = self._command(PING)
        if reply.args[:1] != (PROTOCOL_NAME,) or reply.args[1:2] != (str(PROTOCOL_VERSION),) \
                or len(reply.args) != 5 or not reply.args[2].isdigit() \
                or not reply.args[3].isdigit() or int(reply.args[2]) <= 0:
            raise HardwareError(f"kicker on {self.port}: firmware answered "
                                f"{' '.join(reply.args)!r} to P, expected "
                                f"'{PROTOCOL_NAME} {PROTOCOL_VERSION} <T_ms> <cap_ms> <state>'")
        self.firmware = f"{PROTOCOL_NAME} {PROTOCOL_VERSION}"
        self.watchdog_s = int(reply.args[2]) / 1000.0
        self.motion_cap_s = int(reply.args[3]) / 1000.0
        self.estopped = reply.args[4] == STATE_ESTOP
        return self.firmware

    def close(self) -> None:
        """Close the port. Idempotent."""
        self.firmware = None
        if self._serial is not None:
            try:
                self._serial.close()
            finally:
                self._serial = None

    @property
    def is_open(self) -> bool:
        return self._serial is not None

    def __enter__(self) -> "KickerLink":
        self.open()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    # ------------------------------------------------------------------ commands

    def kick(self, speed_pct: int, *, idle: Callable[[], Any] | None = None) -> None:
        """Swing both arms forward at ``speed_pct`` (1..100) and back; returns when they are at rest."""
        if not 1 <= int(speed_pct) <= 100:
            raise ValueError(f"speed_pct must be in [1, 100], got {speed_pct}")
        self._command(KICK, int(speed_pct), wait_done=True, idle=idle)

    def circle(self, angle_deg: float, radius_m: float, *,
               idle: Callable[[], Any] | None = None) -> None:
        """Travel ``angle_deg`` (anticlockwise seen from above > 0) around the point ``radius_m`` ahead."""
        self._command(CIRCLE, round(angle_deg * 100), round(radius_m * 1000), wait_done=True,
                      idle=idle)

    def move(self, x_m: float, y_m: float, yaw_deg: float, *,
             idle: Callable[[], Any] | None = None) -> None:
        """Translate by ``(x_m, y_m)`` in the robot frame (x forward, y left) and turn by ``yaw_deg``."""
        self._command(MOVE, round(x_m * 1000), round(y_m * 1000), round(yaw_deg * 100),
                      wait_done=True, idle=idle)

    def stop(self) -> None:
        """Stop every motor now (a running motion then ends with ``ERR <its seq> STOPPED``)."""
        self._command(STOP, wait_done=True)

    def estop(self) -> None:
        """Latch the emergency stop: motors off, every motion refused until :meth:`clear_estop`."""
        self._command(ESTOP, wait_done=True)
        self.estopped = True

    def clear_estop(self) -> None:
        """Release a latched emergency stop (the operator's explicit reset)."""
        self._command(CLEAR_ESTOP, wait_done=True)
        self.estopped = False

    def status(self) -> KickerStatus:
        """Ask the firmware how it stands (``H``; also a watchdog heartbeat)."""
        return self._parse_status(self._command(HEARTBEAT))

    # ------------------------------------------------------------------ the exchange

    def _next_seq(self) -> int:
        self._seq = self._seq % MAX_SEQ + 1
        return self._seq

    def _write(self, line: bytes) -> None:
        try:
            self._serial.write(line)
            flush = getattr(self._serial, "flush", None)
            if flush is not None:
                flush()
        except Exception as e:  # serial.SerialException, OSError, SerialTimeoutException
            raise HardwareError(f"kicker on {self.port}: writing {line!r} failed: {e}") from e

    def _read_line(self, deadline: float, idle: Callable[[], Any] | None) -> bytes | None:
        """The next complete line received before ``deadline``, or None."""
        while True:
            newline = self._buffer.find(b"\n")
            if newline >= 0:
                line, self._buffer = self._buffer[:newline + 1], self._buffer[newline + 1:]
                return line
            if len(self._buffer) > 4 * MAX_LINE_BYTES:  # noise without newlines
                self.stats["bad_lines"] += 1
                self._buffer = b""
            if self.clock() >= deadline:
                return None
            try:
                waiting = self._serial.in_waiting
                chunk = self._serial.read(max(1, waiting))
            except Exception as e:
                raise HardwareError(f"kicker on {self.port}: reading failed: {e}") from e
            if chunk:
                self._buffer += chunk
            elif idle is not None:
                idle()

    def _next_reply(self, deadline: float, idle: Callable[[], Any] | None) -> Line | None:
        """The next readable line before ``deadline``; ``Line("BAD", None)`` for an unreadable one."""
        raw = self._read_line(deadline, idle)
        if raw is None:
            return None
        try:
            return parse_line(raw)
        except ProtocolError as e:
            self.stats["bad_lines"] += 1
            log.warning("kicker on %s: ignored a bad line: %s", self.port, e)
            return Line("BAD", None)

    def _await(self, seq: int, verbs: tuple[str, ...], deadline: float,
               idle: Callable[[], Any] | None, sent: bytes) -> Line | None:
        """The first reply to ``seq`` with a verb in ``verbs`` (or ERR), or None at ``deadline``.

        Returns the sentinel ``Line("RESEND", None)`` when the firmware reports a
        checksum error without a seq: it did not understand the line we sent.
        """
        while True:
            reply = self._next_reply(deadline, idle)
            if reply is None:
                return None
            if reply.verb == "BAD":
                continue
            if reply.verb == ERR and reply.seq is None:
                self.stats["bad_lines"] += 1
                log.warning("kicker on %s: firmware could not read %r (%s)", self.port, sent,
                            " ".join(reply.args))
                return Line("RESEND", None)
            if reply.seq != seq or reply.verb not in (*verbs, ERR):
                self.stats["stale_replies"] += 1
                continue
            return reply

    def _raise_err(self, reply: Line, sent: bytes) -> None:
        self.stats["errors"] += 1
        reason = reply.args[0] if reply.args else "UNKNOWN"
        if reason == "ESTOP":
            self.estopped = True
        raise KickerRefused(f"kicker on {self.port}: firmware answered "
                            f"'ERR {reply.seq} {' '.join(reply.args)}' to "
                            f"{sent.decode('ascii').strip()!r}", reason)

    def _parse_status(self, reply: Line) -> KickerStatus:
        if len(reply.args) != 3 or not reply.args[1].isdigit():
            raise HardwareError(f"kicker on {self.port}: firmware answered "
                                f"{' '.join(reply.args)!r} to H, expected "
                                f"'<state> <motion seq> <outcome>'")
        status = KickerStatus(reply.args[0], int(reply.args[1]), reply.args[2])
        self.estopped = status.state == STATE_ESTOP
        return status

    def _command(self, verb: str, *args: Any, wait_done: bool = False,
                 idle: Callable[[], Any] | None = None) -> Line:
        if self._serial is None:
            raise HardwareError(f"kicker on {self.port}: not open")
        seq = self._next_seq()
        line = encode_line(verb, seq, *args)
        self.stats["commands"] += 1
        attempts = self.retries + 1
        ack: Line | None = None
        for attempt in range(attempts):
            if attempt:
                self.stats["resends"] += 1
                log.info("kicker on %s: no answer to %r, resending (%d of %d)", self.port,
                         line, attempt, self.retries)
            self._write(line)
            reply = self._await(seq, (OK, DONE), self.clock() + self.ack_timeout_s, idle, line)
            if reply is None or reply.verb == "RESEND":
                continue
            if reply.verb == ERR:
                self._raise_err(reply, line)
            ack = reply
            break
        if ack is None:
            self.stats["timeouts"] += 1
            raise HardwareError(f"kicker on {self.port}: no answer to "
                                f"{line.decode('ascii').strip()!r} after {attempts} attempts of "
                                f"{self.ack_timeout_s:g} s (is the microcontroller powered and "
                                f"at {self.baud} baud?)")
        if not wait_done or ack.verb == DONE:
            return ack
        return self._await_done(verb, seq, line, idle)

    def _await_done(self, verb: str, seq: int, line: bytes,
                    idle: Callable[[], Any] | None) -> Line:
        """Wait for the ``DONE`` of the accepted command ``seq``, beating the watchdog.

        A line that cannot be read (ours may have been garbled on the way, or the
        firmware's ``DONE``) is followed by a status query at once; the answer
        says whether the motion still runs, ended, or failed.
        """
        started = self.clock()
        deadline = started + self.motion_timeout_s
        beat_s = (self.watchdog_s or self.ack_timeout_s) / 2.0
        next_beat = started + beat_s
        query_seq: int | None = None
        ask_now = False
        while True:
            now = self.clock()
            if now >= deadline:
                break
            if ask_now or now >= next_beat:
                query_seq = self._next_seq()
                self.stats["status_queries" if ask_now else "heartbeats"] += 1
                self._write(encode_line(HEARTBEAT, query_seq))
                next_beat = now + beat_s
                ask_now = False
            reply = self._next_reply(min(next_beat, deadline), idle)
            if reply is None:
                continue
            if reply.verb == "BAD" or (reply.verb == ERR and reply.seq is None):
                if reply.verb == ERR:
                    self.stats["bad_lines"] += 1
                ask_now = True
                continue
            if reply.seq == seq:
                if reply.verb == DONE:
                    return reply
                if reply.verb == ERR:
                    self._raise_err(reply, line)
                continue  # a replayed OK
            if reply.seq == query_seq and reply.verb == OK:
                status = self._parse_status(reply)
                if status.motion_seq != seq:
                    raise HardwareError(f"kicker on {self.port}: the firmware's last motion is "
                                        f"seq {status.motion_seq}, not the accepted "
                                        f"{line.decode('ascii').strip()!r} (did it restart?)")
                if status.outcome == DONE:
                    return Line(DONE, seq)
                if status.outcome != OUTCOME_RUNNING:
                    self._raise_err(Line(ERR, seq, (status.outcome,)), line)
                continue
            self.stats["stale_replies"] += 1
        self.stats["timeouts"] += 1
        if verb != STOP:
            try:
                self.stop()
            except HardwareError as e:
                log.error("kicker on %s: stop after a timeout failed too: %s", self.port, e)
        raise HardwareError(f"kicker on {self.port}: {line.decode('ascii').strip()!r} was "
                            f"accepted but did not finish within {self.motion_timeout_s:g} s "
                            f"(motors stopped)")
