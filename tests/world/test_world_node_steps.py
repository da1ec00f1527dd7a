"""The world node's lockstep step (lcmtypes/PROTOCOL.md): the after-action frame first,
then the step result naming it; no frame after an action that lost the object."""

import pytest

from lexlcm.bus.node import ACTION, CAMERA, STEP_RESULT, TRIAL_EVENT, WORLD_CONTROL
from lexlcm.msgs import action_t, camera_frame_t, step_result_t, trial_event_t, world_control_t

pytestmark = pytest.mark.timeout(300)


def test_a_step_that_loses_the_object_names_no_frame_and_sends_none(memq_world):
    node, world = memq_world("learner", "steps/")
    got: list = []
    node.subscribe(TRIAL_EVENT, trial_event_t, lambda c, m: got.append(("event", m)))
    node.subscribe(CAMERA, camera_frame_t, lambda c, m: got.append(("frame", m)))
    node.subscribe(STEP_RESULT, step_result_t, lambda c, m: got.append(("result", m)))

    def spin() -> None:
        for _ in range(3):
            node.spin_once(0.01)

    start = world_control_t()
    start.seq, start.command, start.trial_id, start.trial_index = \
        1, world_control_t.START_TRIAL, 0, 0
    start.object_name = "box"
    node.publish(WORLD_CONTROL, start)
    spin()
    for seq, action in enumerate([1, 0], start=1):  # an orbit, a kick: the box stays
        msg = action_t()
        msg.seq, msg.trial_id, msg.action = seq, 0, action
        node.publish(ACTION, msg)
        spin()
    start.seq, start.trial_id, start.trial_index, start.object_name = 2, 1, 0, "ball"
    node.publish(WORLD_CONTROL, start)
    spin()
    msg = action_t()
    msg.seq, msg.trial_id, msg.action = 3, 1, 0  # the kicked ball rolls out of sight
    node.publish(ACTION, msg)
    spin()
    kinds = [kind for kind, _ in got]
    assert kinds == ["frame", "event", "frame", "result", "frame", "result",
                     "frame", "event", "result", "event"]
    frames = [m.frame_seq for kind, m in got if kind == "frame"]
    results = [m for kind, m in got if kind == "result"]
    assert [r.frame_seq for r in results] == [frames[1], frames[2], -1]
    assert [r.object_lost for r in results] == [False, False, True]
    assert results[2].trial_done and world.world.frames_rendered == 4
    end = got[-1][1]
    assert end.event == trial_event_t.END and end.last_frame_seq == frames[3]
