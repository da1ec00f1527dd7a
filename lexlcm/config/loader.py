"""Configuration: YAML files (``safe_load`` only), ``extends:``, ``--set`` overrides,
validation that names the file and the key path, and writing back out.

A config is a nested mapping. A file may start from another with
``extends: other.yaml`` (relative to the file; ``default`` names the shipped
default); its keys are merged over the base, mapping by mapping. ``--set
a.b.c=value`` overrides one leaf, the value parsed as YAML (``0.5``, ``true``,
``[1, 2]``, ``null``).

Every leaf remembers where it came from, so that an error raised while checking
the merged config names the file (or ``--set``) that supplied the bad value::

    my.yaml: learner.behavior.gamma: expected a number in (0, 1), got 1.5

Sections are checked by :func:`validate`, against specs owned by the code that
uses them (plugins by their ``params``, the world by ``WORLD_PARAMS``, the
experiment by ``EXPERIMENT_PARAMS``...).
"""

from __future__ import annotations

import copy
import io
import os
import stat
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from lexlcm.errors import ConfigError

DEFAULT_CONFIG_NAME = "default"
#: Largest YAML file read (config, ``extends:``, object file), checked before reading:
#: the shipped ones are a few kB; a 50 MB file would take minutes to parse.
MAX_YAML_BYTES = 1 << 20
#: Deepest nesting of mappings and lists in a YAML file (the shipped ones: 5).
MAX_YAML_DEPTH = 64
#: Most values a YAML file may hold with its aliases expanded (an alias bomb holds 10^9).
MAX_YAML_VALUES = 100_000
#: File names ``extends:`` accepts (besides the shipped configs' names).
YAML_SUFFIXES = (".yaml", ".yml")


def shipped_config_path(name: str = DEFAULT_CONFIG_NAME) -> Path:
    """Path of a config shipped in ``lexlcm/configs`` (``default``, ``visual_only``, ...)."""
    return Path(str(resources.files("lexlcm") / "configs" / f"{name}.yaml"))


def shipped_config_names() -> list[str]:
    folder = Path(str(resources.files("lexlcm") / "configs"))
    return sorted(p.stem for p in folder.glob("*.yaml"))


@dataclass
class Config:
    """A merged configuration and the origin of each of its values.

    Attributes:
        data: the nested mapping.
        source: the file the user named (or the shipped default).
        origins: dotted key path -> where that value came from.
    """

    data: dict[str, Any]
    source: str
    origins: dict[str, str] = field(default_factory=dict)

    def origin(self, key_path: str) -> str:
        """Where the value at ``key_path`` (or its nearest ancestor) came from."""
        path = key_path
        while path:
            if path in self.origins:
                return self.origins[path]
            path = path.rpartition(".")[0]
        return self.source

    def get(self, key_path: str, default: Any = None) -> Any:
        node: Any = self.data
        for part in key_path.split("."):
            if isinstance(node, Mapping) and part in node:
                node = node[part]
            else:
                return default
        return node

    def section(self, key_path: str) -> Any:
        """The value at ``key_path``; a ConfigError if it is missing."""
        sentinel = object()
        value = self.get(key_path, sentinel)
        if value is sentinel:
            raise ConfigError("missing section", source=self.source, key_path=key_path)
        return value

    def to_yaml(self) -> str:
        """The merged config as YAML, loadable again to the same data."""
        return dump_yaml(self.data)

    def save(self, path: str | Path) -> None:
        Path(path).write_text(self.to_yaml())


def dump_yaml(data: Any) -> str:
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=100)


def read_yaml_file(path: Path, shown: str, what: str = "YAML file") -> Any:
    """``yaml.safe_load`` of a file, in bounded time and memory, every failure one line.

    Refused before parsing: what is not a regular file (a FIFO would block, ``/dev/zero``
    never ends), files over :data:`MAX_YAML_BYTES`, text that is not UTF-8 (binary,
    Latin-1, UTF-16). Refused after the event pass, before anything walks the value:
    nesting deeper than :data:`MAX_YAML_DEPTH`, more than :data:`MAX_YAML_VALUES` values
    with aliases expanded. The file's content is never quoted in the message.

    Raises:
        ConfigError: names ``shown`` and what was wrong.
    """
    try:
        info = os.stat(path)
    except FileNotFoundError as e:
        raise ConfigError("no such file", source=shown) from e
    except OSError as e:
        raise ConfigError(f"cannot read: {e.strerror}", source=shown) from e
    if stat.S_ISDIR(info.st_mode):
        raise ConfigError(f"is a directory, not a {what}", source=shown)
    if not stat.S_ISREG(info.st_mode):
        kind = "a FIFO" if stat.S_ISFIFO(info.st_mode) else \
            "a device" if stat.S_ISCHR(info.st_mode) or stat.S_ISBLK(info.st_mode) else \
            "not a regular file"
        raise ConfigError(f"is {kind}, not a {what}", source=shown)
    if info.st_size > MAX_YAML_BYTES:
        raise ConfigError(f"{info.st_size} bytes: larger than a {what} may be "
                          f"({MAX_YAML_BYTES} bytes)", source=shown)
    try:
        with open(path, "rb") as f:
            data = f.read(MAX_YAML_BYTES + 1)
    except OSError as e:
        raise ConfigError(f"cannot read: {e.strerror}", source=shown) from e
    if len(data) > MAX_YAML_BYTES:
        raise ConfigError(f"larger than a {what} may be ({MAX_YAML_BYTES} bytes)", source=shown)
    text = _utf8_text(data, shown, what)
    _check_shape(text, shown)
    try:
        value = yaml.safe_load(io.StringIO(text))
    except yaml.YAMLError as e:
        raise _yaml_error(e, shown) from e
    _check_expanded_size(value, shown)
    return value


def _yaml_error(e: yaml.YAMLError, shown: str) -> ConfigError:
    """A YAML parser's error as one line naming the file and the line (the problem cut short)."""
    if isinstance(e, yaml.MarkedYAMLError):
        mark = e.problem_mark or e.context_mark
        problem = (e.problem or e.context or "invalid YAML").strip()
        return ConfigError(f"YAML syntax error: {problem[:120]}", source=shown,
                           line=None if mark is None else mark.line + 1)
    return ConfigError(f"YAML error: {type(e).__name__}", source=shown)


def _utf8_text(data: bytes, shown: str, what: str) -> str:
    if data.startswith((b"\xff\xfe", b"\xfe\xff")) or _utf16_without_bom(data):
        raise ConfigError(f"UTF-16 text, not a {what} in UTF-8 (save it as UTF-8)",
                          source=shown)
    if b"\x00" in data:
        raise ConfigError(f"binary data (NUL bytes), not a {what}", source=shown)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ConfigError(f"not UTF-8 text (byte 0x{data[e.start]:02x} at offset {e.start}; "
                          f"Latin-1? save it as UTF-8)", source=shown) from e


def _utf16_without_bom(data: bytes) -> bool:
    if b"\x00" not in data[:2]:
        return False
    for encoding in ("utf-16-le", "utf-16-be"):
        try:
            text = data.decode(encoding)
        except UnicodeDecodeError:
            continue
        if all(c.isprintable() or c in "\t\r\n" for c in text):
            return True
    return False


def _check_shape(text: str, shown: str) -> None:
    """Nesting depth from the parser's events (iterative: no recursion on deep input)."""
    depth = 0
    try:
        for event in yaml.parse(io.StringIO(text), Loader=yaml.SafeLoader):
            if isinstance(event, yaml.CollectionStartEvent):
                depth += 1
                if depth > MAX_YAML_DEPTH:
                    line = event.start_mark.line + 1 if event.start_mark else None
                    raise ConfigError(f"nested more than {MAX_YAML_DEPTH} deep", source=shown,
                                      line=line)
            elif isinstance(event, yaml.CollectionEndEvent):
                depth -= 1
    except yaml.YAMLError as e:
        raise _yaml_error(e, shown) from e


def _check_expanded_size(value: Any, shown: str) -> None:
    """Count values as a walk would meet them (aliases expanded), without walking them."""
    sizes: dict[int, int] = {}
    stack: list[tuple[Any, bool]] = [(value, False)]
    while stack:
        node, children_done = stack.pop()
        if not isinstance(node, (list, dict)) or id(node) in sizes and not children_done:
            continue
        children = list(node.keys()) + list(node.values()) if isinstance(node, dict) \
            else node
        if children_done:
            total = 1 + sum(sizes.get(id(c), 1) for c in children)
            sizes[id(node)] = total
            if total > MAX_YAML_VALUES:
                raise ConfigError(f"more than {MAX_YAML_VALUES} values with its aliases "
                                  "expanded (an alias bomb?)", source=shown)
            continue
        stack.append((node, True))
        stack.extend((c, False) for c in children if isinstance(c, (list, dict)))


def _read_yaml(path: Path, shown: str) -> Any:
    return read_yaml_file(path, shown, "YAML config")


def _merge(base: dict, over: Mapping, origins: dict[str, str], source: str,
           prefix: str = "") -> dict:
    for key, value in over.items():
        path = f"{prefix}{key}"
        if isinstance(value, Mapping) and isinstance(base.get(key), Mapping) \
                and "type" not in value:
            _merge(base[key], value, origins, source, f"{path}.")
        else:
            # A mapping with its own ``type`` replaces the base plugin whole:
            # keys of another plugin type would not fit the new one.
            base[key] = copy.deepcopy(value)
            for stale in [p for p in origins if p.startswith(f"{path}.")]:
                del origins[stale]
            _mark(value, origins, source, path)
    return base


def _mark(value: Any, origins: dict[str, str], source: str, path: str) -> None:
    origins[path] = source
    if isinstance(value, Mapping):
        for key, sub in value.items():
            _mark(sub, origins, source, f"{path}.{key}")


def _load_file(path: Path, shown: str, origins: dict[str, str], depth: int = 0) -> dict:
    if depth > 8:
        raise ConfigError("'extends' nests more than 8 deep (a cycle?)", source=shown,
                          key_path="extends")
    raw = _read_yaml(path, shown)
    if raw is None:
        raw = {}
    if not isinstance(raw, Mapping):
        raise ConfigError(f"expected a mapping at the top level, got {type(raw).__name__}",
                          source=shown)
    raw = dict(raw)
    base: dict[str, Any] = {}
    if "extends" in raw:
        parent = raw.pop("extends")
        if not isinstance(parent, str):
            raise ConfigError(f"expected a file name, got {_cut(parent)}", source=shown,
                              key_path="extends")
        if parent in shipped_config_names() and not (path.parent / parent).exists():
            parent_path = shipped_config_path(parent)
            parent_shown = f"<shipped {parent}.yaml>"
        elif not parent.endswith(YAML_SUFFIXES):
            # Not read: a file that is not YAML (/etc/shadow) must not be quoted back.
            raise ConfigError(f"expected a .yaml or .yml file or a shipped config "
                              f"({', '.join(shipped_config_names())}), got a file named "
                              f"{_cut(parent)}", source=shown, key_path="extends")
        else:
            parent_path = (path.parent / parent).resolve()
            parent_shown = str(parent_path)
        base = _load_file(parent_path, parent_shown, origins, depth + 1)
    return _merge(base, raw, origins, shown)


def _cut(value: Any, limit: int = 40) -> str:
    """``repr(value)`` cut to ``limit`` characters (errors echo at most this much input)."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def parse_override(text: str) -> tuple[str, Any]:
    """``a.b=value`` -> (``a.b``, YAML-parsed value)."""
    if "=" not in text:
        raise ConfigError(f"expected KEY=VALUE, got {text!r}", source="--set")
    key, _, value = text.partition("=")
    key = key.strip()
    if not key or any(not part for part in key.split(".")):
        raise ConfigError(f"bad key {key!r} in {text!r}", source="--set")
    try:
        parsed = yaml.safe_load(value) if value.strip() else ""
    except yaml.YAMLError as e:
        raise ConfigError(f"cannot parse value {value!r} as YAML", source="--set",
                          key_path=key) from e
    return key, parsed


def apply_override(config: Config, key_path: str, value: Any, source: str = "--set") -> None:
    node = config.data
    parts = key_path.split(".")
    for i, part in enumerate(parts[:-1]):
        child = node.get(part) if isinstance(node, Mapping) else None
        if child is None:
            child = node[part] = {}
        if not isinstance(child, dict):
            raise ConfigError(f"cannot set a key inside {child!r}", source=source,
                              key_path=".".join(parts[: i + 1]))
        node = child
    node[parts[-1]] = copy.deepcopy(value)
    for stale in [p for p in config.origins if p.startswith(f"{key_path}.")]:
        del config.origins[stale]
    _mark(value, config.origins, source, key_path)


def load_config(path: str | Path | None = None, overrides: list[str] | tuple[str, ...] = (),
                *, validate_sections: bool = True) -> Config:
    """Load a config file (or the shipped default), apply ``--set`` overrides, validate.

    Args:
        path: a YAML file, a shipped config's name (``default``, ``visual_only``), or None
            for the shipped default.
        overrides: ``key.path=value`` strings, applied in order.
        validate_sections: check every section against its spec (see :func:`validate`).
    """
    origins: dict[str, str] = {}
    if path is None:
        file, shown = shipped_config_path(), f"<shipped {DEFAULT_CONFIG_NAME}.yaml>"
    else:
        file = Path(path)
        shown = str(path)
        if not file.exists() and str(path) in shipped_config_names():
            file, shown = shipped_config_path(str(path)), f"<shipped {path}.yaml>"
    data = _load_file(file, shown, origins)
    config = Config(data=data, source=shown, origins=origins)
    for text in overrides:
        key, value = parse_override(text)
        apply_override(config, key, value)
    if validate_sections:
        config.data = validate(config)
    return config


def load_config_text(text: str, source: str = "<string>") -> Config:
    """Load a config from YAML text (tests, saved configs)."""
    try:
        data = yaml.safe_load(text) or {}
    except yaml.MarkedYAMLError as e:
        mark = e.problem_mark
        raise ConfigError(f"YAML syntax error: {(e.problem or '').strip()}", source=source,
                          line=None if mark is None else mark.line + 1) from e
    config = Config(data=dict(data), source=source)
    config.data = validate(config)
    return config


def validate(config: Config) -> dict[str, Any]:
    """Check every section of ``config``; return the data with defaults filled in."""
    from lexlcm.config.schema import (
        validate_config,  # the schema imports plugin modules
    )

    return validate_config(config)


def load_from_args(args) -> Config:
    """The config named by a subcommand's CONFIG, ``--set`` and ``--seed`` arguments."""
    overrides = list(getattr(args, "overrides", []) or [])
    if getattr(args, "seed", None) is not None:
        overrides.append(f"seed={int(args.seed)}")
    return load_config(getattr(args, "config", None), overrides)
