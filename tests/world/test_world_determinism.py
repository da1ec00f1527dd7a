"""Acceptance: the same seed and the same actions give bit-identical results in two processes."""

import subprocess
import sys
import textwrap

import numpy as np

from bullet_world import World

SCRIPT = textwrap.dedent("""
    import hashlib
    from bullet_world import World
    digest = hashlib.sha256()
    def add(*values):
        for v in values:
            digest.update(repr(v).encode() if not isinstance(v, float) else v.hex().encode())
    with World(seed=1234) as world:
        for name, index, actions in (("car", 0, [1, 2, 0, 0]), ("box", 5, [0, 0, 2, 0]),
                                     ("ball", 2, [2, 0])):
            obs = world.start_trial(name, index)
            digest.update(obs.rgb.tobytes())
            for action in actions:
                out = world.step(action)
                add(out.reward, out.displacement_m, out.object_lost, out.kicks, out.steps,
                    out.trial_done, out.reason, out.sim_time_s)
                digest.update(out.rgb.tobytes())
                gt = world.ground_truth()
                add(*gt.object_position, *gt.object_orientation, *gt.robot_pose)
                if out.trial_done:
                    break
        obs = world.present("new_car", 3)
        digest.update(obs.rgb.tobytes())
    print(digest.hexdigest())
""")


def _run() -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", SCRIPT], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def test_two_processes_give_bit_identical_steps():
    first, second = _run(), _run()
    out_a, err_a = first.communicate(timeout=300)
    out_b, err_b = second.communicate(timeout=300)
    assert first.returncode == 0, err_a
    assert second.returncode == 0, err_b
    digest_a, digest_b = out_a.split()[-1], out_b.split()[-1]
    assert len(digest_a) == 64
    assert digest_a == digest_b


def test_different_seeds_give_different_trials():
    frames = []
    for seed in (1, 2):
        with World(seed=seed) as world:
            frames.append(world.start_trial("car", 0).rgb)
    assert not np.array_equal(frames[0], frames[1])
