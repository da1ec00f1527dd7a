"""Foxglove: ``lexlcm export LOG OUT.mcap`` and ``lexlcm foxglove`` (a live WebSocket server).

Both speak through the official ``foxglove-sdk`` (``pip install lexlcm[foxglove]``):

* camera frames (``camera_frame_t``) become ``foxglove.RawImage`` messages
  (``rgb8`` and ``uyvy`` are encodings Foxglove shows as they are), on a topic
  named like the channel (``lexlcm8652/CAMERA``);
* the frame of a label query that carries pixels is a RawImage too, on
  ``<channel>/image``;
* every message of a project type is also written as JSON, with a JSON schema
  made from the generated class and the ``///`` comments of its ``lcmtypes/``
  file (:func:`json_schema`; each field's comment is its ``description``,
  where the source tree is at hand): byte arrays appear as
  ``{"bytes": n, "crc32": "..."}``, the pixels travel in the RawImage. A
  message of an unknown type is left out (counted).

Log times are kept: an MCAP message's log time is the LCM event's timestamp;
a RawImage's ``timestamp`` is the frame's ``utime``. A researcher watches the
camera in an Image panel, and ``reliability``, ``action_value_error`` and
``hebbian_weights`` of ``LEARNER_STATUS`` in a Plot or Raw Messages panel.
"""

from __future__ import annotations

import functools
import json
import os
import re
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, TextIO

from lexlcm.bus.transport import MessageDecodeError, decode_exact
from lexlcm.errors import ConfigError, LexlcmError
from lexlcm.tools.msgtypes import PRIMITIVE_SIZES, fields_of, lookup, nested_type

#: Where the RawImage of a label query goes: ``<channel>`` + this.
QUERY_IMAGE_SUFFIX = "/image"
#: The JSON schema type of each LCM primitive.
_JSON_TYPES = {"int8_t": "integer", "int16_t": "integer", "int32_t": "integer",
               "int64_t": "integer", "float": "number", "double": "number",
               "boolean": "boolean", "string": "string"}


class FoxgloveMissing(LexlcmError):
    """The optional ``foxglove-sdk`` is not installed."""


def _foxglove() -> Any:
    try:
        import foxglove
    except ImportError as e:
        raise FoxgloveMissing("Foxglove support needs the foxglove-sdk package: "
                              "pip install 'lexlcm[foxglove]'") from e
    return foxglove


# ---------------------------------------------------------------------- schemas and JSON

#: Where the message definitions are, in a source checkout (not in an installed wheel).
LCMTYPES_DIR = Path(__file__).resolve().parents[2] / "lcmtypes"
_STRUCT_LINE = re.compile(r"^\s*struct\s+(\w+)")
_FIELD_LINE = re.compile(r"^\s*(const\s+)?[\w.]+\s+(\w+)\s*(\[[^\]]*\])*\s*(=[^;]*)?;")


@functools.cache
def lcm_descriptions(directory: Path = LCMTYPES_DIR) -> dict[str, dict[str, str]]:
    """``{type name: {"": the struct's comment, field: its comment}}`` from ``*.lcm`` files.

    A ``///`` comment belongs to the struct or field declared on the line after it
    (the convention of ``lcmtypes/``). Empty when the directory is not there.
    """
    found: dict[str, dict[str, str]] = {}
    if not directory.is_dir():
        return found
    for path in sorted(directory.glob("*.lcm")):
        comment: list[str] = []
        current: dict[str, str] | None = None
        for line in path.read_text().splitlines():
            stripped = line.strip()
            if stripped.startswith("///"):
                comment.append(stripped[3:].strip())
                continue
            struct = _STRUCT_LINE.match(line)
            field = _FIELD_LINE.match(line)
            text = " ".join(c for c in comment if c)
            if struct:
                current = found.setdefault(struct.group(1), {"": text})
            elif field and current is not None and not field.group(1) and text:
                current[field.group(2)] = text
            comment = []
    return found

def _field_schema(typename: str, dims: tuple) -> dict[str, Any]:
    if dims:
        if len(dims) == 1 and typename == "byte":
            return {"type": "object", "description": "byte array: its length and CRC-32",
                    "properties": {"bytes": {"type": "integer"}, "crc32": {"type": "string"}}}
        return {"type": "array", "items": _field_schema(typename, dims[1:])}
    if typename in _JSON_TYPES:
        return {"type": _JSON_TYPES[typename]}
    if typename in PRIMITIVE_SIZES:  # byte
        return {"type": "integer"}
    return _struct_schema(nested_type(typename))


def _struct_schema(msg_type: type) -> dict[str, Any]:
    docs = lcm_descriptions().get(msg_type.__name__, {})
    properties = {}
    for f in fields_of(msg_type):
        properties[f.name] = _field_schema(f.typename, f.dims)
        if docs.get(f.name):
            properties[f.name] = {**properties[f.name], "description": docs[f.name]}
    schema: dict[str, Any] = {"type": "object", "title": f"lexlcm.msgs.{msg_type.__name__}",
                              "properties": properties}
    if docs.get(""):
        schema["description"] = docs[""]
    return schema


def json_schema(msg_type: type) -> dict[str, Any]:
    """The JSON schema of the JSON form of a generated message class (see :func:`to_json`)."""
    schema = _struct_schema(msg_type)
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    return schema


def to_json(msg: Any) -> dict[str, Any]:
    """A decoded message as JSON data (byte arrays summarised, non-finite floats as strings)."""
    from lexlcm.tools.spy import to_jsonable

    return to_jsonable(msg)


# ---------------------------------------------------------------------- the bridge

class Bridge:
    """Turns LCM payloads into Foxglove channel messages, in a foxglove ``Context``.

    Channels are made when a channel's first payload arrives. Call it as
    ``bridge(channel, data, log_time_ns)``.

    Args:
        context: the foxglove ``Context`` the channels belong to (an MCAP writer
            or a WebSocket server opened on it receives their messages).
    """

    def __init__(self, context: Any):
        self.fox = _foxglove()
        self.context = context
        self._json: dict[tuple[str, str], Any] = {}
        self._images: dict[str, Any] = {}
        self.messages = 0
        self.images = 0
        self.skipped = 0

    def _json_channel(self, channel: str, msg_type: type) -> Any:
        key = (channel, msg_type.__name__)
        found = self._json.get(key)
        if found is None:
            schema = self.fox.Schema(name=f"lexlcm.msgs.{msg_type.__name__}",
                                     encoding="jsonschema",
                                     data=json.dumps(json_schema(msg_type)).encode())
            found = self._json[key] = self.fox.Channel(channel, schema=schema,
                                                       message_encoding="json",
                                                       context=self.context)
        return found

    def _image_channel(self, topic: str) -> Any:
        found = self._images.get(topic)
        if found is None:
            from foxglove.channels import RawImageChannel

            found = self._images[topic] = RawImageChannel(topic, context=self.context)
        return found

    def raw_image(self, frame: Any) -> Any:
        """The ``foxglove.RawImage`` of a ``camera_frame_t`` (timestamp: its ``utime``)."""
        from foxglove.messages import RawImage, Timestamp

        return RawImage(timestamp=Timestamp(sec=frame.utime // 1_000_000,
                                            nsec=frame.utime % 1_000_000 * 1000),
                        frame_id="camera", width=frame.width, height=frame.height,
                        encoding=frame.encoding, step=frame.stride, data=bytes(frame.data))

    def __call__(self, channel: str, data: bytes, log_time_ns: int) -> None:
        info = lookup(data)
        if info is None:
            self.skipped += 1
            return
        try:
            msg = decode_exact(info.msg_type, data)
        except MessageDecodeError:
            self.skipped += 1
            return
        if info.name == "camera_frame_t":
            self._image_channel(channel).log(self.raw_image(msg), log_time=log_time_ns)
            self.images += 1
            return
        if info.name == "label_query_t" and msg.frame.data:
            self._image_channel(channel + QUERY_IMAGE_SUFFIX).log(self.raw_image(msg.frame),
                                                                 log_time=log_time_ns)
            self.images += 1
        self._json_channel(channel, info.msg_type).log(to_json(msg), log_time=log_time_ns)
        self.messages += 1


# ---------------------------------------------------------------------- export

def export_mcap(log_path: str | os.PathLike[str], out_path: str | os.PathLike[str], *,
                channels: str = ".*", overwrite: bool = False) -> Bridge:
    """Write an LCM log as an MCAP file (see the module docstring).

    Raises:
        ConfigError: ``out_path`` exists and ``overwrite`` is false.
        TransportError: the log cannot be read.
        FoxgloveMissing: foxglove-sdk is not installed.
    """
    from lexlcm.tools.logtools import check_is_log, iter_log

    fox = _foxglove()
    check_is_log(log_path)
    out_path = Path(out_path)
    if out_path.exists() and not overwrite:
        raise ConfigError(f"{out_path} exists; remove it or choose another file name",
                          key_path="OUT")
    context = fox.Context()
    writer = fox.open_mcap(str(out_path), allow_overwrite=overwrite, context=context)
    bridge = Bridge(context)
    try:
        for event in iter_log(log_path, channels):
            bridge(event.channel, event.data, event.timestamp * 1000)
    finally:
        writer.close()
    return bridge


def export_main(args: Any, *, out: TextIO | None = None) -> int:
    """``lexlcm export LOG OUT.mcap``."""
    out = sys.stderr if out is None else out
    bridge = export_mcap(args.log, args.output, channels=args.channels, overwrite=args.force)
    skipped = f", {bridge.skipped} of unknown type left out" if bridge.skipped else ""
    print(f"lexlcm export: wrote {bridge.images} images and {bridge.messages} JSON messages "
          f"to {args.output}{skipped}", file=out)
    return 0


# ---------------------------------------------------------------------- live server

def serve(*, url: str | None, host: str, port: int, duration_s: float | None = None,
          on_ready: Callable[[Any], None] | None = None,
          announce: TextIO | None = sys.stderr) -> Bridge:
    """Serve the live bus on a Foxglove WebSocket server until stopped (see :func:`run_live`).

    Every payload is logged with the time it arrived (log time, ns since the epoch).
    """
    from lexlcm.tools.spy import run_live

    fox = _foxglove()
    context = fox.Context()
    try:
        server = fox.start_server(name="lexlcm", host=host, port=port, context=context)
    except Exception as e:  # the SDK raises its own error type for a port in use
        raise ConfigError(f"cannot serve on {host}:{port}: {e}", key_path="--port") from e
    bridge = Bridge(context)
    try:
        if announce is not None:
            print(f"lexlcm foxglove: serving the bus on ws://{host}:{server.port} "
                  f"(open it in Foxglove: Open connection, Foxglove WebSocket)",
                  file=announce, flush=True)
        if on_ready is not None:
            on_ready(server)
        run_live(url, ".*", lambda channel, data, t: bridge(channel, data, time.time_ns()),
                 duration_s=duration_s, announce=announce)
    finally:
        server.stop()
    return bridge


def serve_main(args: Any) -> int:
    """``lexlcm foxglove [--url URL] [--host H] [--port P]``."""
    if args.duration is not None and args.duration <= 0:
        raise ConfigError(f"expected a duration > 0 s, got {args.duration}", key_path="--duration")
    bridge = serve(url=args.url, host=args.host, port=args.port, duration_s=args.duration)
    print(f"lexlcm foxglove: served {bridge.images} images and {bridge.messages} messages",
          file=sys.stderr)
    return 0
