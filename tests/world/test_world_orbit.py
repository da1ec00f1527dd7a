"""Moving around an object (actions 1 and 2) must not push it.

The robot circles at ``working_distance_m`` from the object's centre. A car (24 cm
long, 15 cm wide over its wheels) swept by the robot's front at 0.31 m was pushed
about 5 cm by each move and turned with the robot, so the robot could never get
behind it, where it rolls (measured: 81 % of moves pushed it, and it was kept near
34 degrees off the robot's line). At 0.33 m the robot clears every training and new
object.
"""

import pytest

from bullet_world.world import World

MOVES = 9  # 360 degrees in 40-degree moves


def _orbit(world: World, name: str, relative_yaw_deg: float, action: int
           ) -> tuple[list[float], list[float]]:
    """Per move: the object's displacement (m) and its axis angle to the robot's line (deg)."""
    world.start_trial(name, 0, relative_yaw_deg=relative_yaw_deg)
    pushed, angles = [], []
    for _ in range(MOVES):
        out = world.step(action)
        pushed.append(out.displacement_m)
        angles.append(world.ground_truth().relative_axis_deg)
    return pushed, angles


@pytest.mark.parametrize("name", ["car", "new_car", "box", "cylinder"])
@pytest.mark.parametrize("relative_yaw_deg", [10.0, 45.0, 80.0])
def test_circling_does_not_push_the_object(name, relative_yaw_deg):
    with World(seed=0) as world:
        assert world.config.working_distance_m == pytest.approx(0.33)
        for action in (1, 2):
            pushed, angles = _orbit(world, name, relative_yaw_deg, action)
            assert max(pushed) < 0.005, (action, pushed)
            # a full circle in 40-degree steps passes within 20 degrees of the axis
            assert min(angles) < 20.0, (action, angles)


def test_at_the_old_working_distance_circling_pushes_the_car():
    with World({"working_distance_m": 0.31}, seed=0) as world:
        pushed, angles = _orbit(world, "car", 45.0, 1)
    assert sum(d > 0.01 for d in pushed) >= MOVES // 2, pushed
    assert min(angles) > 20.0, angles  # it never gets behind the car
