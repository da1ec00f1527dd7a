"""A frame drawn as two halves at once (bullet_world.split_render) is the same frame."""

from __future__ import annotations

import numpy as np
import pytest

from bullet_world.split_render import half_projection
from bullet_world.world import World


def test_half_projections_map_each_half_onto_a_whole_viewport():
    # an identity projection: clip y = view y; the top half (y in [0, 1]) must cover
    # [-1, 1], the bottom half (y in [-1, 0]) too, and x, z, w stay as they were
    identity = tuple(np.eye(4).T.reshape(-1))
    top = np.asarray(half_projection(identity, True)).reshape(4, 4).T
    bottom = np.asarray(half_projection(identity, False)).reshape(4, 4).T
    for y, want in ((1.0, 1.0), (0.5, 0.0), (0.0, -1.0)):
        assert (top @ [0.3, y, 0.2, 1.0])[1] == pytest.approx(want)
    for y, want in ((0.0, 1.0), (-0.5, 0.0), (-1.0, -1.0)):
        assert (bottom @ [0.3, y, 0.2, 1.0])[1] == pytest.approx(want)
    assert list(top @ [0.3, 0.7, 0.2, 1.0])[::2] == [0.3, 0.2]


def _frames(world: World) -> list[np.ndarray]:
    """First frames and three steps of a trial of every object, a presentation, and
    (with seed 1) a frame whose halves differ from the whole in one edge pixel."""
    frames = []
    for i, name in enumerate(o.name for o in world.objects.objects):
        frames.append(world.start_trial(name, i).rgb)
        for action in (0, 1, 2):
            if not world.trial_active:
                break
            frames.append(world.step(action).rgb)
    frames.append(world.present("car", 3).rgb)
    frames.append(world.start_trial("new_ball", 60).rgb)
    return frames


#: A subprocess on one CPU: a world with split_render draws the halves itself.
_ONE_CPU = ("import os, sys, numpy as np; os.sched_setaffinity(0, [min(os.sched_getaffinity(0))]); "
            "sys.path.insert(0, {tests!r}); from test_split_render import _frames; "
            "from bullet_world.world import World; w = World({{'split_render': True}}, seed=1); "
            "assert w._split is None; np.save({out!r}, np.stack(_frames(w))); w.close()")


def test_split_frames_are_the_same_on_one_cpu_and_on_two(tmp_path):
    """The worker's halves and the halves drawn one after the other are one frame."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    if len(os.sched_getaffinity(0)) < 2:
        pytest.skip("needs two CPUs for the worker")
    out = tmp_path / "one_cpu.npy"
    subprocess.run([sys.executable, "-c", _ONE_CPU.format(tests=str(Path(__file__).parent),
                                                          out=str(out))],
                   check=True, timeout=300)
    split = World({"split_render": True}, seed=1)
    try:
        assert split._split is not None
        frames = _frames(split)
    finally:
        split.close()
    split.close()  # idempotent
    one_cpu = np.load(out)
    assert len(frames) == len(one_cpu) >= 17
    for i, (a, b) in enumerate(zip(frames, one_cpu)):
        assert np.array_equal(a, b), i


def test_split_frames_differ_from_whole_ones_in_a_rare_edge_pixel_at_most():
    """Why a world on one CPU draws the halves too: a whole frame is not always the same."""
    whole = World(seed=1)
    split = World({"split_render": True}, seed=1)
    try:
        pairs = list(zip(_frames(whole), _frames(split)))
        assert split.frames_rendered == whole.frames_rendered == len(pairs)
    finally:
        whole.close()
        split.close()
    differing = [int((a != b).any(axis=2).sum()) for a, b in pairs]
    assert max(differing) <= 2, differing
    assert 1 <= sum(d > 0 for d in differing) <= len(pairs) // 4, differing


def test_a_world_kept_on_one_cpu_draws_frames_whole(tmp_path):
    """A sweep pins each of several runs to one CPU; there a worker would only wait."""
    import os
    import subprocess
    import sys

    code = ("import os; os.sched_setaffinity(0, [min(os.sched_getaffinity(0))]); "
            "from bullet_world.world import World; "
            "w = World({'split_render': True}); print(w._split is None); w.close()")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=120).stdout.split()
    assert out[-1] == "True"
    if len(os.sched_getaffinity(0)) >= 2:
        world = World({"split_render": True})
        try:
            assert world._split is not None
        finally:
            world.close()


@pytest.mark.parametrize("start", ["fork", "spawn"])
def test_the_render_worker_ends_when_its_world_is_killed(start):
    """A world killed with SIGKILL leaves no worker behind, forked or spawned (a forked
    one was born holding the world's end of their pipe, which then never closed)."""
    import os
    import signal
    import subprocess
    import sys
    import time

    from processes import alive

    if len(os.sched_getaffinity(0)) < 2:
        pytest.fail("this test needs two CPUs (the world splits frames only with two)")
    # a second thread makes the world spawn its worker instead of forking it
    code = ("import threading, time, sys; "
            + ("threading.Thread(target=time.sleep, args=(60,), daemon=True).start(); "
               if start == "spawn" else "")
            + "from bullet_world.world import World; w = World({'split_render': True}); "
              "w.start_trial('ball', 0); print(w._split._process.pid, flush=True); "
              "time.sleep(60)")
    world = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        worker = int(world.stdout.readline())
        os.kill(world.pid, signal.SIGKILL)
        world.wait(10)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and alive(worker):
            time.sleep(0.05)
        assert not alive(worker)
    finally:
        world.kill()
