"""A firmware emulator for the kicker protocol, on a pseudo-terminal pair.

:class:`Firmware` is the protocol logic of the microcontroller, with no I/O: it
takes received bytes and the time, and returns the bytes to send. It is the
reference behaviour docs/hardware.md describes (a firmware writer can port it
line by line). :class:`KickerEmulator` runs it in a thread on the master side
of ``os.openpty()`` (the slave set to raw mode with ``tty.setraw`` so that the
line discipline neither echoes nor translates newlines) and hands out the
slave's path, which pyserial opens like any serial device. Tests and
``lexlcm driver --kicker emulator`` use it.

Fault injection (tests): :meth:`Firmware.drop_replies`,
:meth:`Firmware.corrupt_replies`, :attr:`Firmware.mute`,
:meth:`Firmware.fail_next`.
"""

from __future__ import annotations

import logging
import os
import select
import threading
import time
import tty
from collections.abc import Callable
from dataclasses import dataclass

from hardware_driver.kicker import (CIRCLE, DONE, ERR, KICK, MAX_LINE_BYTES, MOVE, OK, PING,
                                    PROTOCOL_NAME, PROTOCOL_VERSION, STOP, ProtocolError,
                                    encode_line, parse_line)

log = logging.getLogger(__name__)

__all__ = ["Firmware", "KickerEmulator", "Executed"]

#: Argument count and inclusive integer ranges of each command (docs/hardware.md).
_ARG_RANGES: dict[str, tuple[tuple[int, int], ...]] = {
    PING: (),
    KICK: ((1, 100),),                                        # speed, percent
    CIRCLE: ((-36000, 36000), (50, 3000)),                    # centidegrees, mm
    MOVE: ((-5000, 5000), (-5000, 5000), (-36000, 36000)),    # mm, mm, centidegrees
    STOP: (),
}


@dataclass(frozen=True)
class Executed:
    """A command the emulated firmware actually carried out (not a replayed duplicate)."""

    verb: str
    seq: int
    args: tuple[int, ...]


class Firmware:
    """The microcontroller's protocol logic.

    Args:
        motion_s: how long a kick, circle or move takes.
        clock: monotonic seconds.

    Attributes:
        executed: every command carried out, in order (duplicates answered from
            memory are not in it).
        mute: while True, nothing is answered (a dead or unplugged board).
    """

    def __init__(self, *, motion_s: float = 0.2, clock: Callable[[], float] = time.monotonic):
        self.motion_s = motion_s
        self.clock = clock
        self.executed: list[Executed] = []
        self.mute = False
        self._buffer = b""
        self._last_line: bytes | None = None     # the last command, for duplicate detection
        self._last_replies: list[bytes] = []     # what was sent for it so far
        self._motion: tuple[int, float] | None = None  # (seq, end time) of the running motion
        self._drop = 0
        self._drop_verb: str | None = None
        self._corrupt = 0
        self._fail_reason: str | None = None
        self._lock = threading.Lock()

    # ------------------------------------------------------------------ faults

    def drop_replies(self, n: int = 1, verb: str | None = None) -> None:
        """Do not send the next ``n`` replies (of ``verb`` only, if given); the firmware still acts and remembers them."""
        with self._lock:
            self._drop += n
            self._drop_verb = verb

    def corrupt_replies(self, n: int = 1) -> None:
        """Send the next ``n`` replies with a wrong checksum."""
        with self._lock:
            self._corrupt += n

    def fail_next(self, reason: str = "STALL") -> None:
        """Let the next motion command end with ``ERR <seq> <reason>`` instead of ``DONE``."""
        with self._lock:
            self._fail_reason = reason

    # ------------------------------------------------------------------ protocol

    def feed(self, data: bytes) -> bytes:
        """Take received bytes; return the bytes to send back."""
        out = []
        with self._lock:
            self._buffer += data
            while True:
                newline = self._buffer.find(b"\n")
                if newline < 0:
                    if len(self._buffer) > MAX_LINE_BYTES:  # noise: resynchronise
                        self._buffer = b""
                        out.append(self._send(encode_line(ERR, None, "SYNTAX")))
                    break
                raw, self._buffer = self._buffer[:newline + 1], self._buffer[newline + 1:]
                out.extend(self._on_line(raw))
            out.extend(self._tick())
        return b"".join(out)

    def poll(self) -> bytes:
        """Advance time: the bytes to send because a motion finished (``DONE``)."""
        with self._lock:
            return b"".join(self._tick())

    def seconds_to_next_event(self) -> float | None:
        """Time until the running motion ends (None: nothing scheduled)."""
        with self._lock:
            if self._motion is None:
                return None
            return max(0.0, self._motion[1] - self.clock())

    def _send(self, line: bytes, *, remember: bool = False) -> bytes:
        if remember:
            self._last_replies.append(line)
        if self.mute:
            return b""
        if self._drop and (self._drop_verb is None
                           or line.startswith(self._drop_verb.encode("ascii") + b" ")):
            self._drop -= 1
            return b""
        if self._corrupt:
            self._corrupt -= 1
            body, _, given = line.rstrip(b"\n").rpartition(b"*")
            wrong = f"{int(given, 16) ^ 0x5A:02X}".encode("ascii")
            return body + b"*" + wrong + b"\n"
        return line

    def _on_line(self, raw: bytes) -> list[bytes]:
        if raw.strip() == b"":
            return []
        try:
            line = parse_line(raw)
        except ProtocolError:
            return [self._send(encode_line(ERR, None, "CHECKSUM"))]
        if line.seq is None or not 1 <= line.seq <= 65535:
            return [self._send(encode_line(ERR, None, "SYNTAX"))]
        if line.verb != PING and raw == self._last_line:
            # a resend of the last command: replay what was said, never act twice
            return [self._send(r) for r in self._last_replies]
        spec = _ARG_RANGES.get(line.verb)
        if spec is None or len(line.args) != len(spec):
            return [self._send(encode_line(ERR, line.seq, "SYNTAX"))]
        try:
            values = tuple(int(a) for a in line.args)
        except ValueError:
            return [self._send(encode_line(ERR, line.seq, "SYNTAX"))]
        if any(not lo <= v <= hi for v, (lo, hi) in zip(values, spec)):
            return [self._send(encode_line(ERR, line.seq, "RANGE"))]
        if line.verb == PING:
            self._last_line, self._last_replies = None, []  # P clears the duplicate memory
            return [self._send(encode_line(OK, line.seq, PROTOCOL_NAME, PROTOCOL_VERSION))]
        if line.verb == STOP:
            out = []
            if self._motion is not None:
                stopped_seq = self._motion[0]
                self._motion = None
                out.append(self._send(encode_line(ERR, stopped_seq, "STOPPED")))
            self._last_line, self._last_replies = raw, []
            self.executed.append(Executed(STOP, line.seq, values))
            out.append(self._send(encode_line(OK, line.seq), remember=True))
            out.append(self._send(encode_line(DONE, line.seq), remember=True))
            return out
        if self._motion is not None:
            return [self._send(encode_line(ERR, line.seq, "BUSY"))]
        self._last_line, self._last_replies = raw, []
        self.executed.append(Executed(line.verb, line.seq, values))
        self._motion = (line.seq, self.clock() + self.motion_s)
        return [self._send(encode_line(OK, line.seq), remember=True)]

    def _tick(self) -> list[bytes]:
        if self._motion is None or self.clock() < self._motion[1]:
            return []
        seq = self._motion[0]
        self._motion = None
        if self._fail_reason is not None:
            reason, self._fail_reason = self._fail_reason, None
            return [self._send(encode_line(ERR, seq, reason), remember=True)]
        return [self._send(encode_line(DONE, seq), remember=True)]


class KickerEmulator:
    """:class:`Firmware` served on a pseudo-terminal, in a daemon thread.

    Use as a context manager or ``start()`` / ``stop()``; :attr:`port` is the
    path to give pyserial (``/dev/pts/N``).

    Args:
        firmware: the protocol logic (default: a new :class:`Firmware`).
        motion_s: motion duration of the default firmware.
    """

    def __init__(self, firmware: Firmware | None = None, *, motion_s: float = 0.2):
        self.firmware = firmware if firmware is not None else Firmware(motion_s=motion_s)
        self._master: int | None = None
        self._slave: int | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self.port: str | None = None

    def start(self) -> str:
        """Open the pty pair and start serving; returns the port path."""
        if self._thread is not None:
            return self.port
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        # The slave stays open here: when its last descriptor closes, reads on the
        # master fail with EIO, and the host's reopen would find a hung-up line.
        self.port = os.ttyname(self._slave)
        self._stop.clear()
        self._thread = threading.Thread(target=self._serve, name="kicker-emulator", daemon=True)
        self._thread.start()
        return self.port

    def _serve(self) -> None:
        master = self._master
        while not self._stop.is_set():
            try:
                due = self.firmware.seconds_to_next_event()
                wait = 0.05 if due is None else min(0.05, due)
                readable, _, _ = select.select([master], [], [], wait)
                data = os.read(master, 256) if readable else b""
            except OSError:  # closed under us by stop()
                return
            out = self.firmware.feed(data) if data else self.firmware.poll()
            if out:
                try:
                    os.write(master, out)
                except OSError:
                    return

    def stop(self) -> None:
        """Stop the thread and close both ends. Idempotent."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        for fd in (self._master, self._slave):
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self._master = self._slave = None

    def __enter__(self) -> "KickerEmulator":
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()
