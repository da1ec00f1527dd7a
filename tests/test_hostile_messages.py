"""Issue 22, items 1-4: one forged label, one NaN, one odd frame, one empty word (memq, real nodes).

Anyone on the host can publish on any channel (LCM has no authentication); what a
publisher sends must at worst teach a wrong word, never shut a channel or stop a node.
"""

from __future__ import annotations

import math

import cv2
import lcm
import numpy as np
import pytest

from lexlcm.bus import conversions as conv
from lexlcm.bus.node import CAMERA, LABEL, STEP_RESULT, Node
from lexlcm.bus.transport import DecodeFailure, MessageDecodeError, decode_exact
from lexlcm.config.loader import load_config
from lexlcm.errors import MessageError
from lexlcm.msgs import camera_frame_t, label_t, step_result_t
from lexlcm.nodes.caregiver import Caregiver
from lexlcm.nodes.learner import LABEL_SEQ_WINDOW, LearnerNode
from short_runs import short_run_yaml

GREEN = (37, 131, 46)


def picture(colour: tuple[int, int, int] = (200, 40, 30)) -> np.ndarray:
    rgb = np.zeros((240, 320, 3), np.uint8)
    rgb[:] = GREEN
    cv2.ellipse(rgb, (160, 130), (60, 22), 20.0, 0, 360, colour, -1)
    return rgb


@pytest.fixture
def bus():
    """A learner and another publisher (the forger, or the caregiver) on one memq bus."""
    lc = lcm.LCM("memq://")
    learner = LearnerNode(load_config(None), node=Node("learner", lc=lc, heartbeat_period_s=None))
    other = Node("other", lc=lc, heartbeat_period_s=None)
    other.publish(CAMERA, conv.image_to_msg(picture(), frame_seq=7))
    serve(learner)
    return learner, other


def serve(learner: LearnerNode, rounds: int = 3) -> None:
    for _ in range(rounds):
        learner.node.spin_once(0.01)
        learner.serve_once()


def label(seq: int, word: str, frame_seq: int = 7) -> label_t:
    msg = label_t()
    msg.seq, msg.word, msg.frame_seq, msg.trial_id = seq, word, frame_seq, -1
    return msg


def test_a_forged_label_of_the_largest_seq_does_not_shut_the_label_channel(bus):
    """Item 1: a LABEL with seq 2^63-1 made every genuine label after it ignored."""
    learner, forger = bus
    forger.publish(LABEL, label(2**63 - 1, "forged"))
    serve(learner)
    for seq, word in ((1, "red thing"), (2, "blob")):
        forger.publish(LABEL, label(seq, word))
        serve(learner)
    assert learner.learner.words == ["forged", "red thing", "blob"]
    assert learner.learner.labels_given == 3
    assert learner.learner.meta["label_seqs"] == [2**63 - 1, 1, 2]


def test_a_label_is_learnt_once_per_seq_within_the_window(bus):
    learner, caregiver = bus
    for _ in range(3):  # repeats (the caregiver missed the status) are not learnt again
        caregiver.publish(LABEL, label(1, "red thing"))
        serve(learner)
    assert learner.learner.labels_given == 1
    learner.learner.meta["label_seqs"] = list(range(100, 100 + LABEL_SEQ_WINDOW))
    learner.teach(label(5000, "red thing"), picture())
    assert len(learner.learner.meta["label_seqs"]) == LABEL_SEQ_WINDOW
    assert learner.learner.meta["label_seqs"][-1] == 5000


def test_the_window_survives_a_restart(bus, tmp_path):
    learner, caregiver = bus
    learner.out, learner.checkpointing = tmp_path, True
    caregiver.publish(LABEL, label(2**63 - 1, "forged"))
    serve(learner)
    resumed = LearnerNode(load_config(None), resume=tmp_path,
                          node=Node("learner2", lc=caregiver.lc, heartbeat_period_s=None))
    caregiver.publish(CAMERA, conv.image_to_msg(picture(), frame_seq=8))
    caregiver.publish(LABEL, label(1, "red thing", frame_seq=8))
    serve(resumed)
    assert resumed.learner.words == ["forged", "red thing"]


def status(labels: list[str], given: int) -> dict:
    return {"labels": labels, "labels_given": given}


@pytest.mark.parametrize("after, problem", [
    (status(["red thing"], 1), None),
    (status(["forged", "red thing"], 2), "learnt for it, not 1"),  # a forged label between
    (status(["forged"], 1), "was not learnt"),  # a forged label took the genuine seq
], ids=["learnt", "another-label-too", "not-learnt"])
def test_the_caregiver_checks_each_label_it_gave_was_learnt(after, problem):
    """Item 1: the caregiver logged each label as taught whatever the learner did."""
    found = Caregiver.label_problem(label(1, "red thing"), 0, after)
    assert found is None if problem is None else problem in found


def step_result(reward: float, **fields) -> step_result_t:
    msg = step_result_t()
    msg.seq, msg.trial_id, msg.reward, msg.steps_in_trial = 3, 0, reward, 1
    for name, value in fields.items():
        setattr(msg, name, value)
    return msg


@pytest.mark.parametrize("fields", [
    {"reward": math.nan}, {"reward": math.inf}, {"displacement_m": -math.inf},
    {"steps_in_trial": -1}, {"kicks_in_trial": -5}, {"status": 9}, {"done_reason": -1},
], ids=["nan-reward", "inf-reward", "inf-displacement", "negative-steps", "negative-kicks",
        "unknown-status", "unknown-reason"])
def test_a_step_result_with_bad_values_is_dropped_as_malformed(fields):
    """Item 2: a STEP_RESULT with reward NaN ended the learner (rewards must be finite)."""
    lc = lcm.LCM("memq://")
    node = Node("learner", lc=lc, heartbeat_period_s=None)
    got = []
    node.subscribe(STEP_RESULT, step_result_t, lambda ch, msg: got.append(msg))
    other = Node("forger", lc=lc, heartbeat_period_s=None)
    other.publish(STEP_RESULT, step_result(**{"reward": 0.5, **fields}))
    other.publish(STEP_RESULT, step_result(0.5))
    node.spin_once(0.01)
    assert len(got) == 1 and got[0].reward == 0.5
    assert node.counters[STEP_RESULT].decode_errors == 1


def test_a_value_check_is_opt_in_so_tools_show_what_was_sent():
    data = step_result(math.nan).encode()
    assert math.isnan(decode_exact(step_result_t, data).reward)
    with pytest.raises(MessageDecodeError) as info:
        decode_exact(step_result_t, data, check_values=True)
    assert info.value.failure is DecodeFailure.DECODE_ERROR and "reward" in str(info.value)


def uyvy(width: int, height: int = 4, size: int | None = None) -> camera_frame_t:
    msg = camera_frame_t()
    msg.frame_seq, msg.width, msg.height, msg.stride = 11, width, height, 2 * width
    msg.encoding = "uyvy"
    msg.data = bytes(2 * width * height)
    msg.size = len(msg.data) if size is None else size
    return msg


def test_a_uyvy_frame_of_odd_width_is_malformed():
    """Item 3: a UYVY frame of odd width crashed the learner with a cv2.error."""
    with pytest.raises(MessageError, match="even width"):
        conv.image_from_msg(uyvy(5))
    assert conv.image_from_msg(uyvy(6)).shape == (4, 6, 3)
    assert "even width" in conv.value_problem(uyvy(5))
    assert "inconsistent sizes" in conv.value_problem(uyvy(6, size=7))


def test_the_learner_drops_an_odd_uyvy_frame_and_answers_queries_about_one(bus):
    learner, forger = bus
    forger.publish(CAMERA, uyvy(5))
    serve(learner)
    assert 11 not in learner.frames
    assert learner.node.counters[CAMERA].decode_errors == 1
    query = conv.query_to_msg(picture(), 4)
    query.frame = uyvy(5)
    assert learner._on_query(query) is None and learner.counters["bad_queries"] == 1


@pytest.mark.parametrize("word", ["", "   "], ids=["empty", "blank"])
def test_an_empty_label_word_is_refused(bus, word):
    """Item 4: an empty LABEL word was learnt as the word '' and then named as an answer."""
    learner, forger = bus
    forger.publish(LABEL, label(1, word))
    serve(learner)
    assert learner.learner.words == [] and learner.learner.labels_given == 0
    assert learner.node.counters[LABEL].decode_errors == 1
    with pytest.raises(MessageError, match="empty word"):
        conv.label_from_msg(label(1, word))


TINY = short_run_yaml(phase3_trials=1, test_images_per_object=2)


@pytest.mark.udpm
@pytest.mark.timeout(300)
def test_a_run_with_a_forged_label_learns_every_genuine_one_and_exits_non_zero(
        tmp_path, udpm_test_url, unique_prefix):
    """Item 1, end to end: a run so attacked learnt only one word and the forged one, exit 0."""
    import json
    import subprocess
    import sys
    import time
    from pathlib import Path

    from lexlcm.bus.node import LEARNER_STATUS
    from lexlcm.msgs import learner_status_t

    config = tmp_path / "tiny.yaml"
    config.write_text(TINY + f"lcm:\n  url: {udpm_test_url!r}\n  prefix: {unique_prefix!r}\n")
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "lexlcm", "run", str(config), "--out",
                             str(out), "--quiet"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            cwd=Path(__file__).resolve().parents[1])
    lc = lcm.LCM(udpm_test_url)
    seen = {"frame": None, "words": []}

    def on_frame(channel, data):
        seen["frame"] = camera_frame_t.decode(data).frame_seq

    def on_status(channel, data):
        seen["words"] = list(learner_status_t.decode(data).labels)

    lc.subscribe(unique_prefix + CAMERA, on_frame)
    lc.subscribe(unique_prefix + LEARNER_STATUS, on_status)
    try:
        deadline = time.monotonic() + 120
        attempt = 0
        while "forged" not in seen["words"] and time.monotonic() < deadline:
            lc.handle_timeout(200)
            if seen["frame"] is not None:  # about a frame the learner holds (a trial's)
                # A seq at the top of the range, a new one each time: a label about a
                # frame in which the object was lost is used up without a word learnt.
                lc.publish(unique_prefix + LABEL, label(2**63 - 1 - attempt, "forged",
                                                        seen["frame"]).encode())
                attempt += 1
        assert "forged" in seen["words"], "the forged label was never learnt"
        stdout, stderr = proc.communicate(timeout=240)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1, stdout + stderr[-3000:]
    events = [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]
    labels = [e for e in events if e["event"] == "label"]
    assert len(labels) == 4  # every genuine label was learnt, after the forged one
    assert set(labels[-1]["labels"]) == {"forged", "ball", "box", "cylinder", "car"}
    summary = json.loads((out / "summary.json").read_text())
    assert any("words no object has: ['forged']" in e for e in summary["errors"]), summary
    assert "lexlcm run: error: the learner learnt words no object has" in stderr
