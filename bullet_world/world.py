"""The simulated twin of the paper's experiment (section 3): robot, kicker, camera, objects.

:class:`World` is a pure simulation driven in lockstep: each call runs the
physics (as fast as it goes, no sleeps) until the action is over and returns
the result. A thin LCM node maps requests to :meth:`World.start_trial`,
:meth:`World.present` and :meth:`World.step`, and publishes what they return.

The learner sees only pixels: observations and step outcomes carry the camera
frame, and the reward and the "object lost" flag that the paper's experimenter
(or the ground truth here) provides. :meth:`World.ground_truth` is for tests
and tools only.

One trial (section 3.3):

* :meth:`World.start_trial` rebuilds the scene, puts the object at a pose drawn
  from a generator seeded by ``(seed, trial_index)`` alone, and the robot at
  the working distance facing it, and returns the first frame.
* :meth:`World.step` performs one action of Fig. 10b: ``0`` kick forward,
  ``1`` move clockwise around the object, ``2`` anticlockwise (seen from
  above). After it, unless the object is lost, the robot drives back to face
  the object at the working distance. Reward = ``reward_scale`` x the object's
  displacement on the floor in metres.
* The trial ends after ``max_kicks`` kicks, when the object is lost (its
  centre beyond the carpet, or outside the camera frame once it has come to
  rest), or after ``max_steps`` actions.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import pybullet as p

from bullet_world import camera as cam
from bullet_world.bodies import (BASE_Z, ObjectBody, RobotBody, build_floor, build_object,
                                 build_robot, quat_from_yaw, rotate, yaw_of)
from bullet_world.config import WorldConfig
from bullet_world.object_set import ObjectSet, load_objects

__all__ = ["ACTION_KICK", "ACTION_CLOCKWISE", "ACTION_ANTICLOCKWISE", "ACTION_NAMES",
           "N_ACTIONS", "Observation", "StepOutcome", "GroundTruth", "Strike", "World"]

ACTION_KICK = 0
ACTION_CLOCKWISE = 1
ACTION_ANTICLOCKWISE = 2
#: Action names by action int (Fig. 10b).
ACTION_NAMES = ("kick", "clockwise", "anticlockwise")
N_ACTIONS = len(ACTION_NAMES)

#: Why a trial ended (``StepOutcome.reason``).
REASON_KICKS = "kicks"
REASON_OFF_CARPET = "off_carpet"
REASON_OUT_OF_VIEW = "out_of_view"
REASON_STEP_LIMIT = "step_limit"

# Streams of the seed sequence: trials and presentations draw from different ones.
_STREAM_TRIAL = 0
_STREAM_PRESENT = 1
_STREAM_AIM = 3  # 2 is the test images' (bullet_world.testimages)


@dataclass(frozen=True)
class Observation:
    """The first frame of a trial or of a presentation.

    Attributes:
        rgb: ``uint8`` camera frame, shape ``(height, width, 3)``.
        object_name: the object in front of the robot.
        index: the trial index (``kind == "trial"``) or presentation index.
        kind: ``"trial"`` or ``"present"``.
        sim_time_s: simulated time since the world was made.
    """

    rgb: np.ndarray
    object_name: str
    index: int
    kind: str
    sim_time_s: float


@dataclass(frozen=True)
class StepOutcome:
    """What one action did.

    Attributes:
        action: the action performed (0 kick, 1 clockwise, 2 anticlockwise).
        reward: ``reward_scale * displacement_m``.
        displacement_m: distance the object's centre moved on the floor.
        object_lost: the object left the carpet or the camera's view.
        kicks: kicks so far in this trial.
        steps: actions so far in this trial.
        trial_done: the trial is over (no more steps).
        reason: why it ended (``kicks``, ``off_carpet``, ``out_of_view``,
            ``step_limit``), ``None`` while it goes on.
        rgb: the camera frame after the action; ``None`` when the object was lost and
            the step was asked for no frame then (``frame_when_lost=False``).
        sim_time_s: simulated time since the world was made.
    """

    action: int
    reward: float
    displacement_m: float
    object_lost: bool
    kicks: int
    steps: int
    trial_done: bool
    reason: str | None
    rgb: np.ndarray
    sim_time_s: float


@dataclass(frozen=True)
class GroundTruth:
    """Simulator state, for tests and tools (never for the learner).

    Attributes:
        object_name: the object in the scene.
        object_position: its centre, world frame, metres.
        object_orientation: its orientation quaternion ``(x, y, z, w)``.
        object_axis: unit vector of its long axis, world frame (``None`` for a sphere).
        object_heading_deg: heading of the long axis on the floor, degrees.
        robot_pose: ``(x, y, yaw_deg)`` of the robot's base.
        relative_axis_deg: angle between the object's long axis and the robot's
            heading, folded into ``[0, 90]`` (0 = a kick pushes along the axis,
            90 = across it); nan for a sphere.
        on_carpet: the object's centre is on the carpet.
        in_view: its centre projects inside the camera frame.
        axis_image_deg: its long axis projected into the image, perception's
            convention (0 = horizontal, counter-clockwise positive, ``[-90, 90)``);
            nan for a sphere.
        centroid_px: its centre projected into the image ``(x, y)``.
        camera: the camera's view.
    """

    object_name: str
    object_position: tuple[float, float, float]
    object_orientation: tuple[float, float, float, float]
    object_axis: tuple[float, float, float] | None
    object_heading_deg: float
    robot_pose: tuple[float, float, float]
    relative_axis_deg: float
    on_carpet: bool
    in_view: bool
    axis_image_deg: float
    centroid_px: tuple[float, float]
    camera: cam.CameraView


@dataclass
class _Trial:
    object_name: str
    index: int
    kicks: int = 0
    steps: int = 0
    done: bool = False
    reason: str | None = None
    max_kicks: int = 5
    max_steps: int = 30
    aim: np.random.Generator | None = None


def _resist(resistance: tuple[int, float, float, float], client: int) -> None:
    """Rolling resistance: a force ``rolling_friction * m * g`` against the object's motion
    (``resistance`` from :meth:`World._resistance`).

    Bullet's own rolling friction clamps the resisting torque about two floor axes
    fixed in the world, so a rolling object stops up to twice as soon when it rolls
    diagonally to them; this force is the same in every direction. It never reverses
    the motion within a step. For a sliding object it is a small addition to Coulomb
    friction (0.03 against 0.48).
    """
    body, mass, limit, dt = resistance
    (vx, vy, _), _ = p.getBaseVelocity(body, physicsClientId=client)
    speed = math.hypot(vx, vy)
    if speed < 1e-6:
        return
    force = min(limit, mass * speed / dt)
    position, _ = p.getBasePositionAndOrientation(body, physicsClientId=client)
    p.applyExternalForce(body, -1, [-force * vx / speed, -force * vy / speed, 0.0], position,
                         p.WORLD_FRAME, physicsClientId=client)


def _wrap(angle: float) -> float:
    """An angle in radians wrapped into ``[-pi, pi)``."""
    return (angle + math.pi) % (2 * math.pi) - math.pi


class Strike:
    """Both arms of the world's robot swinging forward at ``speed`` (rad/s), velocity
    controlled with a bounded torque, so the impulse the object receives comes from the
    arms hitting it.

    Call :meth:`after_step` after each physics step: an arm retracts at the end of its
    short swing (a strike, not a shove), or, if ``kick_release_s`` is set, once it has
    been apart from the object that long. Retracting at the first loss of contact cut
    the strike short: the fingers bounce off for a step right after touching.
    """

    def __init__(self, world: World, speed: float):
        cfg, self._robot, self._client = world.config, world._robot, world.client
        self._cfg = cfg
        for j in self._robot.arm_joints:
            p.setJointMotorControl2(self._robot.body, j, p.VELOCITY_CONTROL,
                                    targetVelocity=speed, force=cfg.kick_arm_torque_nm,
                                    physicsClientId=self._client)
        dt = cfg.time_step_s
        self._swing_end = math.radians(cfg.kick_angle_deg)
        self.swinging = set(self._robot.arm_joints)
        self._touched: set[int] = set()
        self._apart = {j: 0 for j in self._robot.arm_joints}
        self._release = None if cfg.kick_release_s is None else \
            max(1, round(cfg.kick_release_s / dt))
        self._object = world._object.body if world._object is not None else None
        #: physics steps the retracted arms need to come back to rest
        self.return_steps = math.ceil(self._swing_end / cfg.kick_return_speed_rad_s / dt) + 1

    def retract(self, j: int) -> None:
        p.setJointMotorControl2(self._robot.body, j, p.POSITION_CONTROL, targetPosition=0.0,
                                force=self._cfg.kick_arm_torque_nm,
                                maxVelocity=self._cfg.kick_return_speed_rad_s,
                                physicsClientId=self._client)
        self.swinging.discard(j)

    def after_step(self) -> bool:
        """Contacts and angles after one physics step; True once every arm retracts."""
        robot, c = self._robot, self._client
        for j in sorted(self.swinging):
            if self._object is not None and p.getContactPoints(
                    robot.body, self._object, linkIndexA=j, physicsClientId=c):
                self._touched.add(j)
                self._apart[j] = 0
            elif j in self._touched:
                self._apart[j] += 1
            angle = p.getJointState(robot.body, j, physicsClientId=c)[0]
            if angle >= self._swing_end or (self._release is not None
                                            and self._apart[j] >= self._release):
                self.retract(j)
        return not self.swinging

    def finish(self) -> None:
        """Retract the arms still swinging (blocked ones give up)."""
        for j in sorted(self.swinging):
            self.retract(j)


class World:
    """The PyBullet world in its own DIRECT client (headless, tiny renderer).

    Methods are called in this order by the node: :meth:`start_trial`, then
    :meth:`step` until ``trial_done``; :meth:`present` (a caregiver showing an
    object, no trial) and :meth:`render` at any time; :meth:`close` at the end.
    The same seed and the same calls give bit-identical results, in any
    process: every trial rebuilds the scene from nothing.

    Args:
        config: world parameters (a mapping is validated, see
            :data:`bullet_world.config.WORLD_PARAMS`); ``None`` for defaults.
        objects: the object set; ``None`` for the shipped eight.
        seed: world seed; with the trial index it decides each trial's start pose.
        config_source: file the config came from, for error messages.
    """

    def __init__(self, config: WorldConfig | Mapping[str, Any] | None = None,
                 objects: ObjectSet | None = None, seed: int = 0, *,
                 config_source: str | None = None):
        if isinstance(config, WorldConfig):
            self.config = config
        else:
            self.config = WorldConfig.from_dict(config, source=config_source)
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
        self.objects = load_objects() if objects is None else objects
        self.seed = int(seed)
        self.client = p.connect(p.DIRECT)
        self._split = None
        self._resistance_of: Any = None
        self._resistance_values: tuple[int, float, float, float] | None = None
        # a second core to draw on: this process may run on two CPUs or more (a sweep
        # that runs one experiment per core pins each to one, and then it would not pay:
        # render() draws the same two halves itself)
        if self.config.split_render and len(os.sched_getaffinity(0)) >= 2:
            from bullet_world.split_render import SplitRenderer

            self._split = SplitRenderer(self.config, self.objects)
        self._physics_steps = 0
        self._frames = 0
        self._object: ObjectBody | None = None
        self._robot: RobotBody | None = None
        self._floor = -1
        self._trial: _Trial | None = None
        self._scenes = 0  # scenes built: with the physics steps, what a prepared trial checks
        self._prepared: tuple[tuple, np.ndarray, tuple[int, int]] | None = None
        self._reset_scene()

    # ------------------------------------------------------------------ lifecycle

    def close(self) -> None:
        """Disconnect the physics client and stop the render worker (idempotent)."""
        if self._split is not None:
            self._split.close()
            self._split = None
        if self.client is not None and self.client >= 0:
            if p.isConnected(physicsClientId=self.client):
                p.disconnect(physicsClientId=self.client)
            self.client = -1

    def __enter__(self) -> "World":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ properties

    @property
    def n_actions(self) -> int:
        """Number of actions (3, Fig. 10b)."""
        return N_ACTIONS

    @property
    def sim_time_s(self) -> float:
        """Simulated seconds since the world was made."""
        return self._physics_steps * self.config.time_step_s

    @property
    def physics_steps(self) -> int:
        """Physics steps run since the world was made."""
        return self._physics_steps

    @property
    def frames_rendered(self) -> int:
        """Frames rendered since the world was made."""
        return self._frames

    @property
    def trial_active(self) -> bool:
        """A trial has started and is not done."""
        return self._trial is not None and not self._trial.done

    # ------------------------------------------------------------------ public API

    def start_trial(self, object_name: str, trial_index: int, *,
                    relative_yaw_deg: float | None = None, max_kicks: int | None = None,
                    max_steps: int | None = None) -> Observation:
        """Begin a trial with one object; returns the first frame.

        The object's position (in a disc of ``spawn_radius_m`` around the carpet
        centre), its heading and the robot's bearing come from a generator
        seeded by ``(seed, trial_index)`` alone, so a trial run again is the
        same trial whatever ran before.

        Args:
            object_name: a name of the object set.
            trial_index: non-negative trial number.
            relative_yaw_deg: for tests and benchmarks: put the object's long
                axis at this angle to the robot's heading (0 = along the kick,
                90 = across), instead of the drawn one.
            max_kicks, max_steps: this trial's limits (default: the config's
                ``max_kicks`` and ``max_steps``).

        Raises:
            KeyError: unknown object name.
            ValueError: negative index.
        """
        rgb = self._set_up((_STREAM_TRIAL, object_name, trial_index, relative_yaw_deg))
        self._trial = _Trial(object_name=object_name, index=int(trial_index),
                             max_kicks=int(max_kicks or self.config.max_kicks),
                             max_steps=int(max_steps or self.config.max_steps),
                             aim=np.random.default_rng([self.seed, _STREAM_AIM,
                                                        int(trial_index)]))
        return Observation(rgb=rgb, object_name=object_name, index=int(trial_index),
                           kind="trial", sim_time_s=self.sim_time_s)

    def prepare_trial(self, object_name: str, trial_index: int, *,
                      relative_yaw_deg: float | None = None) -> None:
        """Set up the trial :meth:`start_trial` with these arguments begins, and draw its
        first frame, without beginning it; that call then only begins it.

        The world does between trials what it would do at the start, while its
        caller (the node, between a trial's end and the next START) is idle: the
        scene, the frame and everything after are those of a plain ``start_trial``.
        Any other call in between (a step, a presentation, another start) makes
        ``start_trial`` set the trial up again. Preparing the prepared trial again
        does nothing.

        Raises:
            RuntimeError: a trial is running (preparing would end it).
            KeyError, ValueError: as :meth:`start_trial`.
        """
        self._prepare((_STREAM_TRIAL, object_name, trial_index, relative_yaw_deg))

    def present(self, object_name: str, index: int) -> Observation:
        """Place an object in front of the robot for the caregiver to label (no trial).

        The pose is drawn like a trial's but from a separate stream, seeded by
        ``(seed, index)``; a running trial is abandoned.
        """
        rgb = self._set_up((_STREAM_PRESENT, object_name, index, None))
        self._trial = None
        return Observation(rgb=rgb, object_name=object_name, index=int(index),
                           kind="present", sim_time_s=self.sim_time_s)

    def prepare_present(self, object_name: str, index: int) -> None:
        """:meth:`prepare_trial` for the presentation :meth:`present` shows."""
        self._prepare((_STREAM_PRESENT, object_name, index, None))

    def _prepare(self, key: tuple) -> None:
        if self.trial_active:
            raise RuntimeError(f"trial {self._trial.index} is running: prepare what follows "
                               f"after it ends")
        rgb = self._set_up(key)  # what is prepared already is kept as it is
        self._prepared = (key, rgb, self._scene_state())

    def _set_up(self, key: tuple) -> np.ndarray:
        """The first frame of the scene ``key`` names: the one prepared for it, if nothing
        happened since, else the scene set up and drawn now."""
        prepared, self._prepared = self._prepared, None
        if prepared is not None and prepared[0] == key and prepared[2] == self._scene_state():
            return prepared[1]
        stream, object_name, index, relative_yaw_deg = key
        self._place(object_name, index, stream, relative_yaw_deg)
        return self.render()

    def _scene_state(self) -> tuple[int, int]:
        """Changes whenever the scene is rebuilt or simulated."""
        return self._scenes, self._physics_steps

    def step(self, action: int, *, frame_when_lost: bool = True) -> StepOutcome:
        """Perform one action and return its outcome (section 3.2.3, Fig. 10b).

        Args:
            action: 0 kick forward, 1 move clockwise around the object,
                2 move anticlockwise around it.
            frame_when_lost: draw the frame after the action also when the object was
                lost (False: ``rgb`` is then ``None``; a learner has no use for it, and
                the frame costs as much as the physics of a kick).

        Raises:
            RuntimeError: no trial is running (not started, or already done).
            ValueError: not an action.
        """
        trial = self._trial
        if trial is None:
            raise RuntimeError("no trial: call start_trial() first")
        if trial.done:
            raise RuntimeError(f"trial {trial.index} is over ({trial.reason}); "
                               f"call start_trial() for the next one")
        if isinstance(action, bool) or not isinstance(action, (int, np.integer)) \
                or not 0 <= action < N_ACTIONS:
            raise ValueError(f"action must be an int in [0, {N_ACTIONS - 1}] "
                             f"({', '.join(f'{i} {n}' for i, n in enumerate(ACTION_NAMES))}), "
                             f"got {action!r}")
        action = int(action)
        start = self._object_xy()
        if action == ACTION_KICK:
            self._kick()
            trial.kicks += 1
        else:
            self._orbit(-1.0 if action == ACTION_CLOCKWISE else 1.0)
        lost = self._lost_reason()
        if lost is None:
            self._face_object()
            lost = self._lost_reason()
        displacement = float(np.hypot(*(self._object_xy() - start)))
        trial.steps += 1
        if lost is not None:
            trial.done, trial.reason = True, lost
        elif trial.kicks >= trial.max_kicks:
            trial.done, trial.reason = True, REASON_KICKS
        elif trial.steps >= trial.max_steps:
            trial.done, trial.reason = True, REASON_STEP_LIMIT
        return StepOutcome(action=action, reward=self.config.reward_scale * displacement,
                           displacement_m=displacement, object_lost=lost is not None,
                           kicks=trial.kicks, steps=trial.steps, trial_done=trial.done,
                           reason=trial.reason,
                           rgb=self.render() if lost is None or frame_when_lost else None,
                           sim_time_s=self.sim_time_s)

    def render(self) -> np.ndarray:
        """The robot camera's current frame, ``uint8`` of shape ``(height, width, 3)``."""
        self._frames += 1
        if self._split is not None:
            return self._split.render(self._camera(), self.client)
        if self.config.split_render:  # on one CPU: the same halves, one after the other
            from bullet_world.split_render import render_halves

            return render_halves(self._camera(), self.config, client=self.client)
        return cam.render(self._camera(), self.config, client=self.client)

    def ground_truth(self) -> GroundTruth:
        """The object's and robot's true state (for tests and tools only).

        Raises:
            RuntimeError: no object has been placed yet.
        """
        if self._object is None:
            raise RuntimeError("no object in the scene: call start_trial() or present() first")
        obj = self._object
        position, orientation = p.getBasePositionAndOrientation(obj.body,
                                                                physicsClientId=self.client)
        rx, ry, ryaw = self._robot_pose()
        view = self._camera()
        centre = np.asarray(position)
        pixels, _ = cam.project(view, centre[None, :])
        axis = None if obj.local_axis is None else rotate(orientation, obj.local_axis)
        if axis is None:
            heading = math.degrees(yaw_of(orientation))
            relative = math.nan
            image_angle = math.nan
        else:
            heading = math.degrees(math.atan2(axis[1], axis[0]))
            relative = abs(math.degrees(_wrap(math.radians(heading) - ryaw)))
            relative = 180.0 - relative if relative > 90.0 else relative
            image_angle = cam.axis_angle_deg(view, centre, axis, obj.spec.half_length)
        half = self.config.carpet_size_m / 2
        return GroundTruth(
            object_name=obj.spec.name, object_position=tuple(position),
            object_orientation=tuple(orientation),
            object_axis=None if axis is None else tuple(float(a) for a in axis),
            object_heading_deg=heading, robot_pose=(rx, ry, math.degrees(ryaw)),
            relative_axis_deg=relative,
            on_carpet=abs(position[0]) <= half and abs(position[1]) <= half,
            in_view=cam.in_frame(view, centre), axis_image_deg=image_angle,
            centroid_px=(float(pixels[0, 0]), float(pixels[0, 1])), camera=view)

    # ------------------------------------------------------------------ scene

    def _reset_scene(self) -> None:
        c = self.client
        p.resetSimulation(physicsClientId=c)
        p.setGravity(0, 0, -self.config.gravity_m_s2, physicsClientId=c)
        p.setPhysicsEngineParameter(fixedTimeStep=self.config.time_step_s,
                                    numSolverIterations=self.config.solver_iterations,
                                    deterministicOverlappingPairs=1, physicsClientId=c)
        self._floor = build_floor(self.config, client=c)
        self._object = None
        self._robot = None

    def _start_pose(self, trial_index: int, stream: int
                    ) -> tuple[float, float, float, float]:
        """``(object_x, object_y, object_yaw, robot_bearing)`` for one trial or presentation."""
        if isinstance(trial_index, bool) or not isinstance(trial_index, (int, np.integer)) \
                or trial_index < 0:
            raise ValueError(f"index must be a non-negative integer, got {trial_index!r}")
        rng = np.random.default_rng([self.seed, stream, int(trial_index)])
        radius = self.config.spawn_radius_m * math.sqrt(rng.random())
        direction = 2 * math.pi * rng.random()
        object_yaw = 2 * math.pi * rng.random()
        bearing = 2 * math.pi * rng.random()
        return (radius * math.cos(direction), radius * math.sin(direction), object_yaw,
                bearing)

    def _place(self, object_name: str, index: int, stream: int,
               relative_yaw_deg: float | None) -> None:
        spec = self.objects[object_name]
        ox, oy, object_yaw, bearing = self._start_pose(index, stream)
        d = self.config.working_distance_m
        rx, ry = ox + d * math.cos(bearing), oy + d * math.sin(bearing)
        robot_yaw = _wrap(bearing + math.pi)
        if relative_yaw_deg is not None:
            object_yaw = robot_yaw + math.radians(relative_yaw_deg)
        self._reset_scene()
        self._scenes += 1
        self._object = build_object(spec, ox, oy, object_yaw, client=self.client)
        self._robot = build_robot(self.config, rx, ry, robot_yaw, floor=self._floor,
                                  client=self.client)
        if self._split is not None:
            self._split.rebuild(spec.name)
        self._simulate(max(1, round(self.config.place_settle_s / self.config.time_step_s)))

    def _simulate(self, n: int, each: Callable[[int], bool] | None = None) -> int:
        """Run up to ``n`` physics steps; ``each(i)`` returning True stops early."""
        c, resistance = self.client, self._resistance()
        for i in range(n):
            if resistance is not None:
                _resist(resistance, c)
            p.stepSimulation(physicsClientId=c)
            self._physics_steps += 1
            if each is not None and each(i):
                return i + 1
        return n

    def _resistance(self) -> tuple[int, float, float, float] | None:
        """``(body, m, rolling_friction * m * g, time step)`` of the object for
        :func:`_resist` (None: no object, or one without rolling resistance); kept per
        object, since the physics loop asks before every step."""
        obj = self._object
        if obj is None or obj.spec.rolling_friction == 0.0:
            return None
        if self._resistance_of is not obj:
            mass = obj.total_mass
            self._resistance_of = obj
            self._resistance_values = (obj.body, mass, obj.spec.rolling_friction * mass
                                       * self.config.gravity_m_s2, self.config.time_step_s)
        return self._resistance_values

    # ------------------------------------------------------------------ state

    def _object_xy(self) -> np.ndarray:
        position, _ = p.getBasePositionAndOrientation(self._object.body,
                                                      physicsClientId=self.client)
        return np.array(position[:2])

    def _robot_pose(self) -> tuple[float, float, float]:
        position, orientation = p.getBasePositionAndOrientation(self._robot.body,
                                                                physicsClientId=self.client)
        return position[0], position[1], yaw_of(orientation)

    def _camera(self) -> cam.CameraView:
        if self._robot is None:
            raise RuntimeError("no robot in the scene: call start_trial() or present() first")
        return cam.camera_view(self.config, *self._robot_pose(), client=self.client)

    def _lost_reason(self) -> str | None:
        x, y = self._object_xy()
        half = self.config.carpet_size_m / 2
        if abs(x) > half or abs(y) > half:
            return REASON_OFF_CARPET
        position, _ = p.getBasePositionAndOrientation(self._object.body,
                                                      physicsClientId=self.client)
        if not cam.in_frame(self._camera(), np.asarray(position)):
            return REASON_OUT_OF_VIEW
        return None

    def _object_at_rest(self) -> bool:
        linear, angular = p.getBaseVelocity(self._object.body, physicsClientId=self.client)
        slow = self.config.settle_speed_m_s
        # angular speed scaled by 5 cm, about an object's radius
        return math.hypot(*linear) < slow and 0.05 * math.hypot(*angular) < slow

    # ------------------------------------------------------------------ motion

    def _set_base_target(self, x: float, y: float, yaw: float) -> None:
        p.changeConstraint(self._robot.constraint, jointChildPivot=[x, y, BASE_Z],
                           jointChildFrameOrientation=quat_from_yaw(yaw),
                           maxForce=self.config.robot_max_force_n, physicsClientId=self.client)

    def _follow(self, path: Callable[[float], tuple[float, float, float]],
                duration_s: float, settle_s: float = 0.1) -> None:
        """Move the base's target along ``path(s)``, ``s`` from 0 to 1, then let it settle.

        The constraint pulls the base with a bounded force, so the robot pushes
        what it runs into rather than passing through it.
        """
        dt = self.config.time_step_s
        n = max(1, math.ceil(duration_s / dt))
        for i in range(1, n + 1):
            self._set_base_target(*path(i / n))
            self._simulate(1)
        self._simulate(max(1, round(settle_s / dt)))

    def _drive_to(self, x: float, y: float, yaw: float) -> None:
        x0, y0, yaw0 = self._robot_pose()
        turn = _wrap(yaw - yaw0)
        distance = math.hypot(x - x0, y - y0)
        if distance < 0.002 and abs(turn) < math.radians(0.5):
            return
        duration = max(distance / self.config.robot_speed_m_s,
                       abs(math.degrees(turn)) / self.config.robot_turn_rate_deg_s)
        self._follow(lambda s: (x0 + s * (x - x0), y0 + s * (y - y0), yaw0 + s * turn), duration)

    def _face_object(self) -> None:
        """Drive to the working distance from the object, facing it, along the current line."""
        ox, oy = self._object_xy()
        rx, ry, _ = self._robot_pose()
        bearing = math.atan2(ry - oy, rx - ox)
        d = self.config.working_distance_m
        self._drive_to(ox + d * math.cos(bearing), oy + d * math.sin(bearing),
                       _wrap(bearing + math.pi))

    def _orbit(self, sign: float) -> None:
        """Move around the object by ``move_angle_deg`` (sign +1 = anticlockwise), facing it."""
        ox, oy = self._object_xy()
        rx, ry, yaw0 = self._robot_pose()
        bearing0 = math.atan2(ry - oy, rx - ox)
        r0 = math.hypot(rx - ox, ry - oy)
        d = self.config.working_distance_m
        sweep = sign * math.radians(self.config.move_angle_deg)
        turn0 = _wrap(bearing0 + math.pi - yaw0)  # any initial misalignment is removed en route

        def path(s: float) -> tuple[float, float, float]:
            bearing = bearing0 + s * sweep
            r = r0 + s * (d - r0)
            return (ox + r * math.cos(bearing), oy + r * math.sin(bearing),
                    yaw0 + s * (turn0 + sweep))

        duration = max(abs(sweep) * d / self.config.robot_speed_m_s,
                       abs(math.degrees(turn0 + sweep)) / self.config.robot_turn_rate_deg_s)
        self._follow(path, duration)

    def _close_in(self) -> None:
        """Drive straight ahead until the object is ``kick_gap_m`` from the folded kicker.

        A range reading (closest points between robot and object), like the
        bumper sensors a real kicker would use: the strike then starts at the
        same short distance whatever the object's shape and pose, so the arms
        meet it early in their swing, moving almost straight forward.
        """
        cfg = self.config
        if cfg.kick_gap_m is None:
            return
        points = p.getClosestPoints(self._robot.body, self._object.body, 1.0,
                                    physicsClientId=self.client)
        if not points:
            return
        advance = min(pt[8] for pt in points) - cfg.kick_gap_m
        if advance <= 0.002:
            return
        x0, y0, yaw = self._robot_pose()
        dx, dy = advance * math.cos(yaw), advance * math.sin(yaw)
        self._follow(lambda s: (x0 + s * dx, y0 + s * dy, yaw),
                     advance / cfg.robot_speed_m_s, settle_s=0.02)

    def _aim(self) -> None:
        """Step sideways by this kick's aim error before the strike.

        A real robot centres the object in its image before it kicks, and never
        exactly: the kicker's centre line passes a few centimetres beside the
        object's centre, so a pushed box or car turns as it slides (it would go
        straight, in the same pose, after every kick of a perfect aim). The
        offset is drawn from the trial's own stream, seeded by ``(seed,
        trial_index)``, so a trial run again is the same trial.
        """
        sigma = self.config.kick_aim_error_m
        trial = self._trial
        if sigma == 0.0 or trial is None or trial.aim is None:
            return
        u = float(np.clip(trial.aim.normal(0.0, sigma), -2.0 * sigma, 2.0 * sigma))
        x, y, yaw = self._robot_pose()
        self._drive_to(x - u * math.sin(yaw), y + u * math.cos(yaw), yaw)

    def _kick(self) -> None:
        """Swing both arms forward at the configured speed, bring them back, wait for rest.

        The arms' motors are velocity-controlled with a bounded torque, so the
        impulse the object receives comes from the arms hitting it.
        """
        cfg = self.config
        dt = cfg.time_step_s
        self._aim()
        self._close_in()
        strike = Strike(self, cfg.kick_arm_speed_rad_s)
        # an arm blocked by a heavy object gives up after a second
        self._simulate(round(1.0 / dt), lambda _: strike.after_step())
        strike.finish()
        need = max(1, round(cfg.settle_time_s / dt))
        # the arms need this long to come back to rest
        min_steps = strike.return_steps
        quiet = [0]

        def at_rest(i: int) -> bool:
            quiet[0] = quiet[0] + 1 if self._object_at_rest() else 0
            return i >= min_steps and quiet[0] >= need

        self._simulate(round(cfg.settle_max_s / dt), at_rest)
