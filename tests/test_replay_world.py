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

SHORT = """\
extends: default
experiment:
  phase1_trials: 8
  phase1_blocks: [2]
  phase2_repetitions: 1
  phase3_trials: 0
  test_images_per_object: 1
"""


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
