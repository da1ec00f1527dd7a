"""The PyBullet world as the robot's body for the hardware driver in the loop (``run.world: hil``).

:class:`SimulatedRobot` moves the world's robot the way the kicker's firmware
moves the real one (docs/hardware.md, "Serial protocol"): a motion command
starts a motion (a kick, a circle about the point ahead, a base move), which
then runs in the physics as the camera asks for frames; a stop halts it where
it is. Physics advances only in :meth:`SimulatedRobot.advance`, one camera
frame period at a time, so the driver's camera sees the motion and the
object's roll frame by frame, and decides by itself when the object is at rest.

What the robot knows is what the real one knows: its own pose (odometry) and,
for a kick, a range reading to the object in front (a bumper sensor). The
object's pose is the world's business; the driver gets pixels only.

The experimenter's hands: :meth:`SimulatedRobot.place` puts an object in front
of the robot for a trial or a presentation, at the pose the PyBullet world
itself would draw for it (``World._place``, seeded by ``(seed, index)``), so
the two worlds start every trial the same way.

It drives the world's own scene, physics step and renderer (``World``'s
helpers, of this package), so the bodies, the physics and the pixels are the
PyBullet world's exactly; only who decides the motions differs. Every
PyBullet call is made under one lock, from whichever thread calls (the
firmware emulator's, for a stop, or the driver's).
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable, Iterator

import pybullet as p

from bullet_world.bodies import build_robot
from bullet_world.world import _STREAM_PRESENT, _STREAM_TRIAL, Strike, World, _wrap

__all__ = ["SimulatedRobot", "Motion"]

#: A motion: one physics step per ``next()``; it ends when the iterator does.
Motion = Iterator[None]


class SimulatedRobot:
    """The world's robot, moved by motion commands instead of by trial actions.

    Args:
        world: the PyBullet world (its scene, physics and camera); closed by :meth:`close`.

    Attributes:
        motions: every motion started, as ``(kind, args)``, in order (for tests).
        stops: how many motions were cut short by :meth:`stop`.
    """

    def __init__(self, world: World):
        self.world = world
        self.motions: list[tuple[str, tuple[float, ...]]] = []
        self.stops = 0
        self._motion: Motion | None = None
        self._lock = threading.RLock()
        if world._robot is None:
            # before the first object is placed the camera sees the empty carpet
            world._reset_scene()
            world._robot = build_robot(world.config, 0.0, 0.0, 0.0, floor=world._floor,
                                       client=world.client)
            if world._split is not None:
                world._split.rebuild(None)

    # ------------------------------------------------------------------ the firmware's side

    @property
    def moving(self) -> bool:
        """A motion is running."""
        with self._lock:
            return self._motion is not None

    def kick(self, speed_pct: float) -> None:
        """Start a kick: close in to the object (range reading), strike, arms back, back off."""
        self._start("kick", (speed_pct,), self._kick(speed_pct))

    def circle(self, angle_deg: float, radius_m: float) -> None:
        """Start a move of ``angle_deg`` (anticlockwise > 0) about the point ``radius_m`` ahead."""
        self._start("circle", (angle_deg, radius_m), self._circle(angle_deg, radius_m))

    def move(self, x_m: float, y_m: float, yaw_deg: float) -> None:
        """Start a base move by ``(x_m, y_m)`` in the robot frame and a turn by ``yaw_deg``."""
        self._start("move", (x_m, y_m, yaw_deg), self._move(x_m, y_m, yaw_deg))

    def stop(self) -> None:
        """Stop every motor now: the base holds where it is, the arms stop."""
        with self._lock:
            if self._motion is None:
                return
            self._motion.close()
            self._motion = None
            self.stops += 1
            self._hold()

    def advance(self, seconds: float) -> None:
        """Run the physics for ``seconds`` (whole physics steps), and the motion in it."""
        with self._lock:
            for _ in range(max(1, round(seconds / self.world.config.time_step_s))):
                if self._motion is None:
                    self.world._simulate(1)
                    continue
                try:
                    next(self._motion)
                except StopIteration:
                    self._motion = None
                    self.world._simulate(1)

    # ------------------------------------------------------------------ the camera's side

    def render(self):
        """The robot camera's frame now, ``uint8`` RGB ``(height, width, 3)``."""
        with self._lock:
            return self.world.render()

    # ------------------------------------------------------------------ the experimenter's side

    def place(self, object_name: str, index: int, *, trial: bool) -> None:
        """Put ``object_name`` in front of the robot, as the PyBullet world does for trial
        (or presentation) ``index``; a running motion is dropped with the old scene.

        Raises:
            KeyError: not an object of the world's set.
            ValueError: a negative index.
        """
        with self._lock:
            if object_name not in self.world.objects:
                raise KeyError(object_name)
            if self._motion is not None:
                self._motion.close()
                self._motion = None
            self.world._place(object_name, int(index), _STREAM_TRIAL if trial else _STREAM_PRESENT,
                              None)

    def close(self) -> None:
        with self._lock:
            self.world.close()

    # ------------------------------------------------------------------ motions

    def _start(self, kind: str, args: tuple[float, ...], motion: Motion) -> None:
        with self._lock:
            if self._motion is not None:
                motion.close()
                raise RuntimeError(f"a motion is running; {kind} refused")
            if self.world._robot is None:
                motion.close()
                raise RuntimeError(f"no robot in the scene; {kind} refused")
            self.motions.append((kind, args))
            self._motion = motion

    def _hold(self) -> None:
        w = self.world
        w._set_base_target(*w._robot_pose())
        for j in w._robot.arm_joints:
            p.setJointMotorControl2(w._robot.body, j, p.VELOCITY_CONTROL, targetVelocity=0.0,
                                    force=w.config.kick_arm_torque_nm, physicsClientId=w.client)

    def _steps(self, n: int) -> Motion:
        for _ in range(n):
            self.world._simulate(1)
            yield

    def _follow(self, path: Callable[[float], tuple[float, float, float]], duration_s: float,
                settle_s: float = 0.1) -> Motion:
        """World._follow, one physics step at a time."""
        w = self.world
        dt = w.config.time_step_s
        n = max(1, math.ceil(duration_s / dt))
        for i in range(1, n + 1):
            w._set_base_target(*path(i / n))
            w._simulate(1)
            yield
        yield from self._steps(max(1, round(settle_s / dt)))

    def _drive(self, x: float, y: float, yaw: float, settle_s: float = 0.1) -> Motion:
        """World._drive_to: a straight line to ``(x, y)`` turning to ``yaw`` on the way."""
        cfg = self.world.config
        x0, y0, yaw0 = self.world._robot_pose()
        turn = _wrap(yaw - yaw0)
        distance = math.hypot(x - x0, y - y0)
        if distance < 0.002 and abs(turn) < math.radians(0.5):
            yield from self._steps(1)
            return
        duration = max(distance / cfg.robot_speed_m_s,
                       abs(math.degrees(turn)) / cfg.robot_turn_rate_deg_s)
        yield from self._follow(lambda s: (x0 + s * (x - x0), y0 + s * (y - y0), yaw0 + s * turn),
                                duration, settle_s)

    def _move(self, x_m: float, y_m: float, yaw_deg: float) -> Motion:
        x0, y0, yaw0 = self.world._robot_pose()
        c, s = math.cos(yaw0), math.sin(yaw0)
        yield from self._drive(x0 + c * x_m - s * y_m, y0 + s * x_m + c * y_m,
                               yaw0 + math.radians(yaw_deg))

    def _circle(self, angle_deg: float, radius_m: float) -> Motion:
        """On a circle about the point ``radius_m`` ahead, turning to keep facing it."""
        cfg = self.world.config
        x0, y0, yaw0 = self.world._robot_pose()
        px, py = x0 + radius_m * math.cos(yaw0), y0 + radius_m * math.sin(yaw0)
        bearing0 = yaw0 + math.pi  # of the robot, seen from the pivot
        sweep = math.radians(angle_deg)

        def path(s: float) -> tuple[float, float, float]:
            bearing = bearing0 + s * sweep
            return (px + radius_m * math.cos(bearing), py + radius_m * math.sin(bearing),
                    yaw0 + s * sweep)

        duration = max(abs(sweep) * radius_m / cfg.robot_speed_m_s,
                       abs(angle_deg) / cfg.robot_turn_rate_deg_s)
        yield from self._follow(path, duration)

    def _range_ahead(self) -> float | None:
        """The bumper's range reading: closest distance from the robot to the object."""
        w = self.world
        if w._object is None:
            return None
        points = p.getClosestPoints(w._robot.body, w._object.body, 1.0,
                                    physicsClientId=w.client)
        return min(pt[8] for pt in points) if points else None

    def _kick(self, speed_pct: float) -> Motion:
        """World._kick's strike, without its aim error and its wait for the object to rest.

        The firmware closes in on its range reading until the object is
        ``kick_gap_m`` from the folded arms (so a strike starts at the same
        short distance whatever the object), swings both arms at
        ``speed_pct`` of ``kick_arm_speed_rad_s``, brings them back, and backs
        off to where it started: a kick leaves the base where it was, as the
        serial protocol's ``K`` says.
        """
        w = self.world
        cfg = w.config
        dt = cfg.time_step_s
        start = w._robot_pose()
        gap = self._range_ahead() if cfg.kick_gap_m is not None else None
        advance = 0.0 if gap is None else gap - cfg.kick_gap_m
        if advance > 0.002:
            x0, y0, yaw = start
            dx, dy = advance * math.cos(yaw), advance * math.sin(yaw)
            yield from self._follow(lambda s: (x0 + s * dx, y0 + s * dy, yaw),
                                    advance / cfg.robot_speed_m_s, settle_s=0.02)
        strike = Strike(w, cfg.kick_arm_speed_rad_s * float(speed_pct) / 100.0)
        # World._kick's strike; an arm blocked by a heavy object gives up after a second
        for _ in range(round(1.0 / dt)):
            w._simulate(1)
            yield
            if strike.after_step():
                break
        strike.finish()
        yield from self._steps(strike.return_steps)
        if advance > 0.002:
            yield from self._drive(*start)
