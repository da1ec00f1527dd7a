"""The schema of a lexlcm config: which sections exist and who checks each.

Top-level sections:

``seed``        the run's seed (every random stream is derived from it).
``lcm``         transport: URL, channel prefix, heartbeats, lockstep timeouts.
``learner``     the learning plugins (perception, features, behavior, the two
                categorisers, association, label policy) and learner options.
``world``       the PyBullet world (checked against ``bullet_world.config.WORLD_PARAMS``).
``driver``      the hardware driver (checked against ``hardware_driver.config.DRIVER_PARAMS``).
``experiment``  the caregiver's schedule of the paper's three phases.
``run``         what ``lexlcm run`` supervises and writes.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Mapping
from typing import Any

from lexlcm import plugins
from lexlcm.errors import ConfigError, shown
from lexlcm.plugins import Param, validate_params

LCM_PARAMS: dict[str, Param] = {
    "url": Param(str, None, "LCM provider URL; null: $LCM_DEFAULT_URL, else udpm on the host (ttl=0)",
                 nullable=True),
    "prefix": Param(str, "", "prefix of every channel name, e.g. 'robot1/'"),
    "heartbeat_period_s": Param(float, 0.5, "seconds between heartbeats", low=0.01),
    "peer_timeout_s": Param(float, 5.0, "a peer unheard for this long is considered dead", low=0.1),
    "request_timeout_s": Param(float, 2.0, "seconds to wait for a lockstep reply before retrying",
                               low=0.01),
    "request_retries": Param(int, 5, "retries of a lockstep request (same seq) before giving up",
                             low=0),
    "peer_wait_s": Param(float, 60.0, "how long a node waits out a peer that stopped answering "
                         "(heartbeat lost, restarting) before giving up", low=0.1),
    "drop_fraction": Param(float, 0.0, "fault injection: every node loses this fraction of the "
                           "payloads it publishes (seeded; 0 = none)", low=0.0, high=0.5),
    "drop_seed": Param(int, 0, "seed of the payload losses of drop_fraction", low=0),
    "drop_channels": Param(str, None, "regular expression of the channels (without prefix) "
                           "drop_fraction applies to; null = all", nullable=True),
}

#: learner section key -> plugin kind
LEARNER_PLUGINS: dict[str, str] = {
    "perception": "perception",
    "features": "features",
    "behavior": "behavior",
    "behavior_categorizer": "categorizer",
    "label_categorizer": "categorizer",
    "association": "association",
    "label_policy": "label_policy",
}

LEARNER_PARAMS: dict[str, Param] = {
    "checkpoint": Param(bool, True, "write a checkpoint after every trial (lexlcm run --resume)"),
    "max_steps_per_trial": Param(int, 20, "the learner ends its side of a trial after this many steps",
                                 low=1),
    "same_look": Param(float, 0.05, "two trials have one look (one object, for the behaviour "
                       "learner) when a frame of one lies within this chi-square distance "
                       "(eq. 14) of a frame of the other, directly or through other trials", low=0.0),
}

EXPERIMENT_PARAMS: dict[str, Param] = {
    "training_objects": Param(list, ["ball", "box", "cylinder", "car"],
                              "objects of phase 1 and 2 (names in the object set)", item=str),
    "new_objects": Param(list, ["new_ball", "new_box", "new_cylinder", "new_car"],
                         "objects of phase 3, presented without labels", item=str),
    "phase1_trials": Param(int, 60, "behaviour-learning trials in phase 1 (section 3.3)", low=0),
    "phase1_blocks": Param(list, [5, 3, 2, 1],
                           "block length per round over the training objects; the last repeats "
                           "(5 of each in the first 20 trials, 3 of each in the next 12, ...)",
                           item=int),
    "phase1_shuffle_rounds": Param(bool, False, "shuffle the object order in each round"),
    "phase2_repetitions": Param(int, 5, "times each training object's label is given (section 3.4)",
                                low=0),
    "phase3_trials": Param(int, 20, "interaction trials with the new objects (section 3.5)", low=0),
    "phase3_order": Param(str, "round_robin", "order of new objects in phase 3",
                          choices=("round_robin", "shuffled")),
    "test_images_per_object": Param(int, 100, "test images per new object (paper: 100)", low=1),
    "test_images_seed": Param(int, 1000, "seed of the test-image viewpoints", low=0),
    "test_images_file": Param(str, None, "use this .npz of test images instead of rendering",
                              nullable=True),
    "evaluate_every": Param(int, 1, "evaluate labelling after every N phase-3 trials", low=1),
}

CAREGIVER_PARAMS: dict[str, Param] = {
    "mode": Param(str, "auto", "auto: scripted from the experiment section; interactive: a human "
                  "types the object in view and the word", choices=("auto", "interactive")),
    "query_timeout_s": Param(float, 5.0, "seconds to wait for a label answer", low=0.01),
    "trial_timeout_s": Param(float, 300.0, "seconds a trial may take before the caregiver aborts it",
                             low=1.0),
}

RUN_PARAMS: dict[str, Param] = {
    "world": Param(str, "bullet", "the world process: bullet (PyBullet), driver (real robot) "
                   "or hil (the real robot's driver with the PyBullet world as its robot)",
                   choices=("bullet", "driver", "hil")),
    "restart_dead": Param(bool, False, "restart a child that dies instead of stopping the run"),
    "max_restarts": Param(int, 3, "restarts per child before the run stops", low=0),
    "record_log": Param(bool, False, "record the whole run as an LCM log (run.lcmlog)"),
    "progress": Param(bool, True, "show progress: a bar on a terminal, else a plain "
                                   "line every few seconds"),
}

SECTIONS: dict[str, Any] = {
    "seed": Param(int, 0, "seed of the whole run", low=0),
    "lcm": LCM_PARAMS,
    "learner": "learner",
    "world": "bullet_world.config:WORLD_PARAMS",
    "driver": "hardware_driver.config:DRIVER_PARAMS",
    "experiment": EXPERIMENT_PARAMS,
    "caregiver": CAREGIVER_PARAMS,
    "run": RUN_PARAMS,
}


def _external_spec(ref: str) -> dict[str, Param]:
    module, _, name = ref.partition(":")
    return getattr(importlib.import_module(module), name)


def validate_learner(raw: Any, *, source_of, key_path: str = "learner") -> dict[str, Any]:
    if not isinstance(raw, Mapping):
        raise ConfigError(f"expected a mapping, got {raw!r}", source=source_of(key_path),
                          key_path=key_path)
    out: dict[str, Any] = {}
    rest = {k: v for k, v in raw.items() if k not in LEARNER_PLUGINS}
    for key in rest:
        if key not in LEARNER_PARAMS:
            known = sorted([*LEARNER_PLUGINS, *LEARNER_PARAMS])
            raise ConfigError(f"unknown key{plugins.suggest(key, known)} (known: {', '.join(known)})",
                              source=source_of(f"{key_path}.{key}"), key_path=f"{key_path}.{key}")
    for key, kind in LEARNER_PLUGINS.items():
        if key not in raw:
            raise ConfigError(f"missing {kind} plugin section (a mapping with 'type')",
                              source=source_of(key_path), key_path=f"{key_path}.{key}")
        path = f"{key_path}.{key}"
        out[key] = plugins.validate(kind, raw[key], key_path=path, source=source_of)
    out.update(validate_params(LEARNER_PARAMS, rest, key_path=key_path, source=source_of))
    return out


def validate_config(config) -> dict[str, Any]:
    """Check every section of a :class:`lexlcm.config.Config`; return the checked data."""
    data = config.data
    source_of = config.origin
    for key in data:
        if key not in SECTIONS:
            shown = str(key) if len(str(key)) <= 40 else str(key)[:37] + "..."
            raise ConfigError(f"unknown section{plugins.suggest(str(key), list(SECTIONS))} "
                              f"(known: {', '.join(SECTIONS)})", source=source_of(str(key)),
                              key_path=shown)
    out: dict[str, Any] = {}
    for name, spec in SECTIONS.items():
        raw = data.get(name)
        if isinstance(spec, Param):
            out[name] = validate_params({name: spec}, {name: raw} if name in data else {},
                                        key_path="", source=source_of(name))[name]
        elif spec == "learner":
            if raw is None:
                raise ConfigError("missing section", source=config.source, key_path=name)
            out[name] = validate_learner(raw, source_of=source_of)
        else:
            params = spec if isinstance(spec, dict) else _external_spec(spec)
            out[name] = _validate_section(params, raw or {}, name, source_of)
    _check_object_references(out, source_of)
    _check_relations(out, source_of)
    return out


#: LCM refuses channel names longer than this (``LCM_MAX_CHANNEL_NAME_LENGTH``).
LCM_MAX_CHANNEL_CHARS = 63
#: The longest channel name of :mod:`lexlcm.bus.node` (``LABEL_BATCH_ANSWER``), without prefix.
LONGEST_CHANNEL_CHARS = 18
#: An object whose colour is this close to the carpet's (largest of |dr|, |dg|, |db|)
#: can hardly be told from it by colour (the learner finds objects as non-carpet pixels).
CARPET_LIKE = 0.08


def _check_relations(data: dict[str, Any], source_of) -> None:
    """Values that are each in range but cannot work together (issue 22, item 10).

    Checked with the rest, so that ``config check`` and ``lexlcm run`` refuse them before
    any process starts (they made the caregiver or the world fail once running).
    """
    def fail(key_path: str, message: str) -> None:
        raise ConfigError(message, source=source_of(key_path.partition("[")[0]),
                          key_path=key_path)

    exp = data["experiment"]
    if not exp["training_objects"] and (exp["phase1_trials"] or exp["phase2_repetitions"]):
        fail("experiment.training_objects", "expected at least one object (phase 1 and 2 "
             "present them; set phase1_trials and phase2_repetitions to 0 for none)")
    if not exp["new_objects"]:
        fail("experiment.new_objects", "expected at least one object (phase 3 and the "
             "evaluation present them)")
    blocks = exp["phase1_blocks"]
    if exp["phase1_trials"] and not blocks:
        fail("experiment.phase1_blocks", "expected at least one block length")
    for i, n in enumerate(blocks):
        if n < 1:
            fail(f"experiment.phase1_blocks[{i}]", f"expected a block length >= 1, got {n}")
    world = data["world"]
    for key, low, high in (("light_direction", -math.inf, math.inf), ("carpet_color", 0.0, 1.0)):
        values = world[key]
        if len(values) != 3 or not all(math.isfinite(v) and low <= v <= high for v in values):
            bounds = "finite numbers" if low == -math.inf else f"numbers in [{low:g}, {high:g}]"
            fail(f"world.{key}", f"expected 3 {bounds}, got {shown(values)}")
    if not any(world["light_direction"]):
        fail("world.light_direction", "expected a direction, got the zero vector")
    if world["camera_near_m"] >= world["camera_far_m"]:
        fail("world.camera_near_m", f"the near plane ({world['camera_near_m']:g} m) must be "
             f"nearer than the far plane (camera_far_m {world['camera_far_m']:g} m)")
    if world["spawn_radius_m"] >= world["carpet_size_m"] / 2:
        fail("world.spawn_radius_m", f"objects would start off the carpet: "
             f"{world['spawn_radius_m']:g} m from the centre of a carpet of side "
             f"{world['carpet_size_m']:g} m (at most half the side)")
    prefix = data["lcm"]["prefix"]
    if len(prefix) + LONGEST_CHANNEL_CHARS > LCM_MAX_CHANNEL_CHARS:
        fail("lcm.prefix", f"{len(prefix)} characters: channel names would be longer than "
             f"LCM's {LCM_MAX_CHANNEL_CHARS} (at most "
             f"{LCM_MAX_CHANNEL_CHARS - LONGEST_CHANNEL_CHARS})")


def config_warnings(config) -> list[str]:
    """What a checked config allows but probably does not mean (printed, not refused).

    An object coloured like the carpet (the learner finds objects as what is not carpet),
    and two objects of one phase with one label (the words cannot tell them apart).
    """
    from bullet_world.object_set import load_objects  # YAML only, no simulator

    data = config.data
    objects = {spec.name: spec for spec in load_objects(data["world"].get("objects"))}
    carpet = data["world"]["carpet_color"]
    notes = []
    used = [*data["experiment"]["training_objects"], *data["experiment"]["new_objects"]]
    for name in dict.fromkeys(used):
        for part, colour in objects[name].colors.items():
            if max(abs(a - b) for a, b in zip(colour, carpet)) < CARPET_LIKE:
                notes.append(f"world.objects: {name}.colors.{part} {list(colour)} is close "
                             f"to world.carpet_color {carpet}: the object may not be found")
    for key in ("training_objects", "new_objects"):
        by_label: dict[str, list[str]] = {}
        for name in data["experiment"][key]:
            by_label.setdefault(objects[name].label, []).append(name)
        for label, names in by_label.items():
            if len(names) > 1:
                notes.append(f"experiment.{key}: {', '.join(names)} all have the label "
                             f"{label!r}")
    return notes


def _check_object_references(data: dict[str, Any], source_of) -> None:
    """The object file must load, and the experiment may name only objects it defines.

    Checked here (not only when the world starts) so that ``lexlcm config check``
    and ``lexlcm run`` refuse a missing or broken object file before any process starts.
    """
    from bullet_world.object_set import load_objects  # YAML only, no simulator

    path = data["world"].get("objects")
    try:
        objects = load_objects(path)
    except ConfigError as e:
        if path is None:
            raise
        raise ConfigError(str(e), source=source_of("world.objects"),
                          key_path="world.objects") from e
    names = set(objects.names)
    for key in ("training_objects", "new_objects"):
        for i, name in enumerate(data["experiment"][key]):
            if name not in names:
                raise ConfigError(f"unknown object {name!r}{plugins.suggest(name, objects.names)} "
                                  f"(the object set {objects.source} has: "
                                  f"{', '.join(objects.names)})",
                                  source=source_of(f"experiment.{key}"),
                                  key_path=f"experiment.{key}[{i}]")


def _validate_section(params: dict[str, Param], raw: Any, key_path: str, source_of) -> dict:
    if not isinstance(raw, Mapping):
        raise ConfigError(f"expected a mapping, got {raw!r}", source=source_of(key_path),
                          key_path=key_path)
    return validate_params(params, raw, key_path=key_path, source=source_of)
