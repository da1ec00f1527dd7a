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


def test_split_frames_equal_whole_frames_pixel_for_pixel():
    whole = World(seed=4)
    split = World({"split_render": True}, seed=4)
    try:
        frames = 0
        names = [o.name for o in whole.objects.objects]
        for i, name in enumerate(names):
            a = whole.start_trial(name, i).rgb
            b = split.start_trial(name, i).rgb
            assert np.array_equal(a, b), name
            for action in (0, 1, 2):
                if not whole.trial_active:
                    break
                a = whole.step(action).rgb
                b = split.step(action).rgb
                assert np.array_equal(a, b), (name, action)
                frames += 1
        a = whole.present("car", 3).rgb
        assert np.array_equal(a, split.present("car", 3).rgb)
        assert frames >= 16 and split.frames_rendered == whole.frames_rendered
    finally:
        whole.close()
        split.close()
    split.close()  # idempotent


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
