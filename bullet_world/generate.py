"""Object sets drawn from a seed: the paper's eight roles with other sizes, masses and colours.

A generated set has the shipped set's names, labels and roles (``ball``, ``box``,
``cylinder``, ``car`` for training, ``new_ball`` ... ``new_car`` for the new
objects), so the shipped experiment config runs on it unchanged with
``--set world.objects=FILE``. Each object is one of the four rolling classes
(sphere, box, lying cylinder, car); its sizes and mass are drawn uniformly from
the ranges below, its materials are the shipped set's, and its colours are drawn
in HSV off the carpet's hue.

Two properties are checked, never assumed (:mod:`bullet_world.checks`): each
object's kick table shows its class's rolling preference, and colour alone
names at most one of the four new objects right. :func:`generate_object_set`
redraws until both hold on the set as written: the colours of the whole set
while the difficulty check fails, an object's shape and mass while its own kick
table fails (each check sees the other's draws: the perception that assigns the
kick table's states sees the colours, the views of the difficulty check see the
shapes). Every draw comes from a generator seeded by the seed, the object and
the attempt number, so one seed always gives the same file.
"""

from __future__ import annotations

import colorsys
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import yaml

from bullet_world import checks
from bullet_world.object_set import ObjectSet
from lexlcm.errors import LexlcmError

__all__ = ["CLASSES", "ROLES", "GenerationError", "GeneratedSet", "draw_colours", "draw_shape",
           "generate_object_set", "object_set_yaml"]

#: The rolling classes, in file order; each is a label and the shape that makes it.
CLASSES: dict[str, str] = {"ball": "sphere", "box": "box", "cylinder": "cylinder",
                           "car": "car"}
#: Roles in file order, and the name of a class's object in each (the shipped set's).
ROLES: dict[str, str] = {"training": "{label}", "new": "new_{label}"}

# ------------------------------------------------------------------ sizes (metres), uniform
BALL_RADIUS_M = (0.055, 0.085)
BOX_WIDTH_M = (0.10, 0.15)
#: Box length / width: elongated enough to have a principal axis in the image.
BOX_ASPECT = (1.6, 2.2)
BOX_HEIGHT_M = (0.08, 0.13)
CYLINDER_RADIUS_M = (0.045, 0.065)
CYLINDER_LENGTH_M = (0.21, 0.28)
CAR_WIDTH_M = (0.09, 0.12)
#: Car body length / width: a car seen from behind must look elongated, not round.
CAR_ASPECT = (2.0, 2.5)
CAR_HEIGHT_M = (0.05, 0.08)
CAR_WHEEL_RADIUS_M = (0.028, 0.040)
CAR_WHEEL_WIDTH_M = (0.016, 0.026)
MASS_KG = (0.40, 0.60)

# ------------------------------------------------------------------ materials (the shipped set's)
FRICTION = 0.6
ROLLING_FRICTION = 0.03
#: A car's wheels turn on axles and roll more freely than a ball or a cylinder.
CAR_ROLLING_FRICTION = 0.02

# ------------------------------------------------------------------ colours (HSV)
#: Hues never drawn, degrees: the perception's carpet hues (70-170) and 15 degrees each side.
CARPET_HUES_DEG = (55.0, 185.0)
SATURATION = (0.55, 0.95)
VALUE = (0.60, 0.95)
#: Near-white parts (cylinder caps, stripes): low saturation, high value.
LIGHT_SATURATION = (0.0, 0.08)
LIGHT_VALUE = (0.85, 0.97)
#: Chance that a car's wheels are dark grey, ``[g, g, g]`` in :data:`WHEEL_GREY` (else a
#: colour of their own: grey wheels on every car are a colour all cars share, by which
#: colour alone names the new car right).
DARK_WHEELS_PROBABILITY = 0.5
WHEEL_GREY = (0.05, 0.15)
#: Chance that a cylinder's caps are near-white (else a colour of their own).
LIGHT_CAPS_PROBABILITY = 0.5
#: The training objects' main colours differ in hue by at least this (around the
#: colour circle), so the learner can tell the four apart by colour.
MIN_TRAINING_HUE_GAP_DEG = 45.0
#: Chance that a new object's main colour is near that of a training object of another
#: class; the jitter of hue (degrees), saturation and value around it.
LOOKALIKE_PROBABILITY = 0.5
LOOKALIKE_JITTER = (10.0, 0.1, 0.1)
#: Chance that an object wears stripes; their count and width.
STRIPES_PROBABILITY = 0.4
STRIPE_COUNT = (1, 2)
STRIPE_WIDTH_M = (0.015, 0.025)
#: Chance that stripes are near-white (else a colour of their own).
LIGHT_STRIPES_PROBABILITY = 0.5

#: Sizes and colours are written with this many decimals (the file is what is checked).
DECIMALS = 3

#: Attempts before giving up: shape draws per object, colour draws per set.
MAX_SHAPE_ATTEMPTS = 40
MAX_COLOUR_ATTEMPTS = 40

# Streams of the seed sequence: an object's shape, the set's colours.
_STREAM_SHAPE = 0
_STREAM_COLOUR = 1


class GenerationError(LexlcmError):
    """No set passing both checks was drawn within the attempt limits."""


def _uniform(rng: np.random.Generator, bounds: tuple[float, float]) -> float:
    return round(float(rng.uniform(*bounds)), DECIMALS)


def draw_shape(label: str, rng: np.random.Generator) -> dict[str, Any]:
    """Shape, sizes, mass and materials of one object of class ``label`` (YAML keys).

    Args:
        label: ``ball``, ``box``, ``cylinder`` or ``car``.
        rng: the draw's generator.
    """
    shape = CLASSES[label]
    out: dict[str, Any] = {"shape": shape}
    if shape == "sphere":
        out["radius"] = _uniform(rng, BALL_RADIUS_M)
    elif shape == "box":
        width = _uniform(rng, BOX_WIDTH_M)
        out["length"] = round(width * float(rng.uniform(*BOX_ASPECT)), DECIMALS)
        out["width"] = width
        out["height"] = _uniform(rng, BOX_HEIGHT_M)
    elif shape == "cylinder":
        out["radius"] = _uniform(rng, CYLINDER_RADIUS_M)
        out["length"] = _uniform(rng, CYLINDER_LENGTH_M)
    else:
        width = _uniform(rng, CAR_WIDTH_M)
        out["length"] = round(width * float(rng.uniform(*CAR_ASPECT)), DECIMALS)
        out["width"] = width
        out["height"] = _uniform(rng, CAR_HEIGHT_M)
        out["wheel_radius"] = _uniform(rng, CAR_WHEEL_RADIUS_M)
        out["wheel_width"] = _uniform(rng, CAR_WHEEL_WIDTH_M)
    out["mass"] = _uniform(rng, MASS_KG)
    out["friction"] = FRICTION
    out["rolling_friction"] = CAR_ROLLING_FRICTION if shape == "car" else ROLLING_FRICTION
    return out


def _rgb(hue_deg: float, saturation: float, value: float) -> list[float]:
    rgb = colorsys.hsv_to_rgb((hue_deg % 360.0) / 360.0, saturation, value)
    return [round(c, DECIMALS) for c in rgb]


def _hue(rng: np.random.Generator) -> float:
    """A hue off the carpet's, degrees in [0, 360)."""
    low, high = CARPET_HUES_DEG
    return (high + rng.uniform(0.0, 360.0 - (high - low))) % 360.0


def _off_carpet(hue_deg: float) -> float:
    """``hue_deg`` moved to the nearer end of the carpet's hues if it lies among them."""
    low, high = CARPET_HUES_DEG
    hue_deg %= 360.0
    if low < hue_deg < high:
        return low if hue_deg - low < high - hue_deg else high
    return hue_deg


def _hue_gap(a: float, b: float) -> float:
    d = abs(a - b) % 360.0
    return min(d, 360.0 - d)


def _colour(rng: np.random.Generator) -> tuple[float, float, float]:
    """A saturated colour off the carpet's hue, as ``(hue_deg, saturation, value)``."""
    return (_hue(rng), float(rng.uniform(*SATURATION)), float(rng.uniform(*VALUE)))


def _lookalike(rng: np.random.Generator, of: tuple[float, float, float]
               ) -> tuple[float, float, float]:
    """A colour near ``of`` (HSV), within the jitters of :data:`LOOKALIKE_JITTER`."""
    dh, ds, dv = LOOKALIKE_JITTER
    return (_off_carpet(of[0] + rng.uniform(-dh, dh)),
            float(np.clip(of[1] + rng.uniform(-ds, ds), *SATURATION)),
            float(np.clip(of[2] + rng.uniform(-dv, dv), *VALUE)))


def _part_colour(rng: np.random.Generator, light_probability: float) -> list[float]:
    """Near-white with ``light_probability``, else a colour of its own."""
    if rng.random() < light_probability:
        return _rgb(rng.uniform(0.0, 360.0), rng.uniform(*LIGHT_SATURATION),
                    rng.uniform(*LIGHT_VALUE))
    return _rgb(*_colour(rng))


def _object_colours(label: str, main: tuple[float, float, float],
                    rng: np.random.Generator) -> dict[str, Any]:
    """``colors`` (and maybe ``stripes``) of one object whose main part has colour ``main``."""
    shape = CLASSES[label]
    if shape == "cylinder":
        colors = {"side": _rgb(*main), "caps": _part_colour(rng, LIGHT_CAPS_PROBABILITY)}
    elif shape == "car":
        if rng.random() < DARK_WHEELS_PROBABILITY:
            grey = round(float(rng.uniform(*WHEEL_GREY)), DECIMALS)
            wheels = [grey, grey, grey]
        else:
            wheels = _rgb(*_colour(rng))
        colors = {"body": _rgb(*main), "wheels": wheels}
    else:
        colors = {"body": _rgb(*main)}
    out: dict[str, Any] = {"colors": colors}
    if rng.random() < STRIPES_PROBABILITY:
        out["stripes"] = {"color": _part_colour(rng, LIGHT_STRIPES_PROBABILITY),
                          "count": int(rng.integers(STRIPE_COUNT[0], STRIPE_COUNT[1] + 1)),
                          "width": _uniform(rng, STRIPE_WIDTH_M)}
    return out


def draw_colours(rng: np.random.Generator) -> dict[str, dict[str, Any]]:
    """The colours of a whole set: object name -> ``{"colors": ..., "stripes": ...}``.

    The training objects' main colours are redrawn until every two differ in hue
    by at least :data:`MIN_TRAINING_HUE_GAP_DEG`. A new object's main colour is,
    with :data:`LOOKALIKE_PROBABILITY`, near that of a training object of another
    class (the paper's new objects: the new car coloured like the box), else
    drawn freely.
    """
    while True:
        training = [_colour(rng) for _ in CLASSES]
        if all(_hue_gap(a[0], b[0]) >= MIN_TRAINING_HUE_GAP_DEG
               for i, a in enumerate(training) for b in training[i + 1:]):
            break
    new = []
    for k in range(len(CLASSES)):
        if rng.random() < LOOKALIKE_PROBABILITY:
            others = [j for j in range(len(CLASSES)) if j != k]
            new.append(_lookalike(rng, training[others[int(rng.integers(len(others)))]]))
        else:
            new.append(_colour(rng))
    mains = {"training": training, "new": new}
    out = {}
    for role, pattern in ROLES.items():
        for label, main in zip(CLASSES, mains[role]):
            out[pattern.format(label=label)] = _object_colours(label, main, rng)
    return out


def _entry(name: str, label: str, role: str, shape: dict[str, Any],
           colours: dict[str, Any]) -> dict[str, Any]:
    return {"name": name, "label": label, "role": role, **shape, **colours}


def _rng(seed: int, stream: int, *more: int) -> np.random.Generator:
    return np.random.default_rng([seed, stream, *more])


@dataclass(frozen=True)
class GeneratedSet:
    """A set that passed both checks, with its checks and how many draws it took.

    Attributes:
        seed: the seed it was drawn from.
        objects: the validated set.
        entries: the YAML mappings of its objects, in file order.
        physics: the kick-table check of every object.
        difficulty: the colour-naming check.
        shape_attempts: object name -> the shape draw that was kept (0 = the first).
        colour_attempts: colour draws of the whole set.
        trials, views: kicks and views per object in the checks.
    """

    seed: int
    objects: ObjectSet
    entries: tuple[dict[str, Any], ...]
    physics: tuple[checks.PhysicsCheck, ...]
    difficulty: checks.DifficultyCheck
    shape_attempts: dict[str, int]
    colour_attempts: int
    trials: int
    views: int


def generate_object_set(seed: int, *, trials: int = checks.DEFAULT_TRIALS,
                        views: int = checks.DEFAULT_VIEWS,
                        progress: Callable[[str], None] | None = None) -> GeneratedSet:
    """Draw an object set from ``seed`` and redraw until it passes both checks.

    Each round builds the set from the current shape draw of every object and
    the current colour draw of the set, and runs the difficulty check (a few
    frames per object); if it fails, the colours are drawn again. Otherwise each
    object's kick table is checked (kicks take longer than frames, and a result
    is kept for an object that has not changed); an object that fails gets its
    next shape draw, and the round starts again, since the difficulty check sees
    the shapes too.

    Args:
        seed: non-negative integer; the same seed gives the same set.
        trials: kicks per object in the physics check.
        views: views per object in the difficulty check.
        progress: called with a short line after each check (for the command line).

    Raises:
        GenerationError: no passing set within :data:`MAX_SHAPE_ATTEMPTS` shape
            draws of an object or :data:`MAX_COLOUR_ATTEMPTS` colour draws.
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    seed = int(seed)
    say = progress or (lambda line: None)
    slots = [(pattern.format(label=label), label, role)
             for role, pattern in ROLES.items() for label in CLASSES]
    shape_attempts = {name: 0 for name, _, _ in slots}
    colour_attempt = 0
    physics_cache: dict[str, checks.PhysicsCheck] = {}
    while True:
        colours = draw_colours(_rng(seed, _STREAM_COLOUR, colour_attempt))
        entries = tuple(
            _entry(name, label, role,
                   draw_shape(label, _rng(seed, _STREAM_SHAPE, index, shape_attempts[name])),
                   colours[name])
            for index, (name, label, role) in enumerate(slots))
        objects = ObjectSet.from_dict({"objects": list(entries)},
                                      source=f"<generated seed {seed}>")
        difficulty = checks.check_difficulty(objects, views=views)
        say(f"colour draw {colour_attempt}: colour alone names {difficulty.right} new "
            f"object(s) right: {'passes' if difficulty.passed else 'fails'}")
        if not difficulty.passed:
            colour_attempt += 1
            if colour_attempt >= MAX_COLOUR_ATTEMPTS:
                raise GenerationError(f"seed {seed}: no colours passed the difficulty check "
                                      f"in {MAX_COLOUR_ATTEMPTS} draws")
            continue
        physics = []
        for entry in entries:
            key = yaml.safe_dump(entry, sort_keys=True)
            if key not in physics_cache:
                physics_cache[key] = checks.check_physics(
                    ObjectSet.from_dict({"objects": [entry]}), trials=trials)[0]
                say(f"{entry['name']}: shape draw {shape_attempts[entry['name']]}: kick table "
                    f"{'passes' if physics_cache[key].passed else 'fails'}")
            physics.append(physics_cache[key])
        failed = [r.name for r in physics if not r.passed]
        if not failed:
            return GeneratedSet(seed=seed, objects=objects, entries=entries,
                                physics=tuple(physics), difficulty=difficulty,
                                shape_attempts=shape_attempts,
                                colour_attempts=colour_attempt + 1, trials=trials, views=views)
        for name in failed:
            shape_attempts[name] += 1
            if shape_attempts[name] >= MAX_SHAPE_ATTEMPTS:
                raise GenerationError(f"seed {seed}: no shape of {name} passed the kick-table "
                                      f"check in {MAX_SHAPE_ATTEMPTS} draws")


def object_set_yaml(generated: GeneratedSet) -> str:
    """The object file of a generated set: a header comment and the ``objects`` list."""
    header = [
        f"# An object set drawn by `lexlcm objects generate --seed {generated.seed}`",
        "# (bullet_world/generate.py; ranges and checks in docs/world.md,",
        "# \"Generated object sets\"). Sizes in metres, masses in kilograms.",
        f"# Checked ({generated.trials} kicks, {generated.views} views per object): each "
        "object's kick",
        "# table shows its class's rolling preference, and colour alone names "
        f"{generated.difficulty.right} of the",
        "# four new objects right.",
        "",
    ]
    body = yaml.safe_dump({"objects": list(generated.entries)}, sort_keys=False,
                          default_flow_style=None, width=100)
    return "\n".join(header) + body
