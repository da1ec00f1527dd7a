"""Acceptance: generated object sets, and the two checks every object set can be put to.

``lexlcm objects generate`` draws a set from a seed and redraws until (a) each
object's kick table, as the learner perceives it, shows its class's rolling
preference, and (b) colour alone names at most one new object right;
``lexlcm objects check`` runs both on any file (docs/world.md, "Generated object
sets"). Generating takes 5-17 s a seed on the 2-core VM and a check 5-7 s, so
two seeds are tested here (all of 0-19 are measured in the docs).
"""

from __future__ import annotations

import colorsys
import copy

import numpy as np
import pytest
import yaml

from bullet_world import checks, generate
from bullet_world.object_set import DEFAULT_OBJECTS_PATH, ObjectSet, load_objects
from lexlcm import cli
from lexlcm.config.loader import load_config

#: Generated seeds tested: 3 redraws the shape of three balls, 13 the colours once.
SEEDS = (3, 13)


def _shipped_raw() -> dict:
    return yaml.safe_load(DEFAULT_OBJECTS_PATH.read_text())


def _one(entry: dict) -> ObjectSet:
    return ObjectSet.from_dict({"objects": [entry]})


# --------------------------------------------------------------------------- generated sets

@pytest.fixture(scope="module")
def generated(tmp_path_factory):
    """Each seed of SEEDS drawn and written as the command line does: seed -> (set, path)."""
    out = {}
    directory = tmp_path_factory.mktemp("objects")
    for seed in SEEDS:
        result = generate.generate_object_set(seed)
        path = directory / f"seed{seed}.yaml"
        path.write_text(generate.object_set_yaml(result), encoding="utf-8")
        out[seed] = (result, path)
    return out


@pytest.mark.slow
@pytest.mark.parametrize("seed", SEEDS, ids=lambda s: f"seed{s}")
def test_generated_set_passed_both_checks_on_what_its_file_loads(generated, seed):
    result, path = generated[seed]
    assert all(r.passed for r in result.physics) and len(result.physics) == 8
    assert result.difficulty.passed and result.difficulty.right <= 1
    objects = load_objects(path)
    # the file reads back as exactly the set that was checked
    assert objects.objects == result.objects.objects
    shipped = load_objects()
    assert [(o.name, o.label, o.role, o.shape) for o in objects] == \
        [(o.name, o.label, o.role, o.shape) for o in shipped]
    # the shipped experiment config runs on it unchanged
    config = load_config(None, [f"world.objects={path}"])
    assert config.data["world"]["objects"] == str(path)


@pytest.mark.slow
def test_seeds_exercise_both_redraws(generated):
    """Pins that the seeds above keep covering the shape and the colour redraws."""
    assert sum(generated[3][0].shape_attempts.values()) > 0
    assert generated[13][0].colour_attempts > 1


@pytest.mark.slow
def test_objects_check_passes_a_generated_file(generated, capsys):
    _, path = generated[SEEDS[0]]
    capsys.readouterr()
    assert cli.main(["objects", "check", str(path)]) == 0
    out = capsys.readouterr().out
    assert "both checks pass" in out and "FAIL" not in out


@pytest.mark.slow
def test_objects_generate_gives_the_same_bytes_for_the_same_seed(generated, tmp_path, capsys):
    seed = SEEDS[1]
    _, first = generated[seed]
    again = tmp_path / "again.yaml"
    assert cli.main(["objects", "generate", "--seed", str(seed), "--out", str(again),
                     "--quiet"]) == 0
    assert f"wrote {again}" in capsys.readouterr().out
    assert again.read_bytes() == first.read_bytes()


@pytest.mark.slow
def test_another_seed_gives_another_set(generated):
    texts = {generated[s][1].read_text() for s in SEEDS}
    assert len(texts) == len(SEEDS)


# --------------------------------------------------------------------------- the draws

@pytest.mark.parametrize("seed", range(40), ids=lambda s: f"seed{s}")
def test_drawn_shapes_lie_in_the_documented_ranges(seed):
    rng = np.random.default_rng(seed)
    ball = generate.draw_shape("ball", rng)
    box = generate.draw_shape("box", rng)
    cylinder = generate.draw_shape("cylinder", rng)
    car = generate.draw_shape("car", rng)

    def within(value, bounds, slack=0.0005):  # rounding to 3 decimals
        return bounds[0] - slack <= value <= bounds[1] + slack

    assert within(ball["radius"], generate.BALL_RADIUS_M)
    assert within(box["width"], generate.BOX_WIDTH_M)
    assert within(box["length"] / box["width"], generate.BOX_ASPECT, 0.01)
    assert within(box["height"], generate.BOX_HEIGHT_M)
    assert within(cylinder["radius"], generate.CYLINDER_RADIUS_M)
    assert within(cylinder["length"], generate.CYLINDER_LENGTH_M)
    assert within(car["width"], generate.CAR_WIDTH_M)
    assert within(car["length"] / car["width"], generate.CAR_ASPECT, 0.01)
    assert within(car["wheel_radius"], generate.CAR_WHEEL_RADIUS_M)
    for entry in (ball, box, cylinder, car):
        assert within(entry["mass"], generate.MASS_KG)
    assert car["rolling_friction"] == generate.CAR_ROLLING_FRICTION
    assert ball["rolling_friction"] == generate.ROLLING_FRICTION


@pytest.mark.parametrize("seed", range(40), ids=lambda s: f"seed{s}")
def test_drawn_colours_are_off_the_carpet_hue_and_training_hues_apart(seed):
    colours = generate.draw_colours(np.random.default_rng(seed))
    assert set(colours) == {"ball", "box", "cylinder", "car",
                            "new_ball", "new_box", "new_cylinder", "new_car"}
    low, high = generate.CARPET_HUES_DEG
    main_hues = {}
    for name, c in colours.items():
        parts = list(c["colors"].values()) + ([c["stripes"]["color"]] if "stripes" in c else [])
        for rgb in parts:
            assert all(0.0 <= v <= 1.0 for v in rgb)
            h, s, _ = colorsys.rgb_to_hsv(*rgb)
            # the perception takes saturation >= 0.25 and hue 70-170 for carpet; the
            # excluded hues reach 15 degrees beyond (0.5 of slack: rounding to 3 decimals)
            if s >= 0.25:
                assert not low + 0.5 < 360.0 * h < high - 0.5, (name, rgb)
        main = c["colors"].get("body", c["colors"].get("side"))
        main_hues[name] = 360.0 * colorsys.rgb_to_hsv(*main)[0]
    training = [main_hues[n] for n in ("ball", "box", "cylinder", "car")]
    for i, a in enumerate(training):
        for b in training[i + 1:]:
            gap = min(abs(a - b), 360.0 - abs(a - b))
            # 0.5 degree of slack: the colour is rounded to 3 decimals after the draw
            assert gap >= generate.MIN_TRAINING_HUE_GAP_DEG - 0.5


def test_drawn_objects_are_valid_object_specs():
    rng = np.random.default_rng(0)
    colours = generate.draw_colours(rng)
    entries = []
    for role, pattern in generate.ROLES.items():
        for label in generate.CLASSES:
            name = pattern.format(label=label)
            entries.append({"name": name, "label": label, "role": role,
                            **generate.draw_shape(label, rng), **colours[name]})
    objects = ObjectSet.from_dict({"objects": entries})
    assert len(objects) == 8 and len(objects.with_role("new")) == 4


# --------------------------------------------------------------------------- the checks

@pytest.mark.slow
def test_the_shipped_set_passes_both_checks(capsys):
    assert cli.main(["objects", "check", str(DEFAULT_OBJECTS_PATH)]) == 0
    out = capsys.readouterr().out
    assert "objects/default.yaml: both checks pass" in out
    # the paper's pairing, as docs/world.md tabulates it
    for new, nearest in (("new_ball", "cylinder"), ("new_box", "car"),
                         ("new_cylinder", "ball"), ("new_car", "box")):
        table = out[out.index("difficulty:"):].splitlines()
        line = next(row for row in table if row.startswith(new + " "))
        assert line.split()[2] == nearest, line


def test_new_objects_in_their_own_class_colours_fail_the_difficulty_check():
    raw = _shipped_raw()
    by_name = {o["name"]: o for o in raw["objects"]}
    for label in generate.CLASSES:
        new = by_name[f"new_{label}"]
        new["colors"] = copy.deepcopy(by_name[label]["colors"])
        new.pop("stripes", None)
    result = checks.check_difficulty(ObjectSet.from_dict(raw))
    assert {n.name: n.named for n in result.namings} == {
        "new_ball": "ball", "new_box": "box", "new_cylinder": "cylinder", "new_car": "car"}
    assert result.right == 4 and not result.passed
    assert "names 4 of 4 new objects right" in result.failures[0]


def _shipped_entry(shipped_name: str, **changes) -> dict:
    entry = next(o for o in _shipped_raw()["objects"] if o["name"] == shipped_name)
    entry.update(changes)
    return entry


@pytest.mark.parametrize("name, changes, expected", [
    # wheels across what the learner sees as its axis: it rolls in state 3
    ("car", dict(length=0.10, width=0.30), ["states 0/6: mean", "state 3: mean"]),
    # a wheel standing on its rim: its image axis is the diameter, so it rolls "along"
    ("cylinder", dict(radius=0.10, length=0.04), ["states 0/6: mean"]),
    # four times the mass: the same kick rolls it 0.8 m
    ("ball", dict(mass=2.0), ["state 7: mean"]),
], ids=["car_30cm_wide", "cylinder_as_a_wheel", "ball_of_2kg"])
def test_a_shape_that_breaks_its_class_fails_the_physics_check(name, changes, expected):
    result = checks.check_physics(_one(_shipped_entry(name, **changes)))[0]
    print("\n" + checks.format_physics([result]))
    assert not result.passed
    for start in expected:
        assert any(f.startswith(start) for f in result.failures), result.failures


@pytest.mark.parametrize("shape, rewards, failures", [
    ("sphere", {7: [1.4, 1.22]}, []),                              # mean 1.31: rolls
    ("sphere", {7: [1.4, 1.18]}, ["state 7: mean 1.29 < 1.3: does not roll"]),
    ("box", {0: [0.2, 0.38], 3: [0.25]}, []),                      # 0.29: slides
    ("box", {3: [0.31]}, ["state 3: mean 0.31 > 0.3: does not only slide"]),
    ("cylinder", {0: [0.2], 6: [0.3], 3: [1.5, 1.1]}, []),
    ("cylinder", {0: [0.2], 3: [1.0]}, ["state 3: mean 1.00 < 1.3: does not roll"]),
    ("cylinder", {0: [0.2], 2: [1.5]},
     ["state 3 never perceived: no kick that should roll it was seen there"]),
    ("car", {0: [2.8], 6: [0.4], 3: [0.1]}, []),                   # states 0/6 pooled: 1.60
    ("car", {6: [0.2], 3: [2.0]}, ["states 0/6: mean 0.20 < 1.3: does not roll",
                                   "state 3: mean 2.00 > 0.3: does not only slide"]),
], ids=["ball_rolls", "ball_short", "box_slides", "box_far", "cylinder",
        "cylinder_short", "cylinder_unseen", "car_pooled", "car_swapped"])
def test_kick_table_rules_by_hand(shape, rewards, failures):
    _, _, found = checks.judge_kick_table(shape, rewards)
    assert list(found) == failures


def test_margins_keep_rolls_a_dq_threshold_above_slides():
    """Table 1's DQ_threshold 1.0: a module that learnt any slide errs above it on any roll."""
    assert checks.ROLL_MIN - checks.SLIDE_MAX == pytest.approx(1.0)
    assert checks.ROLL_SLIDE_GAP == pytest.approx(1.0)


def test_check_poses_alternate_along_and_across_within_the_jitter():
    poses = checks.check_poses_deg(8, seed=0)
    for i, yaw in enumerate(poses):
        assert abs(yaw - checks.CHECK_POSES_DEG[i % 4]) <= checks.POSE_JITTER_DEG
    assert poses == checks.check_poses_deg(8, seed=0)
    assert poses != checks.check_poses_deg(8, seed=1)


# --------------------------------------------------------------------------- the command line

def test_a_failing_check_exits_1(tmp_path, capsys):
    """Two objects: a car 30 cm wide, and a new car in its colours (colour names it right,
    which one of one may; the car's kick table fails)."""
    car = _shipped_entry("car", length=0.10, width=0.30)
    new_car = _shipped_entry("car", name="new_car", role="new")
    path = tmp_path / "bad_car.yaml"
    path.write_text(yaml.safe_dump({"objects": [car, new_car]}))
    assert cli.main(["objects", "check", str(path), "--trials", "2", "--views", "2"]) == 1
    out = capsys.readouterr().out
    assert "FAIL: rolls along its axis" in out
    assert "physics fails (car)" in out and "difficulty fails" not in out


def test_a_bad_file_is_one_line_and_exit_2(tmp_path, capsys):
    raw = _shipped_raw()
    raw["objects"][0]["radius"] = -1
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(raw))
    assert cli.main(["objects", "check", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"lexlcm objects: error: {path}: objects[0].radius: expected a number in "
                   f"[0.005, 1], got -1"]


def test_a_missing_file_is_exit_2(tmp_path, capsys):
    assert cli.main(["objects", "check", str(tmp_path / "none.yaml")]) == 2
    assert "cannot read object file" in capsys.readouterr().err


def test_too_few_trials_is_exit_2(capsys):
    assert cli.main(["objects", "check", str(DEFAULT_OBJECTS_PATH), "--trials", "1"]) == 2
    assert "--trials: expected an integer >= 2, got 1" in capsys.readouterr().err


def test_help_states_the_check_defaults(capsys):
    with pytest.raises(SystemExit):
        cli.main(["objects", "check", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert f"(default {checks.DEFAULT_TRIALS}:" in text
    assert f"(default {checks.DEFAULT_VIEWS})" in text
