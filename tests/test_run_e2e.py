"""The whole experiment, shortened, as real processes over udpm (issue 5)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from lexlcm.config.loader import load_config
from lexlcm.experiment.protocol import read_events
from processes import alive
from short_runs import short_run_yaml

TINY = short_run_yaml()

SUMMARY_KEYS = {"seed", "modules", "object_module", "module_consistency", "hebbian_bijection",
                "success", "trials_to_80", "wall_seconds"}


def run(tmp_path: Path, out: str, *extra: str) -> dict:
    config = tmp_path / "tiny.yaml"
    config.write_text(TINY)
    proc = subprocess.run([sys.executable, "-m", "lexlcm", "run", str(config), "--out",
                           str(tmp_path / out), "--quiet", *extra],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return json.loads((tmp_path / out / "summary.json").read_text())


@pytest.mark.udpm
def test_short_experiment_writes_every_output(tmp_path):
    summary = run(tmp_path, "a", "--seed", "3")
    out = tmp_path / "a"
    assert SUMMARY_KEYS <= set(summary)
    assert summary["seed"] == 3
    assert summary["phase1_trials"] == 4 and summary["phase3_trials"] == 2
    assert summary["labels_given"] == 4
    assert summary["modules"] >= 1
    assert set(summary["object_module"]) == {"ball", "box", "cylinder", "car"}
    # one evaluation before phase 3 and one after each of its 2 trials
    assert [s["trial"] for s in summary["success"]] == [0, 1, 2]
    for s in summary["success"]:
        assert 0.0 <= s["mean"] <= 1.0
        assert set(s["per_object"]) == {"new_ball", "new_box", "new_cylinder", "new_car"}
    events = read_events(out / "events.jsonl")
    trials = [e for e in events if e["event"] == "trial"]
    assert [e["object"] for e in trials] == ["ball", "box", "cylinder", "car", "new_ball",
                                             "new_box"]
    for e in trials:
        assert len(e["action_value_error"]) == e["n_modules"]
        assert e["steps"] >= 1 and e["rewards"]
    for name in ("fig11_action_value_error.png", "fig12_hebbian.png", "fig13_success.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # the exact config used is saved and loads again
    saved = load_config(out / "config.yaml")
    assert saved.data["seed"] == 3
    assert saved.data["experiment"]["phase1_trials"] == 4
    assert (out / "learner" / "checkpoint" / "state.json").exists()


@pytest.mark.udpm
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="prctl(PR_SET_PDEATHSIG)")
def test_the_children_of_a_killed_run_die_with_it(tmp_path):
    """SIGKILL leaves ``lexlcm run`` no chance to stop its world, learner and caregiver
    (each in a session of its own): the kernel stops them when the run dies."""
    from lexlcm.experiment.sweep import _descendants

    config = tmp_path / "tiny.yaml"
    config.write_text(TINY)
    proc = subprocess.Popen([sys.executable, "-m", "lexlcm", "run", str(config), "--out",
                             str(tmp_path / "a"), "--quiet"], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    children: list[int] = []
    try:
        deadline = time.monotonic() + 120
        while len(children) < 3 and time.monotonic() < deadline:  # world, learner, caregiver
            assert proc.poll() is None, f"the run exited ({proc.returncode}) too soon"
            time.sleep(0.1)
            children = _descendants(proc.pid)
        assert len(children) >= 3, f"the run started {len(children)} children in 120 s"
        time.sleep(1.0)  # past their start-up, into the experiment
        proc.kill()
        proc.wait(10)
        deadline = time.monotonic() + 20
        while any(alive(c) for c in children) and time.monotonic() < deadline:
            time.sleep(0.1)
        survivors = [c for c in children if alive(c)]
        assert not survivors, f"{len(survivors)} children outlived the killed run"
    finally:
        for c in children:
            if alive(c):
                os.kill(c, signal.SIGKILL)
        if proc.poll() is None:
            proc.kill()


@pytest.mark.udpm
def test_same_seed_same_summary(tmp_path):
    a = run(tmp_path, "a")
    b = run(tmp_path, "b")
    for s in (a, b):
        for key in ("wall_seconds", "caregiver_seconds"):
            s.pop(key)
    assert a == b


def test_plot_redraws_from_a_results_directory(tmp_path):
    out = tmp_path / "r"
    out.mkdir()
    events = [{"event": "trial", "phase": 1, "trial": 0, "object": "ball", "module": 0,
               "created": True, "n_modules": 1, "reliability": [0.2],
               "action_value_error": [0.8]},
              {"event": "label", "count": 1, "object": "ball", "word": "ball",
               "labels": ["ball"], "hebbian": [[0.1]]},
              {"event": "evaluation", "trial": 0, "mean": 0.25, "per_object": {"new_ball": 0.25}}]
    (out / "events.jsonl").write_text("".join(json.dumps(e) + "\n" for e in events))
    (out / "config.yaml").write_text(yaml.safe_dump({"learner": {"behavior":
                                                                 {"dq_threshold": 1.0}}}))
    proc = subprocess.run([sys.executable, "-m", "lexlcm", "plot", str(out)], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert {p.name for p in out.glob("*.png")} == {"fig11_action_value_error.png",
                                                   "fig12_hebbian.png", "fig13_success.png"}


def test_plot_of_an_empty_directory_is_one_line_exit_2(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "lexlcm", "plot", str(tmp_path)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "no events.jsonl" in proc.stderr
