"""The kick table: how far one kick sends each object along and across its principal axis.

The physical check behind the paper's task (section 3.1, objects with
different rolling preferences): a ball rolls whichever way it is kicked, a box
slides a little, a cylinder lying on its side rolls when kicked on its side and
slides when kicked on a cap, a car rolls when kicked from behind and slides
when kicked from the side. Used by ``tests/world`` and ``tools/bench_world.py``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from bullet_world.object_set import ObjectSet
from bullet_world.world import ACTION_KICK, World

__all__ = ["KickRow", "kick_table", "format_kick_table"]


@dataclass(frozen=True)
class KickRow:
    """One object's displacement after one kick from the working distance.

    Attributes:
        name, label, shape: the object.
        along_m: displacement when the kick pushes along its long axis (axis
            parallel to the robot's heading; a cap, the car's rear).
        across_m: displacement when the kick pushes across it (a side).
        along_reward, across_reward: the rewards of those two kicks.
    """

    name: str
    label: str
    shape: str
    along_m: float
    across_m: float
    along_reward: float
    across_reward: float


def kick_table(objects: ObjectSet | None = None, config: Any = None, seed: int = 0,
               trial_index: int = 0) -> list[KickRow]:
    """Kick every object once along and once across its axis, from the same trial start.

    Args:
        objects: the object set (``None`` = the shipped eight).
        config: world config (mapping or WorldConfig; ``None`` = defaults).
        seed: world seed.
        trial_index: which trial's start position to use.
    """
    rows = []
    with World(config, objects, seed) as world:
        for spec in world.objects:
            results = []
            for relative_yaw_deg in (0.0, 90.0):
                world.start_trial(spec.name, trial_index, relative_yaw_deg=relative_yaw_deg)
                results.append(world.step(ACTION_KICK))
            rows.append(KickRow(name=spec.name, label=spec.label, shape=spec.shape,
                                along_m=results[0].displacement_m,
                                across_m=results[1].displacement_m,
                                along_reward=results[0].reward,
                                across_reward=results[1].reward))
    return rows


def format_kick_table(rows: list[KickRow]) -> str:
    """A plain-text table of :func:`kick_table`'s rows."""
    lines = [f"{'object':<14}{'shape':<10}{'along [m]':>10}{'across [m]':>12}"
             f"{'along/across':>14}",
             "-" * 60]
    for r in rows:
        ratio = r.along_m / r.across_m if r.across_m > 0 else float("inf")
        lines.append(f"{r.name:<14}{r.shape:<10}{r.along_m:>10.2f}{r.across_m:>12.2f}"
                     f"{ratio:>14.2f}")
    return "\n".join(lines)
