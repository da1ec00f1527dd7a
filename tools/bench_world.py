"""Benchmark of the PyBullet world: physics and rendering speed, a typical trial, the kick table.

Prints figures; asserts nothing (speed depends on the machine and its load).

    python tools/bench_world.py [--seed 0] [--trials 12]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import pybullet as p

from bullet_world import World
from bullet_world.kicktable import format_kick_table, kick_table


def physics_steps_per_second(world: World, n: int = 2400) -> float:
    """Raw ``stepSimulation`` rate with the robot and one object in the scene."""
    world.start_trial("car", 0)
    start = time.perf_counter()
    for _ in range(n):
        p.stepSimulation(physicsClientId=world.client)
    return n / (time.perf_counter() - start)


def frames_per_second(world: World, n: int = 100) -> float:
    """Rate of ``World.render`` (tiny renderer, 320 x 240, no shadows)."""
    world.start_trial("car", 0)
    start = time.perf_counter()
    for _ in range(n):
        world.render()
    return n / (time.perf_counter() - start)


def typical_trials(world: World, n_trials: int, seed: int) -> dict[str, float]:
    """Trials of the four training objects with random actions, as the learner starts."""
    rng = np.random.default_rng(seed)
    names = [o.name for o in world.objects.with_role("training")]
    sim0, frames0 = world.sim_time_s, world.frames_rendered
    steps = 0
    start = time.perf_counter()
    for k in range(n_trials):
        world.start_trial(names[k % len(names)], k)
        while True:
            steps += 1
            if world.step(int(rng.integers(world.n_actions))).trial_done:
                break
    wall = time.perf_counter() - start
    sim = world.sim_time_s - sim0
    return {"trials": n_trials, "actions": steps, "wall_s": wall, "sim_s": sim,
            "frames": world.frames_rendered - frames0,
            "sim_per_wall": sim / wall, "wall_per_action_ms": 1000 * wall / steps}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--trials", type=int, default=12)
    args = parser.parse_args()
    with World(seed=args.seed) as world:
        sps = physics_steps_per_second(world)
        fps = frames_per_second(world)
        trial = typical_trials(world, args.trials, args.seed)
        dt = world.config.time_step_s
    print(f"physics steps per second : {sps:9.0f}  ({sps * dt:.1f}x real time at "
          f"{1 / dt:.0f} Hz, robot + car)")
    print(f"frames per second        : {fps:9.1f}  (320x240, ER_TINY_RENDERER, no shadows)")
    print(f"typical trials           : {trial['trials']} trials, {trial['actions']} actions, "
          f"{trial['frames']} frames, {trial['sim_s']:.1f} s simulated in "
          f"{trial['wall_s']:.2f} s wall")
    print(f"simulated s per wall s   : {trial['sim_per_wall']:9.1f}  "
          f"({trial['wall_per_action_ms']:.0f} ms wall per action)")
    start = time.perf_counter()
    rows = kick_table(seed=args.seed)
    print(f"\nkick table (one kick from the working distance; {time.perf_counter() - start:.2f} s)")
    print(format_kick_table(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
