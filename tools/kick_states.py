#!/usr/bin/env python3
"""The reward of one kick per principal-axis state, as the learner sees it (section 3.2.3).

For each object, ``--trials`` seeded trials: the first frame of the trial goes
through the learner's own perception (``green_carpet`` segmentation,
``uv_histogram`` features) to get the state, then the robot kicks once and the
reward (the object's displacement in metres) is recorded under that state.
Prints, per object and state, the number of trials, the mean reward and the
range ``[min..max]``; nothing is asserted (the targets are in docs/world.md).

States: 0 and 6 = the long axis vertical in the image (along the kick), 3 =
horizontal (across the kick), 1, 2, 4, 5 in between, 7 = round (no axis).
The kicks come from :func:`bullet_world.checks.kick_rewards_by_state`, which
``lexlcm objects check`` uses with set poses.

    python tools/kick_states.py [--seed 1] [--trials 60] [--objects car box]
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from bullet_world.checks import kick_rewards_by_state
from bullet_world.world import World

DEFAULT_OBJECTS = ("car", "cylinder", "box", "ball",
                   "new_car", "new_cylinder", "new_box", "new_ball")


def format_states(name: str, rewards: dict[int, list[float]]) -> str:
    """One block of the table: ``state  n  mean  [min..max]`` per perceived state."""
    lines = [f"{name}"]
    for state in sorted(rewards):
        r = np.asarray(rewards[state])
        lines.append(f"  state {state:>2}: n {len(r):>2}  mean {r.mean():5.2f}  "
                     f"[{r.min():4.2f}..{r.max():4.2f}]  range {r.max() - r.min():4.2f}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--trials", type=int, default=60)
    parser.add_argument("--objects", nargs="+", default=list(DEFAULT_OBJECTS))
    args = parser.parse_args(argv)
    with World(seed=args.seed) as world:
        for name in args.objects:
            start = time.perf_counter()
            rewards = kick_rewards_by_state(world, name, args.trials)
            print(format_states(name, rewards)
                  + f"\n  ({time.perf_counter() - start:.1f} s wall)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
