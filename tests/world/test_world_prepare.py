"""A prepared trial (World.prepare_trial, WORLD_CONTROL PREPARE_TRIAL) is the trial that
start_trial would begin: the same first frame and the same steps after it, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from bullet_world import World
from lexlcm.bus import conversions as conv
from lexlcm.bus.node import CAMERA, TRIAL_EVENT, WORLD_CONTROL
from lexlcm.msgs import camera_frame_t, trial_event_t, world_control_t

pytestmark = pytest.mark.timeout(300)

ACTIONS = [1, 0, 2, 0]


def trace(world: World, first: np.ndarray) -> list:
    """The first frame and what the actions after it give, exactly, and when (the world's
    clock counts every physics step it ever ran)."""
    out = [first.tobytes()]
    for action in ACTIONS:
        step = world.step(action)
        out.append((step.rgb.tobytes(), step.reward.hex(), step.kicks, step.trial_done,
                    tuple(world.ground_truth().object_position), step.sim_time_s))
        if step.trial_done:
            break
    return out


def session(prepare: bool, between: str | None = None) -> tuple[list, int, int]:
    """A presentation, then trial 3 of the car (prepared first, and ``between`` done after
    preparing): its trace, and the physics steps and frames from preparing to its end."""
    with World(seed=7) as world:
        world.present("box", 0)
        steps, frames = world.physics_steps, world.frames_rendered
        if prepare:
            world.prepare_trial("car", 3)
            world.prepare_trial("car", 3)  # again: nothing more is done
        if between == "present":
            world.present("ball", 1)
        elif between == "other_start":
            world.start_trial("ball", 1)
            world.step(0)
        elif between == "other_prepare":
            world.prepare_trial("car", 4)
        first = world.start_trial("car", 3).rgb
        out = trace(world, first)
        return out, world.physics_steps - steps, world.frames_rendered - frames


def test_a_prepared_trial_is_the_trial_a_plain_start_begins():
    # the same frames and steps, and not one physics step or frame more
    assert session(prepare=True) == session(prepare=False)


@pytest.mark.parametrize("between", ["present", "other_start", "other_prepare"])
def test_anything_between_preparing_and_starting_sets_the_trial_up_again(between):
    prepared, _, frames = session(prepare=True, between=between)
    plain, _, plain_frames = session(prepare=False,
                                     between=None if between == "other_prepare" else between)
    # the same trial, later on the world's clock by the prepared trial's settling
    assert [step[:-1] for step in prepared[1:]] == [step[:-1] for step in plain[1:]]
    assert prepared[0] == plain[0]
    assert frames > plain_frames  # the prepared frame was drawn for nothing


def test_preparing_during_a_trial_is_refused():
    with World(seed=7) as world:
        world.start_trial("box", 0)
        with pytest.raises(RuntimeError, match="trial 0 is running"):
            world.prepare_trial("car", 3)
        assert world.trial_active


def test_the_world_node_does_not_answer_a_prepare_and_starts_the_prepared_trial(memq_world):
    node, world = memq_world("caregiver", "prep/")
    events: list[trial_event_t] = []
    frames: list[camera_frame_t] = []
    node.subscribe(TRIAL_EVENT, trial_event_t, lambda c, m: events.append(m))
    node.subscribe(CAMERA, camera_frame_t, lambda c, m: frames.append(m))
    def send(command: int, seq: int, trial_id: int, name: str) -> None:
        msg = world_control_t()
        msg.seq, msg.command, msg.trial_id, msg.trial_index = seq, command, trial_id, trial_id
        msg.object_name = name
        node.publish(WORLD_CONTROL, msg)
        for _ in range(3):
            node.spin_once(0.01)

    send(world_control_t.PREPARE_TRIAL, 1, 3, "car")
    send(world_control_t.PREPARE_TRIAL, 2, 0, "no_such_object")  # dropped, unanswered
    assert events == [] and frames == []
    assert world.world.frames_rendered == 1  # the prepared trial's first frame
    send(world_control_t.START_TRIAL, 3, 3, "car")
    assert [(e.event, e.control_seq, e.trial_id) for e in events] == \
        [(trial_event_t.START, 3, 3)]
    assert world.world.frames_rendered == 1
    with World(seed=7) as plain:
        rgb = plain.start_trial("car", 3).rgb
    assert np.array_equal(conv.image_from_msg(frames[0]), rgb)
    # during the trial, a PREPARE is ignored: the trial goes on
    send(world_control_t.PREPARE_TRIAL, 4, 4, "ball")
    send(world_control_t.PREPARE_PRESENT, 5, 5, "ball")
    assert world.world.trial_active and world.world.frames_rendered == 1
    assert [e.event for e in events] == [trial_event_t.START]


def presented(prepare: str | None) -> tuple[bytes, bytes, int]:
    """Present the ball (prepared as ``prepare`` says), then start the car's trial 3:
    both first frames and the frames drawn in all."""
    with World(seed=7) as world:
        world.present("box", 0)
        if prepare == "present":
            world.prepare_present("ball", 5)
        elif prepare == "other":
            world.prepare_present("ball", 6)
        shown = world.present("ball", 5).rgb
        started = world.start_trial("car", 3).rgb
        return shown.tobytes(), started.tobytes(), world.frames_rendered


def test_a_prepared_presentation_is_the_one_a_plain_present_shows():
    plain = presented(None)
    assert presented("present") == plain
    other = presented("other")
    assert other[:2] == plain[:2] and other[2] == plain[2] + 1
