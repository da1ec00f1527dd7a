"""``lexlcm record`` and ``lexlcm replay``, and the Python API under them.

Logs are standard LCM event logs written and read with ``lcm.EventLog``, so
they interoperate with LCM's own tools: ``lcm-logplayer`` plays what ``lexlcm
record`` wrote, ``lexlcm replay`` and ``lexlcm spy --log`` read what
``lcm-logger`` wrote. Each event's timestamp is the wall-clock time, in
microseconds since the epoch, at which the recorder handled it: normally well
under a millisecond after its arrival (``lcm-logger`` stamps the receive
thread's time, which the Python binding does not expose).

API, in the order a replay-as-world would use it:

* :func:`iter_log` - the events of a log, filtered by a channel regex;
* :func:`replay_into` - feed a log to a :class:`~lexlcm.bus.node.Node` (through its
  own subscriptions: decoding, counters, handlers) or to a
  ``handler(channel, data)`` in this process, as fast as possible or paced;
* :func:`replay` - publish a log onto the bus (``lexlcm replay``);
* :func:`record` - write the bus to a log (``lexlcm record``).

Channel filters are Python regular expressions that must match the whole
channel name (as LCM's subscriptions do).
"""

from __future__ import annotations

import os
import re
import struct
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

from lexlcm.bus.transport import SELF_TEST_CHANNEL, open_lcm, resolve_url
from lexlcm.errors import ConfigError, TransportError

#: Longest single sleep while pacing, seconds, so that a stop request is noticed.
MAX_SLEEP_S = 0.05
#: Longest wait inside one spin while recording, seconds.
RECORD_POLL_S = 0.05
#: Every event of an LCM log starts with this word (big-endian), then the event
#: number (int64), the timestamp (int64, us), the channel's and the data's lengths
#: (int32 each), the channel name and the data.
LOG_SYNC_WORD = 0xEDA1DA01
_EVENT_HEADER = struct.Struct(">IqqII")


def _compile_channels(pattern: str, option: str = "--channels") -> re.Pattern[str]:
    try:
        return re.compile(pattern)
    except re.error as e:
        raise ConfigError(f"bad channel regular expression {pattern!r}: {e}",
                          key_path=option) from e


@dataclass
class LogStats:
    """What a record or replay moved.

    Attributes:
        path: the log file.
        events: events written (record) or delivered (replay).
        bytes: their payload bytes.
        skipped: events of the log that the channel filter left out (replay).
        omitted: messages left out for their size (record with ``max_size``).
        channels: events per channel.
        first_utime, last_utime: timestamps of the first and last event moved (0 if none).
        wall_s: wall-clock seconds the operation took.
    """

    path: str
    events: int = 0
    bytes: int = 0
    skipped: int = 0
    omitted: int = 0
    channels: dict[str, int] = field(default_factory=dict)
    first_utime: int = 0
    last_utime: int = 0
    wall_s: float = 0.0

    def add(self, channel: str, size: int, utime: int) -> None:
        self.events += 1
        self.bytes += size
        self.channels[channel] = self.channels.get(channel, 0) + 1
        if not self.first_utime:
            self.first_utime = utime
        self.last_utime = utime

    def summary(self) -> str:
        """One line for the terminal."""
        span = (self.last_utime - self.first_utime) / 1e6 if self.events else 0.0
        return (f"{self.events} events, {self.bytes / 1e6:.2f} MB on {len(self.channels)} "
                f"channels, {span:.1f} s of log time")


# ---------------------------------------------------------------------- reading

@dataclass(frozen=True)
class LogEntry:
    """The header of one event of a log (what :func:`scan_log` reads without the data).

    Attributes:
        utime: the event's timestamp, microseconds.
        channel: its channel.
        size: its payload's length in bytes.
        offset: byte offset of the payload in the file.
    """

    utime: int
    channel: str
    size: int
    offset: int


def check_is_log(path: str | os.PathLike[str]) -> None:
    """Raise :class:`TransportError` unless ``path`` is readable and empty or starts like an LCM log.

    ``lcm.EventLog`` reads a file of another kind as a log with no events; this
    check makes ``spy --log README.md`` an error instead of an empty table.
    """
    path = os.fspath(path)
    try:
        with open(path, "rb") as f:
            head = f.read(4)
    except OSError as e:
        raise TransportError(f"cannot read LCM log {path!r}: {e.strerror or e}") from e
    if head and (len(head) < 4 or struct.unpack(">I", head)[0] != LOG_SYNC_WORD):
        raise TransportError(f"{path}: not an LCM log (no LCM event header at byte 0)")


def scan_log(path: str | os.PathLike[str]) -> Iterator[LogEntry]:
    """Yield the event headers of a log, skipping over the payloads (fast on a large log).

    LCM's self-test channel is left out. A log cut short (a recorder killed
    mid-write) ends at its last complete event.

    Raises:
        TransportError: the file cannot be read or is not an LCM log.
    """
    path = os.fspath(path)
    check_is_log(path)
    with open(path, "rb") as f:
        size = os.fstat(f.fileno()).st_size
        while True:
            header = f.read(_EVENT_HEADER.size)
            if len(header) < _EVENT_HEADER.size:
                return
            sync, _, utime, channel_len, data_len = _EVENT_HEADER.unpack(header)
            if sync != LOG_SYNC_WORD:
                raise TransportError(f"{path}: broken LCM log (no event header at byte "
                                     f"{f.tell() - _EVENT_HEADER.size})")
            channel = f.read(channel_len).decode("utf-8", "replace")
            offset = f.tell()
            if offset + data_len > size:
                return
            f.seek(data_len, os.SEEK_CUR)
            if channel != SELF_TEST_CHANNEL:
                yield LogEntry(utime, channel, data_len, offset)


def log_channels(path: str | os.PathLike[str]) -> dict[str, int]:
    """Event count per channel of a log (headers only, see :func:`scan_log`)."""
    counts: dict[str, int] = {}
    for entry in scan_log(path):
        counts[entry.channel] = counts.get(entry.channel, 0) + 1
    return counts


def iter_log(path: str | os.PathLike[str], channels: str = ".*") -> Iterator[Any]:
    """Yield the ``lcm.Event`` s of a log (``.timestamp``, ``.channel``, ``.data``) in file order.

    LCM's self-test channel is never yielded.

    Args:
        path: an LCM event log.
        channels: regex that a channel name must match in full.

    Raises:
        TransportError: the file cannot be opened or read as an LCM log.
        ConfigError: ``channels`` is not a valid regular expression.
    """
    import lcm

    wanted = _compile_channels(channels)
    check_is_log(path)
    try:
        log = lcm.EventLog(os.fspath(path), "r")
    except (OSError, ValueError) as e:
        raise TransportError(f"cannot read LCM log {os.fspath(path)!r}: {e}") from e
    try:
        for event in log:
            if event.channel != SELF_TEST_CHANNEL and wanted.fullmatch(event.channel):
                yield event
    finally:
        log.close()


def _paced(events: Iterator[Any], speed: float, *, clock: Callable[[], float],
           sleep: Callable[[float], None], stop: Callable[[], bool]) -> Iterator[Any]:
    """Yield events no earlier than their log time (relative to the first) divided by ``speed``."""
    if speed < 0:
        raise ValueError(f"speed must be >= 0 (0 = as fast as possible), got {speed}")
    log_t0 = wall_t0 = None
    for event in events:
        if stop():
            return
        if speed > 0:
            if log_t0 is None:
                log_t0, wall_t0 = event.timestamp, clock()
            due = wall_t0 + (event.timestamp - log_t0) / 1e6 / speed
            while True:
                wait = due - clock()
                if wait <= 0:
                    break
                if stop():
                    return
                sleep(min(wait, MAX_SLEEP_S))
        yield event


# ---------------------------------------------------------------------- replay

def replay_into(log_path: str | os.PathLike[str], target: Any, channels: str = ".*", *,
                speed: float = 0.0, clock: Callable[[], float] = time.monotonic,
                sleep: Callable[[float], None] = time.sleep,
                stop: Callable[[], bool] = lambda: False) -> LogStats:
    """Feed a log to a node or a handler in this process, in log order.

    Args:
        log_path: the LCM log.
        target: a :class:`~lexlcm.bus.node.Node` on ``memq://`` (each event is
            published on the node's own LCM instance and the node spun once, so
            it reaches the node's subscriptions exactly as live traffic would:
            decode checks, counters, handlers, latest-only queues), or a
            callable ``handler(channel, data)`` (raw payloads, like
            ``Node.subscribe_raw``).
        channels: regex that a channel name must match in full.
        speed: 0 = as fast as possible (the default: a test or an offline
            learner does not wait), 1 = the log's pace, 2 = twice as fast...
        clock, sleep: injected by tests when ``speed > 0``.
        stop: polled before each event; true ends the replay early.

    Returns:
        The :class:`LogStats` of what was delivered.

    Raises:
        ValueError: ``target`` is a node on a network URL (its events would
            reach every process on the bus: use :func:`replay`), or neither a
            node nor a callable.
    """
    deliver: Callable[[str, bytes], Any]
    if hasattr(target, "spin_once") and hasattr(target, "lc"):
        url = getattr(target, "url", None)
        if url and not url.startswith("memq://"):
            raise ValueError(f"replay_into needs a node on memq://, got one on {url!r}; "
                             f"use replay() to play a log onto the bus")
        node = target

        def deliver(channel: str, data: bytes) -> None:
            node.lc.publish(channel, data)
            node.spin_once(0.0)
    elif callable(target):
        deliver = target
    else:
        raise ValueError(f"target must be a Node or a callable(channel, data), got {target!r}")
    stats = LogStats(path=os.fspath(log_path))
    started = time.monotonic()
    for event in _paced(iter_log(log_path, channels), speed, clock=clock, sleep=sleep, stop=stop):
        deliver(event.channel, event.data)
        stats.add(event.channel, len(event.data), event.timestamp)
    stats.wall_s = time.monotonic() - started
    return stats


def replay(log_path: str | os.PathLike[str], *, url: str | None = None, speed: float = 1.0,
           channels: str = ".*", lc: Any = None, clock: Callable[[], float] = time.monotonic,
           sleep: Callable[[float], None] = time.sleep,
           stop: Callable[[], bool] = lambda: False) -> LogStats:
    """Publish the events of a log onto the bus at ``speed`` times their recorded pace.

    Args:
        log_path: the LCM log.
        url: LCM URL to publish on (:func:`~lexlcm.bus.transport.resolve_url`).
        speed: playback speed; 0 = as fast as possible.
        channels: regex that a channel name must match in full.
        lc: an open ``lcm.LCM`` to publish on instead of opening ``url``.
        clock, sleep, stop: see :func:`replay_into`.

    Returns:
        The :class:`LogStats` of what was published (``skipped``: filtered out).
    """
    if speed < 0:
        raise ConfigError(f"expected a speed >= 0 (0 = as fast as possible), got {speed}",
                          key_path="--speed")
    wanted = _compile_channels(channels)
    if lc is None:
        lc = open_lcm(resolve_url(url))
    stats = LogStats(path=os.fspath(log_path))
    started = time.monotonic()

    def counted(events: Iterator[Any]) -> Iterator[Any]:
        for event in events:
            if wanted.fullmatch(event.channel):
                yield event
            else:
                stats.skipped += 1

    for event in _paced(counted(iter_log(log_path)), speed, clock=clock, sleep=sleep, stop=stop):
        try:
            lc.publish(event.channel, event.data)
        except (OSError, RuntimeError) as e:
            raise TransportError(f"publishing {len(event.data)} bytes on {event.channel!r} "
                                 f"failed: {e}") from e
        stats.add(event.channel, len(event.data), event.timestamp)
    stats.wall_s = time.monotonic() - started
    return stats


# ---------------------------------------------------------------------- record

def record(path: str | os.PathLike[str], *, url: str | None = None, channels: str = ".*",
           duration_s: float | None = None, overwrite: bool = False, lc: Any = None,
           max_size: int | None = None, max_size_channels: str = ".*",
           install_signal_handlers: bool = False, stop: Callable[[], bool] = lambda: False,
           on_ready: Callable[[Any], None] | None = None,
           clock: Callable[[], float] = time.monotonic) -> LogStats:
    """Write every message on channels matching ``channels`` to a standard LCM log.

    Recording stops after ``duration_s``, when ``stop()`` is true, or at
    SIGINT/SIGTERM (with ``install_signal_handlers``); the log is closed (and so
    flushed) in every case, including errors.

    Args:
        path: log file to create.
        url: LCM URL to listen on (:func:`~lexlcm.bus.transport.resolve_url`).
        channels: regex that a channel name must match in full.
        duration_s: stop after this many seconds; ``None``: until stopped.
        overwrite: replace an existing file instead of refusing.
        lc: an open ``lcm.LCM`` to listen on instead of opening ``url``.
        max_size: messages larger than this many bytes on the channels matching
            ``max_size_channels`` are left out (counted in ``omitted``); ``None``: none.
        max_size_channels: regex of the channels ``max_size`` applies to.
        install_signal_handlers: make SIGINT/SIGTERM stop the recording (main thread only).
        stop: polled between spins.
        on_ready: called with the recording node once it is subscribed.
        clock: monotonic seconds, for ``duration_s``.

    Returns:
        The :class:`LogStats` of what was written.

    Raises:
        ConfigError: the file exists and ``overwrite`` is false, or a bad regex.
        TransportError: the log cannot be written, or LCM failed.
    """
    import lcm

    from lexlcm.bus.node import Node

    path = os.fspath(path)
    _compile_channels(channels)
    size_limited = _compile_channels(max_size_channels, "--max-size-channels")
    if max_size is not None and max_size < 0:
        raise ConfigError(f"expected a size >= 0 bytes, got {max_size}", key_path="--max-size")
    if duration_s is not None and duration_s <= 0:
        raise ConfigError(f"expected a duration > 0 s, got {duration_s}", key_path="--duration")
    if os.path.exists(path) and not overwrite:
        raise ConfigError(f"{path} exists; remove it or choose another file name",
                          key_path="FILE")
    try:
        log = lcm.EventLog(path, "w", overwrite=overwrite)
    except (OSError, ValueError) as e:
        raise TransportError(f"cannot create LCM log {path!r}: {e}") from e
    stats = LogStats(path=path)
    write_error: list[Exception] = []

    def on_payload(channel: str, data: bytes) -> None:
        if write_error:
            return
        if max_size is not None and len(data) > max_size and size_limited.fullmatch(channel):
            stats.omitted += 1
            return
        utime = time.time_ns() // 1000
        try:
            log.write_event(utime, channel, data)
        except (OSError, ValueError, RuntimeError) as e:
            write_error.append(e)
            return
        stats.add(channel, len(data), utime)

    started = time.monotonic()
    try:
        node = Node("record", url=None if lc is not None else resolve_url(url), lc=lc,
                    heartbeat_period_s=None, clock=clock)
        try:
            if install_signal_handlers:
                node.install_signal_handlers()
            node.subscribe_raw(channels, on_payload, queue="deep")
            if on_ready is not None:
                on_ready(node)
            deadline = None if duration_s is None else clock() + duration_s
            while not node.stop_requested and not stop() and not write_error:
                wait = RECORD_POLL_S
                if deadline is not None:
                    remaining = deadline - clock()
                    if remaining <= 0:
                        break
                    wait = min(wait, remaining)
                node.spin_once(wait)
            if not write_error:
                node.spin_once(0.0)  # what already arrived belongs in the log
        finally:
            node.close()
    finally:
        log.close()
        stats.wall_s = time.monotonic() - started
    if write_error:
        raise TransportError(f"writing LCM log {path!r} failed after {stats.events} events: "
                             f"{write_error[0]}") from write_error[0]
    return stats


# ---------------------------------------------------------------------- command line

def record_main(args: Any) -> int:
    """``lexlcm record FILE [--url URL] [--prefix P] [--channels REGEX] [--duration S]``."""
    url = resolve_url(args.url)
    channels = args.channels
    prefix = getattr(args, "prefix", None)
    if prefix:
        _compile_channels(channels)
        channels = re.escape(prefix) + "(?:" + channels + ")"

    def ready(node: Any) -> None:
        print(f"lexlcm record: recording {channels!r} on {url} to {args.output} "
              f"(Ctrl-C to stop)", file=sys.stderr, flush=True)

    stats = record(args.output, url=url, channels=channels, duration_s=args.duration,
                   max_size=getattr(args, "max_size", None),
                   max_size_channels=getattr(args, "max_size_channels", ".*"),
                   install_signal_handlers=True, on_ready=ready)
    omitted = f" ({stats.omitted} larger than {args.max_size} bytes left out)" \
        if stats.omitted else ""
    print(f"lexlcm record: wrote {stats.summary()} to {args.output}{omitted}", file=sys.stderr)
    return 0


def replay_main(args: Any) -> int:
    """``lexlcm replay FILE [--url URL] [--speed X] [--channels REGEX]``."""
    import signal

    if args.speed < 0:
        raise ConfigError(f"expected a speed >= 0 (0 = as fast as possible), got {args.speed}",
                          key_path="--speed")
    from lexlcm.tools.channels import resolve_pattern, suggestion

    in_log = log_channels(args.log)
    wanted, prefix = resolve_pattern(args.channels, in_log, getattr(args, "prefix", None))
    if in_log and not any(wanted.fullmatch(c) for c in in_log):
        raise ConfigError(f"no channel of {args.log} matches {prefix}{args.channels}"
                          f"{suggestion(args.channels, in_log)} (channels: "
                          f"{', '.join(sorted(in_log))})", key_path="--channels")
    if prefix and args.channels != ".*":
        print(f"lexlcm replay: channels {args.channels!r} under the log's run prefix "
              f"{prefix!r}", file=sys.stderr)
    url = resolve_url(args.url)
    stopping: list[int] = []

    def on_signal(signum: int, frame: Any) -> None:
        if stopping:
            raise KeyboardInterrupt
        stopping.append(signum)

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        speed_text = "as fast as possible" if args.speed == 0 else f"at speed {args.speed:g}"
        print(f"lexlcm replay: playing {args.log} onto {url} {speed_text}", file=sys.stderr,
              flush=True)
        stats = replay(args.log, url=url, speed=args.speed, channels=wanted.pattern,
                       stop=lambda: bool(stopping))
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    skipped = f", {stats.skipped} filtered out" if stats.skipped else ""
    stopped = " (stopped)" if stopping else ""
    print(f"lexlcm replay: published {stats.summary()}{skipped} in {stats.wall_s:.1f} s"
          f"{stopped}", file=sys.stderr)
    return 0
