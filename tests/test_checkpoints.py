"""Issue 7.1: the learner's checkpoints hold its whole state, resume exactly, and a damaged
one is refused with one clear line while the previous good one is kept."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lexlcm.config.loader import load_config
from lexlcm.core import learner as core
from lexlcm.core.learner import CURRENT, PREVIOUS, Learner, load_tree, save_tree
from lexlcm.errors import CheckpointError

pytestmark = pytest.mark.timeout(120)

REPO = Path(__file__).resolve().parents[1]
OBJECTS = ("ball", "box", "cylinder", "car")


@pytest.fixture(scope="module")
def world():
    from bullet_world.world import World

    w = World(seed=0)
    yield w
    w.close()


def learner_config() -> dict:
    return load_config(None).data["learner"]


def play(learner: Learner, world, trials: range) -> list:
    """Run trials in-process (no LCM): the learner's decisions and summaries."""
    out = []
    for index in trials:
        obs = world.start_trial(OBJECTS[index % 4], index)
        learner.begin_trial(obs.rgb)
        while True:
            action = learner.choose_action()
            step = world.step(action)
            learner.observe_step(action, step.reward, None if step.object_lost else step.rgb,
                                 step.object_lost)
            if step.trial_done or learner.steps_in_trial >= learner.max_steps_per_trial:
                break
        out.append(learner.end_trial())
        if index == 1:
            learner.teach_label(OBJECTS[index % 4], world.present(OBJECTS[index % 4], 7).rgb)
    return out


def canonical(tree):
    """Exact, NaN-equal form of a state tree."""
    if isinstance(tree, np.ndarray):
        return (str(tree.dtype), tree.shape, tree.tobytes())
    if isinstance(tree, dict):
        return {k: canonical(v) for k, v in tree.items()}
    if isinstance(tree, (list, tuple)):
        return [canonical(v) for v in tree]
    if isinstance(tree, float):
        return repr(tree)
    return tree


@pytest.fixture(scope="module")
def played(world, tmp_path_factory):
    """One learner through trials 0-5; another through 0-2, saved, loaded, then 3-5."""
    directory = tmp_path_factory.mktemp("ckpt") / "checkpoint"
    straight = Learner(learner_config(), seed=3)
    summaries = play(straight, world, range(6))
    first = Learner(learner_config(), seed=3)
    play(first, world, range(3))
    first.save(directory)
    resumed = Learner.load(directory)
    resumed_summaries = play(resumed, world, range(3, 6))
    return straight, summaries, resumed, resumed_summaries, directory


def test_a_resumed_learner_decides_as_one_never_interrupted(played):
    straight, summaries, resumed, resumed_summaries, _ = played
    assert canonical([s.__dict__ for s in resumed_summaries]) == \
        canonical([s.__dict__ for s in summaries[3:]])
    # the actions came from the random stream (epsilon-greedy): its state was restored too
    assert sum(len(s.actions) for s in summaries[3:]) > 3
    assert canonical(resumed.state_dict()) == canonical(straight.state_dict())
    # the box of trial 5 is given the look of trial 1's box, stored before the save
    assert resumed_summaries[2].look == summaries[1].look
    assert [s.look for s in resumed_summaries] == [s.look for s in summaries[3:]]


def test_the_checkpoint_holds_the_whole_state_as_json_and_npz(played):
    _, _, _, _, directory = played
    meta = json.loads((directory / CURRENT).read_text())  # plain JSON
    assert set(meta) == {"arrays", "sha256", "tree", "digest"}  # digest: arrays and tree
    with np.load(directory / meta["arrays"], allow_pickle=False) as npz:  # no pickle
        assert all(npz[k].dtype != object for k in npz.files)
    tree = load_tree(directory)
    # modules' models and values, both adaptive networks, the Hebbian network,
    # counters, the random generator's state, the shell's bookkeeping
    for key in ("behavior", "behavior_net", "label_net", "hebbian", "trials_done",
                "labels_given", "words", "meta", "seed", "config"):
        assert key in tree
    assert tree["trials_done"] == 3 and tree["labels_given"] == 1
    assert "rng_state" in tree["behavior"]
    assert tree["behavior"]["rng_state"]["bit_generator"]


def make_checkpoints(directory: Path) -> tuple[dict, dict]:
    """Two saves: ``(first tree, second tree)``; the second is current."""
    first = {"format": 1, "trials_done": 1, "labels_given": 0, "x": np.arange(5.0)}
    second = {"format": 1, "trials_done": 2, "labels_given": 1, "x": np.arange(6.0)}
    save_tree(first, directory)
    save_tree(second, directory)
    return first, second


def arrays_of(directory: Path, name: str = CURRENT) -> Path:
    return directory / json.loads((directory / name).read_text())["arrays"]


def test_the_previous_checkpoint_is_kept(tmp_path):
    first, second = make_checkpoints(tmp_path)
    assert canonical(load_tree(tmp_path)) == canonical(second)
    assert canonical(load_tree(tmp_path, name=PREVIOUS)) == canonical(first)
    # exactly the two generations' arrays are on disk
    assert len(list(tmp_path.glob("arrays-*.npz"))) == 2
    third = {"format": 1, "trials_done": 3, "labels_given": 1, "x": np.arange(7.0)}
    save_tree(third, tmp_path)
    assert canonical(load_tree(tmp_path, name=PREVIOUS)) == canonical(second)
    assert len(list(tmp_path.glob("arrays-*.npz"))) == 2


def test_arrays_of_each_dtype_share_one_member_and_come_back_exactly(tmp_path):
    tree = {"format": 1, "counts": np.arange(6.0).reshape(2, 3), "empty": np.zeros((0, 3)),
            "index": np.array([[3, -1]], dtype=np.int64), "flags": np.array([True, False]),
            "scalar": np.array(2.5), "nested": [np.full(4, np.nan), {"row": np.arange(3)}],
            "fortran": np.asfortranarray(np.arange(6.0).reshape(3, 2))}
    save_tree(tree, tmp_path)
    with np.load(arrays_of(tmp_path), allow_pickle=False) as npz:
        # float64, int64, bool: three members for seven arrays
        assert sorted(str(npz[k].dtype) for k in npz.files) == ["bool", "float64", "int64"]
    loaded = load_tree(tmp_path)
    assert canonical(loaded) == canonical(tree)
    # each array has memory of its own, not a view into its dtype's member
    assert not np.shares_memory(loaded["counts"], loaded["fortran"])
    # in its memory order, as np.save keeps it (sums may depend on it)
    assert loaded["fortran"].flags.f_contiguous and not loaded["fortran"].flags.c_contiguous
    assert loaded["counts"].flags.c_contiguous


def write_checkpoint(directory: Path, arrays: dict[str, np.ndarray], tree: dict) -> None:
    """A checkpoint made by hand, digests right, from ``arrays`` and a JSON ``tree``."""
    import hashlib
    import io

    buf = io.BytesIO()
    np.savez(buf, **arrays)
    blob = buf.getvalue()
    digest = hashlib.sha256(blob).hexdigest()
    name = "arrays-0123456789abcdef.npz"
    (directory / name).write_bytes(blob)
    (directory / CURRENT).write_text(json.dumps({"arrays": name, "sha256": digest, "tree": tree,
                                                 "digest": core._whole_digest(digest, tree)}))


def test_a_checkpoint_of_one_member_per_array_still_loads(tmp_path):
    write_checkpoint(tmp_path, {"a0": np.arange(3.0), "a1": np.eye(2)},
                     {"trials_done": 2, "x": {"__array__": "a0"}, "y": [{"__array__": "a1"}]})
    tree = load_tree(tmp_path)
    assert canonical(tree) == canonical({"trials_done": 2, "x": np.arange(3.0),
                                         "y": [np.eye(2)]})


@pytest.mark.parametrize("ref", [["p0", 2, [2]], ["p0", -1, [1]], ["p0", 0, [2, 2]]])
def test_a_slice_outside_its_member_is_refused(tmp_path, ref):
    write_checkpoint(tmp_path, {"p0": np.arange(3.0)}, {"x": {"__slice__": ref}})
    with pytest.raises(CheckpointError, match="inconsistent checkpoint") as refused:
        load_tree(tmp_path)
    assert str(tmp_path / CURRENT) in str(refused.value)


def test_the_previous_checkpoint_is_kept_without_hard_links(tmp_path, monkeypatch):
    def no_links(src, dst):
        raise OSError("hard links not supported")

    monkeypatch.setattr(core.os, "link", no_links)
    first, second = make_checkpoints(tmp_path)
    assert canonical(load_tree(tmp_path)) == canonical(second)
    assert canonical(load_tree(tmp_path, name=PREVIOUS)) == canonical(first)
    assert not list(tmp_path.glob(".*.tmp*"))


def flip_byte(path: Path) -> None:
    blob = bytearray(path.read_bytes())
    blob[len(blob) // 2] ^= 0x01
    path.write_bytes(bytes(blob))


def truncate(path: Path) -> None:
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


DAMAGE = {
    "arrays_flipped_byte": (lambda d: flip_byte(arrays_of(d)), "checksum mismatch"),
    "arrays_truncated": (lambda d: truncate(arrays_of(d)), "checksum mismatch"),
    "arrays_missing": (lambda d: arrays_of(d).unlink(), "incomplete checkpoint"),
    "state_truncated": (lambda d: truncate(d / CURRENT), "corrupted or truncated"),
    "state_not_json": (lambda d: (d / CURRENT).write_text("{\"arrays\": "),
                       "corrupted or truncated"),
    "state_escapes_directory": (
        lambda d: (d / CURRENT).write_text(json.dumps({"arrays": "../elsewhere.npz",
                                                       "sha256": "0", "tree": {}})),
        "corrupted or truncated"),
}


@pytest.mark.parametrize("damage", sorted(DAMAGE))
def test_a_damaged_checkpoint_is_refused_naming_the_previous_good_one(tmp_path, damage):
    first, _ = make_checkpoints(tmp_path)
    spoil, problem = DAMAGE[damage]
    spoil(tmp_path)
    with pytest.raises(CheckpointError) as refused:
        load_tree(tmp_path)
    message = str(refused.value)
    assert problem in message and str(tmp_path) in message
    assert "\n" not in message
    assert f"the previous good checkpoint (after 1 trials and 0 labels) is kept in " \
           f"{tmp_path / PREVIOUS}" in message
    assert canonical(load_tree(tmp_path, name=PREVIOUS)) == canonical(first)


def test_a_save_over_a_damaged_checkpoint_keeps_the_previous_good_one(tmp_path):
    first, _ = make_checkpoints(tmp_path)
    flip_byte(arrays_of(tmp_path))
    third = {"format": 1, "trials_done": 3, "labels_given": 1, "x": np.arange(7.0)}
    save_tree(third, tmp_path)
    assert canonical(load_tree(tmp_path)) == canonical(third)
    # the damaged second checkpoint did not push the good first one out
    assert canonical(load_tree(tmp_path, name=PREVIOUS)) == canonical(first)


def test_a_save_killed_midway_leaves_the_last_checkpoint_current(tmp_path, monkeypatch):
    first, second = make_checkpoints(tmp_path)
    real = core._atomic_write

    def dies_on_state(path, data):
        if path.name == CURRENT:
            tmp = path.with_name(f".{path.name}.tmp999")
            tmp.write_bytes(data[: len(data) // 3])  # a torn temporary file
            raise OSError("killed")
        real(path, data)

    monkeypatch.setattr(core, "_atomic_write", dies_on_state)
    with pytest.raises(OSError):
        save_tree({"format": 1, "trials_done": 9, "labels_given": 9, "x": np.zeros(3)}, tmp_path)
    monkeypatch.setattr(core, "_atomic_write", real)
    assert canonical(load_tree(tmp_path)) == canonical(second)
    # the next save cleans up what the killed one left
    save_tree({"format": 1, "trials_done": 3, "labels_given": 1, "x": np.ones(2)}, tmp_path)
    assert not list(tmp_path.glob(".*.tmp*"))
    assert len(list(tmp_path.glob("arrays-*.npz"))) == 2


def test_an_object_array_is_refused_on_save_and_on_load(tmp_path):
    with pytest.raises(CheckpointError, match="object array"):
        save_tree({"x": np.array([{"a": 1}], dtype=object)}, tmp_path)
    # a hand-made checkpoint whose npz holds a pickled object array
    write_checkpoint(tmp_path, {"a0": np.array([{"a": 1}], dtype=object)},
                     {"x": {"__array__": "a0"}})
    with pytest.raises(CheckpointError, match="unreadable arrays"):
        load_tree(tmp_path)


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "lexlcm", *args], capture_output=True,
                          text=True, timeout=60, cwd=REPO)


@pytest.fixture
def damaged_results(tmp_path) -> Path:
    """A results directory whose learner's last checkpoint is damaged."""
    out = tmp_path / "run"
    config = load_config(None, ["lcm.url=memq://", "lcm.prefix=ckpt/"])
    out.mkdir()
    config.save(out / "config.yaml")
    directory = out / "learner" / "checkpoint"
    learner = Learner(config.data["learner"], seed=0)
    learner.save(directory)
    learner.trials_done = 1
    learner.save(directory)
    flip_byte(arrays_of(directory))
    return out


def test_the_learner_refuses_a_damaged_checkpoint_in_one_line(damaged_results):
    proc = run_cli("learner", str(damaged_results / "config.yaml"), "--resume",
                   str(damaged_results / "learner"))
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert lines[0].startswith("lexlcm learner: error: ")
    assert "checksum mismatch" in lines[0] and "previous.json" in lines[0]


def test_the_learner_resumes_from_the_previous_checkpoint_when_named(damaged_results):
    from lexlcm.nodes.learner import resolve_checkpoint

    directory = damaged_results / "learner" / "checkpoint"
    assert resolve_checkpoint(damaged_results / "learner") == (directory, CURRENT)
    assert resolve_checkpoint(directory / PREVIOUS) == (directory, PREVIOUS)
    assert Learner.load(directory, name=PREVIOUS).trials_done == 0
    with pytest.raises(CheckpointError, match="no checkpoint to resume from"):
        resolve_checkpoint(damaged_results / "nowhere")


def test_run_resume_refuses_a_damaged_checkpoint_before_starting_anything(damaged_results):
    proc = run_cli("run", "--resume", str(damaged_results), "--quiet")
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert lines[0].startswith("lexlcm run: error: ") and "checksum mismatch" in lines[0]
    assert "rename it to state.json" in lines[0]
    assert not (damaged_results / "world.log").exists()  # no process was started


def test_the_caregiver_redoes_what_an_older_checkpoint_does_not_hold(tmp_path):
    """Resuming from previous.json: recorded events past the learner's state are dropped."""
    import lcm

    from lexlcm.bus.node import Node
    from lexlcm.nodes.caregiver import Caregiver

    config = load_config(None, ["lcm.url=memq://"])
    caregiver = Caregiver(config, tmp_path, node=Node("caregiver", lc=lcm.LCM("memq://"),
                                                      heartbeat_period_s=None))
    events = [{"event": "trial", "trial": 0, "n_modules": 1},
              {"event": "trial", "trial": 1, "n_modules": 1},
              {"event": "label", "count": 1},
              {"event": "label", "count": 2},
              {"event": "evaluation", "trial": 0}]
    text = "".join(json.dumps(e) + "\n" for e in events)
    (tmp_path / "events.jsonl").write_text(text)
    caregiver.status = {"last_trial_id": 1, "last_label_seq": 1}
    kept = caregiver.reconcile(events)
    assert kept == events[:3]  # label 2 (and what came after it) is done again
    assert (tmp_path / "events.jsonl").read_text().splitlines() == \
        [json.dumps(e) for e in events[:3]]
    assert (tmp_path / "events.jsonl.before-resume").read_text() == text
    # a learner that holds everything keeps everything (and the file untouched)
    caregiver.status = {"last_trial_id": 5, "last_label_seq": 9}
    assert caregiver.reconcile(events[:3]) == events[:3]
