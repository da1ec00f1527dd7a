"""The experiment's schedules (sections 3.3-3.5) and the summary of a run."""

from __future__ import annotations

import json

import numpy as np
import pytest

from lexlcm.experiment.protocol import (
    phase1_schedule,
    phase2_schedule,
    phase3_schedule,
    read_events,
    summarize,
)

OBJECTS = ["ball", "box", "cylinder", "car"]


def test_phase1_schedule_is_the_papers():
    s = phase1_schedule(OBJECTS, [5, 3, 2, 1], 60)
    assert len(s) == 60
    # 5 trials of each object in the first 20, switching after each block
    assert s[:20] == ["ball"] * 5 + ["box"] * 5 + ["cylinder"] * 5 + ["car"] * 5
    # 3 of each in the next 12
    assert s[20:32] == ["ball"] * 3 + ["box"] * 3 + ["cylinder"] * 3 + ["car"] * 3
    assert s[32:40] == ["ball"] * 2 + ["box"] * 2 + ["cylinder"] * 2 + ["car"] * 2
    # then blocks of one: the object switches after every trial
    assert s[40:48] == OBJECTS * 2
    assert all(s.count(o) == 15 for o in OBJECTS)


def test_phase1_shuffled_rounds_keep_block_lengths():
    s = phase1_schedule(OBJECTS, [5, 3], 32, np.random.default_rng(3))
    assert sorted(set(s[:20])) == sorted(OBJECTS)
    for i in range(0, 20, 5):
        assert len(set(s[i:i + 5])) == 1
    assert phase1_schedule(OBJECTS, [5, 3], 32, np.random.default_rng(3)) == s


def test_phase1_rejects_bad_blocks():
    with pytest.raises(ValueError):
        phase1_schedule(OBJECTS, [0], 4)
    with pytest.raises(ValueError):
        phase1_schedule([], [1], 4)


def test_phase2_gives_each_label_n_times_in_random_order():
    s = phase2_schedule(OBJECTS, 5, np.random.default_rng(0))
    assert sorted(s) == sorted(OBJECTS * 5)
    assert s != sorted(s)


def test_phase3_round_robin():
    assert phase3_schedule(["a", "b", "c"], 7, "round_robin", np.random.default_rng(0)) == \
        ["a", "b", "c", "a", "b", "c", "a"]


def _trial(obj, module, n_modules, phase=1):
    return {"event": "trial", "phase": phase, "object": obj, "module": module,
            "n_modules": n_modules, "created": False, "reliability": [], "action_value_error": []}


def test_summary_from_events(tmp_path):
    events = [_trial("ball", 0, 1), _trial("ball", 0, 1), _trial("ball", 1, 2),
              _trial("box", 1, 2), _trial("box", 1, 2), _trial("box", 1, 2)]
    events.append({"event": "label", "labels": ["box", "ball"],
                   "hebbian": [[0.1, 0.3], [0.4, -0.1]]})
    events += [{"event": "evaluation", "trial": t, "mean": m, "per_object": {"new_ball": m}}
               for t, m in [(0, 0.25), (1, 0.5), (2, 0.8), (3, 0.9)]]
    s = summarize(events, seed=4, training_objects=["ball", "box"],
                  labels={"ball": "ball", "box": "box"}, first_block={"ball": 1, "box": 1})
    assert s["seed"] == 4 and s["modules"] == 2
    assert s["object_module"] == {"ball": 0, "box": 1}
    # ball after its first trial: modules [0, 1] -> half select module 0
    assert s["module_consistency"] == {"ball": 0.5, "box": 1.0}
    # module 0 -> strongest 'ball' (0.3), module 1 -> 'box' (0.4): distinct and right
    assert s["hebbian_bijection"] is True
    assert s["trials_to_80"] == 2
    assert s["success_before"] == 0.25
    assert [e["trial"] for e in s["success"]] == [0, 1, 2, 3]
    json.dumps(s)


def test_phase3_identified_counts_trials_in_the_module_of_the_objects_word():
    # ball -> module 0, box -> module 1; new_ball's trials before trial 12: modules
    # 0, 0, 1 (2 of 3 in ball's module; its trial at phase_trial 12 is not counted);
    # new_box: -1 (undecided), 1 (1 of 2); a new object whose word no module has: 0 of 1
    events = [_trial("ball", 0, 2), _trial("box", 1, 2)]
    for t, (obj, m) in enumerate([("new_ball", 0), ("new_box", -1), ("new_ball", 0),
                                  ("new_box", 1), ("new_ball", 1), ("new_cup", 0)]):
        events.append({**_trial(obj, m, 2, phase=3), "phase_trial": t})
    events.append({**_trial("new_ball", 1, 2, phase=3), "phase_trial": 12})
    s = summarize(events, seed=0, training_objects=["ball", "box"],
                  labels={"ball": "ball", "box": "box", "new_ball": "ball", "new_box": "box",
                          "new_cup": "cup"})
    assert s["phase3_identified"] == {"new_ball": {"trials": 3, "identified": 2},
                                      "new_box": {"trials": 2, "identified": 1},
                                      "new_cup": {"trials": 1, "identified": 0}}


def test_summary_bijection_false_when_two_modules_share_a_label():
    events = [_trial("ball", 0, 2), _trial("box", 1, 2),
              {"event": "label", "labels": ["ball", "box"], "hebbian": [[0.5, 0.0], [0.2, 0.1]]}]
    s = summarize(events, seed=0, training_objects=["ball", "box"],
                  labels={"ball": "ball", "box": "box"})
    assert s["hebbian_bijection"] is False
    assert s["trials_to_80"] is None


def test_an_unidentified_trial_is_no_object_module_but_counts_against_consistency():
    # module -1: a trial no module learnt (an undecided look); three of them outnumber
    # the box's module but cannot be its object's module
    events = [_trial("box", 1, 2), _trial("box", -1, 2), _trial("box", -1, 2),
              _trial("box", -1, 2), _trial("box", 1, 2), _trial("ball", -1, 2)]
    s = summarize(events, seed=0, training_objects=["ball", "box"],
                  labels={"ball": "ball", "box": "box"})
    assert s["object_module"] == {"ball": None, "box": 1}
    assert s["module_consistency"] == {"ball": None, "box": pytest.approx(2 / 5)}


def test_read_events_skips_a_torn_last_line(tmp_path):
    path = tmp_path / "events.jsonl"
    path.write_text('{"event": "phase", "phase": 1}\n{"event": "tri')
    assert read_events(path) == [{"event": "phase", "phase": 1}]
