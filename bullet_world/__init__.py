"""The PyBullet world: the simulated twin of the paper's experiment, on the LCM channel contract.

``bullet_world.config`` and ``bullet_world.object_set`` are plain Python (YAML and
numbers), so the config checker and the caregiver can read them without loading
PyBullet; the simulator (``bullet_world.world``) is imported on first use of one of
its names here.
"""

from bullet_world.config import WORLD_PARAMS, WorldConfig
from bullet_world.object_set import DEFAULT_OBJECTS_PATH, ObjectSet, ObjectSpec, load_objects

_WORLD_NAMES = ("ACTION_ANTICLOCKWISE", "ACTION_CLOCKWISE", "ACTION_KICK", "ACTION_NAMES",
                "N_ACTIONS", "GroundTruth", "Observation", "StepOutcome", "World")

__all__ = [
    "WORLD_PARAMS", "WorldConfig",
    "DEFAULT_OBJECTS_PATH", "ObjectSet", "ObjectSpec", "load_objects", *_WORLD_NAMES,
]


def __getattr__(name: str):
    if name in _WORLD_NAMES:
        from bullet_world import world

        return getattr(world, name)
    raise AttributeError(f"module 'bullet_world' has no attribute {name!r}")
