"""``lexlcm log info FILE`` and ``lexlcm log frames FILE --channel C --out DIR``.

``info`` is ``ros2 bag info`` for an LCM log: the start and end time, the
duration, and per channel the message type (by fingerprint), the count, the
mean rate and the bytes. It reads the event headers and each payload's
8-byte fingerprint only (:func:`lexlcm.tools.logtools.scan_log`), so a log of
gigabytes takes seconds.

``frames`` writes the images of a ``camera_frame_t`` channel, or of a
``label_query_t`` channel (its frame; queries that name an image by digest
carry no pixels and are skipped), as ``DIR/<channel>_<n>.png``, from a log or,
with ``-n``, from the live bus. Channels are found as every tool finds them
(:mod:`lexlcm.tools.channels`: ``CAMERA`` is the one run's ``lexlcm8652/CAMERA``).
"""

from __future__ import annotations

import datetime as dt
import io
import json
import os
import sys
from pathlib import Path
from typing import Any, TextIO

from lexlcm.errors import ConfigError
from lexlcm.tools.channels import resolve_channel
from lexlcm.tools.logtools import check_is_log, iter_log, log_channels, scan_log
from lexlcm.tools.msgtypes import lookup

UNKNOWN = "unknown"


def log_info(path: str | os.PathLike[str]) -> dict[str, Any]:
    """What a log holds (the JSON of ``lexlcm log info --json``).

    Returns:
        ``{"path", "bytes", "events", "start_utime", "end_utime", "duration_s",
        "channels": {name: {"type", "types", "count", "bytes", "rate_hz",
        "first_utime", "last_utime"}}}``; the mean rate is the count over the
        log's duration (``None`` for a log shorter than a microsecond).
    """
    path = os.fspath(path)
    check_is_log(path)
    channels: dict[str, dict[str, Any]] = {}
    start = end = None
    with open(path, "rb") as f:
        for entry in scan_log(path):
            f.seek(entry.offset)
            info = lookup(f.read(min(8, entry.size)))
            type_name = info.name if info is not None else UNKNOWN
            c = channels.setdefault(entry.channel, {"types": {}, "count": 0, "bytes": 0,
                                                    "first_utime": entry.utime})
            c["types"][type_name] = c["types"].get(type_name, 0) + 1
            c["count"] += 1
            c["bytes"] += entry.size
            c["last_utime"] = entry.utime
            start = entry.utime if start is None else min(start, entry.utime)
            end = entry.utime if end is None else max(end, entry.utime)
    duration = (end - start) / 1e6 if start is not None else 0.0
    for c in channels.values():
        c["type"] = max(c["types"], key=c["types"].__getitem__)
        c["rate_hz"] = round(c["count"] / duration, 4) if duration > 0 else None
    return {"path": path, "bytes": os.path.getsize(path),
            "events": sum(c["count"] for c in channels.values()),
            "start_utime": start, "end_utime": end, "duration_s": round(duration, 6),
            "channels": dict(sorted(channels.items()))}


def _when(utime: int | None) -> str:
    if utime is None:
        return "-"
    stamp = dt.datetime.fromtimestamp(utime / 1e6, tz=dt.timezone.utc)
    return f"{stamp:%Y-%m-%d %H:%M:%S.%f} UTC ({utime / 1e6:.6f})"


def render_info(info: dict[str, Any]) -> list[str]:
    """``log_info`` as the lines ``lexlcm log info`` prints."""
    from lexlcm.tools.spy import _human_bytes

    lines = [f"Files:          {info['path']}",
             f"Size:           {_human_bytes(info['bytes'])}",
             f"Duration:       {info['duration_s']:.3f} s",
             f"Start:          {_when(info['start_utime'])}",
             f"End:            {_when(info['end_utime'])}",
             f"Messages:       {info['events']}",
             f"Channels:       {len(info['channels'])}"]
    rows = [["CHANNEL", "TYPE", "COUNT", "RATE Hz", "BYTES"]]
    for name, c in info["channels"].items():
        type_text = c["type"] if len(c["types"]) == 1 else f"{c['type']}+{len(c['types']) - 1}"
        rows.append([name, type_text, str(c["count"]),
                     "-" if c["rate_hz"] is None else f"{c['rate_hz']:.2f}",
                     _human_bytes(c["bytes"])])
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    for row in rows:
        lines.append("  " + "  ".join(cell.ljust(w) if i < 2 else cell.rjust(w)
                                      for i, (cell, w) in enumerate(zip(row, widths))).rstrip())
    return lines


class FrameWriter:
    """Writes the frames of one channel as PNG files (``handler(channel, data, t)``).

    Args:
        channel: full channel name.
        out_dir: where the PNGs go (created).
        limit: stop after this many frames (``None``: all).
    """

    def __init__(self, channel: str, out_dir: Path, *, limit: int | None = None):
        self.channel = channel
        self.out_dir = Path(out_dir)
        self.limit = limit
        self.written: list[Path] = []
        self.skipped = 0
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self._stem = channel.replace("/", "_")

    @property
    def done(self) -> bool:
        return self.limit is not None and len(self.written) >= self.limit

    def __call__(self, channel: str, data: bytes, t: float = 0.0) -> None:
        import cv2

        from lexlcm.bus.conversions import image_from_msg
        from lexlcm.bus.transport import MessageDecodeError, decode_exact
        from lexlcm.errors import MessageError

        if channel != self.channel or self.done:
            return
        info = lookup(data)
        if info is None or info.name not in ("camera_frame_t", "label_query_t"):
            name = UNKNOWN if info is None else info.name
            raise ConfigError(f"{channel} carries {name}, not camera_frame_t or label_query_t",
                              key_path="--channel")
        try:
            msg = decode_exact(info.msg_type, data)
        except MessageDecodeError:
            self.skipped += 1
            return
        frame = msg if info.name == "camera_frame_t" else msg.frame
        if not frame.data:  # a label query naming its image by digest
            self.skipped += 1
            return
        try:
            rgb = image_from_msg(frame, channel=channel)
        except MessageError:
            self.skipped += 1
            return
        path = self.out_dir / f"{self._stem}_{len(self.written):05d}.png"
        if not cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)):
            raise ConfigError(f"cannot write {path}", key_path="--out")
        self.written.append(path)


def frames_main(args: Any, out: TextIO) -> int:
    if args.n is not None and args.n <= 0:
        raise ConfigError(f"expected N > 0, got {args.n}", key_path="-n")
    if args.file is None:
        from lexlcm.tools.spy import Echo, run_live

        if args.n is None:
            raise ConfigError("on the live bus give -n N (frames to write)", key_path="-n")
        # The channel is found live as echo finds it (prefix given or detected).
        finder = Echo(args.channel, prefix=args.prefix, out=io.StringIO(), notice=sys.stderr)
        writer: FrameWriter | None = None

        def on_payload(channel: str, data: bytes, t: float) -> None:
            nonlocal writer
            if finder.matched is None:
                finder.matches(channel)
            if finder.matched == channel:
                if writer is None:
                    writer = FrameWriter(channel, Path(args.out), limit=args.n)
                writer(channel, data, t)

        run_live(args.url, ".*", on_payload, done=lambda: writer is not None and writer.done)
    else:
        channel = resolve_channel(args.channel, log_channels(args.file), args.prefix)
        writer = FrameWriter(channel, Path(args.out), limit=args.n)
        for event in iter_log(args.file):
            writer(event.channel, event.data)
            if writer.done:
                break
    written = writer.written if writer is not None else []
    skipped = writer.skipped if writer is not None else 0
    note = f" ({skipped} without pixels skipped)" if skipped else ""
    print(f"lexlcm log frames: wrote {len(written)} PNG files to {args.out}{note}", file=out)
    return 0


def main(args: Any, *, out: TextIO | None = None) -> int:
    """``lexlcm log info|frames``: see the module docstring."""
    out = sys.stdout if out is None else out
    if args.action == "info":
        info = log_info(args.file)
        if args.json:
            out.write(json.dumps(info) + "\n")
        else:
            out.write("\n".join(render_info(info)) + "\n")
        return 0
    return frames_main(args, out)
