"""The hardware driver in the loop: the real driver against the PyBullet world (``run.world: hil``).

``lexlcm driver hil CONFIG`` runs :class:`hardware_driver.node.Driver`
unchanged (serial protocol, settling, the reward from the camera) with three
thin adapters in place of the hardware, all on one
:class:`bullet_world.hil.SimulatedRobot`:

:class:`SimulatedFirmware`
    the emulated firmware (:class:`hardware_driver.emulator.Firmware`, served
    on a pty by :class:`~hardware_driver.emulator.KickerEmulator`, with its
    checksums, duplicate memory, watchdog, time cap and e-stop) whose motions
    move the simulated robot instead of waiting ``motion_s``: ``K`` kicks,
    ``R`` circles, ``M`` drives, ``S``/``E``/the watchdog stop it, and ``DONE``
    goes out when the simulated motion has ended.
:class:`SimulationCamera`
    a camera backend whose frames are the robot camera's renders. Each
    ``grab`` runs the physics (and the motion) for one frame period, then
    renders: simulated time passes one frame at a time, as fast as the CPU
    draws, and the driver's settling judges rest from these frames alone.
:class:`SimulationHands`
    the experimenter: on START_TRIAL and PRESENT it puts the object in front
    of the robot, as the PyBullet world does (the driver's ``experimenter``).

The driver's robot geometry (camera height, pitch, offset and field of view,
working distance, circling angle) and the trial's limits are the simulated
robot's, from the ``world:`` section: that is the calibration of this robot.
docs/hardware.md, "Hardware in the loop", lists how this path differs from
the PyBullet world's.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from typing import Any

from hardware_driver.camera import Camera, Frame
from hardware_driver.config import DriverConfig
from hardware_driver.emulator import Firmware, KickerEmulator
from hardware_driver.kicker import CIRCLE, KICK, MOVE
from lexlcm.msgs import world_control_t

log = logging.getLogger(__name__)

__all__ = ["SimulatedFirmware", "SimulationCamera", "SimulationHands", "hil_driver_config",
           "open_robot"]


class SimulatedFirmware(Firmware):
    """The kicker firmware with the simulated robot as its motors.

    Motions end when the simulated one does (checked when the camera advances
    the simulation, in :meth:`advance`), or are cut by the firmware's own
    rules (``S``, ``E``, the watchdog, the time cap), which stop the robot.

    The firmware's clock is the robot's: simulated time, which passes only as
    the camera advances the physics. The time cap counts it. The watchdog
    counts host silence in both the robot's time and the wall clock's and
    stops the robot once both exceed 2T. The robot cannot drive away while the
    host's loop is slow (no frame, no motion), and the host beats by its own
    clock, so a simulation faster than real time does not make its beats late.

    Args:
        robot: a :class:`bullet_world.hil.SimulatedRobot`.
        watchdog_s, motion_cap_s: those of :class:`Firmware`.
        wall_clock: monotonic wall seconds, the host's clock.
    """

    def __init__(self, robot: Any, *, watchdog_s: float = 0.25, motion_cap_s: float = 15.0,
                 wall_clock: Callable[[], float] = time.monotonic):
        self.robot = robot
        self.wall_clock = wall_clock
        self._last_rx_wall = wall_clock()
        super().__init__(motion_s=0.0, watchdog_s=watchdog_s, motion_cap_s=motion_cap_s,
                         clock=lambda: robot.world.sim_time_s)

    def _heard(self) -> None:
        super()._heard()
        self._last_rx_wall = self.wall_clock()

    def _silence(self) -> float:
        return min(super()._silence(), self.wall_clock() - self._last_rx_wall)

    def _start_motors(self, verb: str, args: tuple[int, ...]) -> None:
        # the protocol's units: percent; centidegrees and millimetres
        if verb == KICK:
            self.robot.kick(args[0])
        elif verb == CIRCLE:
            self.robot.circle(args[0] / 100.0, args[1] / 1000.0)
        elif verb == MOVE:
            self.robot.move(args[0] / 1000.0, args[1] / 1000.0, args[2] / 100.0)

    def _stop_motors(self) -> None:
        self.robot.stop()

    def _motion_finished(self, elapsed_s: float) -> bool:
        return not self.robot.moving

    def _motion_seconds_left(self, elapsed_s: float) -> float | None:
        return None

    def advance(self, seconds: float) -> bytes:
        """Run the simulation ``seconds`` on; the bytes to send (a ``DONE`` if the motion ended).

        Under the firmware's lock, so that the end of a motion is reported in
        the frame period in which it happened, never by the emulator's thread later.
        """
        with self._lock:
            self.robot.advance(seconds)
            return b"".join(self._tick())


class SimulationCamera(Camera):
    """Frames rendered from the simulated robot's camera, one frame period of physics each.

    Args:
        robot: the :class:`bullet_world.hil.SimulatedRobot` to render.
        firmware: the :class:`SimulatedFirmware` whose motions run as frames pass.
        emulator: the :class:`KickerEmulator` serving that firmware (it sends the
            firmware's answers to the host).
        frame_rate_hz: frames per simulated second.
        clock: monotonic seconds; frames are stamped ``start + k / frame_rate_hz``
            on it (simulated time, so the driver numbers them without gaps).
    """

    encoding = "rgb8"

    def __init__(self, robot: Any, firmware: SimulatedFirmware, emulator: KickerEmulator, *,
                 frame_rate_hz: float = 30.0, clock: Callable[[], float] = time.monotonic):
        if frame_rate_hz <= 0:
            raise ValueError(f"frame_rate_hz must be > 0, got {frame_rate_hz}")
        self.robot = robot
        self.firmware = firmware
        self.emulator = emulator
        self.frame_rate_hz = float(frame_rate_hz)
        self.clock = clock
        self.source = "bullet"
        self.frames = 0
        self._t0: float | None = None

    def open(self) -> None:
        pass

    def start(self) -> None:
        self._t0 = self.clock()
        self.frames = 0

    def grab(self, timeout_s: float) -> Frame | None:
        if self._t0 is None:
            raise RuntimeError("camera bullet: grab() before start()")
        # what the host sent before asking for this frame acts from this frame on
        self.emulator.answer_pending()
        out = self.firmware.advance(1.0 / self.frame_rate_hz)
        # a DONE is readable before the host reads the line again: it learns of the
        # end of a motion in the frame in which it happened, however loaded the machine
        self.emulator.deliver(out)
        rgb = self.robot.render()
        self.frames += 1
        return Frame(rgb, "rgb8", camera_utime=round((self._t0 + self.frames / self.frame_rate_hz)
                                                     * 1e6), frame_id=self.frames)

    def stop(self) -> None:
        self._t0 = None

    def close(self) -> None:
        self.stop()


class SimulationHands:
    """The experimenter: puts the caregiver's object in front of the simulated robot.

    Args:
        robot: the :class:`bullet_world.hil.SimulatedRobot`.
    """

    def __init__(self, robot: Any):
        self.robot = robot

    def place(self, command: world_control_t) -> None:
        """Place ``command.object_name`` for a START_TRIAL (or a PRESENT) of ``trial_index``.

        Raises:
            ValueError: an object the world does not have, or a negative index.
        """
        names = self.robot.world.objects.names
        if command.object_name not in names:
            raise ValueError(f"unknown object {command.object_name!r} (objects: "
                             f"{', '.join(names)})")
        if command.trial_index < 0:
            raise ValueError(f"negative trial_index {command.trial_index}")
        self.robot.place(command.object_name, int(command.trial_index),
                         trial=command.command == world_control_t.START_TRIAL)


def hil_driver_config(driver: DriverConfig, world: Any) -> DriverConfig:
    """The driver's parameters with the simulated robot's geometry and trial limits.

    Args:
        driver: the ``driver:`` section's config.
        world: a :class:`bullet_world.config.WorldConfig`.
    """
    return driver.replace(
        camera_height_m=world.camera_height_m, camera_pitch_deg=world.camera_pitch_deg,
        camera_offset_m=world.camera_offset_m, camera_fov_deg=world.camera_fov_deg,
        fx_px=None, fy_px=None, cx_px=None, cy_px=None, calibration_file="",
        image_width=world.image_width, image_height=world.image_height,
        working_distance_m=world.working_distance_m, circle_angle_deg=world.move_angle_deg,
        reward_scale=world.reward_scale, max_kicks=world.max_kicks, max_steps=world.max_steps)


def open_robot(config: Any) -> Any:
    """The simulated robot of a resolved config (``world``, ``seed``).

    Raises:
        ConfigError: an unknown object set or a bad world value (naming the key path).
    """
    from bullet_world.hil import SimulatedRobot
    from bullet_world.object_set import load_objects
    from bullet_world.world import World
    from lexlcm.errors import ConfigError

    world_cfg = dict(config.data["world"])
    try:
        objects = load_objects(world_cfg.get("objects"))
    except KeyError as e:
        raise ConfigError(f"unknown object {e}", source=config.origin("world"),
                          key_path="world.objects") from e
    world = World(world_cfg, objects, seed=int(config.data["seed"]),
                  config_source=config.origin("world"))
    return SimulatedRobot(world)
