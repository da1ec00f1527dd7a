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
:meth:`Firmware.fail_next`; the robot's e-stop button:
:meth:`Firmware.press_estop`. :attr:`Firmware.stops` records every time the
wheels were stopped and why, for the safety tests.
"""

from __future__ import annotations

import fcntl
import logging
import os
import select
import struct
import termios
import threading
import time
import tty
from collections.abc import Callable
from dataclasses import dataclass

from hardware_driver.kicker import (
    CIRCLE,
    CLEAR_ESTOP,
    DONE,
    ERR,
    ESTOP,
    HEARTBEAT,
    KICK,
    MAX_LINE_BYTES,
    MOVE,
    OK,
    OUTCOME_RUNNING,
    PING,
    PROTOCOL_NAME,
    PROTOCOL_VERSION,
    STATE_ESTOP,
    STATE_IDLE,
    STATE_MOVING,
    STATE_READY,
    STOP,
    ProtocolError,
    encode_line,
    parse_line,
)

log = logging.getLogger(__name__)

__all__ = ["Firmware", "KickerEmulator", "Executed", "WheelStop"]

#: Argument count and inclusive integer ranges of each command (docs/hardware.md).
_ARG_RANGES: dict[str, tuple[tuple[int, int], ...]] = {
    PING: (),
    KICK: ((1, 100),),                                        # speed, percent
    CIRCLE: ((-36000, 36000), (50, 3000)),                    # centidegrees, mm
    MOVE: ((-5000, 5000), (-5000, 5000), (-36000, 36000)),    # mm, mm, centidegrees
    STOP: (),
    HEARTBEAT: (),
    ESTOP: (),
    CLEAR_ESTOP: (),
}


@dataclass(frozen=True)
class Executed:
    """A command the emulated firmware actually carried out (not a replayed duplicate)."""

    verb: str
    seq: int
    args: tuple[int, ...]


@dataclass(frozen=True)
class WheelStop:
    """A motion that ended other than by finishing: when, which, why.

    Attributes:
        at: the firmware clock when the wheels (or arms) stopped.
        seq: the motion's seq.
        reason: ``STOPPED``, ``WATCHDOG``, ``TIMECAP`` or ``ESTOP``.
        silent_s: time since the last line the firmware could read.
    """

    at: float
    seq: int
    reason: str
    silent_s: float


class Firmware:
    """The microcontroller's protocol logic.

    Args:
        motion_s: how long a kick, circle or move takes.
        watchdog_s: the watchdog period T: a motion stops after 2T without a
            readable line from the host.
        motion_cap_s: no motion runs longer than this.
        clock: monotonic seconds.

    Attributes:
        executed: every command carried out, in order (duplicates answered from
            memory, ``H`` and ``P`` are not in it).
        stops: every motion that was cut short, in order.
        mute: while True, nothing is answered (a dead or unplugged board).
        estop: the emergency stop is latched.
        kicker_armed: False after a watchdog stop until the next ``P``.
    """

    def __init__(self, *, motion_s: float = 0.2, watchdog_s: float = 0.25,
                 motion_cap_s: float = 15.0, clock: Callable[[], float] = time.monotonic):
        if watchdog_s <= 0 or motion_cap_s <= 0:
            raise ValueError("watchdog_s and motion_cap_s must be > 0")
        self.motion_s = motion_s
        self.watchdog_s = watchdog_s
        self.motion_cap_s = motion_cap_s
        self.clock = clock
        self.executed: list[Executed] = []
        self.stops: list[WheelStop] = []
        self.mute = False
        self.estop = False
        self.kicker_armed = True
        self._buffer = b""
        self._last_line: bytes | None = None     # the last command, for duplicate detection
        self._last_replies: list[bytes] = []     # what was sent for it so far
        self._motion: tuple[int, float] | None = None       # (seq, start time) of the running one
        self._last_motion: tuple[int, str] = (0, DONE)       # (seq, outcome) for H
        self._last_rx = 0.0
        self._heard()
        self._drop = 0
        self._drop_verb: str | None = None
        self._corrupt = 0
        self._fail_reason: str | None = None
        self._lock = threading.Lock()

    @property
    def moving(self) -> bool:
        """A motion is running (wheels or arms powered)."""
        with self._lock:
            return self._motion is not None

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

    def press_estop(self) -> bytes:
        """The robot's e-stop button: latch, stop any motion; returns the bytes to send."""
        with self._lock:
            return b"".join(self._latch_estop())

    # ------------------------------------------------------------------ protocol

    def feed(self, data: bytes) -> bytes:
        """Take received bytes; return the bytes to send back."""
        out = []
        with self._lock:
            out.extend(self._tick())  # a deadline that passed before these bytes came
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
        """Advance time: the bytes to send because a motion finished or was cut short."""
        with self._lock:
            return b"".join(self._tick())

    def seconds_to_next_event(self) -> float | None:
        """Time until the running motion ends or the watchdog fires (None: nothing scheduled)."""
        with self._lock:
            if self._motion is None:
                return None
            started = self._motion[1]
            end = self._motion_seconds_left(self.clock() - started)
            due = min(started + self.motion_cap_s,
                      self.clock() + 2 * self.watchdog_s - self._silence())
            if end is not None:
                due = min(due, self.clock() + end)
            return max(0.0, due - self.clock())

    # ------------------------------------------------------------------ the watchdog

    def _heard(self) -> None:
        """A readable line came from the host now."""
        self._last_rx = self.clock()

    def _silence(self) -> float:
        """How long the host has been silent, as the watchdog counts it."""
        return self.clock() - self._last_rx

    # ------------------------------------------------------------------ the motors
    # What a motion does to the robot. This firmware only times it (``motion_s``);
    # a subclass can drive a simulated robot instead (hardware_driver.hil).

    def _start_motors(self, verb: str, args: tuple[int, ...]) -> None:
        """A motion command was accepted: start the wheels or the arms."""

    def _stop_motors(self) -> None:
        """A motion is cut short (S, E, the watchdog, the time cap): stop everything now."""

    def _motion_finished(self, elapsed_s: float) -> bool:
        """The running motion has ended by itself, ``elapsed_s`` after it started.

        A timed motion longer than the cap never ends by itself: the cap cuts it.
        """
        return self.motion_s <= self.motion_cap_s and elapsed_s >= self.motion_s

    def _motion_seconds_left(self, elapsed_s: float) -> float | None:
        """How long the running motion has still to go (None: not known in advance)."""
        return max(0.0, self.motion_s - elapsed_s)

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

    def _cut(self, reason: str) -> list[bytes]:
        """Stop the running motion now, ending it with ``ERR <seq> <reason>``."""
        if self._motion is None:
            return []
        seq = self._motion[0]
        self._motion = None
        self._stop_motors()
        now = self.clock()
        self.stops.append(WheelStop(now, seq, reason, self._silence()))
        self._last_motion = (seq, reason)
        return [self._send(encode_line(ERR, seq, reason),
                           remember=self._last_line is not None
                           and self._last_line.split(b" ")[1:2] == [str(seq).encode()])]

    def _latch_estop(self) -> list[bytes]:
        self.estop = True
        return self._cut("ESTOP")

    def _on_line(self, raw: bytes) -> list[bytes]:
        if raw.strip() == b"":
            return []
        try:
            line = parse_line(raw)
        except ProtocolError:
            return [self._send(encode_line(ERR, None, "CHECKSUM"))]
        if line.seq is None or not 1 <= line.seq <= 65535:
            return [self._send(encode_line(ERR, None, "SYNTAX"))]
        self._heard()  # a readable line from the host feeds the watchdog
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
            self._last_motion = (0, DONE)
            self.kicker_armed = True
            return [self._send(encode_line(OK, line.seq, PROTOCOL_NAME, PROTOCOL_VERSION,
                                           round(self.watchdog_s * 1000),
                                           round(self.motion_cap_s * 1000),
                                           STATE_ESTOP if self.estop else STATE_READY))]
        if line.verb == HEARTBEAT:  # outside the duplicate memory: it never moves anything
            state = STATE_ESTOP if self.estop else \
                STATE_MOVING if self._motion is not None else STATE_IDLE
            motion_seq, outcome = (self._motion[0], OUTCOME_RUNNING) if self._motion is not None \
                else self._last_motion
            return [self._send(encode_line(OK, line.seq, state, motion_seq, outcome))]
        if line.verb in (STOP, ESTOP, CLEAR_ESTOP):
            out = self._latch_estop() if line.verb == ESTOP else self._cut("STOPPED")
            if line.verb == CLEAR_ESTOP:
                self.estop = False
            self._last_line, self._last_replies = raw, []
            self.executed.append(Executed(line.verb, line.seq, values))
            out.append(self._send(encode_line(OK, line.seq), remember=True))
            out.append(self._send(encode_line(DONE, line.seq), remember=True))
            return out
        if self.estop:
            return [self._send(encode_line(ERR, line.seq, "ESTOP"))]
        if self._motion is not None:
            return [self._send(encode_line(ERR, line.seq, "BUSY"))]
        if line.verb == KICK and not self.kicker_armed:
            return [self._send(encode_line(ERR, line.seq, "DISARMED"))]
        self._last_line, self._last_replies = raw, []
        self.executed.append(Executed(line.verb, line.seq, values))
        self._motion = (line.seq, self.clock())
        self._start_motors(line.verb, values)
        return [self._send(encode_line(OK, line.seq), remember=True)]

    def _tick(self) -> list[bytes]:
        if self._motion is None:
            return []
        now = self.clock()
        if self._silence() > 2 * self.watchdog_s:
            self.kicker_armed = False
            return self._cut("WATCHDOG")
        seq, started = self._motion
        if not self._motion_finished(now - started):
            return self._cut("TIMECAP") if now - started >= self.motion_cap_s else []
        self._motion = None
        if self._fail_reason is not None:
            reason, self._fail_reason = self._fail_reason, None
            self._last_motion = (seq, reason)
            return [self._send(encode_line(ERR, seq, reason), remember=True)]
        self._last_motion = (seq, DONE)
        return [self._send(encode_line(DONE, seq), remember=True)]


class KickerEmulator:
    """:class:`Firmware` served on a pseudo-terminal, in a daemon thread.

    Use as a context manager or ``start()`` / ``stop()``; :attr:`port` is the
    path to give pyserial (``/dev/pts/N``).

    Args:
        firmware: the protocol logic (default: a new :class:`Firmware`).
        motion_s, watchdog_s, motion_cap_s: those of the default firmware.
    """

    def __init__(self, firmware: Firmware | None = None, *, motion_s: float = 0.2,
                 watchdog_s: float = 0.25, motion_cap_s: float = 15.0):
        self.firmware = firmware if firmware is not None else \
            Firmware(motion_s=motion_s, watchdog_s=watchdog_s, motion_cap_s=motion_cap_s)
        self._master: int | None = None
        self._slave: int | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._write_lock = threading.Lock()  # lines from two threads never interleave
        self._io_lock = threading.Lock()     # one thread at a time reads and answers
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
                select.select([master], [], [], wait)
                if not self._answer(master):
                    with self._io_lock:
                        self.send(self.firmware.poll())
            except OSError:  # closed under us by stop()
                return

    def _answer(self, master: int) -> bool:
        """Read what the host has sent (without waiting) and answer it; False if nothing came."""
        with self._io_lock:
            readable, _, _ = select.select([master], [], [], 0)
            if not readable:
                return False
            self.send(self.firmware.feed(os.read(master, 256)))
            return True

    def answer_pending(self) -> None:
        """Read and answer, from the caller's thread, every line the host has sent so far.

        The simulated camera calls it before it runs the simulation on, so a command
        the host wrote before asking for a frame acts from that frame on, whichever
        thread happens to read it (hardware_driver.hil).
        """
        master = self._master
        if master is None:
            return
        while self._answer(master):
            pass

    def send(self, data: bytes) -> None:
        """Send bytes to the host (the firmware's answers made outside this thread)."""
        if data and self._master is not None:
            with self._write_lock:
                os.write(self._master, data)

    def deliver(self, data: bytes, timeout_s: float = 0.1) -> None:
        """Send bytes and wait (up to ``timeout_s``) until the host's end can read them.

        The pty moves bytes to the host's end asynchronously; a caller in the
        host's own thread (the simulated camera, hardware_driver.hil) waits so
        that the host's next read finds them, whatever the machine's load.
        """
        if not data or self._slave is None:
            return
        before = self._readable_by_host()
        self.send(data)
        deadline = time.monotonic() + timeout_s
        while self._readable_by_host() < before + len(data) and time.monotonic() < deadline:
            time.sleep(0.0002)

    def _readable_by_host(self) -> int:
        try:
            return struct.unpack("i", fcntl.ioctl(self._slave, termios.FIONREAD, b"\0" * 4))[0]
        except (OSError, TypeError):
            return 0

    def press_estop(self) -> None:
        """Press the robot's e-stop button (the firmware latches and tells the host)."""
        self.send(self.firmware.press_estop())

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
