"""World API: trials, actions, trial end rules, reproducible trials, physical pushing."""

import math

import numpy as np
import pytest

from bullet_world import (ACTION_ANTICLOCKWISE, ACTION_CLOCKWISE, ACTION_KICK, World,
                          WorldConfig)


@pytest.fixture(scope="module")
def world():
    with World(seed=7) as w:
        yield w


def _robot_relative(gt):
    """Robot's distance to the object, its bearing from the object, and facing error (deg)."""
    ox, oy, _ = gt.object_position
    rx, ry, ryaw = gt.robot_pose
    bearing = math.atan2(ry - oy, rx - ox)
    facing = math.degrees(math.atan2(oy - ry, ox - rx)) - ryaw
    return (math.hypot(rx - ox, ry - oy), bearing,
            abs((facing + 180.0) % 360.0 - 180.0))


def test_start_trial_gives_a_frame_and_robot_at_working_distance(world):
    obs = world.start_trial("box", 0)
    assert obs.rgb.dtype == np.uint8 and obs.rgb.shape == (240, 320, 3)
    assert (obs.kind, obs.object_name, obs.index) == ("trial", "box", 0)
    gt = world.ground_truth()
    distance, _, facing_error = _robot_relative(gt)
    assert distance == pytest.approx(world.config.working_distance_m, abs=0.005)
    assert facing_error < 1.0
    assert gt.in_view and gt.on_carpet
    assert np.array_equal(world.render(), obs.rgb)


def test_a_trial_run_again_is_the_same_trial(world):
    first = world.start_trial("car", 4)
    gt_first = world.ground_truth()
    world.start_trial("ball", 9)
    world.step(ACTION_KICK)
    again = world.start_trial("car", 4)
    assert np.array_equal(first.rgb, again.rgb)
    assert world.ground_truth().object_position == gt_first.object_position


def test_trial_pose_depends_on_the_trial_index_not_on_presentations(world):
    world.start_trial("box", 1)
    pose_1 = world.ground_truth().object_position
    world.present("box", 1)
    pose_present = world.ground_truth().object_position
    world.start_trial("box", 2)
    pose_2 = world.ground_truth().object_position
    assert pose_1 != pose_2 and pose_1 != pose_present


@pytest.mark.parametrize("action, sign", [(ACTION_CLOCKWISE, -1), (ACTION_ANTICLOCKWISE, 1)],
                         ids=["clockwise", "anticlockwise"])
def test_move_around_keeps_distance_and_faces_the_object(world, action, sign):
    world.start_trial("cylinder", 3)
    before = _robot_relative(world.ground_truth())
    out = world.step(action)
    after = _robot_relative(world.ground_truth())
    turned = math.degrees((after[1] - before[1] + math.pi) % (2 * math.pi) - math.pi)
    # seen from above (z up), anticlockwise = increasing bearing
    assert turned == pytest.approx(sign * world.config.move_angle_deg, abs=1.0)
    assert after[0] == pytest.approx(world.config.working_distance_m, abs=0.005)
    assert after[2] < 1.0
    assert out.kicks == 0 and out.steps == 1 and not out.trial_done
    assert out.displacement_m < 0.02 and out.reward == pytest.approx(out.displacement_m)


def test_kick_on_a_box_is_not_lost_and_the_robot_comes_back(world):
    world.start_trial("box", 0, relative_yaw_deg=90)
    start = np.array(world.ground_truth().object_position[:2])
    out = world.step(ACTION_KICK)
    gt = world.ground_truth()
    moved = float(np.hypot(*(np.array(gt.object_position[:2]) - start)))
    assert out.displacement_m == pytest.approx(moved)
    assert 0.05 < out.displacement_m < 0.5
    assert not out.object_lost and out.kicks == 1 and not out.trial_done and out.reason is None
    distance, _, facing_error = _robot_relative(gt)
    assert distance == pytest.approx(world.config.working_distance_m, abs=0.005)
    assert facing_error < 1.0


def test_a_rolled_ball_is_lost_and_ends_the_trial(world):
    world.start_trial("ball", 0)
    out = world.step(ACTION_KICK)
    gt = world.ground_truth()
    assert out.object_lost and out.trial_done
    assert out.reason in ("off_carpet", "out_of_view")
    assert (out.reason == "off_carpet") == (not gt.on_carpet)
    assert out.displacement_m > 1.0
    with pytest.raises(RuntimeError, match="is over"):
        world.step(ACTION_KICK)


def test_a_step_asked_for_no_frame_when_lost_draws_none_and_changes_nothing_else():
    def roll(frame_when_lost: bool):
        with World(seed=7) as w:
            w.start_trial("box", 0, relative_yaw_deg=90)
            kept = w.step(ACTION_KICK, frame_when_lost=frame_when_lost)  # the box stays
            w.start_trial("ball", 0)
            frames = w.frames_rendered
            lost = w.step(ACTION_KICK, frame_when_lost=frame_when_lost)
            return kept, lost, w.frames_rendered - frames, w.ground_truth().object_position

    kept, lost, drawn, position = roll(False)
    kept_plain, lost_plain, drawn_plain, position_plain = roll(True)
    assert not kept.object_lost and np.array_equal(kept.rgb, kept_plain.rgb)
    assert lost.object_lost and lost.rgb is None and drawn == 0
    assert lost_plain.rgb is not None and drawn_plain == 1
    assert (lost.reward, lost.reason, lost.sim_time_s, position) == \
        (lost_plain.reward, lost_plain.reason, lost_plain.sim_time_s, position_plain)


def test_trial_ends_after_max_kicks():
    with World({"max_kicks": 2}, seed=1) as w:
        w.start_trial("box", 0, relative_yaw_deg=90)
        first = w.step(ACTION_KICK)
        second = w.step(ACTION_KICK)
    assert not first.trial_done
    assert second.trial_done and second.reason == "kicks" and second.kicks == 2


def test_trial_ends_at_the_step_limit():
    with World({"max_steps": 3}, seed=1) as w:
        w.start_trial("box", 0)
        outs = [w.step(ACTION_CLOCKWISE) for _ in range(3)]
    assert [o.trial_done for o in outs] == [False, False, True]
    assert outs[-1].reason == "step_limit" and outs[-1].steps == 3


def test_reward_is_displacement_times_scale():
    with World({"reward_scale": 2.5}, seed=2) as w:
        w.start_trial("box", 0, relative_yaw_deg=0)
        out = w.step(ACTION_KICK)
    assert out.displacement_m > 0.05
    assert out.reward == pytest.approx(2.5 * out.displacement_m, rel=1e-12)


@pytest.mark.parametrize("action", [3, -1, True, 1.0, "0"],
                         ids=["three", "negative", "bool", "float", "str"])
def test_bad_actions_are_refused(world, action):
    world.start_trial("box", 0)
    with pytest.raises(ValueError, match="action must be an int"):
        world.step(action)


def test_numpy_int_action_is_accepted(world):
    world.start_trial("box", 0)
    assert world.step(np.int64(ACTION_CLOCKWISE)).action == ACTION_CLOCKWISE


def test_step_without_trial_and_after_present_is_refused():
    with World(seed=0) as w:
        with pytest.raises(RuntimeError, match="start_trial"):
            w.step(ACTION_KICK)
        with pytest.raises(RuntimeError, match="start_trial"):
            w.ground_truth()
        obs = w.present("new_car", 3)
        assert obs.kind == "present" and obs.rgb.shape == (240, 320, 3)
        with pytest.raises(RuntimeError, match="start_trial"):
            w.step(ACTION_KICK)


def test_bad_indices_and_names_are_refused(world):
    with pytest.raises(ValueError, match="non-negative"):
        world.start_trial("box", -1)
    with pytest.raises(KeyError, match="did you mean 'box'"):
        world.start_trial("bx", 0)
    with pytest.raises(ValueError, match="seed"):
        World(seed=-1)


def test_robot_pushes_what_it_drives_into():
    """Regression: the base must be driven physically (a force-bounded constraint),
    not teleported through objects (resetBasePositionAndOrientation goes 32 mm in)."""
    with World(seed=0) as w:
        w.start_trial("box", 0, relative_yaw_deg=90)
        gt = w.ground_truth()
        rx, ry, yaw_deg = gt.robot_pose
        yaw = math.radians(yaw_deg)
        start = np.array(gt.object_position[:2])
        # white box: drive 0.25 m straight ahead, into the box
        w._drive_to(rx + 0.25 * math.cos(yaw), ry + 0.25 * math.sin(yaw), yaw)
        gt = w.ground_truth()
        moved = np.array(gt.object_position[:2]) - start
        along = moved @ np.array([math.cos(yaw), math.sin(yaw)])
        rx2, ry2, _ = gt.robot_pose
        gap = math.hypot(gt.object_position[0] - rx2, gt.object_position[1] - ry2)
    assert along > 0.1
    # base front face 0.15 m + kicker arm 0.02 m + half the box's width 0.06 m
    assert gap > 0.15 + 0.06


def test_world_config_object_is_used_as_is():
    config = WorldConfig.from_dict({"move_angle_deg": 30})
    with World(config, seed=0) as w:
        assert w.config is config
        assert w.n_actions == 3


def test_learner_facing_results_carry_pixels_not_simulator_state():
    """Perception must never read simulator state: only frames, reward and the lost flag."""
    from dataclasses import fields

    from bullet_world import Observation, StepOutcome
    assert {f.name for f in fields(Observation)} == {"rgb", "object_name", "index", "kind",
                                                     "sim_time_s"}
    assert {f.name for f in fields(StepOutcome)} == {
        "action", "reward", "displacement_m", "object_lost", "kicks", "steps", "trial_done",
        "reason", "rgb", "sim_time_s"}


def test_the_kick_comes_from_the_arms():
    """The box's slide grows with the arms' speed: faster fingers, a bigger impulse.

    At 8 rad/s the finger tips (0.085 m from the pivots) move at 0.68 m/s and the box
    slides v^2 / (2 (mu g + 0.03 g)) = 0.68^2 / (2 x 4.99) = 0.046 m (measured 0.059 m);
    the short strike (a 40 deg swing) gives the box less than the tips' speed at higher
    speeds, so the growth is below quadratic (measured 0.059, 0.081, 0.118 m: x2.0)."""
    slides = []
    for speed in (8.0, 12.0, 17.0):
        with World({"kick_arm_speed_rad_s": speed}, seed=0) as w:
            w.start_trial("box", 0, relative_yaw_deg=90)
            slides.append(w.step(ACTION_KICK).displacement_m)
    assert slides[0] < slides[1] < slides[2]
    assert 1.5 < slides[2] / slides[0] < 6.0
