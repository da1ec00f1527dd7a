"""Issue 22, items 5-7: a checkpoint that could not be written, one edited or half
deleted, and a full disk each end in one clear line and a non-zero exit, never in a
run that looks normal."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import lcm
import pytest

from lexlcm.bus.node import Node
from lexlcm.config.loader import load_config
from lexlcm.core import learner as core
from lexlcm.core.learner import CURRENT, PREVIOUS, Learner, load_tree
from lexlcm.errors import CheckpointError
from lexlcm.nodes.caregiver import Caregiver
from lexlcm.nodes.learner import LearnerNode, resolve_checkpoint
from short_runs import short_run_yaml

pytestmark = pytest.mark.timeout(120)

REPO = Path(__file__).resolve().parents[1]


def lexlcm(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "lexlcm", *args], capture_output=True,
                          text=True, timeout=60, cwd=REPO, check=False)


@pytest.fixture
def results(tmp_path) -> Path:
    """A results directory whose learner has two good checkpoints (0 and 1 trials)."""
    out = tmp_path / "run"
    config = load_config(None, ["lcm.url=memq://", "lcm.prefix=ckpt22/"])
    out.mkdir()
    config.save(out / "config.yaml")
    learner = Learner(config.data["learner"], seed=0)
    learner.save(out / "learner" / "checkpoint")
    learner.trials_done = 1
    learner.save(out / "learner" / "checkpoint")
    return out


def edit_tree(path: Path, change, *, forge: bool = False) -> None:
    """Change the JSON tree of a checkpoint; ``forge``: recompute its digest too."""
    meta = json.loads(path.read_text())
    change(meta)
    if forge:
        meta["digest"] = core._whole_digest(meta["sha256"], meta["tree"])
    path.write_text(json.dumps(meta))


def one_line(proc: subprocess.CompletedProcess, command: str, *fragments: str) -> str:
    assert proc.returncode == 2, (proc.returncode, proc.stderr[-2000:])
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr[-2000:]
    assert lines[0].startswith(f"lexlcm {command}: error: ")
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])
    return lines[0]


def test_the_digest_covers_the_json_tree(results):
    """Item 6: an edited RNG state loaded silently (only the arrays were checksummed)."""
    directory = results / "learner" / "checkpoint"

    def reseed(meta):
        state = meta["tree"]["behavior"]["rng_state"]["state"]
        state["state"] = int(state["state"]) + 1

    edit_tree(directory / CURRENT, reseed)
    with pytest.raises(CheckpointError, match="checksum mismatch of its JSON tree"):
        load_tree(directory)
    one_line(lexlcm("run", "--resume", str(results), "--quiet"), "run", "JSON tree",
             "rename it to state.json")
    assert not (results / "world.log").exists()  # refused before any process started


def test_a_forged_tree_that_does_not_fit_a_learner_is_refused_before_the_run(results):
    """Item 6: "trials_done": "x" passed the pre-start check and crashed the learner later."""
    directory = results / "learner" / "checkpoint"
    edit_tree(directory / CURRENT, lambda m: m["tree"].update(trials_done="x"), forge=True)
    load_tree(directory)  # the digests match: a forger who can write the directory
    with pytest.raises(CheckpointError, match="does not fit a learner"):
        Learner.load(directory)
    one_line(lexlcm("run", "--resume", str(results), "--quiet"), "run", "does not fit")
    assert not (results / "world.log").exists()


@pytest.mark.parametrize("name", ["..", "/etc/passwd", "arrays-0.npz", 7],
                         ids=["dotdot", "absolute", "bad-pattern", "number"])
def test_an_arrays_name_that_is_not_one_is_refused(results, name):
    """Item 6: "arrays": ".." gave a traceback (IsADirectoryError)."""
    directory = results / "learner" / "checkpoint"
    edit_tree(directory / CURRENT, lambda m: m.update(arrays=name))
    with pytest.raises(CheckpointError, match="bad arrays file name"):
        load_tree(directory)


def test_state_json_deleted_with_a_good_previous_is_refused(results):
    """Item 6: the learner started from zero and the caregiver dropped the recorded trials."""
    directory = results / "learner" / "checkpoint"
    (directory / CURRENT).unlink()
    with pytest.raises(CheckpointError, match="rename it to state.json"):
        resolve_checkpoint(results / "learner")
    one_line(lexlcm("run", "--resume", str(results), "--quiet"), "run", "state.json missing",
             "after 0 trials", "rename it to state.json")
    assert not (results / "world.log").exists()
    (directory / PREVIOUS).rename(directory / CURRENT)
    assert Learner.load(directory).trials_done == 0


def test_an_unwritable_checkpoint_is_an_error_of_the_run(tmp_path):
    """Item 5: with the checkpoint directory unwritable the run exited 0 with a normal summary."""
    lc = lcm.LCM("memq://")
    (tmp_path / "checkpoint").write_text("not a directory")  # every save fails, even as root
    learner = LearnerNode(load_config(None), out=tmp_path,
                          node=Node("learner", lc=lc, heartbeat_period_s=None))
    caregiver = Caregiver(load_config(None), tmp_path / "cg",
                          node=Node("caregiver", lc=lc, heartbeat_period_s=None))
    assert caregiver.learner_errors() == []
    learner.checkpoint()
    learner.checkpoint()
    assert learner.counters["checkpoint_errors"] == 2
    learner.node.publish_heartbeat()
    caregiver.node.spin_once(0.01)
    assert caregiver.learner_errors() == [
        "the learner could not write 2 checkpoint(s) (learner.log)"]


def test_a_full_disk_is_one_line_and_keeps_the_last_good_checkpoint(results):
    """Item 7: the learner died on the trials.jsonl append with a traceback."""
    out = results / "learner"
    learner = LearnerNode(load_config(None), out=out, resume=out,
                          node=Node("learner", lc=lcm.LCM("memq://"), heartbeat_period_s=None))
    (out / "trials.jsonl").symlink_to("/dev/full")  # every write: ENOSPC
    with pytest.raises(CheckpointError) as info:
        learner.log_event({"trial_id": 2})
    message = str(info.value)
    assert "no space left on device" in message and "\n" not in message
    assert "the last good checkpoint (after 1 trials and 0 labels) is kept" in message
    assert "--resume" in message
    assert Learner.load(out / "checkpoint").trials_done == 1


TINY = short_run_yaml(phase3_trials=1, test_images_per_object=2)


@pytest.mark.timeout(300)
def test_a_run_whose_checkpoints_were_not_written_exits_non_zero(tmp_path):
    """Item 5, end to end: the run finishes what it can, then reports and exits 1."""
    config = tmp_path / "tiny.yaml"
    config.write_text(TINY)
    out = tmp_path / "out"
    (out / "learner").mkdir(parents=True)
    (out / "learner" / "checkpoint").write_text("in the way")  # no save can succeed
    proc = subprocess.run([sys.executable, "-m", "lexlcm", "run", str(config), "--out",
                           str(out), "--quiet"], capture_output=True, text=True, timeout=280,
                          cwd=REPO, check=False)
    assert proc.returncode == 1, proc.stdout + proc.stderr[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["errors"] and "could not write" in summary["errors"][0]
    assert "lexlcm run: error: the learner could not write" in proc.stderr
    assert "Traceback" not in proc.stderr
