"""Plugins chosen by ``type:`` in YAML, and typed parameter specs.

Every swappable part (feature extractor, behaviour learner, categoriser,
association network, label policy, world, ...) is a subclass of :class:`Plugin`
that names its ``plugin_kind`` (on the kind's base class) and its
``plugin_name`` (on the concrete class). Defining the class registers it;
a second class with the same kind and name is refused.

A YAML section such as::

    behavior:
      type: multi_module_rl
      gamma: 0.3

is turned into an instance by :func:`build`, which checks every key against the
class's ``params`` (a ``dict[str, Param]``): unknown keys, wrong types and values
out of range raise :class:`~lexlcm.errors.ConfigError` naming the source file and
the key path. The validated values are passed to the constructor as keyword
arguments, together with runtime context (e.g. ``seed``) that is not config.

Plugins store each parameter as an attribute of the same name, so that
:meth:`Plugin.to_dict` can write the instance back out as the YAML that makes it.

Only registered names can be loaded. An explicit ``import: package.module`` key
in a section imports that module first (so that it can register more plugins);
that is an opt-in that runs code named in the config file, and is documented as
such in ``docs/security.md``.
"""

from __future__ import annotations

import contextlib
import copy
import difflib
import importlib
import importlib.util
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

from lexlcm.errors import ConfigError, PluginError, shown

_REGISTRY: dict[str, dict[str, type["Plugin"]]] = {}


@dataclass(frozen=True)
class Param:
    """The spec of one configuration value.

    Args:
        kind: ``float``, ``int``, ``bool``, ``str``, ``list`` or ``dict``
            (an int is accepted where a float is expected; a bool never is a number).
        default: value when the key is absent; ``REQUIRED`` makes it mandatory.
        doc: one line for ``--help``-like listings and the docs.
        low, high: inclusive bounds unless ``low_open``/``high_open``.
        choices: allowed values for a ``str``.
        item: element kind for a ``list`` (``float``, ``int``, ``str``), checked per item.
        nullable: ``None`` (YAML ``null``) is allowed.
    """

    kind: type
    default: Any
    doc: str = ""
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    choices: tuple | None = None
    item: type | None = None
    nullable: bool = False

    def describe(self) -> str:
        """Human text of what is expected, e.g. ``a number in (0, 1)``."""
        names = {float: "a number", int: "an integer", bool: "true or false",
                 str: "a string", list: "a list", dict: "a mapping"}
        text = names.get(self.kind, self.kind.__name__)
        if self.low is not None or self.high is not None:
            lo = "-inf" if self.low is None else f"{self.low:g}"
            hi = "inf" if self.high is None else f"{self.high:g}"
            text += f" in {'(' if self.low_open or self.low is None else '['}{lo}, " \
                    f"{hi}{')' if self.high_open or self.high is None else ']'}"
        if self.choices:
            text += " (one of " + ", ".join(repr(c) for c in self.choices) + ")"
        if self.kind is list and self.item is not None:
            text += f" of {names.get(self.item, self.item.__name__)}s"
        if self.nullable:
            text += " or null"
        return text


REQUIRED = object()


def _type_ok(kind: type, value: Any) -> bool:
    if kind is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if kind is int:
        return isinstance(value, int) and not isinstance(value, bool)
    return isinstance(value, kind)


def check_value(spec: Param, value: Any, *, key_path: str, source: str | None) -> Any:
    """Validate one value against its spec and return it (ints widened to float)."""
    original = value

    def fail() -> ConfigError:
        return ConfigError(f"expected {spec.describe()}, got {shown(original)}",
                           source=source, key_path=key_path)

    if value is None:
        if spec.nullable:
            return None
        raise fail()
    if not _type_ok(spec.kind, value):
        raise fail()
    if spec.kind is float:
        value = float(value)
        if not math.isfinite(value):
            raise fail()
    if spec.kind in (float, int):
        if spec.low is not None and (value < spec.low or (spec.low_open and value == spec.low)):
            raise fail()
        if spec.high is not None and (value > spec.high or (spec.high_open and value == spec.high)):
            raise fail()
    if spec.choices is not None and value not in spec.choices:
        raise fail()
    if spec.kind is list and spec.item is not None:
        items = []
        for i, v in enumerate(value):
            if not _type_ok(spec.item, v):
                raise ConfigError(f"expected {spec.describe()}, item {i} is {shown(v)}",
                                  source=source, key_path=key_path)
            items.append(float(v) if spec.item is float else v)
        value = items
    return value


def suggest(name: str, options: list[str]) -> str:
    """``; did you mean 'x'?`` or an empty string (Gymnasium-style)."""
    close = difflib.get_close_matches(name, options, n=1, cutoff=0.5)
    return f"; did you mean {close[0]!r}?" if close else ""


Source = "str | None | Callable[[str], str | None]"


def _source_at(source: Any, key_path: str) -> str | None:
    """``source`` is a file name, or a function of the key path (per-key origins)."""
    return source(key_path) if callable(source) else source


def validate_params(params: Mapping[str, Param], raw: Mapping[str, Any], *,
                    key_path: str, source: Source,
                    ignore: tuple[str, ...] = ()) -> dict[str, Any]:
    """Check ``raw`` against ``params``: unknown keys, missing required keys,
    types and ranges. Returns the values with defaults filled in.

    ``source`` names the file the values came from, or is a function from a key
    path to the file that key came from (merged configs)."""
    if not isinstance(raw, Mapping):
        raise ConfigError(f"expected a mapping, got {shown(raw)}",
                          source=_source_at(source, key_path),
                          key_path=key_path or None)
    prefix = f"{key_path}." if key_path else ""
    out: dict[str, Any] = {}
    for key in raw:
        if key in ignore:
            continue
        if key not in params:
            known = sorted(params)
            raise ConfigError(
                f"unknown key{suggest(str(key), known)} (known: {', '.join(known) or 'none'})",
                source=_source_at(source, f"{prefix}{key}"), key_path=f"{prefix}{key}")
    for key, spec in params.items():
        if key in raw:
            out[key] = check_value(spec, raw[key], key_path=f"{prefix}{key}",
                                   source=_source_at(source, f"{prefix}{key}"))
        elif spec.default is REQUIRED:
            raise ConfigError(f"missing required key ({spec.describe()})",
                              source=_source_at(source, key_path), key_path=f"{prefix}{key}")
        else:
            out[key] = copy.deepcopy(spec.default)
    return out


class Plugin:
    """Base of every swappable part.

    Subclasses that set ``plugin_name`` are registered under their
    ``plugin_kind`` when the class is defined. Parameters declared in ``params``
    arrive as keyword arguments of ``__init__`` and must be kept as attributes of
    the same name (see :meth:`to_dict`).
    """

    plugin_kind: ClassVar[str] = ""
    plugin_name: ClassVar[str] = ""
    params: ClassVar[dict[str, Param]] = {}

    def __init_subclass__(cls, **kwargs: Any):
        super().__init_subclass__(**kwargs)
        name = cls.__dict__.get("plugin_name")
        if not name:
            return
        if not cls.plugin_kind:
            raise PluginError(f"plugin {cls.__qualname__} has a plugin_name but no plugin_kind")
        kind = _REGISTRY.setdefault(cls.plugin_kind, {})
        if name in kind and kind[name] is not cls:
            raise PluginError(
                f"duplicate {cls.plugin_kind} plugin name {name!r}: "
                f"{kind[name].__module__}.{kind[name].__qualname__} and "
                f"{cls.__module__}.{cls.__qualname__}")
        kind[name] = cls

    @classmethod
    def default_config(cls) -> dict[str, Any]:
        """The YAML mapping that builds this plugin with its defaults."""
        return {"type": cls.plugin_name,
                **{k: p.default for k, p in cls.params.items() if p.default is not REQUIRED}}

    def check_params(self) -> None:
        """Check the parameter attributes against ``params`` (for direct construction).

        :func:`build` has already checked them with the full key path; a plugin's
        ``__init__`` calls this so that constructing it directly with a bad value
        (``AdaptiveNetwork(sigma=-1, dim=4)``) fails too, with a ``ValueError``
        that names the parameter. Ints given for floats are widened.
        """
        for key, spec in self.params.items():
            try:
                setattr(self, key, check_value(spec, getattr(self, key), key_path=key,
                                               source=None))
            except ConfigError as e:
                raise ValueError(str(e)) from e

    def to_dict(self) -> dict[str, Any]:
        """The YAML mapping that makes this instance (``type`` plus its params)."""
        return {"type": self.plugin_name, **{k: getattr(self, k) for k in self.params}}


def registered(kind: str) -> dict[str, type[Plugin]]:
    """Registered plugins of one kind, by name (a copy)."""
    _load_builtin_plugins()
    return dict(_REGISTRY.get(kind, {}))


def lookup(kind: str, name: Any, *, key_path: str, source: str | None) -> type[Plugin]:
    """The class registered as ``name`` for ``kind``, or a PluginError with a suggestion."""
    options = registered(kind)
    if not isinstance(name, str) or name not in options:
        known = sorted(options)
        hint = suggest(name, known) if isinstance(name, str) else ""
        raise PluginError(
            f"unknown {kind} plugin type {shown(name)}{hint} "
            f"(registered: {', '.join(known) or 'none'})",
            source=source, key_path=f"{key_path}.type" if key_path else "type")
    return options[name]


_imports_run = True


@contextlib.contextmanager
def imports_not_run():
    """Within it, a section's ``import:`` is not run (``config check``, ``config show``).

    The module is only looked for; a plugin type that it would register is not checked.
    """
    global _imports_run
    before, _imports_run = _imports_run, False
    try:
        yield
    finally:
        _imports_run = before


def validate(kind: str, raw: Any, *, key_path: str, source: Source = None
             ) -> dict[str, Any]:
    """Check a plugin section without building it; return ``{type, **params}`` with
    defaults filled in (what :func:`build` would pass to the constructor)."""
    whole = source
    source = _source_at(whole, key_path)
    if not isinstance(raw, Mapping):
        raise ConfigError(f"expected a mapping with a 'type' key, got {shown(raw)}",
                          source=source, key_path=key_path)
    if "type" not in raw:
        raise ConfigError(f"missing key 'type' (registered {kind} plugins: "
                          f"{', '.join(sorted(registered(kind)))})",
                          source=source, key_path=f"{key_path}.type")
    if "import" in raw:
        module = raw["import"]
        if not _imports_run:
            # checked for existence only (its top-level package is found, not run)
            top = str(module).partition(".")[0]
            try:
                found = bool(top) and importlib.util.find_spec(top) is not None
            except (ImportError, ValueError):
                found = False
            if not found:
                raise ConfigError(f"cannot import plugin module {shown(module)}: not found",
                                  source=source, key_path=f"{key_path}.import")
            if raw["type"] not in registered(kind):
                return dict(raw)  # its parameters are checked where the module is imported
        else:
            try:
                importlib.import_module(str(module))
            except Exception as e:  # any failure in user code is a config error here
                raise ConfigError(f"cannot import plugin module {shown(module)}: "
                                  f"{shown(str(e), 80)}", source=source,
                                  key_path=f"{key_path}.import") from e
    cls = lookup(kind, raw["type"], key_path=key_path,
                 source=_source_at(whole, f"{key_path}.type"))
    values = validate_params(cls.params, raw, key_path=key_path, source=whole,
                             ignore=("type", "import"))
    out = {"type": raw["type"], **values}
    if "import" in raw:
        out["import"] = raw["import"]
    return out


def build(kind: str, raw: Any, *, key_path: str, source: str | None = None,
          **context: Any) -> Plugin:
    """Instantiate the plugin that the mapping ``raw`` names with ``type:``.

    Args:
        kind: the plugin kind (``features``, ``behavior``, ...).
        raw: the YAML mapping, with ``type`` and the plugin's parameters.
        key_path: where ``raw`` sits in the config, for error messages.
        source: the file ``raw`` came from.
        **context: runtime arguments that are not configuration (seed, sizes).
    """
    values = validate(kind, raw, key_path=key_path, source=source)
    cls = lookup(kind, values.pop("type"), key_path=key_path, source=_source_at(source, key_path))
    values.pop("import", None)
    try:
        return cls(**values, **context)
    except (ValueError, TypeError) as e:
        raise ConfigError(str(e), source=_source_at(source, key_path), key_path=key_path) from e


_BUILTINS_LOADED = False


def _load_builtin_plugins() -> None:
    """Import the modules that define the shipped plugins (once)."""
    global _BUILTINS_LOADED
    if _BUILTINS_LOADED:
        return
    _BUILTINS_LOADED = True
    for module in BUILTIN_PLUGIN_MODULES:
        try:
            importlib.import_module(module)
        except ModuleNotFoundError as e:
            # Only a module that is absent altogether is tolerated (a partial
            # install); an import error inside a present module is a bug.
            if e.name != module:
                raise


#: Modules whose import registers the shipped plugins.
BUILTIN_PLUGIN_MODULES: tuple[str, ...] = (
    "lexlcm.core.features",
    "lexlcm.core.mmrl",
    "lexlcm.core.bayes",
    "lexlcm.core.categorize",
    "lexlcm.core.hebbian",
    "lexlcm.core.label_policy",
)
