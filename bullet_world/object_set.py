"""The objects of the world, loaded from YAML (paper Fig. 8).

An object file is a mapping with one key, ``objects``, holding a list of
objects. Each object has a ``name`` (unique in the file), the caregiver's word
for it (``label``), a ``role`` (``training`` for Fig. 8a-d, ``new`` for Fig.
8e-h), a ``shape`` with its sizes, its physical material and the colours of its
parts::

    objects:
      - name: cylinder
        label: cylinder
        role: training
        shape: cylinder          # lying on its side, axis = the object's long axis
        radius: 0.06
        length: 0.24
        mass: 0.5
        friction: 0.6
        rolling_friction: 0.03
        colors: {side: [0.15, 0.25, 0.85], caps: [0.92, 0.92, 0.92]}
        stripes: {color: [0.9, 0.9, 0.9], count: 2, width: 0.02}   # optional

Shapes, their size keys (metres) and colour parts:

=========  ===========================================  ==================
shape      sizes                                        colours
=========  ===========================================  ==================
sphere     radius                                       body
box        length, width, height (length = long axis)   body
cylinder   radius, length (lying; length = long axis)   side, caps
car        length, width, height (body), wheel_radius,  body, wheels
           wheel_width, wheelbase and track (optional)
=========  ===========================================  ==================

Stripes are optional on every shape: bands around the long axis (sphere, box,
cylinder) or along the top of the car's body. Colours are ``[r, g, b]`` in
``[0, 1]``; avoid the carpet's green hue (70-170 degrees), which the perception
takes for background.

The file is read with ``yaml.safe_load``; every error is a
:class:`~lexlcm.errors.ConfigError` naming the file and the key path, e.g.
``objects/default.yaml: objects[3].mass: expected a number in (0, inf), got -1``.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from lexlcm.errors import ConfigError
from lexlcm.plugins import REQUIRED, Param, check_value, suggest, validate_params

__all__ = ["SHAPES", "ObjectSpec", "ObjectSet", "load_objects", "DEFAULT_OBJECTS_PATH"]

#: The shipped object set: the paper's eight objects (Fig. 8).
DEFAULT_OBJECTS_PATH = Path(__file__).resolve().parent / "objects" / "default.yaml"

_POSITIVE_LENGTH = dict(low=0.005, high=1.0)

_COMMON_PARAMS: dict[str, Param] = {
    "name": Param(str, REQUIRED, "unique name of the object (e.g. new_ball)"),
    "label": Param(str, REQUIRED, "the caregiver's word for it (e.g. ball)"),
    "role": Param(str, "training", "training (Fig. 8a-d) or new (Fig. 8e-h)",
                  choices=("training", "new")),
    "shape": Param(str, REQUIRED, "sphere, box, cylinder (lying) or car",
                   choices=("sphere", "box", "cylinder", "car")),
    "mass": Param(float, REQUIRED, "kilograms", low=0.0, low_open=True),
    "friction": Param(float, 0.6, "lateral friction coefficient (multiplied by the carpet's)",
                      low=0.0, high=5.0),
    "rolling_friction": Param(float, 0.03, "rolling resistance: force against the motion / "
                              "weight", low=0.0, high=1.0),
    "spinning_friction": Param(float, 0.001, "spinning (torsional) friction coefficient",
                               low=0.0, high=1.0),
    "colors": Param(dict, REQUIRED, "colour of each part, [r, g, b] in [0, 1]"),
    "stripes": Param(dict, None, "optional stripes: color, count, width", nullable=True),
}

#: Size keys and colour parts of each shape.
SHAPES: dict[str, tuple[dict[str, Param], tuple[str, ...]]] = {
    "sphere": ({"radius": Param(float, REQUIRED, "metres", **_POSITIVE_LENGTH)}, ("body",)),
    "box": ({"length": Param(float, REQUIRED, "metres, along the long axis", **_POSITIVE_LENGTH),
             "width": Param(float, REQUIRED, "metres", **_POSITIVE_LENGTH),
             "height": Param(float, REQUIRED, "metres", **_POSITIVE_LENGTH)}, ("body",)),
    "cylinder": ({"radius": Param(float, REQUIRED, "metres", **_POSITIVE_LENGTH),
                  "length": Param(float, REQUIRED, "metres, along the axis",
                                  **_POSITIVE_LENGTH)}, ("side", "caps")),
    "car": ({"length": Param(float, REQUIRED, "body length, metres (along the wheels)",
                             **_POSITIVE_LENGTH),
             "width": Param(float, REQUIRED, "body width, metres", **_POSITIVE_LENGTH),
             "height": Param(float, REQUIRED, "body height, metres", **_POSITIVE_LENGTH),
             "wheel_radius": Param(float, REQUIRED, "metres", **_POSITIVE_LENGTH),
             "wheel_width": Param(float, REQUIRED, "metres", **_POSITIVE_LENGTH),
             "wheelbase": Param(float, None, "axle distance, metres (default 0.7 x length)",
                                nullable=True, **_POSITIVE_LENGTH),
             "track": Param(float, None, "distance between the left and right wheels' "
                            "centres, metres (default: the wheels outside the body, width + "
                            "wheel_width + 4 mm; less than width - wheel_width puts them under "
                            "it)", nullable=True, **_POSITIVE_LENGTH)}, ("body", "wheels")),
}

_STRIPE_PARAMS: dict[str, Param] = {
    "color": Param(list, REQUIRED, "[r, g, b] in [0, 1]", item=float),
    "count": Param(int, 1, "number of stripes", low=1, high=8),
    "width": Param(float, 0.015, "stripe width, metres", low=0.002, high=0.2),
}


@dataclass(frozen=True)
class ObjectSpec:
    """One object of the world (validated).

    Attributes:
        name: unique name, e.g. ``new_ball``.
        label: the caregiver's word, e.g. ``ball``.
        role: ``training`` or ``new``.
        shape: ``sphere``, ``box``, ``cylinder`` or ``car``.
        sizes: the shape's size keys (see :data:`SHAPES`), metres.
        mass: kilograms.
        friction, rolling_friction, spinning_friction: material coefficients.
        colors: part name -> ``(r, g, b)``.
        stripes: ``None`` or ``{"color": (r, g, b), "count": int, "width": float}``.
    """

    name: str
    label: str
    role: str
    shape: str
    sizes: Mapping[str, float]
    mass: float
    friction: float
    rolling_friction: float
    spinning_friction: float
    colors: Mapping[str, tuple[float, float, float]]
    stripes: Mapping[str, Any] | None = None

    @property
    def elongated(self) -> bool:
        """True when the object has a principal axis (everything but a sphere)."""
        return self.shape != "sphere"

    @property
    def half_length(self) -> float:
        """Half the extent along the long axis (the radius for a sphere), metres."""
        if self.shape == "sphere":
            return self.sizes["radius"]
        return 0.5 * self.sizes["length"]

    def to_dict(self) -> dict[str, Any]:
        """The YAML mapping that makes this object."""
        out: dict[str, Any] = {"name": self.name, "label": self.label, "role": self.role,
                               "shape": self.shape}
        out.update({k: v for k, v in self.sizes.items() if v is not None})
        out.update(mass=self.mass, friction=self.friction,
                   rolling_friction=self.rolling_friction,
                   spinning_friction=self.spinning_friction,
                   colors={k: list(v) for k, v in self.colors.items()})
        if self.stripes is not None:
            out["stripes"] = {**self.stripes, "color": list(self.stripes["color"])}
        return out


@dataclass(frozen=True)
class ObjectSet:
    """The objects of one file, in file order, by name.

    Attributes:
        objects: the specs in file order.
        source: where they came from (for messages).
    """

    objects: tuple[ObjectSpec, ...]
    source: str = "<objects>"
    _by_name: dict[str, ObjectSpec] = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        object.__setattr__(self, "_by_name", {o.name: o for o in self.objects})

    def __getitem__(self, name: str) -> ObjectSpec:
        try:
            return self._by_name[name]
        except KeyError:
            raise KeyError(f"no object {name!r} in {self.source}"
                           f"{suggest(str(name), list(self._by_name))} "
                           f"(objects: {', '.join(self._by_name)})") from None

    def __contains__(self, name: object) -> bool:
        return name in self._by_name

    def __iter__(self) -> Iterator[ObjectSpec]:
        return iter(self.objects)

    def __len__(self) -> int:
        return len(self.objects)

    @property
    def names(self) -> list[str]:
        """Object names in file order."""
        return [o.name for o in self.objects]

    @property
    def labels(self) -> list[str]:
        """Distinct labels in order of first appearance."""
        return list(dict.fromkeys(o.label for o in self.objects))

    def with_role(self, role: str) -> list[ObjectSpec]:
        """The objects of one role (``training`` or ``new``), in file order."""
        return [o for o in self.objects if o.role == role]

    def to_dict(self) -> dict[str, Any]:
        """The YAML mapping that makes this set."""
        return {"objects": [o.to_dict() for o in self.objects]}

    @classmethod
    def from_dict(cls, raw: Any, *, source: str = "<objects>") -> "ObjectSet":
        """Validate a parsed object file.

        Args:
            raw: the parsed YAML (a mapping with the key ``objects``).
            source: file name for error messages.

        Raises:
            ConfigError: naming ``source`` and the key path of the first problem.
        """
        if not isinstance(raw, Mapping):
            raise ConfigError(f"expected a mapping with the key 'objects', got {raw!r}",
                              source=source)
        extra = [k for k in raw if k != "objects"]
        if extra:
            raise ConfigError(f"unknown key{suggest(str(extra[0]), ['objects'])} "
                              f"(known: objects)", source=source, key_path=str(extra[0]))
        items = raw.get("objects")
        if not isinstance(items, list) or not items:
            raise ConfigError(f"expected a non-empty list of objects, got {items!r}",
                              source=source, key_path="objects")
        specs: list[ObjectSpec] = []
        seen: dict[str, int] = {}
        for i, item in enumerate(items):
            spec = _parse_object(item, key_path=f"objects[{i}]", source=source)
            if spec.name in seen:
                raise ConfigError(f"duplicate object name {spec.name!r} "
                                  f"(first at objects[{seen[spec.name]}])",
                                  source=source, key_path=f"objects[{i}].name")
            seen[spec.name] = i
            specs.append(spec)
        return cls(tuple(specs), source=source)


def _validate(params: Mapping[str, Param], raw: Mapping[str, Any], *, key_path: str,
              source: str) -> dict[str, Any]:
    """:func:`validate_params`, quoting a bad value as written (``-1``, not ``-1.0``)."""
    try:
        return validate_params(params, raw, key_path=key_path, source=source)
    except ConfigError as e:
        key = (e.key_path or "").rpartition(".")[2]
        if key in params and key in raw and e.message.startswith("expected "):
            raise ConfigError(f"expected {params[key].describe()}, got {raw[key]!r}",
                              source=source, key_path=e.key_path) from e
        raise


def _color(value: Any, *, key_path: str, source: str) -> tuple[float, float, float]:
    ok = (isinstance(value, list) and len(value) == 3
          and all(isinstance(v, (int, float)) and not isinstance(v, bool) and 0.0 <= v <= 1.0
                  for v in value))
    if not ok:
        raise ConfigError(f"expected a colour [r, g, b] of 3 numbers in [0, 1], got {value!r}",
                          source=source, key_path=key_path)
    return (float(value[0]), float(value[1]), float(value[2]))


def _parse_object(item: Any, *, key_path: str, source: str) -> ObjectSpec:
    if not isinstance(item, Mapping):
        raise ConfigError(f"expected a mapping, got {item!r}", source=source, key_path=key_path)
    # the shape decides which size keys exist, so check it before the rest
    shape = check_value(_COMMON_PARAMS["shape"], item.get("shape"),
                        key_path=f"{key_path}.shape", source=source) \
        if "shape" in item else None
    if shape is None:
        raise ConfigError(f"missing required key ({_COMMON_PARAMS['shape'].describe()})",
                          source=source, key_path=f"{key_path}.shape")
    size_params, parts = SHAPES[shape]
    values = _validate({**_COMMON_PARAMS, **size_params}, item, key_path=key_path,
                       source=source)
    if not values["name"].strip() or not values["label"].strip():
        which = "name" if not values["name"].strip() else "label"
        raise ConfigError("expected a non-empty string", source=source,
                          key_path=f"{key_path}.{which}")
    colors_raw = values["colors"]
    colors: dict[str, tuple[float, float, float]] = {}
    for part in colors_raw:
        if part not in parts:
            raise ConfigError(f"unknown colour part{suggest(str(part), list(parts))} for a "
                              f"{shape} (parts: {', '.join(parts)})", source=source,
                              key_path=f"{key_path}.colors.{part}")
    for part in parts:
        if part not in colors_raw:
            raise ConfigError("missing colour ([r, g, b] in [0, 1])", source=source,
                              key_path=f"{key_path}.colors.{part}")
        colors[part] = _color(colors_raw[part], key_path=f"{key_path}.colors.{part}",
                              source=source)
    stripes = None
    if values["stripes"] is not None:
        stripes = _validate(_STRIPE_PARAMS, values["stripes"],
                            key_path=f"{key_path}.stripes", source=source)
        stripes["color"] = _color(values["stripes"]["color"],
                                  key_path=f"{key_path}.stripes.color", source=source)
    sizes = {k: values[k] for k in size_params}
    _check_geometry(shape, sizes, key_path=key_path, source=source)
    return ObjectSpec(name=values["name"], label=values["label"], role=values["role"],
                      shape=shape, sizes=sizes, mass=values["mass"],
                      friction=values["friction"], rolling_friction=values["rolling_friction"],
                      spinning_friction=values["spinning_friction"], colors=colors,
                      stripes=stripes)


def _check_geometry(shape: str, sizes: dict[str, Any], *, key_path: str, source: str) -> None:
    """Relations between sizes that single-key ranges cannot express."""
    if shape == "car":
        if sizes["wheelbase"] is None:
            sizes["wheelbase"] = round(0.7 * sizes["length"], 6)
        if sizes["track"] is None:
            # twice the wheels' offset from the centre line, the body's half width +
            # half a wheel + 2 mm (exactly: a world built before track existed is unchanged)
            sizes["track"] = 2 * (sizes["width"] / 2 + sizes["wheel_width"] / 2 + 0.002)
        if sizes["track"] < sizes["wheel_width"]:
            raise ConfigError(f"the wheels overlap: track must be >= wheel_width "
                              f"({sizes['wheel_width']:g}), got {sizes['track']:g}",
                              source=source, key_path=f"{key_path}.track")
        if sizes["wheelbase"] + 2 * sizes["wheel_radius"] > 1.5 * sizes["length"]:
            raise ConfigError(f"wheels stick out too far: wheelbase + 2 x wheel_radius must be "
                              f"<= 1.5 x length ({1.5 * sizes['length']:g}), got "
                              f"{sizes['wheelbase'] + 2 * sizes['wheel_radius']:g}",
                              source=source, key_path=f"{key_path}.wheelbase")


def _display_name(path: Path) -> str:
    """``objects/default.yaml`` for the shipped files, the path as given otherwise."""
    try:
        return str(path.resolve().relative_to(DEFAULT_OBJECTS_PATH.parent.parent))
    except ValueError:
        return str(path)


def load_objects(path: str | Path | None = None) -> ObjectSet:
    """Load and validate an object file (the shipped eight when ``path`` is None).

    Args:
        path: a YAML file; ``None`` for ``bullet_world/objects/default.yaml``.

    Returns:
        The validated :class:`ObjectSet`.

    Raises:
        ConfigError: the file is missing, is not valid YAML, or a value is wrong;
            the message names the file and the key path.
    """
    path = DEFAULT_OBJECTS_PATH if path is None else Path(path)
    source = _display_name(path)
    # bounded in size, encoding, depth and aliases, like a config (issue 22)
    from lexlcm.config.loader import read_yaml_file

    try:
        raw = read_yaml_file(path, source, "YAML object file")
    except ConfigError as e:
        problem = "invalid YAML" if e.message.startswith("YAML") else "cannot read object file"
        raise ConfigError(f"{problem}: {e.message}", source=source, line=e.line) from e
    return ObjectSet.from_dict(raw, source=source)
