"""The whole experiment, shortened, with the hardware driver in the loop (``run.world: hil``).

Real processes over udpm: ``lexlcm driver hil`` (the driver, the firmware
emulator on a pty, the PyBullet world as its robot), the learner and the
caregiver, as ``lexlcm run`` starts them.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from short_runs import short_run_yaml

from lexlcm.experiment.protocol import read_events

pytestmark = [pytest.mark.udpm, pytest.mark.slow, pytest.mark.timeout(400)]


def test_the_short_experiment_runs_through_the_driver_on_the_pybullet_world(tmp_path,
                                                                            udpm_test_url):
    config = tmp_path / "tiny.yaml"
    config.write_text(short_run_yaml())
    out = tmp_path / "hil"
    proc = subprocess.run([sys.executable, "-m", "lexlcm", "run", str(config), "--out", str(out),
                           "--quiet", "--seed", "1", "--set", "run.world=hil",
                           "--set", f"lcm.url={udpm_test_url}"],
                          capture_output=True, text=True, timeout=360)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["seed"] == 1 and summary["labels_given"] == 4
    assert [s["trial"] for s in summary["success"]] == [0, 1, 2]
    events = read_events(out / "events.jsonl")
    trials = [e for e in events if e["event"] == "trial"]
    assert [e["object"] for e in trials] == ["ball", "box", "cylinder", "car", "new_ball",
                                             "new_box"]
    assert sum(e["event"] == "label" for e in events) == 4
    assert sum(e["event"] == "evaluation" for e in events) == 3
    for e in trials:
        assert e["steps"] >= 1 and len(e["rewards"]) == e["steps"]
    # the rewards are the driver's, measured from the camera: a kicked box moves some
    # centimetres, circling a still object next to nothing
    box = next(e for e in trials if e["object"] == "box")
    assert max(box["rewards"]) > 0.05
    world_log = (out / "world.log").read_text()
    assert "hardware in the loop" in world_log and "camera bullet started" in world_log
    assert "Traceback" not in world_log
