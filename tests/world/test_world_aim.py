"""The kicker's aim error (``world.kick_aim_error_m``).

A real robot centres the object in its image before a kick, never exactly: the
strike passes a little beside the object's centre, so a pushed box turns as it
slides. With a perfect aim a box kicked across its axis slides straight and
stays in the same pose, kick after kick.
"""

import math

import numpy as np
import pytest

from bullet_world.world import ACTION_KICK, World


def _turns(world: World, name: str, trial: int, kicks: int) -> list[float]:
    """How far the object's heading turned (degrees, folded to [0, 90]) on each kick."""
    world.start_trial(name, trial, relative_yaw_deg=90.0, max_kicks=kicks + 1)
    turns = []
    for _ in range(kicks):
        before = world.ground_truth().object_heading_deg
        out = world.step(ACTION_KICK)
        assert not out.object_lost, f"{name} lost on trial {trial}"
        delta = abs((world.ground_truth().object_heading_deg - before + 90.0) % 180.0 - 90.0)
        turns.append(delta)
    return turns


def test_with_a_perfect_aim_a_box_slides_straight():
    with World({"kick_aim_error_m": 0.0}, seed=0) as world:
        turns = [t for trial in range(3) for t in _turns(world, "box", trial, 2)]
    assert max(turns) < 4.0, turns


def test_with_the_default_aim_error_a_pushed_box_turns():
    with World(seed=0) as world:
        assert world.config.kick_aim_error_m == pytest.approx(0.02)
        turns = [t for trial in range(3) for t in _turns(world, "box", trial, 2)]
    # an offset of 1-4 cm turns the box by about 10-35 degrees (measured)
    assert max(turns) > 8.0, turns
    assert sum(t > 4.0 for t in turns) >= 3, turns


def test_the_aim_error_is_part_of_the_trial_and_repeats_with_it():
    with World(seed=3) as world:
        first = _turns(world, "box", 7, 2)
        positions = world.ground_truth().object_position
        _turns(world, "box", 8, 1)  # another trial in between changes nothing
        again = _turns(world, "box", 7, 2)
        assert again == first
        assert world.ground_truth().object_position == positions


def test_the_aim_offset_is_bounded_at_two_standard_deviations():
    sigma = 0.05
    with World({"kick_aim_error_m": sigma}, seed=1) as world:
        for trial in range(6):
            world.start_trial("box", trial)
            x0, y0, yaw = world._robot_pose()
            world._aim()
            x1, y1, _ = world._robot_pose()
            # the step is sideways: perpendicular to the heading, at most 2 sigma
            along = (x1 - x0) * math.cos(yaw) + (y1 - y0) * math.sin(yaw)
            side = -(x1 - x0) * math.sin(yaw) + (y1 - y0) * math.cos(yaw)
            assert abs(along) < 0.01
            assert abs(side) <= 2 * sigma + 0.01


@pytest.mark.parametrize("bad", [-0.01, 0.5, "x"])
def test_bad_aim_error_is_refused_with_its_key(bad):
    from lexlcm.errors import ConfigError

    with pytest.raises(ConfigError, match="world.kick_aim_error_m"):
        World({"kick_aim_error_m": bad}, seed=0)


def test_aim_offsets_differ_between_kicks_and_trials():
    with World({"kick_aim_error_m": 0.02}, seed=0) as world:
        sides = []
        for trial in range(3):
            world.start_trial("box", trial)
            for _ in range(2):
                x0, y0, yaw = world._robot_pose()
                world._aim()
                x1, y1, _ = world._robot_pose()
                sides.append(-(x1 - x0) * math.sin(yaw) + (y1 - y0) * math.cos(yaw))
    assert len(set(np.round(sides, 4))) == len(sides), sides
