"""Test images of section 3.5 for a config, and ``lexlcm testimages``.

The views are rendered by :mod:`bullet_world.testimages` in a PyBullet client of
their own (never the training world's), from the viewpoint seed
``experiment.test_images_seed``, ``experiment.test_images_per_object`` views of each
new object, with the world's camera geometry.

The same object set, world settings and seed always give the same images, so
:func:`cached_test_images` renders them once per machine and keeps them in a cache
directory (``$LEXLCM_CACHE_DIR``, else ``$XDG_CACHE_HOME/lexlcm``, else
``~/.cache/lexlcm``) under a digest of everything that decides them.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from pathlib import Path
from typing import Any

from lexlcm.config.loader import load_from_args

#: Changes whenever the rendering of test images changes in a way the key cannot see.
CACHE_FORMAT = 1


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


def cache_dir() -> Path:
    """Where lexlcm keeps what it can compute again (rendered test images)."""
    given = os.environ.get("LEXLCM_CACHE_DIR")
    if given:
        return Path(given)
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "lexlcm"


def test_images_key(data: dict[str, Any]) -> str:
    """Digest of what decides a config's test images: the object set's file, every world
    setting, the views' seed, count and objects, the PyBullet build and the way frames
    are made (``bullet_world.camera.RENDERING``)."""
    import pybullet

    from bullet_world.camera import RENDERING
    from bullet_world.object_set import DEFAULT_OBJECTS_PATH

    exp = data["experiment"]
    world = dict(data["world"])
    objects_file = Path(world.pop("objects", None) or DEFAULT_OBJECTS_PATH)
    h = hashlib.blake2b(digest_size=16)
    h.update(json.dumps({"format": CACHE_FORMAT, "world": world,
                         "seed": exp["test_images_seed"],
                         "per_object": exp["test_images_per_object"],
                         "names": list(exp["new_objects"]),
                         "pybullet": pybullet.getAPIVersion(), "rendering": RENDERING},
                        sort_keys=True, default=str).encode())
    h.update(objects_file.read_bytes())
    return h.hexdigest()


def cached_test_images(data: dict[str, Any], path: str | Path) -> Path:
    """Write a config's test images to ``path``, from the cache when it holds them.

    A miss renders them (:func:`generate_for_config`) and stores them in the
    cache first, by an atomic rename, so runs at once never see half a file.
    """
    path = Path(path)
    cached = cache_dir() / "test_images" / f"{test_images_key(data)}.npz"
    if not cached.exists():
        cached.parent.mkdir(parents=True, exist_ok=True)
        tmp = cached.with_name(f".{cached.stem}.{os.getpid()}.npz")
        try:
            generate_for_config(data, tmp)
            os.replace(tmp, cached)
        finally:
            tmp.unlink(missing_ok=True)
    shutil.copyfile(cached, path)
    return path


def main(args) -> int:
    config = load_from_args(args)
    path = generate_for_config(config.data, args.output, args.objects, args.per_object)
    print(f"wrote {path}")
    return 0
