"""The Learner composed of its plugins: pixels in, decisions out, saved and loaded."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from lexlcm.config.loader import load_config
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


def test_lookalikes_are_the_modules_the_first_frame_looks_like(config):
    learner = Learner(config, seed=0)
    rng = np.random.default_rng(0)
    play_trial(learner, "red", rng, round_=True)      # module 0: the red ball
    play_trial(learner, "yellow", rng, round_=False)  # another object, another module
    assert learner.behavior.n_modules == 2
    learner.begin_trial(frame("red", 0.0, round_=True))
    learner.observe_step(0, 1.4, None, True)
    summary = learner.end_trial()
    assert summary.suggested_module == 0 and summary.lookalikes == [0]
    learner.begin_trial(frame("blue", 0.0, round_=True))  # looks like neither
    learner.observe_step(0, 1.4, None, True)
    summary = learner.end_trial()
    assert summary.suggested_module is None and summary.lookalikes == []


@pytest.mark.parametrize("all_frames", [True, False])
def test_later_lookalikes_are_the_modules_only_later_frames_look_like(config, all_frames):
    config = dict(config, lookalikes_all_frames=all_frames)
    learner = Learner(config, seed=0)
    rng = np.random.default_rng(0)
    play_trial(learner, "red", rng, round_=True)      # module 0: the red ball
    play_trial(learner, "yellow", rng, round_=False)  # module 1
    assert learner.behavior.n_modules == 2
    learner.begin_trial(frame("blue", 0.0))            # the first frame looks like neither
    learner.observe_step(1, 0.0, frame("yellow", 40.0), False)  # a later one like module 1
    learner.observe_step(0, 1.4, None, True)
    summary = learner.end_trial()
    assert summary.lookalikes == []
    assert summary.later_lookalikes == ([1] if all_frames else [])


def test_an_unidentified_trial_trains_no_categoriser(config):
    behavior = dict(config["behavior"], novel_margin=0.5)
    learner = Learner(dict(config, behavior=behavior), seed=0)
    learner.begin_trial(frame("red", 0.0))
    learner.observe_step(0, 0.2, None, True)   # module 0: a 0.2 slide when kicked
    assert learner.end_trial().module == 0
    state = learner.behavior.modules[0].visits.sum(axis=1).argmax()
    updates = learner.behavior_net.state_dict()["n_updates"]
    # the same shape in the same pose, another colour: it looks like nothing learnt
    assert learner.begin_trial(frame("blue", 0.0)).state == state
    assert learner.behavior.suggested_module is None
    learner.observe_step(0, 0.9, None, True)   # |0.9 - 0.2| = 0.7: reliability 0.3 < 0.5
    summary = learner.end_trial()
    assert summary.module == -1 and not summary.created
    assert summary.reliability == pytest.approx([0.3])
    assert learner.behavior_net.state_dict()["n_updates"] == updates  # nothing trained
    assert learner.behavior.modules[0].visits.sum() == 1               # nothing learnt


def rolling_module(learner: Learner, state: int, reward: float):
    """A module that kicked in ``state`` three times for ``reward`` (and lost the object)."""
    from lexlcm.core.mmrl import LearningModule
    module = LearningModule(learner.perception.n_states, 3, gamma=0.3)
    module.add_transitions([state] * 3, [0] * 3, [reward] * 3, [-1] * 3, [True] * 3)
    module.plan()
    return module


def sliding_learner(config, memory: int) -> Learner:
    """A learner (novel_margin 0.5) whose module 0 learnt one red object's 0.2 slide."""
    behavior = dict(config["behavior"], novel_margin=0.5)
    learner = Learner(dict(config, behavior=behavior, unidentified_memory=memory), seed=0)
    assert kick_trial(learner, "red", 0.2).module == 0
    return learner


def kick_trial(learner: Learner, colour: str, reward: float, *, end: bool = True):
    """One trial of a drawn object: kicked at once for ``reward``, and lost."""
    learner.begin_trial(frame(colour, 0.0))
    learner.observe_step(0, reward, None, True)
    return learner.end_trial() if end else None


def two_more_modules(learner: Learner) -> int:
    """Module 0 slides (0.2) when kicked in its state; add module 1 (2.0 rolls) and
    module 2 (1.35) there. Returns the state."""
    state = int(learner.behavior.modules[0].visits.sum(axis=1).argmax())
    learner.behavior.modules.append(rolling_module(learner, state, 2.0))
    learner.behavior.modules.append(rolling_module(learner, state, 1.35))
    return state


@pytest.mark.parametrize("memory", [0, 4])
def test_an_unidentified_trial_rules_out_what_it_contradicted(config, memory):
    learner = sliding_learner(config, memory)
    state = two_more_modules(learner)
    # an object that looks like nothing learnt: 0.8 is 0.6 from the slide (reliability
    # 0.4), 1.2 from the roll (-0.2, contradicted) and 0.55 from module 2 (0.45): all
    # below the margin, unidentified
    assert learner.perception.perceive(frame("blue", 0.0)).state == state
    first = kick_trial(learner, "blue", 0.8)
    assert first.module == -1 and first.reliability == pytest.approx([0.4, -0.2, 0.45])
    # the same object again: 1.8 fits the roll best (0.8), module 2 too (0.55)
    kick_trial(learner, "blue", 1.8, end=False)
    saved = learner.state_dict()
    second = learner.end_trial()
    assert second.reliability == pytest.approx([-0.6, 0.8, 0.55])
    if not memory:
        assert second.module == 1 and second.excluded == []
        return
    # the first trial of this look contradicted module 1: the trial goes to module 2
    assert second.module == 2 and second.excluded == [1]
    assert learner.behavior.modules[1].visits[state, 0] == 3      # module 1 learnt nothing
    assert learner._unidentified == []                            # identified: forgotten
    # a checkpoint taken within the trial remembers the first trial
    again = Learner(learner.config, seed=0)
    again.load_state_dict(saved)
    assert again.end_trial().excluded == [1]


def test_what_an_unidentified_trial_ruled_out_holds_only_for_its_look(config):
    learner = sliding_learner(config, 4)
    two_more_modules(learner)
    # unidentified, module 1 contradicted
    assert kick_trial(learner, "blue", 0.8).module == -1
    # another look is another object: nothing is ruled out for it
    summary = kick_trial(learner, "yellow", 1.8)
    assert summary.module == 1 and summary.excluded == []
    assert len(learner._unidentified) == 1
    # the blue object again, a 2.4 roll: module 1 (Q 1.95 since the yellow trial; its
    # targets 2.0, 2.0, 2.0, 1.8 spread by 0.087, spread_tolerance) 1 - (0.45 - 0.087),
    # module 2 -0.05, module 0 -1.2: only the ruled-out module explains it, so the
    # trials disagree and this one decides as usual
    summary = kick_trial(learner, "blue", 2.4)
    spread = float(np.std([2.0, 2.0, 2.0, 1.8]))
    assert summary.reliability == pytest.approx([-1.2, 1.0 - (0.45 - spread), -0.05])
    assert summary.excluded == [1] and summary.module == 1


def test_unidentified_memory_keeps_the_last_trials(config):
    learner = sliding_learner(config, 2)
    for _ in range(3):                                  # three unidentified trials
        assert kick_trial(learner, "blue", 0.8).module == -1   # reliability 0.4 < 0.5
    assert len(learner._unidentified) == 2
