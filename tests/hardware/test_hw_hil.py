"""The hardware-in-the-loop adapters (hardware_driver/hil.py, bullet_world/hil.py) and the driver.

Real pieces throughout: the PyBullet world, the firmware emulator on a pty,
:class:`~hardware_driver.kicker.KickerLink` over it, the learner's perception,
and the driver on a memq node.
"""

from __future__ import annotations

import math
import time

import lcm
import numpy as np
import pytest

from bullet_world.hil import SimulatedRobot
from bullet_world.world import World
from hardware_driver.camera import FrameSequencer
from hardware_driver.config import DriverConfig
from hardware_driver.emulator import KickerEmulator
from hardware_driver.geometry import BaseMove, circle_move, to_new_frame
from hardware_driver.hil import (
    SimulatedFirmware,
    SimulationCamera,
    SimulationHands,
    hil_driver_config,
)
from hardware_driver.kicker import HEARTBEAT, MOVE, KickerLink, KickerRefused, encode_line
from hardware_driver.node import HIL_KICKER_POLL_S, Driver
from lexlcm.bus.node import STEP_RESULT, TRIAL_EVENT, Node
from lexlcm.core.features import GreenCarpetPerception
from lexlcm.msgs import action_t, step_result_t, trial_event_t, world_control_t

pytestmark = pytest.mark.timeout(120)


class Loop:
    """The simulated robot, its firmware on a pty, the host's link, and the camera."""

    def __init__(self, seed: int = 0, watchdog_s: float = 0.25, wall_clock=time.monotonic):
        self.world = World({}, seed=seed)
        self.robot = SimulatedRobot(self.world)
        self.firmware = SimulatedFirmware(self.robot, watchdog_s=watchdog_s, wall_clock=wall_clock)
        self.emulator = KickerEmulator(self.firmware)
        self.port = self.emulator.start()
        self.link = KickerLink(self.port, poll_s=HIL_KICKER_POLL_S)
        self.camera = SimulationCamera(self.robot, self.firmware, self.emulator)
        self.camera.open()
        self.camera.start()
        self.frames = 0

    def idle(self) -> None:
        """What the driver does while the link waits: take a frame."""
        self.camera.grab(0.1)
        self.frames += 1

    def pose(self) -> tuple[float, float, float]:
        x, y, yaw_deg = self.world.ground_truth().robot_pose
        return x, y, yaw_deg

    def close(self) -> None:
        self.link.close()
        self.emulator.stop()
        self.robot.close()


@pytest.fixture
def loop():
    made = []

    def build(**kwargs) -> Loop:
        made.append(Loop(**kwargs))
        made[-1].link.open()
        return made[-1]

    yield build
    for item in made:
        item.close()


def robot_frame(pose0, point_xy):
    """A world point in the robot frame of ``pose0`` = (x, y, yaw_deg)."""
    x0, y0, yaw = pose0[0], pose0[1], math.radians(pose0[2])
    dx, dy = point_xy[0] - x0, point_xy[1] - y0
    return (math.cos(yaw) * dx + math.sin(yaw) * dy, -math.sin(yaw) * dx + math.cos(yaw) * dy)


def test_before_any_object_the_camera_sees_empty_carpet(loop):
    hil = loop()
    frame = hil.camera.grab(0.1)
    assert frame.pixels.shape == (240, 320, 3) and frame.encoding == "rgb8"
    assert not GreenCarpetPerception().perceive(frame.pixels).found


def test_each_frame_is_one_frame_period_of_physics_and_numbered_without_gaps(loop):
    hil = loop()
    sequencer = FrameSequencer(hil.camera.frame_rate_hz)
    t0 = hil.world.sim_time_s
    seqs = [sequencer.next(hil.camera.grab(0.1).camera_utime) for _ in range(6)]
    assert seqs == [0, 1, 2, 3, 4, 5] and sequencer.lost == 0
    # 30 Hz at 240 Hz physics: 8 steps a frame
    assert hil.world.sim_time_s - t0 == pytest.approx(6 / 30.0)


def test_the_experimenter_places_an_object_where_the_pybullet_world_would(loop):
    hil = loop()
    hands = SimulationHands(hil.robot)
    command = world_control_t()
    command.command, command.object_name, command.trial_index = \
        world_control_t.START_TRIAL, "box", 3
    hands.place(command)
    placed = hil.world.ground_truth()
    with World({}, seed=0) as reference:
        reference.start_trial("box", 3)
        expected = reference.ground_truth()
    assert placed.object_position == expected.object_position
    assert placed.robot_pose == expected.robot_pose
    assert GreenCarpetPerception().perceive(hil.camera.grab(0.1).pixels).found


def test_the_experimenter_refuses_an_unknown_object_naming_the_set(loop):
    hands = SimulationHands(loop().robot)
    command = world_control_t()
    command.command, command.object_name = world_control_t.PRESENT, "teapot"
    with pytest.raises(ValueError, match="unknown object 'teapot'.*ball"):
        hands.place(command)


def test_a_kick_strikes_the_object_and_leaves_the_base_where_it_was(loop):
    hil = loop()
    hil.robot.place("box", 0, trial=True)
    for _ in range(3):
        hil.idle()
    start_pose, start_object = hil.pose(), hil.world.ground_truth().object_position
    hil.link.kick(100, idle=hil.idle)
    # DONE came once the simulated motion had ended
    assert not hil.robot.moving and hil.robot.motions == [("kick", (100,))]
    end_pose = hil.pose()
    assert math.dist(start_pose[:2], end_pose[:2]) < 0.005
    assert abs(end_pose[2] - start_pose[2]) < 1.0
    moved = math.dist(start_object[:2], hil.world.ground_truth().object_position[:2])
    assert moved > 0.05                              # the box was pushed
    assert 5 < hil.frames < 60                        # the camera saw the motion, frame by frame


@pytest.mark.parametrize("angle_deg", [40.0, -40.0], ids=["ccw", "cw"])
def test_circling_moves_the_base_as_the_protocol_says(loop, angle_deg):
    hil = loop()
    hil.robot.place("box", 1, trial=True)
    pose0 = hil.pose()
    hil.link.circle(angle_deg, 0.33, idle=hil.idle)
    pose1 = hil.pose()
    expected = circle_move(0.33, angle_deg)
    x, y = robot_frame(pose0, pose1[:2])
    assert x == pytest.approx(expected.x_m, abs=0.01)
    assert y == pytest.approx(expected.y_m, abs=0.01)
    assert (pose1[2] - pose0[2] + 180) % 360 - 180 == pytest.approx(angle_deg, abs=1.5)
    # the pivot, a point 0.33 m ahead, is still 0.33 m straight ahead
    pivot = (pose0[0] + 0.33 * math.cos(math.radians(pose0[2])),
             pose0[1] + 0.33 * math.sin(math.radians(pose0[2])))
    assert robot_frame(pose1, pivot) == pytest.approx((0.33, 0.0), abs=0.01)


def test_a_base_move_goes_to_the_point_in_the_robot_frame(loop):
    hil = loop()
    hil.robot.place("box", 2, trial=True)
    pose0 = hil.pose()
    far = (pose0[0] + 2 * math.cos(math.radians(pose0[2])),
           pose0[1] + 2 * math.sin(math.radians(pose0[2])))
    before = robot_frame(pose0, far)
    hil.link.move(-0.10, 0.05, 15.0, idle=hil.idle)
    after = robot_frame(hil.pose(), far)
    assert after == pytest.approx(to_new_frame(before, BaseMove(-0.10, 0.05, 15.0)), abs=0.01)


def test_stop_halts_the_simulated_motion_where_it_is(loop):
    hil = loop()
    hil.robot.place("box", 2, trial=True)
    pose0 = hil.pose()
    frames = [0]

    def idle() -> None:
        hil.idle()
        frames[0] += 1
        if frames[0] == 5:
            raise RuntimeError("abandon the wait")

    with pytest.raises(RuntimeError):
        hil.link.move(-1.0, 0.0, 0.0, idle=idle)     # 2 s of driving, stopped after 5 frames
    hil.link.stop()
    assert not hil.robot.moving and hil.robot.stops == 1
    stopped = hil.pose()
    for _ in range(10):
        hil.idle()
    assert math.dist(stopped[:2], hil.pose()[:2]) < 0.005       # it holds where it stopped
    assert 0.05 < math.dist(pose0[:2], stopped[:2]) < 0.5


def start_long_move(hil, seq=900):
    """The host starts a long move (2 m back) and reads nothing more."""
    hil.link._write(encode_line(MOVE, seq, -2000, 0, 0))
    deadline = time.monotonic() + 2.0
    while not hil.robot.moving and time.monotonic() < deadline:
        time.sleep(0.01)
    assert hil.robot.moving


def test_the_watchdog_stops_the_simulated_robot_when_the_host_falls_silent(loop):
    hil = loop()
    hil.robot.place("box", 2, trial=True)
    start_long_move(hil)
    time.sleep(3 * hil.firmware.watchdog_s)
    # no frame, no robot time: the robot has not moved, and the watchdog waits for it
    assert hil.robot.moving and hil.firmware.stops == []
    frames = 0
    while hil.robot.moving and frames < 60:
        hil.idle()
        frames += 1
    # 2T = 0.5 s of robot time is 15 frames at 30 Hz: it stops in the 16th
    assert frames == 16
    assert [s.reason for s in hil.firmware.stops] == ["WATCHDOG"]
    assert 2 * hil.firmware.watchdog_s < hil.firmware.stops[0].silent_s \
        <= 2 * hil.firmware.watchdog_s + 1 / 30
    stopped = hil.pose()
    for _ in range(10):
        hil.idle()
    assert math.dist(stopped[:2], hil.pose()[:2]) < 0.005


def test_a_host_whose_loop_is_slow_but_beats_every_frame_keeps_the_robot_moving(loop):
    wall = [0.0]
    hil = loop(wall_clock=lambda: wall[0])
    hil.robot.place("box", 2, trial=True)
    start_long_move(hil)
    for k in range(10):
        wall[0] += 1.0                     # a second of wall time between frames: 4T
        hil.link._write(encode_line(HEARTBEAT, 901 + k))
        hil.idle()
    assert hil.robot.moving and hil.firmware.stops == []


def test_a_simulation_faster_than_the_wall_clock_does_not_make_the_beats_late(loop):
    wall = [0.0]
    hil = loop(wall_clock=lambda: wall[0])
    hil.robot.place("box", 2, trial=True)
    start_long_move(hil)
    for _ in range(30):                    # 1 s of robot time within no wall time
        hil.idle()
    assert hil.robot.moving and hil.firmware.stops == []
    wall[0] += 2 * hil.firmware.watchdog_s + 0.01   # now silent 2T by both clocks
    hil.idle()
    assert not hil.robot.moving
    assert [s.reason for s in hil.firmware.stops] == ["WATCHDOG"]


def test_a_latched_estop_refuses_simulated_motions(loop):
    hil = loop()
    hil.robot.place("box", 2, trial=True)
    hil.link.estop()
    with pytest.raises(KickerRefused, match="ESTOP"):
        hil.link.kick(100, idle=hil.idle)
    assert hil.robot.motions == []


# ---------------------------------------------------------------------- the driver on it

class DriverLoop(Loop):
    """:class:`Loop` with the real driver on a memq node, as ``lexlcm driver hil`` wires it."""

    def __init__(self, seed: int = 0):
        super().__init__(seed=seed)
        self.camera = SimulationCamera(self.robot, self.firmware, self.emulator)
        self.config = hil_driver_config(DriverConfig(), self.world.config)
        self.node = Node("hardware_driver", lc=lcm.LCM("memq://"), heartbeat_period_s=None)
        self.driver = Driver(self.node, self.camera, self.link, self.config,
                             GreenCarpetPerception(), experimenter=SimulationHands(self.robot))
        self.driver.open()
        self.seq = 0

    def control(self, kind: int, object_name: str = "", trial_index: int = 0, trial_id: int = 0):
        msg = world_control_t()
        msg.command, msg.object_name, msg.trial_index, msg.trial_id = \
            kind, object_name, trial_index, trial_id
        msg.phase = "behavior"
        return self.driver._on_control(msg)

    def act(self, action: int, trial_id: int = 0) -> step_result_t:
        self.seq += 1
        msg = action_t()
        msg.seq, msg.trial_id, msg.action = self.seq, trial_id, action
        replies = self.driver._on_action(msg)
        return next(reply for channel, reply in replies if channel == STEP_RESULT)

    def close(self) -> None:
        self.driver.close()
        self.node.close()
        self.emulator.stop()
        self.robot.close()


@pytest.fixture
def driver_loop():
    made = []

    def build(**kwargs) -> DriverLoop:
        made.append(DriverLoop(**kwargs))
        return made[-1]

    yield build
    for item in made:
        item.close()


def test_start_trial_places_the_object_and_answers_with_a_frame_of_it(driver_loop):
    hil = driver_loop()
    replies = hil.control(world_control_t.START_TRIAL, "cylinder", trial_index=4, trial_id=9)
    event = next(reply for channel, reply in replies if channel == TRIAL_EVENT)
    assert event.event == trial_event_t.START and event.trial_id == 9
    assert hil.world.ground_truth().object_name == "cylinder"
    refused = hil.control(world_control_t.PRESENT, "teapot", trial_index=0)
    assert refused.event == trial_event_t.REFUSED and "unknown object 'teapot'" in refused.detail


def test_circling_a_still_object_measures_almost_no_displacement(driver_loop):
    """The reward of circling is the object's motion, not the robot's: with the object at the
    pivot it is a centimetre or two of back-projection error (docs/hardware.md)."""
    hil = driver_loop()
    hil.control(world_control_t.START_TRIAL, "box", trial_index=0)
    for action in (action_t.CIRCLE_CW, action_t.CIRCLE_CCW):
        result = hil.act(action)
        assert result.status == step_result_t.STATUS_OK and not result.object_lost
        assert result.displacement_m < 0.03


def test_a_pushed_box_is_measured_within_a_centimetre_of_the_truth(driver_loop):
    hil = driver_loop()
    hil.control(world_control_t.START_TRIAL, "box", trial_index=0)
    start = np.array(hil.world.ground_truth().object_position[:2])
    result = hil.act(action_t.KICK)
    truth = float(np.linalg.norm(np.array(hil.world.ground_truth().object_position[:2]) - start))
    assert truth > 0.05 and not result.object_lost
    assert result.displacement_m == pytest.approx(truth, abs=0.01)


def test_an_object_kicked_out_of_view_is_rewarded_for_the_way_it_was_seen_to_go(driver_loop):
    """A ball kicked out of view was rewarded 0 (no after-point); its displacement is now
    measured to the last place the camera saw it, a lower bound of the true one."""
    hil = driver_loop()
    hil.control(world_control_t.START_TRIAL, "ball", trial_index=0)
    start = np.array(hil.world.ground_truth().object_position[:2])
    result = hil.act(action_t.KICK)
    assert result.object_lost and result.trial_done
    truth = float(np.linalg.norm(np.array(hil.world.ground_truth().object_position[:2]) - start))
    assert 0.4 < result.displacement_m <= truth + 0.02


def test_the_loop_is_repeatable_frame_for_frame(loop):
    """A command the host wrote before asking for a frame must act from that frame on, and a
    DONE must reach the host in the frame its motion ended, whichever thread and however
    loaded the machine (KickerEmulator.answer_pending, .deliver): the same commands then
    give the same physics, step for step."""
    runs = []
    for _ in range(2):
        hil = loop()
        hil.robot.place("box", 1, trial=True)
        starts = []
        original = hil.robot._start

        def start(kind, args, motion, hil=hil, starts=starts, original=original):
            starts.append((kind, hil.world.physics_steps))
            original(kind, args, motion)

        hil.robot._start = start
        hil.link.kick(100, idle=hil.idle)
        hil.link.circle(-40.0, 0.33, idle=hil.idle)
        hil.link.move(0.05, 0.0, 10.0, idle=hil.idle)
        runs.append((starts, hil.frames, hil.world.ground_truth().object_position, hil.pose()))
    assert runs[0] == runs[1]
    assert [kind for kind, _ in runs[0][0]] == ["kick", "circle", "move"]
