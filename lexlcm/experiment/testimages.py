"""Test images of section 3.5 for a config, and ``lexlcm testimages``.

The views are rendered by :mod:`bullet_world.testimages` in a PyBullet client of
their own (never the training world's), from the viewpoint seed
``experiment.test_images_seed``, ``experiment.test_images_per_object`` views of each
new object, with the world's camera geometry.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from lexlcm.config.loader import load_from_args


def generate_for_config(data: dict[str, Any], path: str | Path,
                        names: list[str] | None = None, per_object: int | None = None) -> Path:
    """Render the test images a config asks for into ``path`` (.npz)."""
    from bullet_world.object_set import load_objects
    from bullet_world.testimages import generate_test_images, save_test_images

    exp = data["experiment"]
    world = dict(data["world"])
    objects = load_objects(world.pop("objects", None))
    images = generate_test_images(objects, per_object or exp["test_images_per_object"],
                                  exp["test_images_seed"],
                                  names=names or exp["new_objects"], config=world)
    return save_test_images(path, images)


def main(args) -> int:
    config = load_from_args(args)
    path = generate_for_config(config.data, args.output, args.objects, args.per_object)
    print(f"wrote {path}")
    return 0
