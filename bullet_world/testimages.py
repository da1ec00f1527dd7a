"""Test images for label association (section 3.5, Fig. 13): seeded views of every object.

The paper measured the labelling success rate on "400 sets of object images
and label (100 sets of testing data were prepared for each object) produced in
the environment of the experiment". :func:`generate_test_images` renders
``n_per_object`` views of each object of a set, each from a seeded viewpoint
(distance, bearing, object heading), with the robot camera's geometry, and
:func:`save_test_images` writes them to an ``.npz`` file (read it back with
:func:`load_test_images`, ``allow_pickle=False``).

Rendering uses its own PyBullet client, so it never touches a training
world's simulation, and its own generator, seeded by ``seed`` alone, so it
never draws from a training world's random stream.

Command line::

    python -m bullet_world.testimages --out test_images.npz --n 100 --seed 0
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pybullet as p

from bullet_world import camera as cam
from bullet_world.bodies import build_floor, build_object, rotate
from bullet_world.config import WorldConfig
from bullet_world.object_set import ObjectSet, load_objects
from lexlcm.errors import ConfigError

__all__ = ["generate_test_images", "save_test_images", "load_test_images", "main"]

#: Arrays of a test-image set, in file order.
FIELDS = ("images", "names", "labels", "roles", "distance_m", "bearing_deg", "heading_deg",
          "axis_image_deg")

_STREAM_TEST_IMAGES = 2


def generate_test_images(objects: ObjectSet | None = None, n_per_object: int = 100,
                         seed: int = 0, *, names: Sequence[str] | None = None,
                         config: WorldConfig | Mapping[str, Any] | None = None,
                         distance_range_m: tuple[float, float] | None = None,
                         settle_steps: int = 24) -> dict[str, np.ndarray]:
    """Render ``n_per_object`` seeded views of each object.

    Each view puts the object at the carpet's centre with a random heading,
    and the robot's camera (its height, pitch and field of view from
    ``config``) at a random bearing and a random distance, facing it.

    Args:
        objects: the object set (``None`` = the shipped eight).
        n_per_object: views per object.
        seed: seeds the viewpoints (nothing else is random).
        names: objects to render (default: all, in file order).
        config: world config for the camera and the scene.
        distance_range_m: robot-centre-to-object distances (default: 0.8 to 1.6 x
            the working distance).
        settle_steps: physics steps that let the object come to rest first.

    Returns:
        Arrays by name (see :data:`FIELDS`): ``images`` ``uint8 (N, H, W, 3)``,
        ``names``, ``labels``, ``roles`` (unicode), ``distance_m``,
        ``bearing_deg`` (robot around the object), ``heading_deg`` (object's axis,
        relative to the camera's heading), ``axis_image_deg`` (projected axis; nan
        for a sphere).
    """
    objects = load_objects() if objects is None else objects
    config = config if isinstance(config, WorldConfig) else WorldConfig.from_dict(config)
    if isinstance(n_per_object, bool) or not isinstance(n_per_object, int) or n_per_object < 1:
        raise ValueError(f"n_per_object must be a positive integer, got {n_per_object!r}")
    chosen = [objects[n] for n in (objects.names if names is None else names)]
    if distance_range_m is None:
        d = config.working_distance_m
        distance_range_m = (0.8 * d, 1.6 * d)
    low, high = distance_range_m
    if not 0 < low <= high:
        raise ValueError(f"distance_range_m must be (low, high) with 0 < low <= high, "
                         f"got {distance_range_m!r}")
    rng = np.random.default_rng([int(seed), _STREAM_TEST_IMAGES])
    out: dict[str, list] = {k: [] for k in FIELDS}
    client = p.connect(p.DIRECT)
    try:
        p.setPhysicsEngineParameter(fixedTimeStep=config.time_step_s,
                                    numSolverIterations=config.solver_iterations,
                                    deterministicOverlappingPairs=1, physicsClientId=client)
        for spec in chosen:
            for _ in range(n_per_object):
                distance = float(rng.uniform(low, high))
                bearing = float(rng.uniform(0.0, 2 * math.pi))
                heading = float(rng.uniform(0.0, 2 * math.pi))
                p.resetSimulation(physicsClientId=client)
                p.setGravity(0, 0, -config.gravity_m_s2, physicsClientId=client)
                build_floor(config, client=client)
                obj = build_object(spec, 0.0, 0.0, heading, client=client)
                for _ in range(settle_steps):
                    p.stepSimulation(physicsClientId=client)
                robot_yaw = bearing + math.pi
                view = cam.camera_view(config, distance * math.cos(bearing),
                                       distance * math.sin(bearing), robot_yaw, client=client)
                position, orientation = p.getBasePositionAndOrientation(obj.body,
                                                                        physicsClientId=client)
                if obj.local_axis is None:
                    axis_angle = math.nan
                else:
                    axis = rotate(orientation, obj.local_axis)
                    axis_angle = cam.axis_angle_deg(view, np.asarray(position), axis,
                                                    spec.half_length)
                out["images"].append(cam.render(view, config, client=client))
                out["names"].append(spec.name)
                out["labels"].append(spec.label)
                out["roles"].append(spec.role)
                out["distance_m"].append(distance)
                out["bearing_deg"].append(math.degrees(bearing))
                out["heading_deg"].append(
                    (math.degrees(heading - robot_yaw) + 180.0) % 360.0 - 180.0)
                out["axis_image_deg"].append(axis_angle)
    finally:
        p.disconnect(physicsClientId=client)
    return {"images": np.stack(out["images"]).astype(np.uint8),
            "names": np.array(out["names"], dtype=str),
            "labels": np.array(out["labels"], dtype=str),
            "roles": np.array(out["roles"], dtype=str),
            **{k: np.array(out[k], dtype=np.float64)
               for k in ("distance_m", "bearing_deg", "heading_deg", "axis_image_deg")}}


def save_test_images(path: str | Path, images: Mapping[str, np.ndarray]) -> Path:
    """Write a test-image set with ``np.savez_compressed`` (no object arrays)."""
    missing = [k for k in FIELDS if k not in images]
    if missing:
        raise ValueError(f"test-image set lacks {', '.join(missing)}")
    path = Path(path)
    np.savez_compressed(path, **{k: np.asarray(images[k]) for k in FIELDS})
    return path if path.suffix == ".npz" else path.with_name(path.name + ".npz")


def check_test_images(path: str | Path) -> None:
    """What :func:`load_test_images` checks of the file's form, without reading its arrays."""
    _arrays(path, read=False)


def load_test_images(path: str | Path) -> dict[str, np.ndarray]:
    """Read a test-image set written by :func:`save_test_images` (``allow_pickle=False``).

    Raises:
        ConfigError: the file is missing, not an ``.npz``, or lacks an array.
    """
    return _arrays(path, read=True)


def _arrays(path: str | Path, read: bool) -> dict[str, Any]:
    try:
        with np.load(path, allow_pickle=False) as data:
            out = {k: data[k] if read else None for k in data.files}
    except (OSError, ValueError) as e:
        raise ConfigError(f"cannot read test images: {e}", source=str(path)) from e
    missing = [k for k in FIELDS if k not in out]
    if missing:
        raise ConfigError(f"not a test-image set: no {', '.join(missing)}", source=str(path))
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: render a test-image set to an ``.npz`` file."""
    parser = argparse.ArgumentParser(prog="python -m bullet_world.testimages",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", required=True, help="output .npz file")
    parser.add_argument("--n", type=int, default=100, help="views per object (default 100)")
    parser.add_argument("--seed", type=int, default=0, help="viewpoint seed (default 0)")
    parser.add_argument("--objects", default=None, help="object YAML (default: shipped set)")
    parser.add_argument("--names", default=None, help="comma-separated object names")
    args = parser.parse_args(argv)
    try:
        objects = load_objects(args.objects)
        names = None if args.names is None else [n for n in args.names.split(",") if n]
        if names is not None:
            for n in names:
                if n not in objects:
                    raise ConfigError(f"no object {n!r} (objects: {', '.join(objects.names)})",
                                      key_path="--names")
        images = generate_test_images(objects, args.n, args.seed, names=names)
        path = save_test_images(args.out, images)
    except (ConfigError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"wrote {len(images['names'])} views of {len(set(images['names'].tolist()))} "
          f"objects to {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
