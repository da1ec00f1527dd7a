"""Issue 7: nothing learned is lost when a process dies, a message is lost, or input is bad.

The first part checks the fault-injection and recovery helpers of
:mod:`lexlcm.bus.faults` in one process (memq). The second runs the scenarios of
``tools/fault_inject.py``: each is a short experiment (``lexlcm run``, three
processes over host-only udpm) with a fault injected, compared with a clean run
of the same config and seed made in the same test session: the summary, the
event log and the learner's final checkpoint must be the same.
"""

from __future__ import annotations

import importlib.util
import sys
from collections import Counter
from pathlib import Path

import lcm
import numpy as np
import pytest

from lexlcm.bus import faults
from lexlcm.bus.node import ACTION, CHANNEL_TYPES, STEP_RESULT, Node, Replier
from lexlcm.bus.transport import decode_exact
from lexlcm.errors import TransportError
from lexlcm.msgs import action_t, step_result_t

REPO_DIR = Path(__file__).resolve().parents[1]


def _load_tool():
    spec = importlib.util.spec_from_file_location("fault_inject",
                                                  REPO_DIR / "tools" / "fault_inject.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


fault_inject = _load_tool()


# ---------------------------------------------------------------------------- dropping

@pytest.mark.timeout(30)
def test_seeded_dropper_loses_the_same_payloads_for_the_same_seed():
    def run(seed):
        dropper = faults.SeededDropper(0.25, seed)
        delivered: list[int] = []
        publish = dropper(lambda channel, data: delivered.append(int(data)))
        for i in range(4000):
            publish("p/ACTION", str(i).encode())
        return dropper, delivered

    a, delivered_a = run(5)
    b, delivered_b = run(5)
    c, delivered_c = run(6)
    assert delivered_a == delivered_b and delivered_a != delivered_c
    # 4000 draws at 0.25: 1000 expected, 3 standard deviations are +-82
    assert 900 < a.dropped["p/ACTION"] < 1100
    assert a.dropped["p/ACTION"] + a.passed["p/ACTION"] == 4000
    assert a.heartbeat_counters() == {"faults:dropped": a.dropped["p/ACTION"],
                                      "faults:passed": len(delivered_a)}


@pytest.mark.timeout(30)
def test_dropper_from_config_applies_to_the_named_channels_only():
    assert faults.publish_wrapper_from_config({"drop_fraction": 0.0}, "world") is None
    dropper = faults.publish_wrapper_from_config(
        {"drop_fraction": 0.5, "drop_seed": 1, "drop_channels": "CAMERA", "prefix": "r1/"},
        "world")
    sent: list[str] = []
    publish = dropper(lambda channel, data: sent.append(channel))
    for _ in range(200):
        publish("r1/CAMERA", b"x")
        publish("r1/STEP_RESULT", b"x")
        publish("r1/CAMERA_X", b"x")  # a longer name is another channel
    assert sent.count("r1/STEP_RESULT") == 200 and sent.count("r1/CAMERA_X") == 200
    assert 60 < sent.count("r1/CAMERA") < 140  # 100 expected, 3 sd = 21
    # each node draws from a stream of its own
    other = faults.publish_wrapper_from_config({"drop_fraction": 0.5, "drop_seed": 1},
                                               "learner")
    assert other.rng.random(8).tolist() != faults.SeededDropper(
        0.5, faults.node_seed(1, "world")).rng.random(8).tolist()


def test_dropper_refuses_a_fraction_outside_0_1():
    with pytest.raises(ValueError, match=r"\[0, 1\)"):
        faults.SeededDropper(1.0)


# ---------------------------------------------------------------------------- garbage

@pytest.mark.parametrize("channel", sorted(CHANNEL_TYPES))
def test_garbage_is_refused_with_the_counter_it_claims(channel):
    msg_type = CHANNEL_TYPES[channel]
    rng = np.random.default_rng(0)
    payloads = list(faults.garbage_payloads(msg_type, 400, rng, big_every=100, big_size=5000))
    kinds = Counter(kind for kind, _, _ in payloads)
    assert kinds == {kind: 100 for kind in faults.GARBAGE_KINDS}
    assert sum(len(data) == 5000 for _, _, data in payloads) == 4  # one big blob per 100
    claimed = Counter()
    for kind, counter, data in payloads:
        with pytest.raises(Exception) as refused:
            decode_exact(msg_type, data)
        assert refused.value.failure.value == counter
        claimed[(kind, counter)] += 1
    assert claimed[("truncated", "truncated")] == 100
    assert claimed[("wrong_type", "wrong_type")] == 100
    assert claimed[("random", "decode_errors")] + claimed[("random", "truncated")] == 100


def test_flood_shares_the_payloads_and_keeps_its_pace():
    clock = [0.0]
    slept: list[float] = []

    def sleep(s):
        slept.append(s)
        clock[0] += s

    sent: list[str] = []
    report = faults.flood(lambda ch, data: sent.append(ch), CHANNEL_TYPES, 1003, seed=1,
                          rate_hz=1000.0, byte_rate=1e12, clock=lambda: clock[0], sleep=sleep)
    assert report.total == 1003 == len(sent)
    per_channel = Counter(sent)
    q, r = divmod(1003, len(CHANNEL_TYPES))  # round robin: r channels get one more
    assert sorted(per_channel.values()) == [q] * (len(CHANNEL_TYPES) - r) + [q + 1] * r
    assert sum(report.kinds.values()) == 1003
    # 1003 payloads at 1000/s take 1.003 s; the sleeps fill the time the clock did not move
    assert sum(slept) == pytest.approx(1.003, abs=0.003)


# ---------------------------------------------------------------------------- patience

class SilentThenAnswering:
    """A world that ignores the first ``silent`` requests (paused), then answers."""

    def __init__(self, silent: int):
        self.silent = silent
        self.seqs: list[int] = []
        self.acted = 0

    def __call__(self, request):
        self.seqs.append(int(request.seq))
        if len(self.seqs) <= self.silent:
            return None  # no reply, nothing cached: as if the request never arrived
        self.acted += 1
        reply = step_result_t()
        reply.reward = float(self.acted)
        return reply


def patient_pair(silent: int):
    lc = lcm.LCM("memq://")
    learner = Node("learner", lc=lc, heartbeat_period_s=None)
    world = Node("world", lc=lc, heartbeat_period_s=None)
    behaviour = SilentThenAnswering(silent)
    replier = Replier(world, ACTION, action_t, STEP_RESULT, behaviour)
    requester = faults.PatientRequester(learner, ACTION, STEP_RESULT, step_result_t,
                                        timeout_s=0.01, retries=0, start_seq=100)
    return requester, replier, behaviour


@pytest.mark.timeout(30)
def test_patient_request_resends_the_same_seq_until_answered():
    requester, _, world = patient_pair(silent=3)
    silences: list[int] = []
    reply = requester.request_patiently(action_t(),
                                        on_silence=lambda n, waited: silences.append(n))
    assert reply.reward == 1.0
    assert world.seqs == [100, 100, 100, 100]  # one request, sent four times
    assert silences == [1, 2, 3]
    assert requester.stats == {"requests": 1, "attempts": 4, "retries": 3, "failures": 0,
                               "stale_replies": 0, "sent_ahead": 0}
    assert requester.next_seq == 101


@pytest.mark.timeout(30)
def test_patient_request_gives_up_with_the_reason():
    requester, _, world = patient_pair(silent=100)
    with pytest.raises(TransportError, match="gave up after 2 silent attempts: the world "
                                             "restarted"):
        requester.request_patiently(
            action_t(), on_silence=lambda n, waited: "the world restarted" if n == 2 else None)
    assert requester.stats["failures"] == 1 and requester.stats["requests"] == 1


@pytest.mark.timeout(30)
def test_resend_asks_again_without_acting_twice():
    requester, replier, world = patient_pair(silent=0)
    msg = action_t()
    first = requester.request_patiently(msg)
    again = requester.request_patiently(msg, resend=True)
    assert world.acted == 1 and replier.stats["replayed"] == 1
    assert again.encode() == first.encode()
    assert world.seqs == [100]  # the handler saw the seq once; the repeat came from memory
    assert requester.stats["requests"] == 1 and requester.stats["retries"] == 1
    # the next new request takes the next seq
    requester.request_patiently(action_t())
    assert world.seqs == [100, 101]


@pytest.mark.parametrize("state, parsed", [
    (faults.trial_state(12, 17000001), faults.LearnerState("trial", 12, 17000001)),
    (faults.trial_state(3, 5, "waiting for frame 9"),
     faults.LearnerState("trial", 3, 5, note="waiting for frame 9")),
    (faults.abandoned_state(4, 6, "the world restarted (pid 1 -> 2)"),
     faults.LearnerState("abandoned", 4, 6, note="the world restarted (pid 1 -> 2)")),
    (faults.label_wait_state(2, 40), faults.LearnerState("label_wait", label_seq=2,
                                                         frame_seq=40)),
    ("idle", faults.LearnerState("other", note="idle")),
    (faults.STATE_WORLD_LOST, faults.LearnerState("other", note=faults.STATE_WORLD_LOST)),
], ids=["trial", "trial_note", "abandoned", "label_wait", "idle", "world_lost"])
def test_learner_states_parse_back(state, parsed):
    assert faults.parse_learner_state(state) == parsed


# ---------------------------------------------------------------------------- scenarios

def stderrs(report) -> str:
    """Every run's stderr in full (a list as the message would be cut to a line)."""
    return "\n".join(f"--- run {i} (exit {code}):\n{err}" for i, (code, err)
                     in enumerate(zip(report.returncodes, report.stderr)))


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    return tmp_path_factory.mktemp("faults")


def assert_nothing_lost(report):
    assert report.returncodes and report.returncodes[-1] == 0, stderrs(report)
    assert report.lost == [], report.lost


@pytest.mark.udpm
@pytest.mark.slow
@pytest.mark.timeout(240)
def test_world_killed_mid_trial_is_restarted_and_the_run_completes(workdir):
    report = fault_inject.kill_world(workdir / "kill_world")
    assert report.returncodes == [0], stderrs(report)
    assert report.injected == {"SIGKILL world": 1}
    assert report.observed["restarts"] == {"world": 1, "learner": 0, "caregiver": 0}
    # the learner undid the partial trial and the caregiver ran it again
    assert any(s.startswith(f"abandoned trial {report.observed['killed_in_trial']} ")
               for s in report.observed["learner_states"]), report.observed
    assert report.observed["trials_started_again"] >= 1
    assert_nothing_lost(report)


@pytest.mark.udpm
@pytest.mark.slow
@pytest.mark.timeout(240)
def test_learner_killed_then_resumed_gives_the_uninterrupted_summary(workdir):
    report = fault_inject.kill_learner_resume(workdir / "kill_learner_resume")
    assert report.injected == {"SIGKILL learner": 1}
    # the run stopped with the learner (exit 1 names it), `lexlcm run --resume` finished it
    assert report.returncodes == [1, 0], stderrs(report)
    assert "learner exited with status -9" in report.stderr[0]
    assert_nothing_lost(report)


@pytest.mark.udpm
@pytest.mark.slow
@pytest.mark.timeout(240)
def test_learner_killed_twice_is_restarted_from_its_checkpoint(workdir):
    report = fault_inject.kill_learner_restart(workdir / "kill_learner_restart")
    assert report.returncodes == [0], stderrs(report)
    assert report.injected == {"SIGKILL learner": 2}
    assert report.observed["restarts"] == {"world": 0, "learner": 2, "caregiver": 0}
    # mid-trial: the trial was run again; during labels: the label was given again
    assert report.observed["caregiver"]["caregiver:trials_started_again"] >= 1
    assert report.observed["caregiver"]["caregiver:labels_repeated"] >= 1
    assert_nothing_lost(report)


@pytest.mark.udpm
@pytest.mark.slow
@pytest.mark.timeout(240)
def test_a_silent_world_and_a_silent_learner_are_waited_out(workdir):
    report = fault_inject.pause(workdir / "pause")
    assert len(report.injected) == 2, report.injected
    assert report.returncodes == [0], stderrs(report)
    observed = report.observed
    assert any(s.endswith("waiting for the world (heartbeat lost)") for s in observed["learner"])
    assert any(s.endswith("waiting for the learner (heartbeat lost)") for s in observed["world"])
    assert any("waiting for the learner (heartbeat lost)" in s for s in observed["caregiver"])
    assert observed["restarts"] == {"world": 0, "learner": 0, "caregiver": 0}
    assert_nothing_lost(report)


@pytest.mark.udpm
@pytest.mark.slow
@pytest.mark.timeout(240)
def test_ten_percent_loss_in_both_directions_changes_nothing(workdir):
    report = fault_inject.lossy(workdir / "lossy")
    assert report.returncodes == [0], stderrs(report)
    # every node lost some of what it published: requests, replies, frames, statuses
    for node in ("world", "learner", "caregiver"):
        assert report.injected[f"payloads dropped by {node}"] > 0, report.injected
    dropped = sum(report.injected.values())
    assert 0.05 < dropped / report.observed["published"] < 0.15
    assert report.observed["ACTION:requester_retries"] > 0
    assert_nothing_lost(report)


@pytest.mark.udpm
@pytest.mark.slow
@pytest.mark.timeout(240)
def test_lost_frames_are_asked_for_again(workdir):
    report = fault_inject.lossy_frames(workdir / "lossy_frames")
    assert report.returncodes == [0], stderrs(report)
    assert report.injected["payloads dropped by world"] > 0
    observed = report.observed
    assert observed["learner:frames_asked_again"] > 0  # after an action
    # a trial's first frame or a label's frame: the command was repeated
    assert observed.get("caregiver:commands_repeated", 0) \
        + observed.get("caregiver:labels_repeated", 0) > 0, observed
    assert_nothing_lost(report)


@pytest.mark.udpm
@pytest.mark.slow
@pytest.mark.timeout(240)
def test_ten_thousand_bad_payloads_are_counted_and_change_nothing(workdir):
    report = fault_inject.garbage(workdir / "garbage")
    assert report.returncodes == [0], stderrs(report)
    assert report.injected["payloads"] == 10_000
    assert report.observed["restarts"] == {"world": 0, "learner": 0, "caregiver": 0}
    # the flood ended while the run went on, and the counters account for each payload
    assert report.observed["run_went_on_s"] > 0.6
    accounting = report.observed["accounting"]
    assert accounting["problems"] == []
    subs = accounting["subscriptions"]
    assert subs["world"] == {"ACTION": 1, "WORLD_CONTROL": 1, "HEARTBEAT": 1}
    assert set(subs["learner"]) == {"CAMERA", "STEP_RESULT", "TRIAL_EVENT", "LABEL",
                                    "LABEL_QUERY", "LABEL_BATCH_QUERY", "HEARTBEAT"}
    assert subs["caregiver"]["TRIAL_EVENT"] == 2  # its requester and its own subscription
    assert_nothing_lost(report)


@pytest.mark.udpm
@pytest.mark.slow
@pytest.mark.timeout(240)
def test_a_corrupted_checkpoint_is_refused_and_the_previous_one_resumes(workdir):
    report = fault_inject.corrupt_checkpoint(workdir / "corrupt_checkpoint")
    # killed (1), refused in one line (2), resumed from previous.json (0)
    assert report.returncodes == [1, 2, 0], stderrs(report)
    refusal = report.observed["refusal"]
    assert len(refusal.splitlines()) == 1 and "Traceback" not in refusal
    assert "checksum mismatch" in refusal and "previous.json" in refusal
    assert report.observed["previous_kept"]
    # (events the older checkpoint does not contain, if the caregiver had recorded
    # them, were done again: tests/test_checkpoints.py checks Caregiver.reconcile)
    assert_nothing_lost(report)


@pytest.mark.udpm
@pytest.mark.slow
@pytest.mark.timeout(240)
def test_caregiver_killed_mid_trial_is_restarted_from_its_event_log(workdir):
    report = fault_inject.kill_caregiver(workdir / "kill_caregiver")
    assert report.returncodes == [0], stderrs(report)
    assert report.injected == {"SIGKILL caregiver": 1}
    observed = report.observed
    assert observed["restarts"] == {"world": 0, "learner": 0, "caregiver": 1}
    # what was learned is the same (summary, learner state) ...
    assert report.lost == [], report.lost
    # ... and the log differs at most in the world's side of the trial in progress
    # (the learner may finish it while no caregiver watches the world's step results)
    assert observed["same_event_count"]
    assert observed["events_differing"] in ([], [observed["killed_in_trial"]])
    assert set(observed["fields_differing"]) <= {"rewards", "steps", "kicks", "reason"}
