"""The Learner composed of its plugins: pixels in, decisions out, saved and loaded."""

from __future__ import annotations

import json
from dataclasses import asdict

import cv2
import numpy as np
import pytest

from lexlcm.config.loader import load_config
from lexlcm.core.distance import chi_square_to_many
from lexlcm.core.learner import Learner
from lexlcm.errors import CheckpointError

GREEN = (37, 131, 46)
COLOURS = {"red": (200, 40, 30), "blue": (40, 60, 200), "yellow": (220, 200, 40)}


def frame(colour: str, angle: float, round_: bool = False) -> np.ndarray:
    rgb = np.zeros((240, 320, 3), np.uint8)
    rgb[:] = GREEN
    axes = (35, 35) if round_ else (60, 22)
    cv2.ellipse(rgb, (160, 130), axes, angle, 0, 360, COLOURS[colour], -1)
    return rgb


def empty() -> np.ndarray:
    rgb = np.zeros((240, 320, 3), np.uint8)
    rgb[:] = GREEN
    return rgb


def play_trial(learner: Learner, colour: str, rng: np.random.Generator, round_: bool) -> list:
    """A drawn object whose kick reward depends on its image angle (a toy 'cylinder')."""
    angle = float(rng.uniform(0, 180))
    decisions = []
    learner.begin_trial(frame(colour, angle, round_))
    for _ in range(6):
        action = learner.choose_action()
        decisions.append(action)
        if action == 0:
            across = abs(np.cos(np.radians(angle)))
            reward = 1.5 * across if not round_ else 1.4
            lost = reward > 1.0
            learner.observe_step(action, reward, None if lost else frame(colour, angle, round_),
                                 lost)
            if lost:
                break
        else:
            angle += 40.0 if action == 1 else -40.0
            learner.observe_step(action, 0.0, frame(colour, angle, round_), False)
    learner.end_trial()
    return decisions


@pytest.fixture
def config():
    return load_config(None).data["learner"]


def drive(learner: Learner, rng: np.random.Generator, trials: int) -> list:
    decisions = []
    for t in range(trials):
        colour = ["red", "blue", "yellow"][t % 3]
        decisions.append(play_trial(learner, colour, rng, round_=(colour == "blue")))
        if t % 3 == 2:
            learner.teach_label(colour, frame(colour, 30.0, colour == "blue"))
    return decisions


def test_saved_and_loaded_learner_takes_the_same_next_100_decisions(tmp_path, config):
    learner = Learner(config, seed=11)
    drive(learner, np.random.default_rng(0), 9)
    learner.save(tmp_path / "ckpt")
    loaded = Learner.load(tmp_path / "ckpt")
    a, b = [], []
    for copy, out in ((learner, a), (loaded, b)):
        rng = np.random.default_rng(1)
        while sum(len(d) for d in out) < 100:
            out.extend(drive(copy, rng, 1))
        out.append([copy.answer(frame(c, 10.0 * i, c == "blue")).word
                    for i, c in enumerate(COLOURS)])
    assert sum(len(d) for d in a[:-1]) >= 100
    assert a == b
    assert json.dumps(learner.status()) == json.dumps(loaded.status())


def test_a_different_seed_decides_differently(config):
    a = drive(Learner(config, seed=1), np.random.default_rng(0), 6)
    b = drive(Learner(config, seed=2), np.random.default_rng(0), 6)
    assert a != b


def test_empty_frames_are_no_object(config):
    learner = Learner(config, seed=0)
    assert learner.teach_label("ball", empty()) is False
    answer = learner.answer(empty())
    assert (answer.found, answer.word, answer.path) == (False, None, "none")
    percept = learner.begin_trial(empty())
    assert not percept.found


def test_labels_are_learnt_from_pixels(config):
    learner = Learner(config, seed=0)
    for _ in range(3):
        learner.teach_label("red thing", frame("red", 20.0))
        learner.teach_label("yellow thing", frame("yellow", 70.0))
    assert learner.answer(frame("red", 100.0)).word == "red thing"
    assert learner.answer(frame("yellow", 5.0)).word == "yellow thing"
    assert learner.status()["labels"] == ["red thing", "yellow thing"]


def test_a_truncated_checkpoint_is_refused(tmp_path, config):
    learner = Learner(config, seed=0)
    drive(learner, np.random.default_rng(0), 3)
    learner.save(tmp_path / "ckpt")
    arrays = next((tmp_path / "ckpt").glob("arrays-*.npz"))
    arrays.write_bytes(arrays.read_bytes()[:100])
    with pytest.raises(CheckpointError, match="checksum|corrupt|truncated"):
        Learner.load(tmp_path / "ckpt")


def kick_trial(learner: Learner, colour: str, reward: float):
    """One trial of a drawn object: kicked at once for ``reward``, and lost."""
    learner.begin_trial(frame(colour, 0.0))
    learner.observe_step(0, reward, None, True)
    return learner.end_trial()


def test_frames_within_sigma_are_one_look_and_another_colour_a_new_one(config):
    learner = Learner(config, seed=0)
    features = {c: learner.perception.perceive(frame(c, 0.0)).features for c in COLOURS}
    sigma = learner.behavior_net.sigma
    # the UV histogram sees the colour: one colour at any angle is one point, two
    # colours lie farther apart than the categoriser's sigma (chi-square, eq. 14)
    red_turned = learner.perception.perceive(frame("red", 70.0)).features
    assert chi_square_to_many(features["red"], red_turned[None])[0] <= sigma
    assert chi_square_to_many(features["red"], features["blue"][None])[0] > sigma
    looks = []
    for colour, angle in (("red", 0.0), ("red", 70.0), ("blue", 0.0), ("red", 30.0)):
        learner.begin_trial(frame(colour, angle))
        looks.append(learner._look)  # the look passed to begin_trial: None when new
        learner.observe_step(0, 0.3, None, True)
        looks.append(learner.end_trial().look)
    assert looks == [None, 0, 0, 0, None, 1, 0, 0]


def test_a_trial_without_the_object_in_view_has_a_look_of_its_own(config):
    learner = Learner(config, seed=0)
    assert kick_trial(learner, "red", 0.3).look == 0
    assert not learner.begin_trial(empty()).found
    learner.observe_step(0, 0.0, None, True)
    assert learner.end_trial().look == 1
    assert kick_trial(learner, "red", 0.3).look == 0


def test_a_trial_near_two_looks_joins_them(config):
    """Red and blue are two looks until a trial sees both (one object, two faces): it
    joins them into the older, for the learner's store and the behaviour learner."""
    learner = Learner(config, seed=0)
    assert kick_trial(learner, "red", 0.3).look == 0
    assert kick_trial(learner, "blue", 0.3).look == 1
    learner.begin_trial(frame("red", 0.0))
    learner.observe_step(0, 0.3, frame("blue", 0.0), False)
    learner.observe_step(0, 0.3, None, True)
    assert learner.end_trial().look == 0
    assert kick_trial(learner, "blue", 0.3).look == 0
    assert [g for _, g in learner._trial_store] == [0, 0, 0, 0]
    assert learner.behavior.state_dict()["trial_looks"].tolist() == [0, 0, 0, 0]


def test_the_paper_learner_gets_the_first_frames_best_category(config):
    """With ``multi_module_rl`` the behaviour categoriser's outputs for the first frame
    pick the module the trial starts with (section 2.3.1)."""
    learner = Learner(dict(config, behavior={"type": "multi_module_rl"}), seed=0)
    suggested, best = [], []
    for colour, reward in (("red", 0.2), ("yellow", 2.0), ("red", 0.2), ("yellow", 2.0)):
        outputs = learner.behavior_net.outputs(learner.perception.perceive(
            frame(colour, 0.0)).features)
        positive = len(outputs) and outputs.max() > 0
        best.append(int(np.argmax(outputs)) if positive else None)
        suggested.append(kick_trial(learner, colour, reward).suggested_module)
    # red: module 0; yellow's 2.0 is 1.8 from red's 0.2, beyond DQ_threshold: module 1.
    # Yellow is beyond the reach of red's unit: the second trial has no category to
    # start with; the fourth starts with yellow's.
    assert learner.behavior.n_modules == 2
    assert suggested == best == [None, None, 0, 1]


def test_renumbered_behaviours_carry_their_hebbian_rows(config):
    from lexlcm.core.mmrl import LearningModule

    learner = Learner(dict(config, behavior={"type": "multi_module_rl"}), seed=0)
    learner.hebbian.load_state_dict({"weights": [[0.1, 0.2], [0.3, 0.4], [0.5, 0.6]]})
    # the behaviour learner kept two of its three modules: old 0 is now 1, old 1 was
    # removed (merged), old 2 is now 0
    learner.behavior.modules.extend(LearningModule(learner.perception.n_states, 3, gamma=0.3)
                                    for _ in range(2))
    learner._renumber_behaviors([1, -1, 0])
    np.testing.assert_array_equal(learner.hebbian.weights, [[0.5, 0.6], [0.1, 0.2]])


@pytest.mark.parametrize("mid_trial", [pytest.param(False, id="between-trials"),
                                       pytest.param(True, id="mid-trial")])
def test_a_reloaded_learner_keeps_its_looks_and_frames(tmp_path, config, mid_trial):
    learner = Learner(config, seed=0)
    assert [kick_trial(learner, c, r).look for c, r in (("red", 0.3), ("blue", 1.5))] == [0, 1]
    if mid_trial:
        learner.begin_trial(frame("blue", 40.0))
        assert learner._look == 1
    learner.save(tmp_path / "ckpt")
    loaded = Learner.load(tmp_path / "ckpt")
    assert len(loaded._trial_store) == len(learner._trial_store) == 2
    for (frames, look), (frames_again, look_again) in zip(learner._trial_store,
                                                          loaded._trial_store):
        np.testing.assert_array_equal(frames, frames_again)
        assert look == look_again
    out = {}
    for name, copy in (("original", learner), ("loaded", loaded)):
        if mid_trial:
            assert copy._look == 1
            copy.observe_step(0, 1.5, None, True)
            first = copy.end_trial()
        else:
            first = kick_trial(copy, "blue", 1.5)
        out[name] = [asdict(first), asdict(kick_trial(copy, "red", 0.3)),
                     asdict(kick_trial(copy, "yellow", 0.6))]
    assert [s["look"] for s in out["loaded"]] == [1, 0, 2]
    assert json.dumps(out["loaded"]) == json.dumps(out["original"])
