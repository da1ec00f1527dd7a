"""``lexlcm pub CHANNEL TYPE 'YAML'``: publish a typed message from the command line.

Like ``ros2 topic pub``::

    lexlcm pub WORLD_CONTROL world_control_t '{seq: 1, command: SHUTDOWN}' --prefix lexlcm8652/
    lexlcm pub LABEL label_t '{word: ball, frame_seq: 12}' -n 5 --rate 2

The YAML mapping names fields of ``TYPE`` (a class of :mod:`lexlcm.msgs`);
fields it leaves out stay as the generated constructor makes them (zero,
empty). ``utime`` is the publication time unless given. A length field
(``n_counters`` of ``counter_names``) follows its array unless given. An
integer field may name one of its type's constants (``command: SHUTDOWN``).
Nested structs are mappings. Every mistake (unknown type or field, wrong
value type) is one line naming the field, with the nearest name.
"""

from __future__ import annotations

import difflib
import sys
import time
from typing import Any

import yaml

from lexlcm.errors import ConfigError
from lexlcm.tools.msgtypes import PRIMITIVE_SIZES, fields_of, nested_type, type_registry

_INTEGER_TYPES = {"int8_t", "int16_t", "int32_t", "int64_t"}
_INT_RANGES = {"int8_t": 8, "int16_t": 16, "int32_t": 32, "int64_t": 64}


def message_type(name: str) -> type:
    """The generated class named ``name`` (``world_control_t``; ``world_control`` works too)."""
    types = {info.name: info.msg_type for info in type_registry().values()}
    for candidate in (name, name + "_t"):
        if candidate in types:
            return types[candidate]
    close = difflib.get_close_matches(name, types, n=1)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    raise ConfigError(f"no message type {name!r}{hint} (types: {', '.join(sorted(types))})",
                      key_path="TYPE")


def _scalar(typename: str, value: Any, path: str, owner: type) -> Any:
    if typename in _INTEGER_TYPES:
        if isinstance(value, str) and hasattr(owner, value) and \
                isinstance(getattr(owner, value), int):
            value = getattr(owner, value)
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{path}: expected an integer ({typename}), got {value!r}",
                              key_path=path)
        bits = _INT_RANGES[typename]
        if not -(2 ** (bits - 1)) <= value < 2 ** (bits - 1):
            raise ConfigError(f"{path}: {value} does not fit in {typename}", key_path=path)
        return value
    if typename in ("float", "double"):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{path}: expected a number ({typename}), got {value!r}",
                              key_path=path)
        return float(value)
    if typename == "boolean":
        if not isinstance(value, bool):
            raise ConfigError(f"{path}: expected true or false, got {value!r}", key_path=path)
        return value
    if typename == "string":
        if not isinstance(value, str):
            raise ConfigError(f"{path}: expected a string, got {value!r}", key_path=path)
        return value
    raise ConfigError(f"{path}: cannot set a field of type {typename}", key_path=path)


def build_message(msg_type: type, fields: Any, *, path: str = "",
                  utime: int | None = None) -> Any:
    """A ``msg_type`` with the values of the mapping ``fields`` (rules in the module docstring).

    Raises:
        ConfigError: an unknown field or a value of the wrong type (names the field).
    """
    if fields is None:
        fields = {}
    if not isinstance(fields, dict):
        raise ConfigError(f"{path or msg_type.__name__}: expected a mapping of fields, "
                          f"got {fields!r}", key_path=path or "YAML")
    specs = {f.name: f for f in fields_of(msg_type)}
    msg = msg_type()
    for name, value in fields.items():
        where = f"{path}{name}"
        spec = specs.get(name)
        if spec is None:
            close = difflib.get_close_matches(str(name), specs, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ConfigError(f"{msg_type.__name__} has no field {where!r}{hint} "
                              f"(fields: {', '.join(specs)})", key_path=where)
        if spec.dims:
            if spec.typename == "byte":
                raise ConfigError(f"{where}: byte arrays cannot be given on the command line",
                                  key_path=where)
            if not isinstance(value, list):
                raise ConfigError(f"{where}: expected a list, got {value!r}", key_path=where)
            if spec.is_nested:
                sub = nested_type(spec.typename)
                items = [build_message(sub, v, path=f"{where}[{i}].") for i, v in enumerate(value)]
            else:
                items = [_scalar(spec.typename, v, f"{where}[{i}]", msg_type)
                         for i, v in enumerate(value)]
            setattr(msg, name, items)
        elif spec.is_nested:
            setattr(msg, name, build_message(nested_type(spec.typename), value,
                                             path=f"{where}.", utime=utime))
        else:
            setattr(msg, name, _scalar(spec.typename, value, where, msg_type))
    for spec in specs.values():  # array lengths follow their arrays unless given
        for dim in spec.dims:
            if isinstance(dim, str) and dim not in fields and spec.name in fields:
                setattr(msg, dim, len(getattr(msg, spec.name)))
    if "utime" in specs and "utime" not in fields and specs["utime"].typename in PRIMITIVE_SIZES:
        msg.utime = time.time_ns() // 1000 if utime is None else utime
    return msg


def main(args: Any) -> int:
    """``lexlcm pub``: see the module docstring."""
    from lexlcm.bus.transport import open_lcm, resolve_url

    if args.n <= 0:
        raise ConfigError(f"expected N > 0, got {args.n}", key_path="-n")
    if args.rate <= 0:
        raise ConfigError(f"expected a rate > 0 Hz, got {args.rate}", key_path="--rate")
    msg_type = message_type(args.type)
    try:
        fields = yaml.safe_load(args.fields)
    except yaml.YAMLError as e:
        raise ConfigError(f"the fields are not valid YAML: {e}".splitlines()[0],
                          key_path="YAML") from e
    build_message(msg_type, fields)  # every mistake before anything is published
    lc = open_lcm(resolve_url(args.url))
    channel = args.prefix + args.channel
    start = time.monotonic()
    for k in range(args.n):
        due = start + k / args.rate
        wait = due - time.monotonic()
        if wait > 0:
            time.sleep(wait)
        lc.publish(channel, build_message(msg_type, fields).encode())
    print(f"lexlcm pub: published {args.n} {msg_type.__name__} on {channel}", file=sys.stderr)
    return 0
