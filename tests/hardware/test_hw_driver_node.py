"""The driver node's side of the channel contract, in one process over memq://.

The learner side is a plain :class:`~lexlcm.bus.node.Node` with Requesters on the
same memq instance; the camera draws scenes that follow what the emulated
firmware has executed (tests/hardware/conftest.py), so a kick moves the object.
With SCENE_CONFIG the camera looks straight down from 1 m with f = 100 px:
one pixel is 1 cm on the floor and the image centre (80, 60) is the floor
point 0.31 m ahead, the working distance.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from hardware_driver.camera_images import ImageSequenceCamera
from hardware_driver.kicker import KickerRefused
from lexlcm.bus.node import (
    ACTION,
    CAMERA,
    HEARTBEAT,
    STEP_RESULT,
    TRIAL_EVENT,
    WORLD_CONTROL,
    Node,
    Requester,
)
from lexlcm.errors import TransportError
from lexlcm.msgs import (
    action_t,
    camera_frame_t,
    heartbeat_t,
    step_result_t,
    trial_event_t,
    world_control_t,
)

pytestmark = pytest.mark.timeout(120)

CENTRE = (80, 60)


def kicks(executed) -> int:
    return sum(1 for e in executed if e.verb == "K")


def still(executed):
    return CENTRE


class Learner:
    """Requesters for WORLD_CONTROL and ACTION on the rig's learner node."""

    def __init__(self, rig):
        self.rig = rig
        self.control = Requester(rig.learner, WORLD_CONTROL, TRIAL_EVENT, trial_event_t,
                                 reply_seq_field="control_seq", timeout_s=5.0, retries=0,
                                 start_seq=100)
        self.action = Requester(rig.learner, ACTION, STEP_RESULT, step_result_t, timeout_s=10.0,
                                retries=0, start_seq=1)

    def command(self, command: int, **fields) -> trial_event_t:
        msg = world_control_t()
        msg.command = command
        msg.trial_id = fields.pop("trial_id", -1)
        msg.trial_index = fields.pop("trial_index", -1)
        for name, value in fields.items():
            setattr(msg, name, value)
        return self.control.request(msg)

    def start(self, trial_id: int = 7, **fields) -> trial_event_t:
        fields.setdefault("object_name", "ball")
        fields.setdefault("phase", "behavior")
        return self.command(world_control_t.START_TRIAL, trial_id=trial_id, trial_index=0,
                            **fields)

    def act(self, action: int, trial_id: int = 7, timeout_s: float | None = None
            ) -> step_result_t:
        msg = action_t()
        msg.trial_id = trial_id
        msg.action = action
        return self.action.request(msg, timeout_s=timeout_s)


@pytest.fixture
def make(rig_factory):
    def build(scene, **config):
        rig = rig_factory(scene, **config)
        return rig, Learner(rig)
    return build


def test_start_trial_names_a_frame_of_the_trial(make):
    rig, learner = make(still)
    event = learner.start(trial_id=7, object_name="ball")
    assert (event.event, event.control_seq, event.trial_id) == (trial_event_t.START, 100, 7)
    assert (event.object_name, event.phase, event.trial_index) == ("ball", "behavior", 0)
    frame = rig.frames[event.first_frame_seq]      # published before the event
    assert frame.trial_id == 7
    assert rig.driver.trial_active


def test_a_kick_is_rewarded_by_the_measured_displacement(make):
    # the kick moves the disc 20 px to the right: 0.2 m on the floor
    rig, learner = make(lambda ex: (100, 60) if kicks(ex) else CENTRE, reward_scale=2.0)
    learner.start()
    result = learner.act(action_t.KICK)
    assert result.status == step_result_t.STATUS_OK
    assert result.displacement_m == pytest.approx(0.2, abs=1e-9)
    assert result.reward == pytest.approx(0.4, abs=1e-9)          # reward_scale 2 per metre
    assert (result.kicks_in_trial, result.steps_in_trial) == (1, 1)
    assert not result.trial_done and not result.object_lost
    assert rig.frames[result.frame_seq].trial_id == 7             # the named frame came first
    # Then the base went back to the working distance, facing the object at (0.31, -0.2):
    # bearing atan(0.2 / 0.31) = 32.829 deg to the right, distance 0.368917; the base moves
    # (1 - 0.31 / 0.368917) * (0.31, -0.2) = (0.04951, -0.03194) m and turns -32.829 deg.
    verbs = [(e.verb, e.args) for e in rig.emulator.firmware.executed]
    assert verbs == [("K", (100,)), ("M", (50, -32, -3283))]


def test_a_calibration_file_replaces_the_pinhole_model(make, tmp_path):
    """A floor homography of 2 cm a pixel (the pinhole scene is 1 cm): the same kick, 0.4 m."""
    import yaml

    path = tmp_path / "calibration.yaml"
    path.write_text(yaml.safe_dump({
        "width": 161, "height": 121,
        "camera_matrix": [[100.0, 0, 80.0], [0, 100.0, 60.0], [0, 0, 1]],
        "distortion": [0, 0, 0, 0, 0],
        # x = 0.31 + (60 - v) * 0.02 forward, y = (80 - u) * 0.02 left
        "floor_homography": [[0, -0.02, 1.51], [-0.02, 0, 1.6], [0, 0, 1]]}))
    rig, learner = make(lambda ex: (100, 60) if kicks(ex) else CENTRE,
                        calibration_file=str(path))
    learner.start()
    result = learner.act(action_t.KICK)
    assert result.displacement_m == pytest.approx(0.4, abs=1e-9)


@pytest.mark.parametrize("action, angle_cdeg", [(action_t.CIRCLE_CW, -4000),
                                                (action_t.CIRCLE_CCW, 4000)], ids=["cw", "ccw"])
def test_circling_a_still_object_gives_no_reward(make, action, angle_cdeg):
    # The disc stays at the image centre = the pivot 0.31 m ahead: the object did not move.
    rig, learner = make(still)
    learner.start()
    result = learner.act(action)
    assert result.status == step_result_t.STATUS_OK
    assert result.displacement_m == pytest.approx(0.0, abs=1e-9)
    assert (result.kicks_in_trial, result.steps_in_trial) == (0, 1)
    # 40 deg about the point 310 mm ahead; no approach (already at the working distance)
    assert [(e.verb, e.args) for e in rig.emulator.firmware.executed] == [
        ("R", (angle_cdeg, 310))]


def test_circling_takes_the_robot_motion_out_of_the_displacement(make):
    """A disc that stays put in the image while the robot circles has moved in the world."""
    # Disc 10 px above the centre: floor point (0.41, 0), 0.1 m beyond the pivot. Seen at the
    # same pixel after circling 90 deg anticlockwise, it must have moved: a still point would
    # appear at (0.31, -0.1) (test_geometry), so the displacement is |(0.41, 0) - (0.31, -0.1)|.
    rig, learner = make(lambda ex: (80, 50), circle_angle_deg=90.0, approach_after_action=False)
    learner.start()
    result = learner.act(action_t.CIRCLE_CCW)
    assert result.displacement_m == pytest.approx(math.hypot(0.1, 0.1), abs=1e-9)


def test_a_trial_ends_after_five_kicks(make):
    rig, learner = make(still)
    learner.start()
    results = [learner.act(action_t.KICK) for _ in range(5)]
    assert [r.kicks_in_trial for r in results] == [1, 2, 3, 4, 5]
    assert [r.trial_done for r in results] == [False] * 4 + [True]
    assert results[-1].done_reason == trial_event_t.REASON_KICKS_DONE
    rig.learner.spin_once(0.0)
    end = rig.events[-1]
    assert (end.event, end.control_seq, end.reason) == (trial_event_t.END, -1,
                                                       trial_event_t.REASON_KICKS_DONE)
    assert (end.kicks, end.steps, end.last_frame_seq) == (5, 5, results[-1].frame_seq)
    assert not rig.driver.trial_active
    # after the trial, frames carry trial_id -1 and actions are refused
    msg, _ = rig.driver.pump()
    assert msg.trial_id == -1
    assert learner.act(action_t.KICK).status == step_result_t.STATUS_NO_TRIAL


def test_the_step_limit_ends_a_trial(make):
    rig, learner = make(still)
    learner.start(max_steps=2)
    first, second = learner.act(action_t.CIRCLE_CW), learner.act(action_t.CIRCLE_CCW)
    assert not first.trial_done
    assert second.trial_done and second.done_reason == trial_event_t.REASON_STEP_LIMIT


def test_an_object_kicked_out_of_view_is_lost(make):
    rig, learner = make(lambda ex: None if kicks(ex) else CENTRE)
    learner.start()
    result = learner.act(action_t.KICK)
    assert result.object_lost and result.trial_done
    assert result.done_reason == trial_event_t.REASON_OBJECT_LOST
    assert result.displacement_m == 0.0              # no after-position: nothing measured
    rig.learner.spin_once(0.0)
    assert rig.events[-1].reason == trial_event_t.REASON_OBJECT_LOST
    # lost objects are not approached
    assert [e.verb for e in rig.emulator.firmware.executed] == ["K"]


def test_a_retried_action_is_answered_from_memory(make):
    rig, learner = make(still)
    learner.start()
    request = action_t()
    request.utime, request.seq, request.trial_id, request.action = 123, 55, 7, action_t.KICK
    rig.learner.publish(ACTION, request)                # utime set: a re-publish is the same bytes
    rig.learner.spin(until=lambda: rig.results, timeout_s=10.0)
    first = rig.results[0]
    assert (first.seq, first.status) == (55, step_result_t.STATUS_OK)
    frames_before = dict(rig.frames)
    repeats = []
    rig.learner.subscribe(CAMERA, camera_frame_t, lambda ch, m: repeats.append(m.frame_seq))
    rig.learner.publish(ACTION, request)
    rig.learner.spin(until=lambda: len(rig.results) == 2, timeout_s=10.0)
    assert rig.results[1].encode() == first.encode()   # the cached reply, byte for byte
    assert repeats == [first.frame_seq]                 # with the same after-action frame
    assert rig.frames == frames_before
    assert kicks(rig.emulator.firmware.executed) == 1  # and nothing kicked twice
    assert rig.driver.action_replier.stats["replayed"] == 1


@pytest.mark.parametrize("trial_id, action, status", [
    pytest.param(8, action_t.KICK, step_result_t.STATUS_WRONG_TRIAL, id="wrong-trial"),
    pytest.param(7, 7, step_result_t.STATUS_BAD_ACTION, id="bad-action"),
])
def test_refused_actions_move_nothing(make, trial_id, action, status):
    rig, learner = make(still)
    learner.start(trial_id=7)
    result = learner.act(action, trial_id=trial_id)
    assert result.status == status
    assert (result.kicks_in_trial, result.steps_in_trial, result.reward) == (0, 0, 0.0)
    assert rig.emulator.firmware.executed == []


def test_an_action_without_a_trial_is_refused(make):
    rig, learner = make(still)
    assert learner.act(action_t.KICK).status == step_result_t.STATUS_NO_TRIAL
    assert rig.emulator.firmware.executed == []


def test_start_without_an_object_in_view_is_refused(make):
    rig, learner = make(lambda ex: None)
    event = learner.start()
    assert event.event == trial_event_t.REFUSED
    assert "no object in view within 0.2 s" in event.detail
    assert not rig.driver.trial_active


def test_world_control_life_cycle(make):
    rig, learner = make(still)
    assert learner.start(trial_id=3).event == trial_event_t.START
    again = learner.start(trial_id=4)
    assert again.event == trial_event_t.REFUSED and "trial 3 is active" in again.detail
    kick = action_t()
    kick.utime, kick.seq, kick.trial_id, kick.action = 123, 9, 3, action_t.KICK
    rig.learner.publish(ACTION, kick)
    rig.learner.spin(until=lambda: rig.results, timeout_s=10.0)
    assert rig.results[-1].status == step_result_t.STATUS_OK
    end = learner.command(world_control_t.END_TRIAL, trial_id=3)
    assert (end.event, end.reason, end.kicks, end.steps, end.trial_id) == \
        (trial_event_t.END, trial_event_t.REASON_ABORTED, 1, 1, 3)
    # END_TRIAL with no active trial repeats the last trial's END with the new control_seq
    repeat = learner.command(world_control_t.END_TRIAL, trial_id=3)
    assert (repeat.event, repeat.reason, repeat.trial_id, repeat.kicks) == \
        (trial_event_t.END, trial_event_t.REASON_ABORTED, 3, 1)
    assert repeat.control_seq == end.control_seq + 1 and repeat.seq > end.seq
    reset = learner.command(world_control_t.RESET)
    assert reset.event == trial_event_t.RESET_DONE
    # RESET forgot the answered ACTIONs: the same bytes again are a new request (and no
    # trial is active any more), not a replay of the old STATUS_OK
    rig.learner.publish(ACTION, kick)
    rig.learner.spin(until=lambda: len(rig.results) == 2, timeout_s=10.0)
    assert rig.results[-1].status == step_result_t.STATUS_NO_TRIAL
    unknown = learner.command(42)
    assert unknown.event == trial_event_t.REFUSED and "unknown command 42" in unknown.detail
    bye = learner.command(world_control_t.SHUTDOWN)
    assert bye.event == trial_event_t.SHUTTING_DOWN
    rig.driver.run()                                   # returns at once after SHUTDOWN
    # event seqs count every event from 0
    assert [e.seq for e in rig.events] == list(range(len(rig.events)))


def test_present_names_a_frame_outside_any_trial(make):
    rig, learner = make(still)
    learner.start(trial_id=5)
    event = learner.command(world_control_t.PRESENT, object_name="new_ball", phase="teach")
    assert (event.event, event.object_name, event.phase, event.trial_id) == \
        (trial_event_t.PRESENTED, "new_ball", "teach", -1)
    assert rig.frames[event.first_frame_seq].trial_id == -1
    assert not rig.driver.trial_active                 # presenting abandons the trial


def test_a_kicker_failure_stops_the_driver_with_a_clear_error(make):
    rig, learner = make(still)
    learner.start()
    rig.emulator.firmware.fail_next("STALL")
    with pytest.raises(TransportError, match="no reply"):  # the learner gets no reply
        learner.act(action_t.KICK, timeout_s=1.0)
    assert isinstance(rig.driver.fatal, KickerRefused)
    assert rig.driver.fatal.reason == "STALL"
    assert rig.driver_node.stop_requested
    with pytest.raises(KickerRefused, match=rig.emulator.port):
        rig.driver.run()


def test_a_stop_request_during_an_action_stops_the_motors(make):
    state = {"node": None, "armed": False, "frames": 0}

    def on_frame(count):
        if state["armed"]:
            state["frames"] += 1
            if state["frames"] == 3:
                state["node"].stop()

    rig, learner = make(still)
    rig.camera.on_frame = on_frame
    state["node"] = rig.driver_node
    learner.start()
    rig.emulator.firmware.motion_s = 1.0
    state["armed"] = True
    with pytest.raises(TransportError, match="no reply"):
        learner.act(action_t.KICK, timeout_s=1.5)
    assert [e.verb for e in rig.emulator.firmware.executed] == ["K", "S"]
    assert rig.driver.fatal is None


def test_heartbeats_go_on_during_a_long_action(emulator, rig_factory):
    rig = rig_factory(still)
    rig.driver_node.heartbeat_period_s = 0.02
    beats = []
    rig.learner.subscribe(HEARTBEAT, heartbeat_t, lambda ch, m: beats.append(m))
    learner = Learner(rig)
    learner.start()
    emulator.firmware.motion_s = 0.4                   # 20 periods
    learner.act(action_t.KICK)
    rig.learner.spin_once(0.0)
    during = [b for b in beats if b.node == "hardware_driver" and b.state == "acting"]
    assert during
    # the first one was sent while the arms were still moving: the kick is not counted yet
    names = dict(zip(during[0].counter_names, during[0].counter_values))
    assert names["ACTION:kicks"] == 0 and names["KICKER:commands"] >= 2


def test_the_images_camera_publishes_the_recorded_frames_in_order(tmp_path, emulator):
    import lcm

    from hardware_driver.config import DriverConfig
    from hardware_driver.kicker import KickerLink
    from hardware_driver.node import Driver
    from lexlcm.bus.node import CAMERA
    from lexlcm.core.features import GreenCarpetPerception
    from lexlcm.msgs import camera_frame_t

    values = [30, 90, 150, 210]
    for i, v in enumerate(values):
        image = np.full((24, 32, 3), (v, 255 - v, 7), np.uint8)  # RGB
        cv2.imwrite(str(tmp_path / f"img{i:02d}.png"), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    lc = lcm.LCM("memq://")
    driver_node = Node("hardware_driver", lc=lc, heartbeat_period_s=None)
    learner = Node("learner", lc=lc, heartbeat_period_s=None)
    received = []
    learner.subscribe(CAMERA, camera_frame_t, lambda ch, m: received.append(m))
    config = DriverConfig(image_width=32, image_height=24)
    camera = ImageSequenceCamera(str(tmp_path / "*.png"), frame_rate_hz=200.0, loop=True,
                                 width=32, height=24)
    driver = Driver(driver_node, camera, KickerLink(emulator.port), config,
                    GreenCarpetPerception())
    driver.open()
    try:
        while len(received) < 6:
            driver.pump()
            learner.spin_once(0.0)
    finally:
        driver.close()
        driver_node.close()
        learner.close()
    assert [m.frame_seq for m in received[:6]] == [0, 1, 2, 3, 4, 5]
    assert [m.data[0] for m in received[:6]] == [30, 90, 150, 210, 30, 90]  # R of pixel 0
    assert all((m.encoding, m.width, m.height, m.trial_id) == ("rgb8", 32, 24, -1)
               for m in received)
    # camera_utime: when each fell due on the monotonic clock, 5 ms a frame at 200 Hz
    assert [m.camera_utime - received[0].camera_utime for m in received[:3]] == [0, 5000, 10000]
