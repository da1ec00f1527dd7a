"""``lexlcm driver``: the real robot on the world's LCM channels (lcmtypes/PROTOCOL.md).

The driver is to the FireFly2 and the kicker what ``bullet_world`` is to
PyBullet: it publishes CAMERA, answers ACTION with STEP_RESULT and
WORLD_CONTROL with TRIAL_EVENT, and beats on HEARTBEAT, so that the learner
cannot tell the two apart. Differences that the protocol allows:

* CAMERA carries every camera frame (30 Hz), not only the ones asked for;
  the named frames (``first_frame_seq``, ``step_result_t.frame_seq``) are the
  first frames captured after the scene was ready or the action finished.
* Nobody places objects: the caregiver is a human. START_TRIAL and PRESENT
  wait up to ``driver.start_wait_s`` for the learner's perception to find an
  object in view, and are REFUSED (``detail`` says so) if none appears.
* The reward and the loss come from vision (no ground truth): the object's
  image centroid before and after an action is back-projected onto the floor
  (:mod:`hardware_driver.geometry`), the robot's own motion is taken out, and
  the distance times ``reward_scale`` is the reward (paper Sec. 3.2.3). The
  object is lost when the perception has not found it in ``lost_frames``
  consecutive frames; a trial ends after 5 kicks or when the object is lost
  (Sec. 3.3), or at the step limit.

One thread does everything: the main loop grabs a frame, publishes it and
spins the node once; while an action runs (inside the ACTION handler) the
kicker link calls :meth:`Driver.pump` whenever it waits, so frames and
heartbeats keep flowing during a kick. SIGINT/SIGTERM stop the loop (or abort
the running action, motors stopped), then the camera's ISO transmission is
switched off and the serial port closed.

Safety. LCM cannot hand the node a message while one of its handlers runs,
so WORLD_CONTROL is also read by a :class:`ControlListener` (a second LCM
instance on the same URL and prefix) at every frame of an action: RESET and
SHUTDOWN stop the motors within one frame period, and ESTOP latches the
firmware's emergency stop; the command itself is then answered as usual
when the node's loop gets it. A latched e-stop (ESTOP, or the robot's own
button) ends the trial with ``REASON_ESTOP``, answers actions with
``STATUS_ESTOP`` and shows as the heartbeat state ``estop`` until
CLEAR_ESTOP. The firmware's watchdog stops the robot by itself if this
process dies (docs/hardware.md, "Safety rules").
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from hardware_driver.camera import Camera, FrameSequencer, frame_to_msg
from hardware_driver.calibration import load_calibration
from hardware_driver.camera_sources import open_camera
from hardware_driver.config import DriverConfig
from hardware_driver.geometry import (
    IDENTITY,
    BaseMove,
    GroundPlaneCamera,
    approach_move,
    circle_move,
    displacement,
)
from hardware_driver.kicker import KickerLink, KickerRefused
from hardware_driver.tracking import ObjectWatch
from lexlcm.bus.conversions import image_from_msg
from lexlcm.bus.node import (
    ACTION,
    CAMERA,
    STEP_RESULT,
    TRIAL_EVENT,
    WORLD_CONTROL,
    Node,
    Replier,
)
from lexlcm.errors import HardwareError
from lexlcm.msgs import (
    action_t,
    camera_frame_t,
    step_result_t,
    trial_event_t,
    world_control_t,
)

log = logging.getLogger(__name__)

__all__ = ["NODE_NAME", "Driver", "ControlListener", "main"]

#: The driver's name in heartbeats.
NODE_NAME = "hardware_driver"
#: The serial read timeout between frames with the simulated camera (``lexlcm driver hil``).
HIL_KICKER_POLL_S = 0.001
#: An approach turning less than this is skipped (with approach_tolerance_m).
APPROACH_TOLERANCE_DEG = 2.0


class _Interrupted(Exception):
    """Stop was requested (signal, SHUTDOWN) while an action or a start was running."""


class _Aborted(Exception):
    """A WORLD_CONTROL RESET, SHUTDOWN or ESTOP arrived while an action or a start was running."""

    def __init__(self, command: world_control_t):
        super().__init__(command.command)
        self.command = command


#: Commands that cut a running action short.
ABORTING_COMMANDS = (world_control_t.RESET, world_control_t.SHUTDOWN, world_control_t.ESTOP)


class ControlListener:
    """WORLD_CONTROL read on an LCM instance of its own, so it can be polled inside a handler.

    Args:
        url, prefix: those of the driver's node.
    """

    def __init__(self, url: str | None, prefix: str):
        self.node = Node(f"{NODE_NAME}_control", url=url, prefix=prefix,
                         heartbeat_period_s=None)
        self._queue: list[world_control_t] = []
        self.node.subscribe(WORLD_CONTROL, world_control_t,
                            lambda channel, msg: self._queue.append(msg))

    def poll(self) -> list[world_control_t]:
        """The commands that arrived since the last call (never waits)."""
        self.node.spin_once(0.0)
        commands, self._queue = self._queue, []
        return commands

    def close(self) -> None:
        self.node.close()


@dataclass
class _Trial:
    trial_id: int
    trial_index: int
    object_name: str
    phase: str
    max_kicks: int
    max_steps: int
    kicks: int = 0
    steps: int = 0
    reason: int = trial_event_t.REASON_NONE
    last_frame_seq: int = -1


class Driver:
    """The driver's logic on a :class:`~lexlcm.bus.node.Node`.

    Life cycle: ``open()`` (kicker handshake, camera open and start), ``run()``
    (until stop, SIGINT/SIGTERM or SHUTDOWN), ``close()`` (camera stopped,
    motors stopped, port closed). Tests may call :meth:`pump` and
    ``node.spin_once`` themselves instead of ``run``.

    Args:
        node: the node to publish and subscribe on (not closed by the driver).
        camera: the frame source (not yet opened).
        kicker: the kicker link (not yet opened).
        config: the driver parameters.
        perception: the learner's perception plugin (finds the object in a frame).
        control_listener: polled for WORLD_CONTROL while an action runs (None:
            such commands wait until the action has ended).
        experimenter: whoever puts the object in front of the robot: its
            ``place(command)`` is called on START_TRIAL and PRESENT before the
            driver looks for the object, and a ``ValueError`` it raises refuses
            the command with its text (:class:`hardware_driver.hil.SimulationHands`).
            None on the real robot: a human places the objects.
    """

    def __init__(self, node: Node, camera: Camera, kicker: KickerLink, config: DriverConfig,
                 perception: Any, control_listener: ControlListener | None = None,
                 experimenter: Any = None):
        self.node = node
        self.experimenter = experimenter
        self.camera = camera
        self.kicker = kicker
        self.config = config
        self.perception = perception
        self.control_listener = control_listener
        self.calibration = load_calibration(config.calibration_file) \
            if config.calibration_file else None
        self.sequencer = FrameSequencer(camera.frame_rate_hz)
        self.watch = ObjectWatch(lost_frames=config.lost_frames,
                                 settle_frames=config.settle_frames, settle_px=config.settle_px)
        #: frame_seq of the last frame published (or about to be, for a held frame).
        self.last_frame_seq = -1
        self.stats = {"frames": 0, "frames_lost": 0, "max_frames_behind": 0, "actions": 0,
                      "kicks": 0, "trials": 0, "latency_us": 0, "max_latency_us": 0,
                      "frames_flushed": 0}
        self._trial: _Trial | None = None
        self._last_trial: _Trial | None = None
        self._event_seq = 0
        self._ground: GroundPlaneCamera | None = None
        self._ground_size: tuple[int, int] | None = None
        self._busy = False
        #: the last frame in which the perception found the object, with its percept
        self._seen: tuple[camera_frame_t, Any] | None = None
        self._beat_at = 0.0
        self._last_frame_at: float | None = None
        self._opened = False
        self._shutdown = False
        #: A hardware failure inside a handler; ``run`` raises it after stopping.
        self.fatal: HardwareError | None = None
        self.action_replier = Replier(node, ACTION, action_t, STEP_RESULT, self._on_action)
        self.control_replier = Replier(node, WORLD_CONTROL, world_control_t, TRIAL_EVENT,
                                       self._on_control, reply_seq_field="control_seq")
        node.add_counter_source(self._counters)

    # ------------------------------------------------------------------ life cycle

    def open(self) -> None:
        """Check the kicker firmware, then open and start the camera.

        Raises:
            HardwareError: either device is missing or does not answer.
        """
        firmware = self.kicker.open()
        log.info("kicker on %s: %s, watchdog %g s, motion cap %g s%s", self.kicker.port, firmware,
                 self.kicker.watchdog_s, self.kicker.motion_cap_s,
                 ", EMERGENCY STOP LATCHED (send CLEAR_ESTOP to release)"
                 if self.kicker.estopped else "")
        self.camera.open()
        try:
            self.camera.start()
        except BaseException:
            self.camera.close()
            raise
        self._opened = True
        self._last_frame_at = self.node.clock()
        log.info("camera %s started at %g Hz", self.camera.source, self.camera.frame_rate_hz)

    def run(self) -> None:
        """Publish frames and answer requests until stopped; then re-raise a hardware failure.

        Raises:
            HardwareError: the camera or the kicker failed (after the loop stopped).
        """
        if not self._opened:
            raise HardwareError("the driver must be opened before run()")
        self.node.state = self._rest_state()
        while not self.node.stop_requested and not self._shutdown:
            self.pump()
            self.node.spin_once(0.0)
        self.node.state = "stopping"
        if self.fatal is not None:
            raise self.fatal

    def close(self) -> None:
        """Stop the camera (ISO transmission off), stop the motors, close the port. Idempotent."""
        errors = []
        try:
            self.camera.close()
        except Exception as e:  # keep releasing the rest
            errors.append(e)
        if self.kicker.is_open:
            if self.kicker.firmware is not None:  # it answered once: worth telling it to stop
                try:
                    self.kicker.stop()
                except HardwareError as e:
                    log.warning("kicker on %s: stop at shutdown failed: %s", self.kicker.port, e)
            self.kicker.close()
        self._opened = False
        log.info("stopped: camera %s closed, kicker port %s closed", self.camera.source,
                 self.kicker.port)
        if errors:
            raise HardwareError(f"camera {self.camera.source}: closing failed: {errors[0]}") \
                from errors[0]

    @property
    def trial_active(self) -> bool:
        return self._trial is not None

    def _counters(self) -> dict[str, int]:
        out = {f"CAMERA:{k}": v for k, v in self.stats.items()
               if k.startswith(("frames", "max", "latency"))}
        out.update({f"ACTION:{k}": v for k, v in self.stats.items()
                    if k in ("actions", "kicks", "trials")})
        out.update({f"KICKER:{k}": v for k, v in self.kicker.stats.items()})
        out["KICKER:estop"] = int(self.kicker.estopped)
        return out

    def _rest_state(self) -> str:
        """The heartbeat state between requests."""
        if self.kicker.estopped:
            return "estop"
        return "in_trial" if self._trial is not None else "idle"

    # ------------------------------------------------------------------ frames

    def _ground_camera(self, msg: camera_frame_t) -> GroundPlaneCamera:
        c = self.config
        if self._ground is None or self._ground_size != (msg.width, msg.height):
            self._ground = GroundPlaneCamera.from_fov(
                width=msg.width, height=msg.height, vfov_deg=c.camera_fov_deg,
                height_m=c.camera_height_m, pitch_deg=c.camera_pitch_deg,
                offset_m=c.camera_offset_m, fx_px=c.fx_px, fy_px=c.fy_px, cx_px=c.cx_px,
                cy_px=c.cy_px)
            self._ground_size = (msg.width, msg.height)
        return self._ground

    def pump(self, *, perceive: bool = False, publish: bool = True
             ) -> tuple[camera_frame_t, Any] | None:
        """Grab one frame (waiting at most two frame periods) and publish it.

        Args:
            perceive: run the perception on it and count it in :attr:`watch`.
            publish: publish it on CAMERA now (False: the caller publishes it,
                e.g. as part of a cached reply).

        Returns:
            ``(message, percept or None)``, or None if no frame came in time.

        Raises:
            HardwareError: no frame for ``grab_timeout_s``.
        """
        frame = self.camera.grab(2.0 / self.camera.frame_rate_hz)
        now = self.node.clock()
        if frame is None:
            if self._last_frame_at is not None and \
                    now - self._last_frame_at > self.config.grab_timeout_s:
                raise HardwareError(f"camera {self.camera.source}: no frame for "
                                    f"{now - self._last_frame_at:.1f} s")
            self._service()
            return None
        self._last_frame_at = now
        seq = self.sequencer.next(frame.camera_utime)
        self.stats["frames"] += 1
        self.stats["frames_lost"] = self.sequencer.lost
        self.stats["max_frames_behind"] = max(self.stats["max_frames_behind"],
                                              frame.frames_behind)
        # capture latency: camera_utime is on the monotonic clock for every backend
        latency_us = max(0, time.monotonic_ns() // 1000 - frame.camera_utime)
        self.stats["latency_us"] = latency_us
        self.stats["max_latency_us"] = max(self.stats["max_latency_us"], latency_us)
        trial_id = self._trial.trial_id if self._trial is not None else -1
        msg = frame_to_msg(frame, frame_seq=seq, trial_id=trial_id)
        self.last_frame_seq = seq
        if publish:
            self.node.publish(CAMERA, msg)
        percept = None
        if perceive:
            percept = self.perception.perceive(image_from_msg(msg))
            self.watch.update(percept.found, percept.centroid if percept.found else None)
            if percept.found:
                self._seen = (msg, percept)
        self._service()
        return msg, percept

    def _service(self) -> None:
        """While a handler runs: heartbeats and stop requests (the spin loop is blocked)."""
        if not self._busy:
            return
        period = self.node.heartbeat_period_s
        if period and self.node.clock() - self._beat_at >= period:
            self._beat_at = self.node.clock()
            self.node.publish_heartbeat()
        if self.node.stop_requested:
            raise _Interrupted()
        if self.control_listener is not None:
            for command in self.control_listener.poll():
                if command.command in ABORTING_COMMANDS:
                    raise _Aborted(command)

    def _idle(self) -> None:
        self.pump(perceive=True)

    def _fresh_frame(self, *, perceive: bool = False) -> tuple[camera_frame_t, Any]:
        """The next frame, held back for the caller to publish."""
        while True:
            grabbed = self.pump(perceive=perceive, publish=False)
            if grabbed is not None:
                return grabbed

    def _floor_point(self, msg: camera_frame_t, centroid: tuple[float, float]
                     ) -> tuple[float, float] | None:
        calibration = self.calibration
        if calibration is not None:
            if (msg.width, msg.height) != (calibration.width, calibration.height):
                raise HardwareError(f"driver.calibration_file {self.config.calibration_file}: "
                                    f"calibrated for {calibration.width}x{calibration.height}, "
                                    f"the camera sends {msg.width}x{msg.height}")
            return calibration.pixel_to_floor(centroid[0], centroid[1])
        return self._ground_camera(msg).pixel_to_ground(
            centroid[0], centroid[1], plane_height_m=self.config.object_height_m)

    # ------------------------------------------------------------------ messages

    def _event(self, event: int, *, trial: _Trial | None = None, **fields: Any) -> trial_event_t:
        msg = trial_event_t()
        msg.seq = self._event_seq
        self._event_seq += 1
        msg.control_seq = -1
        msg.event = event
        msg.trial_id = trial.trial_id if trial is not None else -1
        msg.trial_index = trial.trial_index if trial is not None else -1
        msg.object_name = trial.object_name if trial is not None else ""
        msg.phase = trial.phase if trial is not None else ""
        msg.reason = trial_event_t.REASON_NONE
        msg.first_frame_seq = -1
        msg.last_frame_seq = -1
        msg.detail = ""
        for name, value in fields.items():
            setattr(msg, name, value)
        return msg

    def _end_event(self, trial: _Trial) -> trial_event_t:
        return self._event(trial_event_t.END, trial=trial, reason=trial.reason,
                           kicks=trial.kicks, steps=trial.steps,
                           last_frame_seq=trial.last_frame_seq)

    def _refused(self, command: world_control_t, detail: str) -> trial_event_t:
        log.warning("WORLD_CONTROL seq %d refused: %s", command.seq, detail)
        return self._event(trial_event_t.REFUSED, trial=self._trial, detail=detail,
                           phase=command.phase)

    def _result(self, request: action_t, status: int, trial: _Trial | None) -> step_result_t:
        msg = step_result_t()
        msg.seq = request.seq
        msg.trial_id = request.trial_id
        msg.action = request.action
        msg.status = status
        msg.reward = 0.0
        msg.displacement_m = 0.0
        msg.object_lost = False
        msg.kicks_in_trial = trial.kicks if trial is not None else 0
        msg.steps_in_trial = trial.steps if trial is not None else 0
        msg.trial_done = False
        msg.done_reason = trial_event_t.REASON_NONE
        msg.frame_seq = self.last_frame_seq
        return msg

    # ------------------------------------------------------------------ handlers

    def _guarded(self, work: Callable[[], Any], what: str,
                 request: action_t | None = None) -> Any:
        """Run a handler's work with the loop's services on; hardware failures stop the driver.

        An e-stop (WORLD_CONTROL ESTOP during the work, or the firmware's
        ``ERR ESTOP``) ends the trial; for an action (``request``) the reply
        is its STATUS_ESTOP result.
        """
        self._busy = True
        self._beat_at = self.node.clock()
        previous_state = self.node.state
        self.node.state = "acting" if what == "action" else previous_state
        if self.control_listener is not None:
            self.control_listener.poll()  # commands from before this one were the node's to answer
        try:
            return work()
        except _Interrupted:
            log.warning("stop requested during %s: motors stopped, no reply sent", what)
            self._stop_motors()
            return None
        except _Aborted as e:
            if e.command.command == world_control_t.ESTOP:
                log.warning("ESTOP during %s: emergency stop latched", what)
                self._estop_motors()
                return self._estopped(request)
            log.warning("WORLD_CONTROL %d during %s: motors stopped, no reply sent",
                        e.command.command, what)
            self._stop_motors()
            return None
        except KickerRefused as e:
            if e.reason != "ESTOP":
                return self._fail(what, e)
            log.warning("%s ended by the robot's emergency stop: %s", what, e)
            return self._estopped(request)
        except HardwareError as e:
            return self._fail(what, e)
        finally:
            self._busy = False
            if self.node.state == "acting":
                self.node.state = self._rest_state()

    def _fail(self, what: str, e: HardwareError) -> None:
        log.error("%s failed: %s", what, e)
        self.fatal = e
        self._stop_motors()
        self.node.stop()

    def _estop_motors(self) -> None:
        try:
            self.kicker.estop()
        except HardwareError as e:
            log.error("kicker on %s: e-stop failed: %s", self.kicker.port, e)

    def _estopped(self, request: action_t | None) -> Any:
        """End the active trial with REASON_ESTOP; an action's STATUS_ESTOP reply (+ END)."""
        trial = self._trial
        self.node.state = "estop"
        if trial is not None:
            trial.reason = trial_event_t.REASON_ESTOP
            trial.last_frame_seq = self.last_frame_seq
            self._finish(trial)
            self.node.state = "estop"
        if request is None:
            return None
        result = self._result(request, step_result_t.STATUS_ESTOP, trial)
        replies: list[tuple[str, Any]] = [(STEP_RESULT, result)]
        if trial is not None:
            result.trial_done = True
            result.done_reason = trial_event_t.REASON_ESTOP
            replies.append((TRIAL_EVENT, self._end_event(trial)))
        return replies

    def _stop_motors(self) -> None:
        if self.kicker.is_open and self.kicker.firmware is not None:
            try:
                self.kicker.stop()
            except HardwareError as e:
                log.error("kicker on %s: stop failed: %s", self.kicker.port, e)

    def _on_action(self, request: action_t) -> Any:
        trial = self._trial
        if trial is None:
            return self._result(request, step_result_t.STATUS_NO_TRIAL, self._last_trial)
        if request.trial_id != trial.trial_id:
            return self._result(request, step_result_t.STATUS_WRONG_TRIAL, trial)
        if not 0 <= request.action < action_t.N_ACTIONS:
            return self._result(request, step_result_t.STATUS_BAD_ACTION, trial)
        if self.kicker.estopped:
            return self._estopped(request)
        return self._guarded(lambda: self._perform(request, trial), "action", request)

    def _locate(self, frames: int) -> tuple[tuple[float, float] | None, Any]:
        """Look at up to ``frames`` frames for the object; its floor point (or None)."""
        for _ in range(frames):
            grabbed = self.pump(perceive=True)
            if grabbed is not None and grabbed[1].found:
                return self._floor_point(grabbed[0], grabbed[1].centroid), grabbed
        return None, None

    def _perform(self, request: action_t, trial: _Trial) -> list[tuple[str, Any]]:
        c = self.config
        self.stats["actions"] += 1
        before, _ = self._locate(c.lost_frames)
        self._seen = None
        move: BaseMove = IDENTITY
        if request.action == action_t.KICK:
            self.kicker.kick(c.kick_speed_pct, idle=self._idle)
            trial.kicks += 1
            self.stats["kicks"] += 1
        else:
            # CW seen from above is a negative angle (docs/hardware.md, robot frame)
            angle = -c.circle_angle_deg if request.action == action_t.CIRCLE_CW \
                else c.circle_angle_deg
            self.kicker.circle(angle, c.working_distance_m, idle=self._idle)
            move = circle_move(c.working_distance_m, angle)
        # the frames "after the action" are those captured after it ended
        self.stats["frames_flushed"] += self.camera.flush()
        # wait until the object is at rest or lost (section 3.2.3: reward from its
        # displacement), at most settle_max_s of the camera's time
        self.watch.restart()
        deadline_us = None
        last_found = None
        while True:
            grabbed = self.pump(perceive=True)
            if grabbed is not None:
                if deadline_us is None:
                    deadline_us = grabbed[0].camera_utime + round(c.settle_max_s * 1e6)
                if grabbed[1].found:
                    last_found = grabbed
            if self.watch.lost or self.watch.settled or \
                    (grabbed is not None and grabbed[0].camera_utime >= deadline_us):
                break
        lost = self.watch.lost or last_found is None
        # A lost object moved at least as far as the last place it was seen (during the
        # action or after it): a kick that sends it out of view is its largest move.
        last_seen = last_found if not lost else self._seen
        after = None if last_seen is None else \
            self._floor_point(last_seen[0], last_seen[1].centroid)
        moved = displacement(before, after, move) if before is not None and after is not None \
            else 0.0
        if not lost and after is not None and c.approach_after_action:
            self._approach(after)
        final, _ = self._fresh_frame()
        trial.steps += 1
        trial.last_frame_seq = final.frame_seq
        if lost:
            trial.reason = trial_event_t.REASON_OBJECT_LOST
        elif trial.kicks >= trial.max_kicks:
            trial.reason = trial_event_t.REASON_KICKS_DONE
        elif trial.steps >= trial.max_steps:
            trial.reason = trial_event_t.REASON_STEP_LIMIT
        result = self._result(request, step_result_t.STATUS_OK, trial)
        result.reward = c.reward_scale * moved
        result.displacement_m = moved
        result.object_lost = lost
        result.frame_seq = final.frame_seq
        replies: list[tuple[str, Any]] = [(CAMERA, final), (STEP_RESULT, result)]
        if trial.reason != trial_event_t.REASON_NONE:
            result.trial_done = True
            result.done_reason = trial.reason
            replies.append((TRIAL_EVENT, self._end_event(trial)))
            self._finish(trial)
        log.info("trial %d step %d: action %d, displacement %.3f m%s", trial.trial_id,
                 trial.steps, request.action, moved, ", object lost" if lost else "")
        return replies

    def _approach(self, target: tuple[float, float]) -> None:
        move = approach_move(target, self.config.working_distance_m)
        if math.hypot(move.x_m, move.y_m) <= self.config.approach_tolerance_m \
                and abs(move.yaw_deg) <= APPROACH_TOLERANCE_DEG:
            return
        self.kicker.move(move.x_m, move.y_m, move.yaw_deg, idle=self._idle)

    def _finish(self, trial: _Trial) -> None:
        self._last_trial = trial
        self._trial = None
        self.node.state = self._rest_state()

    def _on_control(self, command: world_control_t) -> Any:
        kind = command.command
        if kind in (world_control_t.PREPARE_TRIAL, world_control_t.PREPARE_PRESENT):
            return None  # a hint, never answered: the experimenter places what is named
        if kind in (world_control_t.START_TRIAL, world_control_t.PRESENT) \
                and self.kicker.estopped:
            return self._refused(command, "the robot's emergency stop is latched: "
                                          "CLEAR_ESTOP releases it")
        if kind == world_control_t.ESTOP:
            self._estop_motors()
            self._estopped(None)
            return self._event(trial_event_t.RESET_DONE, phase=command.phase,
                               detail="emergency stop latched")
        if kind == world_control_t.CLEAR_ESTOP:
            try:
                self.kicker.clear_estop()
            except HardwareError as e:
                return self._refused(command, f"the emergency stop stays latched: {e}")
            self.node.state = self._rest_state()
            log.warning("emergency stop released by WORLD_CONTROL CLEAR_ESTOP")
            return self._event(trial_event_t.RESET_DONE, phase=command.phase,
                               detail="emergency stop released")
        if kind == world_control_t.START_TRIAL:
            if self._trial is not None:
                return self._refused(command, f"trial {self._trial.trial_id} is active; "
                                              f"END_TRIAL it first")
            if not command.object_name:
                return self._refused(command, "START_TRIAL needs an object_name")
            return self._guarded(lambda: self._start(command), "START_TRIAL")
        if kind == world_control_t.PRESENT:
            if not command.object_name:
                return self._refused(command, "PRESENT needs an object_name")
            return self._guarded(lambda: self._present(command), "PRESENT")
        if kind == world_control_t.END_TRIAL:
            trial = self._trial
            if trial is None:
                last = self._last_trial
                if last is None:
                    return self._event(trial_event_t.END, phase=command.phase)
                return self._end_event(last)
            if command.trial_id not in (-1, trial.trial_id):
                return self._refused(command, f"trial {trial.trial_id} is active, not "
                                              f"{command.trial_id}")
            trial.reason = trial_event_t.REASON_ABORTED
            trial.last_frame_seq = self.last_frame_seq
            self._finish(trial)
            return self._end_event(trial)
        if kind == world_control_t.RESET:
            self._trial = None
            self._last_trial = None
            self.action_replier.clear()
            self.control_replier.clear()  # this RESET's own answer is cached after we return
            self._stop_motors()
            self.node.state = self._rest_state()
            return self._event(trial_event_t.RESET_DONE, phase=command.phase)
        if kind == world_control_t.SHUTDOWN:
            self._trial = None
            self._shutdown = True
            self.node.state = "stopping"
            return self._event(trial_event_t.SHUTTING_DOWN, phase=command.phase)
        return self._refused(command, f"unknown command {kind}")

    def _place(self, command: world_control_t) -> trial_event_t | None:
        """The experimenter places the object (if there is one); a REFUSED if it cannot."""
        if self.experimenter is None:
            return None
        try:
            self.experimenter.place(command)
        except ValueError as e:
            return self._refused(command, str(e))
        return None

    def _wait_for_object(self, command: world_control_t) -> tuple[camera_frame_t, Any] | None:
        """Frames until the perception finds an object (held back), or None after start_wait_s."""
        deadline = self.node.clock() + self.config.start_wait_s
        while True:
            msg, percept = self._fresh_frame(perceive=True)
            if percept.found:
                return msg, percept
            self.node.publish(CAMERA, msg)
            if self.node.clock() >= deadline:
                return None

    def _start(self, command: world_control_t) -> list[tuple[str, Any]] | trial_event_t:
        refusal = self._place(command)
        if refusal is not None:
            return refusal
        self.watch.restart()
        found = self._wait_for_object(command)
        if found is None:
            return self._refused(command, f"no object in view within "
                                          f"{self.config.start_wait_s:g} s: place "
                                          f"{command.object_name!r} in front of the robot")
        first, _ = found
        c = self.config
        trial = _Trial(trial_id=int(command.trial_id), trial_index=int(command.trial_index),
                       object_name=command.object_name, phase=command.phase,
                       max_kicks=command.max_kicks or c.max_kicks,
                       max_steps=command.max_steps or c.max_steps,
                       last_frame_seq=first.frame_seq)
        first.trial_id = trial.trial_id
        self._trial = trial
        self.stats["trials"] += 1
        self.node.state = "in_trial"
        log.info("trial %d (%s, index %d) started at frame %d", trial.trial_id,
                 trial.object_name, trial.trial_index, first.frame_seq)
        return [(CAMERA, first),
                (TRIAL_EVENT, self._event(trial_event_t.START, trial=trial,
                                          first_frame_seq=first.frame_seq))]

    def _present(self, command: world_control_t) -> list[tuple[str, Any]] | trial_event_t:
        # as in the PyBullet world, presenting abandons a running trial
        if self._trial is not None:
            log.info("PRESENT abandons trial %d", self._trial.trial_id)
            self._trial.reason = trial_event_t.REASON_ABORTED
            self._trial.last_frame_seq = self.last_frame_seq
            self._finish(self._trial)
        refusal = self._place(command)
        if refusal is not None:
            return refusal
        found = self._wait_for_object(command)
        if found is None:
            return self._refused(command, f"no object in view within "
                                          f"{self.config.start_wait_s:g} s: show "
                                          f"{command.object_name!r} to the camera")
        shown, _ = found
        event = self._event(trial_event_t.PRESENTED, object_name=command.object_name,
                            phase=command.phase, first_frame_seq=shown.frame_seq)
        return [(CAMERA, shown), (TRIAL_EVENT, event)]


# ---------------------------------------------------------------------- command line

def _build_perception(config: Any) -> Any:
    from lexlcm import plugins

    section = config.data["learner"]["perception"]
    return plugins.build("perception", section, key_path="learner.perception",
                         source=config.origin("learner.perception"))


def _calibrate(args: Any) -> int:
    from hardware_driver.calibration import calibrate
    from hardware_driver.probe import parse_board

    missing = [flag for flag, value in (("--views", args.views), ("--floor", args.floor),
                                        ("--floor-origin", args.floor_origin),
                                        ("--out", args.out)) if not value]
    if missing:
        raise HardwareError(f"driver calibrate needs {', '.join(missing)}")
    columns, rows = parse_board(args.board)
    try:
        x_m, y_m = (float(v) for v in args.floor_origin.split(","))
    except ValueError as e:
        raise HardwareError(f"--floor-origin: expected X,Y in metres, got "
                            f"{args.floor_origin!r}") from e
    calibration = calibrate(args.views, args.floor, columns=columns, rows=rows,
                            square_m=args.square_m, floor_origin_m=(x_m, y_m),
                            floor_yaw_deg=args.floor_yaw)
    calibration.save(args.out)
    m = calibration.camera_matrix
    print(f"calibration of {calibration.width}x{calibration.height}: fx {m[0, 0]:.1f} "
          f"fy {m[1, 1]:.1f} cx {m[0, 2]:.1f} cy {m[1, 2]:.1f} px, reprojection error "
          f"{calibration.rms_px:.3f} px; written to {args.out} (set driver.calibration_file)")
    return 0


def main(args: Any) -> int:
    """``lexlcm driver [probe|calibrate|hil] [CONFIG] [--camera SRC] [--kicker PORT] ...``.

    Without a word it runs the driver; ``probe`` checks each device once and
    ``calibrate`` writes a calibration file (:mod:`hardware_driver.probe`);
    ``hil`` runs the driver with the PyBullet world as its robot
    (:mod:`hardware_driver.hil`, ``run.world: hil``).

    Returns:
        0 after a clean stop (SIGINT, SIGTERM or SHUTDOWN); for probe, 1 if a part failed.

    Raises:
        HardwareError: a device is missing or failed (one line on the command line).
        ConfigError: a bad config value.
    """
    from lexlcm.config.loader import load_from_args
    from lexlcm.errors import ConfigError

    if not logging.getLogger().handlers:
        logging.basicConfig(level=logging.INFO,
                            format="%(asctime)s hardware_driver %(levelname)s %(message)s")
    words = getattr(args, "words", None)
    task = None
    if words is not None:
        words = list(words)
        if words and words[0] in ("probe", "calibrate", "hil"):
            task = words.pop(0)
        if len(words) > 1:
            raise ConfigError(f"expected at most one CONFIG, got {' '.join(words)!r}")
        args.config = words[0] if words else None
    if task == "calibrate":
        return _calibrate(args)
    config = load_from_args(args)
    driver_config = DriverConfig.from_dict(config.data["driver"])
    changes = {}
    if getattr(args, "camera", None):
        changes["camera"] = args.camera
    if getattr(args, "kicker", None):
        changes["kicker_port"] = args.kicker
    if changes:
        driver_config = driver_config.replace(**changes)
    if task == "hil":
        return _run_hil(config, driver_config)

    emulator = None
    port = driver_config.kicker_port
    if port == "emulator":
        from hardware_driver.emulator import KickerEmulator

        emulator = KickerEmulator(motion_s=driver_config.emulator_motion_s,
                                  watchdog_s=driver_config.emulator_watchdog_s,
                                  motion_cap_s=driver_config.emulator_motion_cap_s)
        port = emulator.start()
        log.info("kicker: firmware emulator on %s", port)
    if task == "probe":
        from hardware_driver.probe import probe

        try:
            return probe(driver_config, png_path=getattr(args, "out", None) or "probe.png",
                         kicker_port=port)
        finally:
            if emulator is not None:
                emulator.stop()
    try:
        _serve(config, driver_config, port, lambda: open_camera(driver_config.camera,
                                                                 driver_config))
    finally:
        if emulator is not None:
            emulator.stop()
    return 0


def _serve(config: Any, driver_config: DriverConfig, port: str,
           make_camera: Callable[[], Camera], experimenter: Any = None,
           kicker_poll_s: float = 0.01) -> None:
    """Open the kicker on ``port`` and the camera, and run the driver on the config's bus.

    ``kicker_poll_s``: the serial read timeout between two camera frames while a
    motion runs (:class:`~hardware_driver.kicker.KickerLink` ``poll_s``).
    """
    lcm_section = config.data["lcm"]
    perception = _build_perception(config)
    node = None
    driver = None
    listener = None
    try:
        kicker = KickerLink(port, baud=driver_config.kicker_baud,
                            ack_timeout_s=driver_config.kicker_ack_timeout_s,
                            retries=driver_config.kicker_retries,
                            motion_timeout_s=driver_config.kicker_motion_timeout_s,
                            poll_s=kicker_poll_s)
        camera = make_camera()
        node = Node(NODE_NAME, url=lcm_section["url"], prefix=lcm_section["prefix"],
                    heartbeat_period_s=lcm_section["heartbeat_period_s"])
        node.state = "starting"
        node.install_signal_handlers()
        listener = ControlListener(lcm_section["url"], lcm_section["prefix"])
        driver = Driver(node, camera, kicker, driver_config, perception, listener,
                        experimenter=experimenter)
        driver.open()
        driver.run()
    finally:
        try:
            if driver is not None:
                driver.close()
        finally:
            if node is not None:
                node.close()
            if listener is not None:
                listener.close()


def _run_hil(config: Any, driver_config: DriverConfig) -> int:
    """``lexlcm driver hil``: the driver with the PyBullet world as its robot (:mod:`.hil`)."""
    from hardware_driver.emulator import KickerEmulator
    from hardware_driver.hil import (
        SimulatedFirmware,
        SimulationCamera,
        SimulationHands,
        hil_driver_config,
        open_robot,
    )

    robot = open_robot(config)
    emulator = None
    try:
        driver_config = hil_driver_config(driver_config, robot.world.config)
        firmware = SimulatedFirmware(robot, watchdog_s=driver_config.emulator_watchdog_s,
                                     motion_cap_s=driver_config.emulator_motion_cap_s)
        emulator = KickerEmulator(firmware)
        port = emulator.start()
        log.info("hardware in the loop: the driver on the PyBullet world (seed %d), the "
                 "firmware emulator on %s", config.data["seed"], port)
        _serve(config, driver_config, port,
               lambda: SimulationCamera(robot, firmware, emulator,
                                        frame_rate_hz=driver_config.frame_rate_hz),
               experimenter=SimulationHands(robot),
               # a simulated camera has no frame period to wait for: read the line briefly
               kicker_poll_s=HIL_KICKER_POLL_S)
    finally:
        if emulator is not None:
            emulator.stop()
        robot.close()
    return 0
