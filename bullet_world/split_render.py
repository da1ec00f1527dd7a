"""The camera frame rendered in two halves at once: this process draws the top, a worker the bottom.

PyBullet's CPU renderer (``ER_TINY_RENDERER``) costs most of a world step, and
in the experiment's lockstep nothing else runs while it draws. A frame drawn as
two half-height images, each with the projection matrix that maps its half of
the view onto the whole of a half-height viewport, is the whole frame but for a
rare pixel on a triangle's edge, where the half projection's rounding puts the
pixel's centre on the other side of the edge (of 86 frames of the new objects, 2
differed in one pixel each). So :class:`SplitRenderer` keeps a worker process
with a scene of its own (the same floor, object and robot, built the same way,
never simulated), puts that scene into the world's state before each frame
(every body's base pose and joint positions: what the renderer reads), and draws
the bottom half there while the world draws the top half; a world that may run
on one CPU only draws the same two halves itself (:func:`render_halves`), so that
its pixels do not depend on how many CPUs it has
(``tests/world/test_split_render.py``).

The worker is a spawned process (never a fork of a process with LCM threads);
the state and the pixels pass through shared memory, and two bytes through a
pipe per frame.
"""

from __future__ import annotations

import multiprocessing as mp
import signal
import threading
from multiprocessing import shared_memory
from typing import Any

import numpy as np
import pybullet as p

from bullet_world.bodies import build_floor, build_object, build_robot
from bullet_world.camera import draw
from bullet_world.config import WorldConfig
from bullet_world.object_set import ObjectSet
from lexlcm.bus.node import die_with_parent

__all__ = ["SplitRenderer", "half_projection", "render_halves", "render_rows",
           "scene_state"]

#: Body base pose (position 3, quaternion 4) and up to this many joint positions.
MAX_JOINTS = 32
_STATE_WIDTH = 7 + MAX_JOINTS
#: Most bodies a scene has (floor, object, robot).
MAX_BODIES = 8


def half_projection(projection_matrix: tuple[float, ...], top: bool) -> list[float]:
    """The column-major projection matrix that shows the top (or bottom) half of the
    view on a viewport of half the height: clip-space y' = 2 y - w (top) or 2 y + w."""
    m = np.asarray(projection_matrix, dtype=np.float64).reshape(4, 4).T  # row-major
    shift = np.eye(4)
    shift[1, 1] = 2.0
    shift[1, 3] = -1.0 if top else 1.0
    return (shift @ m).T.reshape(-1).tolist()


def render_rows(view: Any, config: WorldConfig, top: bool, *, client: int) -> np.ndarray:
    """The top or bottom half (``height // 2`` rows) of :func:`bullet_world.camera.render`."""
    return draw(view.width, view.height // 2, view.view_matrix,
                half_projection(view.projection_matrix, top), config, client=client)


def render_halves(view: Any, config: WorldConfig, *, client: int) -> np.ndarray:
    """The frame as :class:`SplitRenderer` draws it, both halves in this process."""
    return np.concatenate([render_rows(view, config, top=True, client=client),
                           render_rows(view, config, top=False, client=client)])


def scene_state(client: int) -> np.ndarray:
    """``(bodies, 7 + MAX_JOINTS)``: each body's base position and quaternion, then its
    joint positions (what the renderer needs to place every link)."""
    n = p.getNumBodies(physicsClientId=client)
    if n > MAX_BODIES:
        raise ValueError(f"a scene of {n} bodies; the split renderer holds {MAX_BODIES}")
    out = np.zeros((n, _STATE_WIDTH))
    for i in range(n):
        body = p.getBodyUniqueId(i, physicsClientId=client)
        position, orientation = p.getBasePositionAndOrientation(body, physicsClientId=client)
        out[i, :3], out[i, 3:7] = position, orientation
        joints = p.getNumJoints(body, physicsClientId=client)
        if joints > MAX_JOINTS:
            raise ValueError(f"body {body} has {joints} joints; the split renderer holds "
                             f"{MAX_JOINTS}")
        if joints:
            states = p.getJointStates(body, list(range(joints)), physicsClientId=client)
            out[i, 7:7 + joints] = [s[0] for s in states]
    return out


def _apply_state(state: np.ndarray, client: int) -> None:
    for i in range(p.getNumBodies(physicsClientId=client)):
        body = p.getBodyUniqueId(i, physicsClientId=client)
        p.resetBasePositionAndOrientation(body, state[i, :3].tolist(), state[i, 3:7].tolist(),
                                          physicsClientId=client)
        for j in range(p.getNumJoints(body, physicsClientId=client)):
            p.resetJointState(body, j, float(state[i, 7 + j]), physicsClientId=client)


def _worker(conn, config_values: dict[str, Any], objects: ObjectSet, state_name: str,
            pixels_name: str, width: int, height: int, world_end=None) -> None:
    """The worker's loop: ``scene`` commands rebuild, ``frame`` commands draw the bottom half.

    It ends when the world closes its end of the pipe, or dies: a forked worker first
    closes the copy of the world's end it was born with (``world_end``), which would
    keep the pipe open after the world is gone, and the kernel ends it when the world
    dies (Linux).
    """
    if world_end is not None:
        world_end.close()
    die_with_parent(signal.SIGKILL)
    config = WorldConfig.from_dict(config_values)
    client = p.connect(p.DIRECT)
    state_shm = shared_memory.SharedMemory(name=state_name)
    pixels_shm = shared_memory.SharedMemory(name=pixels_name)
    state = np.ndarray((MAX_BODIES, _STATE_WIDTH), np.float64, buffer=state_shm.buf)
    pixels = np.ndarray((height - height // 2, width, 3), np.uint8, buffer=pixels_shm.buf)
    try:
        while True:
            command = conn.recv()
            if command[0] == "scene":
                _, object_name, view_rows = command
                p.resetSimulation(physicsClientId=client)
                floor = build_floor(config, client=client)
                if object_name is not None:
                    build_object(objects[object_name], 0.0, 0.0, 0.0, client=client)
                build_robot(config, 0.0, 0.0, 0.0, floor=floor, client=client)
                conn.send(("ok",))
            elif command[0] == "frame":
                _, view = command
                _apply_state(state, client)
                pixels[:] = render_rows(view, config, top=False, client=client)
                conn.send(("ok",))
            else:
                return
    finally:
        del state, pixels
        state_shm.close()
        pixels_shm.close()
        p.disconnect(physicsClientId=client)


class SplitRenderer:
    """Renders a world's frames in two halves, the bottom one in a worker process.

    Call :meth:`rebuild` after every scene rebuild (same object, same order of
    bodies), then :meth:`render` for each frame; :meth:`close` at the end.

    Args:
        config: the world's parameters (the camera size must have an even height).
        objects: the world's object set.
    """

    def __init__(self, config: WorldConfig, objects: ObjectSet):
        if config.image_height % 2:
            raise ValueError(f"split rendering needs an even image height, got "
                             f"{config.image_height}")
        self.config = config
        width, height = config.image_width, config.image_height
        self._state_shm = shared_memory.SharedMemory(create=True,
                                                     size=MAX_BODIES * _STATE_WIDTH * 8)
        self._pixels_shm = shared_memory.SharedMemory(create=True,
                                                      size=(height // 2) * width * 3)
        self._state = np.ndarray((MAX_BODIES, _STATE_WIDTH), np.float64,
                                 buffer=self._state_shm.buf)
        self._pixels = np.ndarray((height // 2, width, 3), np.uint8, buffer=self._pixels_shm.buf)
        # a fork starts at once with this process's modules loaded (the world waits for
        # the worker before its first frame); a process with other threads spawns one
        fork = threading.active_count() == 1 and "fork" in mp.get_all_start_methods()
        ctx = mp.get_context("fork" if fork else "spawn")
        self._conn, child = ctx.Pipe()
        self._process = ctx.Process(
            target=_worker, name="lexlcm-render", daemon=True,
            args=(child, config.to_dict(), objects, self._state_shm.name, self._pixels_shm.name,
                  width, height, self._conn if fork else None))
        self._process.start()
        child.close()
        self._rebuilding = False

    def _answer(self) -> None:
        if not self._conn.poll(30.0):
            raise RuntimeError("the render worker did not answer within 30 s")
        self._conn.recv()

    def _settle(self) -> None:
        """Wait for the worker to finish a rebuild sent before."""
        if self._rebuilding:
            self._rebuilding = False
            self._answer()

    def rebuild(self, object_name: str | None) -> None:
        """The world rebuilt its scene with this object (None: floor and robot only).

        The worker rebuilds its copy while the world goes on (it settles the new
        scene's physics); the next :meth:`render` waits for it."""
        self._settle()
        self._conn.send(("scene", object_name, None))
        self._rebuilding = True

    def render(self, view: Any, client: int) -> np.ndarray:
        """The frame of ``view`` in the world's ``client``, as :func:`camera.render` draws it."""
        self._settle()
        state = scene_state(client)
        self._state[:len(state)] = state
        self._conn.send(("frame", view))
        top = render_rows(view, self.config, top=True, client=client)
        self._answer()
        return np.concatenate([top, self._pixels])

    def close(self) -> None:
        """Stop the worker and free the shared memory (idempotent)."""
        if self._process is not None:
            try:
                self._conn.send(("stop",))
            except (BrokenPipeError, OSError):
                pass
            self._process.join(5.0)
            if self._process.is_alive():
                self._process.kill()
            self._process = None
            self._conn.close()
            del self._state, self._pixels
            self._state_shm.close()
            self._state_shm.unlink()
            self._pixels_shm.close()
            self._pixels_shm.unlink()
