"""What the tools know about the project's message types, read from the generated classes.

The generated Python classes describe their own layout (``__slots__``,
``__typenames__``, ``__dimensions__``). From that, once per type, this module
works out what :mod:`lexlcm.tools.spy` needs to account for a payload without
decoding it:

* the 8-byte fingerprint that identifies the type on the wire
  (:func:`lexlcm.bus.transport.fingerprint_of`);
* the *sequence field* (``frame_seq``, ``seq``, ``query_id``, ...) and its byte
  offset in the encoded message, when every field before it has a fixed size,
  so that a gap check is one ``struct.unpack_from``;
* the *stream key* of types that several publishers share a channel with
  (heartbeats: one seq counter per node), read at its fixed offset too.

It also flattens a decoded message into ``path=value`` lines
(:func:`field_lines`), the common format in which the C and Java checks
(``tools/c_decode_check.py``, ``tools/build_java_types.py``) print what they
decoded, so that the three languages can be compared field for field.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

from lexlcm.bus.transport import FINGERPRINT_BYTES, fingerprint_of, known_message_types

#: Encoded size in bytes of each LCM primitive type.
PRIMITIVE_SIZES: dict[str, int] = {
    "int8_t": 1, "int16_t": 2, "int32_t": 4, "int64_t": 8,
    "float": 4, "double": 8, "boolean": 1, "byte": 1,
}
#: ``struct`` formats of the integer primitives a sequence field may have.
_INT_FORMATS = {"int16_t": ">h", "int32_t": ">i", "int64_t": ">q"}
#: Names a sequence counter goes by in the protocol (PROTOCOL.md): the first
#: field of a type, in declaration order, with one of these names is its seq.
SEQ_FIELD_NAMES: tuple[str, ...] = ("frame_seq", "seq", "query_id")
#: Types whose seq counts per publisher rather than per channel: type name ->
#: string field naming the publisher (every node publishes HEARTBEAT with its
#: own counter).
STREAM_KEY_FIELDS: dict[str, str] = {"heartbeat_t": "node"}
#: Element types whose arrays :func:`field_lines` summarises as length + hash.
BYTE_TYPES = frozenset({"byte", "int8_t"})


@dataclass(frozen=True)
class FieldSpec:
    """One field of a generated message class.

    Attributes:
        name: the field name.
        typename: LCM type: a primitive (``"int64_t"``), ``"string"`` or a
            nested struct's full name (``"lexlcm.msgs.camera_frame_t"``).
        dims: array dimensions (ints or names of length fields); empty for a scalar.
    """

    name: str
    typename: str
    dims: tuple[int | str, ...]

    @property
    def is_primitive(self) -> bool:
        """True for a number, boolean or byte (not a string nor a struct)."""
        return self.typename in PRIMITIVE_SIZES

    @property
    def is_nested(self) -> bool:
        """True for a field whose type is another struct."""
        return not self.is_primitive and self.typename != "string"


def fields_of(msg_type: type) -> list[FieldSpec]:
    """The fields of a generated message class, in declaration (= wire) order."""
    return [FieldSpec(name, typename, tuple(dims or ()))
            for name, typename, dims in zip(msg_type.__slots__, msg_type.__typenames__,
                                            msg_type.__dimensions__)]


@dataclass(frozen=True)
class TypeInfo:
    """What the spy needs to know about one message type.

    Attributes:
        msg_type: the generated class.
        name: its short name, e.g. ``"camera_frame_t"``.
        fingerprint: the 8 bytes every encoding of it starts with.
        seq_field: name of its sequence field, or ``None``.
        seq_offset: byte offset of ``seq_field`` in the payload (fingerprint
            included), or ``None`` when the field is not at a fixed offset.
        seq_format: ``struct`` format of the sequence field.
        stream_field: string field that names the publisher of the seq
            (:data:`STREAM_KEY_FIELDS`), or ``None``.
        stream_offset: byte offset of that string's length prefix, or ``None``.
    """

    msg_type: type
    name: str
    fingerprint: bytes
    seq_field: str | None
    seq_offset: int | None
    seq_format: str
    stream_field: str | None
    stream_offset: int | None

    def read_seq(self, data: bytes) -> int | None:
        """The sequence number of an encoded message, or ``None`` if it has none or is too short."""
        offset = self.seq_offset
        if offset is None or len(data) < offset + struct.calcsize(self.seq_format):
            return None
        return struct.unpack_from(self.seq_format, data, offset)[0]

    def read_stream_key(self, data: bytes) -> str | None:
        """The publisher name of an encoded message (see ``stream_field``), or ``None``."""
        offset = self.stream_offset
        if offset is None or len(data) < offset + 4:
            return None
        (length,) = struct.unpack_from(">I", data, offset)  # includes the NUL terminator
        end = offset + 4 + length
        if length < 1 or end > len(data):
            return None
        return data[offset + 4:end - 1].decode("utf-8", "replace")


def type_info(msg_type: type) -> TypeInfo:
    """Work out the :class:`TypeInfo` of a generated message class."""
    name = msg_type.__name__
    stream_field = STREAM_KEY_FIELDS.get(name)
    seq_field = seq_offset = stream_offset = None
    seq_format = ">q"
    offset: int | None = FINGERPRINT_BYTES
    for field in fields_of(msg_type):
        if offset is None:
            break
        if (seq_field is None and field.name in SEQ_FIELD_NAMES and not field.dims
                and field.typename in _INT_FORMATS):
            seq_field, seq_offset, seq_format = field.name, offset, _INT_FORMATS[field.typename]
        if field.name == stream_field and field.typename == "string" and not field.dims:
            stream_offset = offset
        if field.is_primitive and not field.dims:
            offset += PRIMITIVE_SIZES[field.typename]
        else:
            offset = None  # past a string, array or struct nothing is at a fixed offset
    return TypeInfo(msg_type=msg_type, name=name, fingerprint=fingerprint_of(msg_type),
                    seq_field=seq_field, seq_offset=seq_offset, seq_format=seq_format,
                    stream_field=stream_field if stream_offset is not None else None,
                    stream_offset=stream_offset)


_REGISTRY: dict[bytes, TypeInfo] | None = None


def type_registry() -> dict[bytes, TypeInfo]:
    """:class:`TypeInfo` of every type of :mod:`lexlcm.msgs`, keyed by fingerprint."""
    global _REGISTRY
    if _REGISTRY is None:
        infos = [type_info(t) for t in known_message_types()]
        _REGISTRY = {info.fingerprint: info for info in infos}
    return _REGISTRY


def lookup(data: bytes) -> TypeInfo | None:
    """The project type an encoded payload claims to be (by fingerprint), or ``None``."""
    return type_registry().get(bytes(data[:FINGERPRINT_BYTES]))


def nested_type(typename: str) -> type:
    """The generated class of a nested struct field, e.g. ``"lexlcm.msgs.camera_frame_t"``."""
    for info in type_registry().values():
        if typename in (info.name, f"{info.msg_type.__module__.rpartition('.')[0]}.{info.name}"):
            return info.msg_type
    raise KeyError(f"unknown nested LCM type {typename!r}")


# ---------------------------------------------------------------------- field lines

def fnv1a64(data: bytes) -> int:
    """64-bit FNV-1a hash: simple enough to write identically in C and Java."""
    h = 0xcbf29ce484222325
    for b in data:
        h = ((h ^ b) * 0x100000001b3) & 0xFFFFFFFFFFFFFFFF
    return h


def bytes_summary(data: bytes) -> str:
    """How :func:`field_lines` prints a byte array: ``len=N fnv1a64=<16 hex digits>``."""
    return f"len={len(data)} fnv1a64={fnv1a64(data):016x}"


def _scalar_text(typename: str, value: Any) -> str:
    if typename == "double":
        return struct.pack(">d", value).hex()  # the bits: exact, and the same in C and Java
    if typename == "float":
        return struct.pack(">f", value).hex()
    if typename == "boolean":
        return "1" if value else "0"
    if typename == "string":
        return value
    return str(int(value))


def _walk(prefix: str, typename: str, dims: tuple, value: Any) -> Iterator[tuple[str, str]]:
    if dims:
        if len(dims) == 1 and typename in BYTE_TYPES:
            raw = value if isinstance(value, (bytes, bytearray)) else bytes(v & 0xFF for v in value)
            yield prefix, bytes_summary(bytes(raw))
            return
        for i, item in enumerate(value):
            yield from _walk(f"{prefix}[{i}]", typename, dims[1:], item)
    elif typename in PRIMITIVE_SIZES or typename == "string":
        yield prefix, _scalar_text(typename, value)
    else:
        yield from _walk_struct(prefix + ".", value)


def _walk_struct(prefix: str, msg: Any) -> Iterator[tuple[str, str]]:
    for field in fields_of(type(msg)):
        yield from _walk(prefix + field.name, field.typename, field.dims,
                         getattr(msg, field.name))


def field_lines(msg: Any) -> dict[str, str]:
    """Flatten a decoded message into ``{path: text}`` for cross-language comparison.

    Paths are dotted for nested structs and indexed for arrays
    (``frame.width``, ``labels[2]``). Integers and booleans print in decimal
    (booleans as 0/1), ``double``/``float`` as the hex of their big-endian bits,
    strings as they are, and byte (and ``int8_t``) arrays as
    :func:`bytes_summary`.
    """
    return dict(_walk_struct("", msg))


# ---------------------------------------------------------------------- names of values

#: Integer fields that hold one of a type's constants: (type, field) -> (the type
#: declaring the constants, the prefix their names start with ("" for any), prefixes
#: of constants that are not values of the field). Echo prints the name with the value.
ENUM_FIELDS: dict[tuple[str, str], tuple[str, str, tuple[str, ...]]] = {
    ("action_t", "action"): ("action_t", "", ("N_",)),
    ("step_result_t", "action"): ("action_t", "", ("N_",)),
    ("step_result_t", "status"): ("step_result_t", "STATUS_", ()),
    ("step_result_t", "done_reason"): ("trial_event_t", "REASON_", ()),
    ("trial_event_t", "event"): ("trial_event_t", "", ("REASON_",)),
    ("trial_event_t", "reason"): ("trial_event_t", "REASON_", ()),
    ("world_control_t", "command"): ("world_control_t", "", ()),
    ("label_answer_t", "path"): ("label_answer_t", "PATH_", ()),
}
#: Parallel arrays that are one list of ``name: value`` pairs: type -> (names
#: field, values field, what the pairs are called).
PAIRED_ARRAYS: dict[str, tuple[str, str, str]] = {
    "heartbeat_t": ("counter_names", "counter_values", "counters"),
}


def enum_name(type_name: str, field: str, value: int) -> str | None:
    """The name of the constant ``value`` of an enum field (:data:`ENUM_FIELDS`), or ``None``.

    The constants are read from the generated class (upper-case integer class
    attributes), so a constant added to ``lcmtypes/`` is named without a change here.
    """
    entry = ENUM_FIELDS.get((type_name, field))
    if entry is None:
        return None
    owner, prefix, excluded = entry
    owner_type = next((info.msg_type for info in type_registry().values() if info.name == owner),
                      None)
    for name, constant in vars(owner_type).items():
        if (name.isupper() and isinstance(constant, int) and constant == value
                and name.startswith(prefix) and not name.startswith(excluded)):
            return name
    return None
