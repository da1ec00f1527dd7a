"""Replay as a world (issue 6): a recorded run replayed into a fresh learner reproduces
the recorded module assignments."""

from __future__ import annotations

import subprocess
import sys

import lcm
import pytest

from lexlcm.bus.node import Node
from lexlcm.config.loader import load_config
from lexlcm.experiment.protocol import read_events
from lexlcm.nodes.learner import LearnerNode
from lexlcm.nodes.replay_world import LogWorld, read_recorded_trials, replay_trials
from short_runs import short_run_yaml

SHORT = short_run_yaml(phase1_trials=8, phase1_blocks=2, phase3_trials=1, test_images_per_object=1)


@pytest.fixture(scope="module")
def recorded_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("recorded")
    (tmp / "short.yaml").write_text(SHORT)
    proc = subprocess.run([sys.executable, "-m", "lexlcm", "run", str(tmp / "short.yaml"),
                           "--out", str(tmp / "run"), "--quiet", "--record", "--seed", "5"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return tmp / "run"


@pytest.mark.udpm
def test_replayed_run_reproduces_the_module_assignments(recorded_run):
    config = load_config(recorded_run / "config.yaml")
    prefix = config.data["lcm"]["prefix"]
    trials = read_recorded_trials(recorded_run / "run.lcmlog", prefix)
    recorded = [e for e in read_events(recorded_run / "events.jsonl") if e["event"] == "trial"]
    assert [t.start.trial_id for t in trials] == [e["trial"] for e in recorded]
    assert [t.module for t in trials] == [e["module"] for e in recorded]

    shared = lcm.LCM("memq://")
    world = LogWorld(trials, Node("log-world", lc=shared, url="memq://", heartbeat_period_s=None))
    learner = LearnerNode(config, out=None, node=Node("learner", lc=shared, url="memq://",
                                                      heartbeat_period_s=None))
    modules = replay_trials(trials, learner)
    assert world.divergences == 0 and world.exhausted == 0
    assert modules == [e["module"] for e in recorded]
    assert learner.learner.behavior.n_modules == max(e["n_modules"] for e in recorded)


@pytest.mark.udpm
def test_a_different_seed_diverges_from_the_recording(recorded_run):
    """The check can fail: a learner with another seed asks for other actions."""
    config = load_config(recorded_run / "config.yaml", ["seed=6"])
    trials = read_recorded_trials(recorded_run / "run.lcmlog", config.data["lcm"]["prefix"])
    shared = lcm.LCM("memq://")
    world = LogWorld(trials, Node("log-world", lc=shared, url="memq://", heartbeat_period_s=None))
    learner = LearnerNode(config, out=None, node=Node("learner", lc=shared, url="memq://",
                                                      heartbeat_period_s=None))
    replay_trials(trials, learner)
    assert world.divergences + world.exhausted > 0


@pytest.mark.udpm
def test_replay_as_world_command_reproduces_trials_labels_and_answers(recorded_run, tmp_path):
    """`lexlcm replay --as-world LOG`: the recorded learner's actions, modules and answers
    come out again, and so its labelling success; another seed is reported as divergent."""
    log = recorded_run / "run.lcmlog"
    proc = subprocess.run([sys.executable, "-m", "lexlcm", "replay", "--as-world", str(log)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    lines = proc.stdout.splitlines()
    recorded = [e for e in read_events(recorded_run / "events.jsonl") if e["event"] == "trial"]
    assert lines[0] == f"trials {len(recorded)}: 0 actions and 0 modules differ " \
                       f"(0 actions beyond the recording)"
    labels = [e for e in read_events(recorded_run / "events.jsonl") if e["event"] == "label"]
    assert lines[1].startswith(f"labels {len(labels)}, queries ")
    assert int(lines[1].split("queries ")[1].split(":")[0]) > 0
    assert ": 0 answers differ (0 queries without pixels left out)" in lines[1]
    recorded_success, replayed_success = (float(x.split()[-1]) for x in
                                          lines[2].split(": ", 1)[1].split(", "))
    assert recorded_success == replayed_success
    assert lines[-1] == "divergences: 0"
    other = tmp_path / "seed6.yaml"
    text = (recorded_run / "config.yaml").read_text()
    assert "\nseed: " in "\n" + text
    other.write_text("\n".join("seed: 6" if line.startswith("seed:") else line
                               for line in text.splitlines()) + "\n")
    diverged = subprocess.run([sys.executable, "-m", "lexlcm", "replay", "--as-world", str(log),
                               "--config", str(other)], capture_output=True, text=True,
                              timeout=300)
    assert diverged.returncode == 1, diverged.stdout + diverged.stderr
    assert diverged.stdout.splitlines()[-1] != "divergences: 0"
