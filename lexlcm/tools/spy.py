"""``lexlcm spy``: what is on the bus (or in a log), headless; ``--echo`` prints one channel.

Channel table (the default)::

    lexlcm spy                       # live bus, table refreshed in place every --period
    lexlcm spy --json --duration 5   # JSON lines for scripts (schema in docs/tools.md)
    lexlcm spy --log run.lcmlog      # the same figures for a log file, in log time

Echo::

    lexlcm spy --echo STEP_RESULT -n 1
    lexlcm spy --echo CAMERA --field width --field encoding --json

Keeping up. The handler that LCM calls does only cheap accounting from the raw
bytes: the 8-byte fingerprint (dict lookup among the project's types), the size,
and, when the type has one at a fixed offset, the sequence number
(:mod:`lexlcm.tools.msgtypes`). Checking that a payload decodes
(:func:`lexlcm.bus.transport.decode_exact`) is deferred: payloads of known types
wait in a bounded backlog that is worked off between spins, when LCM's queue is
empty. If the backlog overflows, the excess is counted as ``unchecked`` instead of
slowing the handler down, so ``count`` never loses messages to decoding. The
subscription's LCM queue is deep (:data:`lexlcm.bus.node.DEEP_QUEUE_CAPACITY`).
"""

from __future__ import annotations

import difflib
import json
import math
import re
import shutil
import sys
import time
import zlib
from collections import deque
from collections.abc import Callable, Iterable
from typing import Any, TextIO

from lexlcm.bus.transport import (
    SELF_TEST_CHANNEL,
    MessageDecodeError,
    decode_exact,
    resolve_url,
)
from lexlcm.errors import ConfigError, LexlcmError
from lexlcm.tools.channels import resolve_channel, split_prefix, suggestion
from lexlcm.tools.logtools import iter_log, log_channels
from lexlcm.tools.msgtypes import (
    PAIRED_ARRAYS,
    TypeInfo,
    enum_name,
    fields_of,
    lookup,
    nested_type,
    type_registry,
)

#: Length of the sliding window for rate, jitter and bandwidth, seconds.
WINDOW_S = 5.0
#: At most this many arrivals per channel are kept in the window (bounds memory
#: of a very fast channel; at 2 kHz the window is then 5 s long anyway).
WINDOW_MAX_SAMPLES = 10_000
#: Payloads waiting for their decode check, at most (count, bytes).
MAX_PENDING_MESSAGES = 10_000
MAX_PENDING_BYTES = 64 * 2**20
#: Time given to decode checks after each spin, seconds: short enough that the
#: LCM queue is drained again long before it could fill (it holds
#: DEEP_QUEUE_CAPACITY messages).
CHECK_BUDGET_S = 0.02
#: Longest wait inside one spin, seconds (signals and the duration are noticed).
POLL_S = 0.05
#: Arrays longer than this are summarised in --echo text output.
ECHO_ARRAY_ITEMS = 8
#: Name of a payload whose fingerprint is none of the project's types.
UNKNOWN = "unknown"


class ChannelStats:
    """Everything the spy counted on one channel. Times are seconds of the spy's clock.

    Attributes:
        channel: the channel name.
        count: payloads received.
        total_bytes: sum of their sizes.
        size_max: largest payload.
        first_t, last_t: arrival times of the first and last payload.
        window: ``(arrival time, size)`` of the payloads of the last ``window_s``.
        by_fingerprint: payload count per 8-byte fingerprint.
        seq_gaps: times a sequence number skipped ahead (one or more missing).
        seq_missing: sequence numbers skipped in total.
        seq_repeats: payloads that repeated the previous sequence number (retries).
        seq_resets: payloads whose sequence number went back (a restarted publisher).
        checked: payloads of known types whose decoding was checked.
        unchecked: payloads of known types not checked because the backlog was full.
        decode_errors: checked payloads that failed to decode.
        last_error: the message of the last decode error.
    """

    __slots__ = ("channel", "count", "total_bytes", "size_max", "first_t", "last_t", "window",
                 "by_fingerprint", "_seq_last", "seq_gaps", "seq_missing", "seq_repeats",
                 "seq_resets", "checked", "unchecked", "decode_errors", "last_error")

    def __init__(self, channel: str, *, max_samples: int = WINDOW_MAX_SAMPLES):
        self.channel = channel
        self.count = 0
        self.total_bytes = 0
        self.size_max = 0
        self.first_t: float | None = None
        self.last_t: float | None = None
        self.window: deque[tuple[float, int]] = deque(maxlen=max_samples)
        self.by_fingerprint: dict[bytes, int] = {}
        self._seq_last: dict[Any, int] = {}
        self.seq_gaps = 0
        self.seq_missing = 0
        self.seq_repeats = 0
        self.seq_resets = 0
        self.checked = 0
        self.unchecked = 0
        self.decode_errors = 0
        self.last_error: str | None = None

    def note_seq(self, stream: Any, seq: int) -> None:
        """Account a sequence number of ``stream`` (a fingerprint, or fingerprint and publisher)."""
        last = self._seq_last.get(stream)
        if last is not None:
            if seq > last + 1:
                self.seq_gaps += 1
                self.seq_missing += seq - last - 1
            elif seq == last:
                self.seq_repeats += 1
            elif seq < last:
                self.seq_resets += 1
        self._seq_last[stream] = seq

    def window_figures(self, now: float | None = None
                       ) -> tuple[float | None, float | None, float | None]:
        """``(rate_hz, jitter_ms, bandwidth_Bps)`` over the window, up to ``now``.

        The rate is the number of intervals between the window's arrivals over
        their total length plus the silence since the last arrival beyond one
        mean interval: while a channel keeps its pace the silence adds nothing,
        when it stops the rate falls, and once the window holds fewer than two
        arrivals it is 0. The jitter is the standard deviation of the
        intervals, the bandwidth the bytes that arrived after the first payload
        of the window over the same length. A channel that ever carried only
        one payload has no rate (``None``).
        """
        n = len(self.window)
        if n < 2:
            if self.count < 2:
                return None, None, None
            return 0.0, None, 0.0
        times = [t for t, _ in self.window]
        span = times[-1] - times[0]
        if span <= 0:
            return None, None, None
        intervals = [b - a for a, b in zip(times, times[1:])]
        mean = span / len(intervals)
        var = sum((d - mean) ** 2 for d in intervals) / len(intervals)
        received = sum(size for _, size in self.window) - self.window[0][1]
        if now is not None:
            span += max(0.0, now - times[-1] - mean)
        return len(intervals) / span, math.sqrt(var) * 1e3, received / span


def _type_counts(stats: ChannelStats, registry: dict[bytes, TypeInfo]) -> dict[str, int]:
    counts: dict[str, int] = {}
    for fp, n in stats.by_fingerprint.items():
        info = registry.get(fp)
        name = info.name if info is not None else UNKNOWN
        counts[name] = counts.get(name, 0) + n
    return dict(sorted(counts.items(), key=lambda kv: (-kv[1], kv[0])))


class Spy:
    """Counts payloads per channel from raw bytes; checks decoding when there is time.

    Args:
        window_s: length of the rate/jitter/bandwidth window, seconds.
        check: check the decoding of payloads of known types (``decode_errors``).
        bounded: bound the backlog of payloads waiting for their check (live: the
            handler must never wait); a log is read with ``bounded=False`` and
            its backlog worked off in batches, so that every payload is checked.
        clock: used only to bound the time spent in :meth:`check_pending`.
    """

    def __init__(self, *, window_s: float = WINDOW_S, check: bool = True, bounded: bool = True,
                 clock: Callable[[], float] = time.monotonic):
        if window_s <= 0:
            raise ValueError(f"window_s must be > 0, got {window_s}")
        self.window_s = window_s
        self.check = check
        self.bounded = bounded
        self.clock = clock
        self.channels: dict[str, ChannelStats] = {}
        self.registry = type_registry()
        self._pending: deque[tuple[ChannelStats, TypeInfo, bytes]] = deque()
        self._pending_bytes = 0

    def account(self, channel: str, data: bytes, t: float) -> None:
        """Count one payload that arrived on ``channel`` at time ``t`` (the LCM handler's work)."""
        if channel == SELF_TEST_CHANNEL:
            return
        stats = self.channels.get(channel)
        if stats is None:
            stats = self.channels[channel] = ChannelStats(channel)
        size = len(data)
        stats.count += 1
        stats.total_bytes += size
        if size > stats.size_max:
            stats.size_max = size
        if stats.first_t is None:
            stats.first_t = t
        stats.last_t = t
        window = stats.window
        window.append((t, size))
        cutoff = t - self.window_s
        while window[0][0] < cutoff:
            window.popleft()
        fingerprint = data[:8]
        stats.by_fingerprint[fingerprint] = stats.by_fingerprint.get(fingerprint, 0) + 1
        info = self.registry.get(fingerprint)
        if info is None:
            return
        if info.seq_offset is not None:
            seq = info.read_seq(data)
            if seq is not None:
                stream = fingerprint if info.stream_offset is None \
                    else (fingerprint, info.read_stream_key(data))
                stats.note_seq(stream, seq)
        if self.check:
            if self.bounded and (len(self._pending) >= MAX_PENDING_MESSAGES
                                 or self._pending_bytes + size > MAX_PENDING_BYTES):
                stats.unchecked += 1
            else:
                self._pending.append((stats, info, data))
                self._pending_bytes += size

    @property
    def pending(self) -> int:
        """Payloads waiting for their decode check."""
        return len(self._pending)

    @property
    def pending_bytes(self) -> int:
        """Bytes of the payloads waiting for their decode check."""
        return self._pending_bytes

    def check_pending(self, budget_s: float | None = CHECK_BUDGET_S) -> int:
        """Check the decoding of waiting payloads for at most ``budget_s`` (``None``: all).

        Returns:
            The number of payloads checked.
        """
        deadline = None if budget_s is None else self.clock() + budget_s
        done = 0
        pending = self._pending
        while pending:
            if deadline is not None and done and self.clock() >= deadline:
                break
            stats, info, data = pending.popleft()
            self._pending_bytes -= len(data)
            stats.checked += 1
            done += 1
            try:
                decode_exact(info.msg_type, data)
            except MessageDecodeError as e:
                stats.decode_errors += 1
                stats.last_error = str(e)
        return done

    def snapshot(self, now: float, *, start: float, final: bool = False) -> list[dict[str, Any]]:
        """One record per channel (schema in docs/tools.md), channels in name order.

        Args:
            now: the spy's current time (live: clock; log: time of the last event read).
            start: the spy's start time; records carry ``t = now - start``.
            final: marks the last snapshot of a run.
        """
        cutoff = now - self.window_s
        records = []
        for channel in sorted(self.channels):
            stats = self.channels[channel]
            while stats.window and stats.window[0][0] < cutoff:
                stats.window.popleft()
            rate, jitter, bandwidth = stats.window_figures(now)
            types = _type_counts(stats, self.registry)
            main_fp = max(stats.by_fingerprint, key=stats.by_fingerprint.__getitem__)
            main_info = self.registry.get(main_fp)
            records.append({
                "t": round(now - start, 6),
                "final": final,
                "channel": channel,
                "type": next(iter(types)),
                "types": types,
                "fingerprint": main_fp.hex(),
                "count": stats.count,
                "rate_hz": _round(rate, 4),
                "jitter_ms": _round(jitter, 4),
                "bandwidth_Bps": _round(bandwidth, 1),
                "bytes": stats.total_bytes,
                "size_mean": round(stats.total_bytes / stats.count, 1),
                "size_max": stats.size_max,
                "age_s": round(now - stats.last_t, 6),
                "seq_field": main_info.seq_field if main_info is not None else None,
                "seq_gaps": stats.seq_gaps,
                "seq_missing": stats.seq_missing,
                "seq_repeats": stats.seq_repeats,
                "seq_resets": stats.seq_resets,
                "checked": stats.checked,
                "unchecked": stats.unchecked,
                "decode_errors": stats.decode_errors,
                "last_error": stats.last_error,
            })
        return records


def _round(value: float | None, digits: int) -> float | None:
    return None if value is None else round(value, digits)


# ---------------------------------------------------------------------- table

def _human_bytes(n: float | None, suffix: str = "B") -> str:
    if n is None:
        return "-"
    if abs(n) < 1000:
        return f"{n:.0f} {suffix}"
    for unit in ("k", "M", "G"):
        n /= 1000
        if abs(n) < 1000 or unit == "G":
            break
    return f"{n:.1f} {unit}{suffix}"


def _opt(value: float | None, fmt: str) -> str:
    return "-" if value is None else format(value, fmt)


#: Columns the table leaves out, in this order, until it fits the width it is given.
DROPPABLE_COLUMNS = ("SIZE mean", "JITTER ms", "SIZE max", "BANDWIDTH", "TYPE")


def render_table(records: list[dict[str, Any]], *, title: str,
                 width: int | None = None) -> list[str]:
    """The channel table as lines of text (no ANSI codes).

    When every channel belongs to one run prefix (``lexlcm8652/``) the rows
    name channels without it and the title says it. With ``width``, the
    columns of :data:`DROPPABLE_COLUMNS` are left out, in order, until the
    rows fit; AGE, GAPS and ERRORS stay.
    """
    from lexlcm.tools.channels import auto_prefix

    headers = ["CHANNEL", "TYPE", "COUNT", "RATE Hz", "JITTER ms", "BANDWIDTH", "SIZE mean",
               "SIZE max", "AGE s", "GAPS", "ERRORS"]
    prefix = auto_prefix(r["channel"] for r in records) or ""
    if prefix:
        title += f"  prefix {prefix}"
    rows = []
    for r in records:
        type_text = r["type"] if len(r["types"]) == 1 else f"{r['type']}+{len(r['types']) - 1}"
        channel = r["channel"][len(prefix):] if r["channel"].startswith(prefix) else r["channel"]
        rows.append([channel, type_text, str(r["count"]), _opt(r["rate_hz"], ".2f"),
                     _opt(r["jitter_ms"], ".1f"), _human_bytes(r["bandwidth_Bps"], "B/s"),
                     _human_bytes(r["size_mean"]), _human_bytes(r["size_max"]),
                     f"{r['age_s']:.2f}", str(r["seq_gaps"]),
                     str(r["decode_errors"]) + ("?" if r["unchecked"] else "")])
    def fitted(columns: list[int]) -> list[int]:
        return [max(len(headers[i]), *(len(row[i]) for row in rows)) if rows
                else len(headers[i]) for i in columns]

    shown = list(range(len(headers)))
    if width is not None:
        for name in DROPPABLE_COLUMNS:
            if sum(fitted(shown)) + 2 * (len(shown) - 1) <= width:
                break
            shown.remove(headers.index(name))
    widths = fitted(shown)
    left = {0, 1}

    def line(cells: list[str]) -> str:
        return "  ".join(cells[i].ljust(w) if i in left else cells[i].rjust(w)
                         for i, w in zip(shown, widths)).rstrip()

    total = sum(r["count"] for r in records)
    out = [title + f"  {len(records)} channels, {total} messages", line(headers)]
    out.extend(line(row) for row in rows)
    if not records:
        out.append("(no messages yet)")
    return out


class TablePrinter:
    """Prints the table; on a terminal, each refresh overwrites the previous one (ANSI)."""

    def __init__(self, out: TextIO, *, in_place: bool):
        self.out = out
        self.in_place = in_place
        self._lines_shown = 0

    def show(self, lines: list[str]) -> None:
        if self.in_place:
            # A wrapped line would throw the cursor-up count off: cut at the terminal's width.
            width = shutil.get_terminal_size().columns
            lines = [line[:width] for line in lines]
        if self.in_place and self._lines_shown:
            # Cursor up to the first line of the last table, then clear to the end of screen.
            self.out.write(f"\x1b[{self._lines_shown}F\x1b[J")
        elif self._lines_shown:
            self.out.write("\n")
        self.out.write("\n".join(lines) + "\n")
        self.out.flush()
        self._lines_shown = len(lines)


# ---------------------------------------------------------------------- echo

_PATH_PART = re.compile(r"^([A-Za-z_]\w*)((?:\[\d+\])*)$")


def _parse_field_path(path: str) -> list[str | int]:
    parts: list[str | int] = []
    for piece in path.split("."):
        m = _PATH_PART.match(piece)
        if m is None:
            raise ConfigError(f"bad field path {path!r}: expected names separated by '.', "
                              f"with optional [index], e.g. frame.width or reliability[0]",
                              key_path="--field")
        parts.append(m.group(1))
        parts.extend(int(i) for i in re.findall(r"\[(\d+)\]", m.group(2)))
    return parts


def _field_names(msg_type: type, prefix: str = "") -> list[str]:
    names = []
    for field in fields_of(msg_type):
        names.append(prefix + field.name)
        if field.is_nested and not field.dims:
            names.extend(_field_names(nested_type(field.typename), prefix + field.name + "."))
    return names


def _resolve(msg: Any, parts: list[str | int]) -> Any:
    value = msg
    for part in parts:
        if isinstance(part, int):
            try:
                value = value[part]
            except (IndexError, TypeError, KeyError):
                return _Missing(f"no element [{part}]")
        else:
            if part not in getattr(type(value), "__slots__", ()):
                return _Missing(f"no field {part!r}")
            value = getattr(value, part)
    return value


class _Missing:
    def __init__(self, why: str):
        self.why = why


def _is_message(value: Any) -> bool:
    return hasattr(type(value), "__typenames__")


def _text_scalar(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _bytes_text(data: bytes, owner: Any, field: str) -> str:
    if field == "data" and all(hasattr(owner, a) for a in ("width", "height", "encoding")):
        return f"<{len(data)} bytes: {owner.width}x{owner.height} {owner.encoding}>"
    return f"<{len(data)} bytes>"


def _text_value(value: Any, owner: Any, field: str) -> str | None:
    """One-line text of a non-struct value; ``None`` for a struct."""
    if isinstance(value, (bytes, bytearray)):
        return _bytes_text(bytes(value), owner, field)
    if isinstance(value, (list, tuple)):
        if value and _is_message(value[0]):
            return None
        items = [_text_scalar(v) for v in value]
        if len(items) <= ECHO_ARRAY_ITEMS:
            return "[" + ", ".join(items) + "]"
        head = ECHO_ARRAY_ITEMS // 2
        return "[" + ", ".join(items[:head]) + ", ..., " + ", ".join(items[-2:]) + \
            f"] ({len(items)} items)"
    if _is_message(value):
        return None
    return _text_scalar(value)


def format_message_text(msg: Any, indent: str = "") -> list[str]:
    """A decoded message as ``field: value`` lines, nested structs indented under their field.

    Enum fields print the constant's name with the value (``status: STATUS_OK (0)``),
    parallel name and value arrays print as one list of pairs (a heartbeat's
    ``counters:``, then ``CAMERA:received: 120`` lines).
    """
    lines = []
    type_name = type(msg).__name__
    paired = PAIRED_ARRAYS.get(type_name)
    for field in fields_of(type(msg)):
        value = getattr(msg, field.name)
        if paired is not None and field.name in paired[:2]:
            if field.name == paired[0]:
                names, values = getattr(msg, paired[0]), getattr(msg, paired[1])
                lines.append(f"{indent}{paired[2]}: ({len(names)} items)")
                lines.extend(f"{indent}  {n}: {_text_scalar(v)}" for n, v in zip(names, values))
            continue
        text = _text_value(value, msg, field.name)
        if isinstance(value, int) and not isinstance(value, bool):
            name = enum_name(type_name, field.name, value)
            if name is not None:
                text = f"{name} ({value})"
        if text is not None:
            lines.append(f"{indent}{field.name}: {text}")
        elif isinstance(value, (list, tuple)):
            lines.append(f"{indent}{field.name}: ({len(value)} items)")
            for i, item in enumerate(value):
                lines.append(f"{indent}  [{i}]:")
                lines.extend(format_message_text(item, indent + "    "))
        else:
            lines.append(f"{indent}{field.name}:")
            lines.extend(format_message_text(value, indent + "  "))
    return lines


def to_jsonable(value: Any) -> Any:
    """A decoded value as JSON data: structs as objects, byte arrays as ``{"bytes", "crc32"}``."""
    if isinstance(value, (bytes, bytearray)):
        return {"bytes": len(value), "crc32": f"{zlib.crc32(value):08x}"}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(v) for v in value]
    if _is_message(value):
        return {f.name: to_jsonable(getattr(value, f.name)) for f in fields_of(type(value))}
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)  # JSON has no NaN/Infinity
    return value


class Echo:
    """Prints the messages of one channel, decoded (``--echo``).

    The channel is found by the rule of :mod:`lexlcm.tools.channels`: with
    ``prefix``, exactly ``prefix + channel``; otherwise ``channel`` itself, or
    the first ``P/channel`` seen of a run prefix ``P`` (announced on ``notice``;
    a second run's ``Q/channel`` is named there once, and left out).

    Args:
        channel: channel name (a protocol name such as ``CAMERA`` finds a run's channel).
        fields: field paths to print (``frame.width``, ``reliability[0]``); empty: all.
        as_json: one JSON object per message instead of text.
        limit: stop after this many messages (``None``: never).
        out: where to print.
        prefix: the run prefix to look under (``None``: detect it).
        notice: where the detected channel is announced (``None``: nowhere).
    """

    def __init__(self, channel: str, *, fields: Iterable[str] = (), as_json: bool = False,
                 limit: int | None = None, out: TextIO = sys.stdout, prefix: str | None = None,
                 notice: TextIO | None = None):
        self.channel = channel
        self.prefix = prefix
        self.notice = notice
        #: the full channel name being echoed, once known
        self.matched: str | None = None if prefix is None else prefix + channel
        self._others: set[str] = set()
        self.seen: set[str] = set()
        self.fields = [p for f in fields for p in f.split(",") if p]
        self._parsed = {p: _parse_field_path(p) for p in self.fields}
        self.as_json = as_json
        self.limit = limit
        self.out = out
        self.printed = 0
        self._checked_types: set[type] = set()
        self._start: float | None = None

    @property
    def done(self) -> bool:
        """True once ``limit`` messages were printed."""
        return self.limit is not None and self.printed >= self.limit

    def _check_fields(self, msg_type: type) -> None:
        if msg_type in self._checked_types:
            return
        known = _field_names(msg_type)
        for path, parts in self._parsed.items():
            names = [p for p in parts if isinstance(p, str)]
            if ".".join(names) not in known:
                close = difflib.get_close_matches(".".join(names), known, n=1)
                hint = f"; did you mean {close[0]!r}?" if close else ""
                raise ConfigError(f"{msg_type.__name__} has no field {path!r}{hint} "
                                  f"(fields: {', '.join(known)})", key_path="--field")
        self._checked_types.add(msg_type)

    def matches(self, channel: str) -> bool:
        """True if ``channel`` is the echoed one (the first match fixes it, see the class)."""
        if channel == self.matched:
            return True
        if self.matched is not None and self.prefix is not None:
            return False
        if self.matched is None and channel == self.channel:
            self.matched = channel
            return True
        split = split_prefix(channel)
        if split is None or split[1] != self.channel:
            return False
        if self.matched is None:
            self.matched = channel
            self._say(f"echoing {channel} (run prefix {split[0]!r}; choose another with "
                      f"--prefix)")
            return True
        if channel not in self._others:
            self._others.add(channel)
            self._say(f"{channel} is on the bus too; left out (choose it with --prefix "
                      f"{split[0]})")
        return False

    def _say(self, text: str) -> None:
        if self.notice is not None:
            print(f"lexlcm spy: {text}", file=self.notice, flush=True)

    def __call__(self, channel: str, data: bytes, t: float) -> None:
        """Handle one payload (any channel; others are ignored)."""
        if self.done:
            return
        self.seen.add(channel)
        if not self.matches(channel):
            return
        if self._start is None:
            self._start = t
        self.printed += 1
        head = {"channel": channel, "n": self.printed, "t": round(t - self._start, 6),
                "size": len(data)}
        info = lookup(data)
        if info is None:
            problem = f"unknown type (fingerprint {bytes(data[:8]).hex()})"
            self._emit(head, None, problem)
            return
        head["type"] = info.name
        try:
            msg = decode_exact(info.msg_type, data)
        except MessageDecodeError as e:
            self._emit(head, None, f"decode error: {e}")
            return
        self._check_fields(info.msg_type)
        self._emit(head, msg, None)

    def _emit(self, head: dict[str, Any], msg: Any, problem: str | None) -> None:
        if self.as_json:
            record = dict(head)
            if problem is not None:
                record["error"] = problem
            elif self.fields:
                record["msg"] = {}
                for path, parts in self._parsed.items():
                    value = _resolve(msg, parts)
                    record["msg"][path] = None if isinstance(value, _Missing) else to_jsonable(value)
            else:
                record["msg"] = to_jsonable(msg)
            self.out.write(json.dumps(record, ensure_ascii=False) + "\n")
        else:
            lines = [f"--- {head['channel']}  {head.get('type', UNKNOWN)}  #{head['n']}  "
                     f"t={head['t']:.3f} s  {head['size']} bytes"]
            if problem is not None:
                lines.append(problem)
            elif self.fields:
                for path, parts in self._parsed.items():
                    value = _resolve(msg, parts)
                    if isinstance(value, _Missing):
                        lines.append(f"{path}: <{value.why}>")
                        continue
                    owner = _resolve(msg, parts[:-1]) if len(parts) > 1 else msg
                    last = parts[-1] if isinstance(parts[-1], str) else ""
                    text = _text_value(value, owner, last)
                    if isinstance(value, int) and not isinstance(value, bool):
                        name = enum_name(type(owner).__name__, last, value)
                        if name is not None:
                            text = f"{name} ({value})"
                    if text is None:
                        lines.append(f"{path}:")
                        lines.extend(format_message_text(value, "  "))
                    else:
                        lines.append(f"{path}: {text}")
            else:
                lines.extend(format_message_text(msg))
            self.out.write("\n".join(lines) + "\n")
        self.out.flush()


# ---------------------------------------------------------------------- sources

def run_log(path: str, on_payload: Callable[[str, bytes, float], None], *,
            duration_s: float | None = None, period_s: float | None = None,
            on_period: Callable[[float, float], None] | None = None,
            after_event: Callable[[], None] | None = None,
            done: Callable[[], bool] = lambda: False) -> tuple[float, float]:
    """Feed the events of a log to ``on_payload(channel, data, t)``, ``t`` in log seconds.

    ``on_period(now, start)`` is called at each multiple of ``period_s`` of
    log time after the first event (``start``); ``duration_s`` stops that long
    after the first event.

    Returns:
        ``(start, end)``: times of the first and last event fed (0, 0 for an empty log).
    """
    start = end = None
    next_period = None
    for event in iter_log(path):
        t = event.timestamp / 1e6
        if start is None:
            start = t
            next_period = None if period_s is None else t + period_s
        if duration_s is not None and t - start > duration_s:
            break
        while next_period is not None and t >= next_period:
            if on_period is not None:
                on_period(next_period, start)
            next_period += period_s
        on_payload(event.channel, event.data, t)
        end = t
        if after_event is not None:
            after_event()
        if done():
            break
    if start is None:
        return 0.0, 0.0
    return start, end


def run_live(url: str | None, pattern: str, on_payload: Callable[[str, bytes, float], None], *,
             duration_s: float | None = None, period_s: float | None = None,
             on_period: Callable[[float, float], None] | None = None,
             after_spin: Callable[[], None] | None = None,
             done: Callable[[], bool] = lambda: False,
             clock: Callable[[], float] = time.monotonic,
             announce: TextIO | None = sys.stderr) -> tuple[float, float]:
    """Subscribe to ``pattern`` on the bus and feed ``on_payload(channel, data, t)`` until stopped.

    Stops at SIGINT/SIGTERM, after ``duration_s``, or when ``done()``. Calls
    ``on_period(now, start)`` every ``period_s`` and ``after_spin()`` after every spin
    (the spy's decode checks run there, outside LCM's handler).

    Returns:
        ``(start, end)`` of the clock.
    """
    from lexlcm.bus.node import Node

    node = Node("spy", url=resolve_url(url), heartbeat_period_s=None, clock=clock)
    failure: list[BaseException] = []

    def handler(channel: str, data: bytes) -> None:
        # A user's mistake found in a payload (a misspelt --field) or a closed
        # stdout must end the command, not be logged by the node and ignored.
        if failure:
            return
        try:
            on_payload(channel, data, clock())
        except (LexlcmError, BrokenPipeError) as e:
            failure.append(e)

    try:
        try:
            node.install_signal_handlers()
        except ValueError:  # not the main thread (tests): Ctrl-C handling stays Python's
            pass
        node.subscribe_raw(pattern, handler, queue="deep")
        if announce is not None:
            print(f"lexlcm spy: listening on {node.url}", file=announce, flush=True)
        start = clock()
        deadline = None if duration_s is None else start + duration_s
        next_period = None if period_s is None else start + period_s
        while not node.stop_requested and not done() and not failure:
            now = clock()
            if deadline is not None and now >= deadline:
                break
            wait = POLL_S
            if deadline is not None:
                wait = min(wait, deadline - now)
            if next_period is not None:
                wait = min(wait, next_period - now)
            node.spin_once(max(0.0, wait))
            if failure:
                break
            if after_spin is not None:
                after_spin()
            now = clock()
            if next_period is not None and now >= next_period:
                if on_period is not None:
                    on_period(now, start)
                next_period = max(next_period + period_s, now)
        if not done() and not failure:
            node.spin_once(0.0)  # what arrived before the stop belongs in the final figures
        if failure:
            raise failure[0]
        return start, clock()
    finally:
        node.close()


# ---------------------------------------------------------------------- nodes

class NodeList:
    """The processes on the bus, from their heartbeats (``--nodes``).

    One entry per (run prefix, node name, pid): the last heartbeat's state,
    the node's uptime (heartbeat number times its period), the time since its
    last heartbeat and its counters.
    """

    def __init__(self) -> None:
        self.nodes: dict[tuple[str, str, int], dict[str, Any]] = {}

    def __call__(self, channel: str, data: bytes, t: float) -> None:
        """Account one payload (heartbeats of any channel; the rest is ignored)."""
        info = lookup(data)
        if info is None or info.name != "heartbeat_t":
            return
        try:
            msg = decode_exact(info.msg_type, data)
        except MessageDecodeError:
            return
        prefix = channel[:-len("HEARTBEAT")] if channel.endswith("HEARTBEAT") else channel + " "
        self.nodes[(prefix, msg.node, msg.pid)] = {
            "prefix": prefix, "node": msg.node, "pid": msg.pid, "state": msg.state,
            "uptime_s": round(msg.seq * msg.heartbeat_period_s, 3),
            "heartbeat_period_s": msg.heartbeat_period_s, "last_t": t,
            "counters": dict(zip(msg.counter_names, msg.counter_values)),
        }

    def records(self, now: float) -> list[dict[str, Any]]:
        """One record per node (``age_s``: since its last heartbeat), sorted by prefix and name."""
        out = []
        for key in sorted(self.nodes):
            entry = dict(self.nodes[key])
            entry["age_s"] = round(now - entry.pop("last_t"), 3)
            out.append(entry)
        return out


def render_nodes(records: list[dict[str, Any]], *, title: str) -> list[str]:
    """The node list as text: one line per node, then one line of counters per channel.

    Counters are named ``CHANNEL:counter``; each channel's line reads
    ``CAMERA: received 57, delivered 57, decode_errors 0``.
    """
    lines = [f"{title}  {len(records)} nodes"]
    for r in records:
        lines.append(f"{r['prefix'] or '-'}  {r['node']}  pid {r['pid']}  {r['state']}  "
                     f"up {r['uptime_s']:.1f} s  last heartbeat {r['age_s']:.1f} s ago")
        by_channel: dict[str, list[str]] = {}
        for name, value in r["counters"].items():
            channel, _, counter = name.rpartition(":")
            by_channel.setdefault(channel or "-", []).append(f"{counter} {value}")
        lines.extend(f"    {channel}: {', '.join(items)}" for channel, items in by_channel.items())
    if not records:
        lines.append("(no heartbeats yet)")
    return lines


# ---------------------------------------------------------------------- main

#: Seconds of traffic without the echoed channel after which the live echo says so.
ECHO_HINT_AFTER_S = 3.0


def _check_args(args: Any) -> None:
    if args.period is not None and args.period <= 0:
        raise ConfigError(f"expected a period > 0 s, got {args.period}", key_path="--period")
    if args.duration is not None and args.duration <= 0:
        raise ConfigError(f"expected a duration > 0 s, got {args.duration}", key_path="--duration")
    if getattr(args, "window", None) is not None and args.window <= 0:
        raise ConfigError(f"expected a window > 0 s, got {args.window}", key_path="--window")
    if args.n is not None and args.n <= 0:
        raise ConfigError(f"expected N > 0, got {args.n}", key_path="-n")
    if args.echo is None and (args.n is not None or args.field):
        raise ConfigError("-n and --field go with --echo CHANNEL", key_path="--echo")
    if args.log and args.url:
        raise ConfigError("give either --log FILE or --url URL, not both", key_path="--log")
    if getattr(args, "nodes", False) and args.echo is not None:
        raise ConfigError("give either --nodes or --echo CHANNEL, not both", key_path="--nodes")


def main(args: Any, *, out: TextIO | None = None) -> int:
    """``lexlcm spy``: see the module docstring; ``args`` as parsed by :mod:`lexlcm.cli`.

    A closed stdout (``lexlcm spy --echo CAMERA | head -3``) raises
    ``BrokenPipeError``, which :func:`lexlcm.cli.main` turns into a quiet exit.
    """
    out = sys.stdout if out is None else out
    _check_args(args)
    if args.echo is not None:
        return _main_echo(args, out)
    if getattr(args, "nodes", False):
        return _main_nodes(args, out)
    return _main_table(args, out)


def _main_echo(args: Any, out: TextIO) -> int:
    prefix = getattr(args, "prefix", None)
    if args.log:
        channel = resolve_channel(args.echo, log_channels(args.log), prefix)
        echo = Echo(channel, fields=args.field, as_json=args.json, limit=args.n, out=out,
                    prefix="")
        run_log(args.log, echo, duration_s=args.duration, done=lambda: echo.done)
        return 0
    echo = Echo(args.echo, fields=args.field, as_json=args.json, limit=args.n, out=out,
                prefix=prefix, notice=sys.stderr)
    started = time.monotonic()
    hinted: list[bool] = []

    def hint() -> None:
        if hinted or echo.printed or time.monotonic() - started < ECHO_HINT_AFTER_S:
            return
        others = echo.seen - {SELF_TEST_CHANNEL}
        if not others:
            return
        hinted.append(True)
        wanted = echo.matched or args.echo
        print(f"lexlcm spy: no channel matches {wanted} yet{suggestion(args.echo, others)} "
              f"(seen: {', '.join(sorted(others)[:12])})", file=sys.stderr, flush=True)

    run_live(args.url, ".*", echo, duration_s=args.duration, done=lambda: echo.done,
             after_spin=hint)
    return 0


def _channel_filter(args: Any, log_names: Iterable[str] | None) -> Callable[[str], bool]:
    """Which channels the table counts: ``--channels REGEX`` under ``--prefix`` or a run prefix.

    On the live bus the regex may match the whole name or the name after its
    run prefix (``--channels 'CAMERA|ACTION'`` finds ``lexlcm8652/CAMERA``).
    """
    from lexlcm.tools.channels import resolve_pattern

    pattern = getattr(args, "channels", None) or ".*"
    prefix = getattr(args, "prefix", None)
    if log_names is not None:
        wanted, _ = resolve_pattern(pattern, log_names, prefix)
        return lambda channel: wanted.fullmatch(channel) is not None
    bare, _ = resolve_pattern(pattern, (), None)
    if prefix is not None:
        return lambda channel: (channel.startswith(prefix)
                                and bare.fullmatch(channel[len(prefix):]) is not None)

    def accept(channel: str) -> bool:
        if bare.fullmatch(channel):
            return True
        split = split_prefix(channel)
        return split is not None and bare.fullmatch(split[1]) is not None

    return accept


def _main_nodes(args: Any, out: TextIO) -> int:
    nodes = NodeList()
    source = args.log or resolve_url(args.url)
    printer = TablePrinter(out, in_place=out.isatty() and not args.log)

    def report(now: float, start: float, final: bool = False) -> None:
        records = nodes.records(now)
        if args.json:
            out.write("".join(json.dumps({"t": round(now - start, 6), "final": final, **r}) + "\n"
                              for r in records))
            out.flush()
        elif final or not args.log:
            printer.show(render_nodes(records, title=f"lexlcm spy --nodes  {source}  "
                                                     f"t={now - start:.1f} s"))

    if args.log:
        start, end = run_log(args.log, nodes, duration_s=args.duration)
    else:
        start, end = run_live(args.url, ".*", nodes, duration_s=args.duration,
                              period_s=args.period, on_period=report)
    report(end, start, final=True)
    return 0


def _main_table(args: Any, out: TextIO) -> int:
    window = getattr(args, "window", None) or WINDOW_S
    spy = Spy(window_s=window, bounded=not args.log)
    source = args.log or resolve_url(args.url)
    printer = TablePrinter(out, in_place=out.isatty() and not args.log)
    accept = _channel_filter(args, log_channels(args.log) if args.log else None)

    def account(channel: str, data: bytes, t: float) -> None:
        if accept(channel):
            spy.account(channel, data, t)

    def report(now: float, start: float, final: bool = False) -> None:
        records = spy.snapshot(now, start=start, final=final)
        if args.json:
            out.write("".join(json.dumps(r) + "\n" for r in records))
            out.flush()
        elif final or not args.log:  # a log is read at full speed: only its final table
            width = shutil.get_terminal_size().columns if out.isatty() else None
            printer.show(render_table(records, title=f"lexlcm spy  {source}  "
                                                      f"t={now - start:.1f} s", width=width))

    if args.log:
        def log_period(now: float, start: float) -> None:
            spy.check_pending(None)
            report(now, start)

        def after_event() -> None:
            # No LCM queue to drain: check in batches; the backlog is unbounded here,
            # so every payload of a log is checked whatever its size.
            if spy.pending >= MAX_PENDING_MESSAGES or spy.pending_bytes >= MAX_PENDING_BYTES:
                spy.check_pending(None)

        start, end = run_log(args.log, account, duration_s=args.duration,
                             period_s=args.period if args.json else None,
                             on_period=log_period, after_event=after_event)
    else:
        start, end = run_live(args.url, ".*", account, duration_s=args.duration,
                              period_s=args.period, on_period=report,
                              after_spin=spy.check_pending)
    spy.check_pending(None)
    report(end, start, final=True)
    return 0
