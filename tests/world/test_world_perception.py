"""Acceptance: frames rendered in the world give the learner the paper's state (section 3.2.3).

lexlcm.core.features' green-carpet perception must find the object's principal
axis within 15 degrees of the truth (the object's long axis projected with the
camera's matrices) in at least 90% of seeded views of the elongated objects,
and the uncertain-axis state for the balls in at least 90% of theirs.
"""

import numpy as np
import pytest

from bullet_world import World
from lexlcm.core.features import GreenCarpetPerception

N_ELONGATED_VIEWS = 200
N_BALL_VIEWS = 60


@pytest.fixture(scope="module")
def world():
    with World(seed=11) as w:
        yield w


@pytest.fixture(scope="module")
def perception():
    return GreenCarpetPerception()


def _axis_error_deg(a: float, b: float) -> float:
    """Difference of two axis directions (mod 180), in [0, 90]."""
    return abs((a - b + 90.0) % 180.0 - 90.0)


def test_axis_error_folds_mod_180():
    assert _axis_error_deg(89.0, -89.0) == pytest.approx(2.0)
    assert _axis_error_deg(10.0, -80.0) == pytest.approx(90.0)
    assert _axis_error_deg(-45.0, -30.0) == pytest.approx(15.0)


def test_principal_axis_matches_the_projected_axis(world, perception):
    names = [o.name for o in world.objects if o.elongated]
    errors = {n: [] for n in names}
    for i in range(N_ELONGATED_VIEWS):
        name = names[i % len(names)]
        percept = perception.perceive(world.present(name, i).rgb)
        truth = world.ground_truth().axis_image_deg
        errors[name].append(_axis_error_deg(percept.theta_deg, truth) if percept.found
                            else 90.0)
    every = np.concatenate([errors[n] for n in names])
    print(f"\naxis error over {len(every)} views: median {np.median(every):.1f} deg, "
          f"90th percentile {np.percentile(every, 90):.1f} deg, max {every.max():.1f} deg")
    for n in names:
        print(f"  {n:<14} within 15 deg: {np.mean(np.array(errors[n]) <= 15):.0%}")
    assert np.mean(every <= 15.0) >= 0.9


def test_balls_get_the_uncertain_axis_state(world, perception):
    balls = [o.name for o in world.objects if not o.elongated]
    assert balls == ["ball", "new_ball"]
    states = []
    for i in range(N_BALL_VIEWS):
        percept = perception.perceive(world.present(balls[i % 2], 1000 + i).rgb)
        states.append(percept.state)
    uncertain = np.mean(np.array(states) == perception.n_axis_states)
    print(f"\nballs: uncertain axis in {uncertain:.0%} of {N_BALL_VIEWS} views")
    assert uncertain >= 0.9


def test_frames_show_only_carpet_without_the_object(world, perception):
    """The scene must show nothing but green around the object: the robot's own
    parts in view and the floor beyond the carpet are background."""
    world.start_trial("ball", 0)
    world.step(0)  # the ball rolls away out of sight
    assert not world.ground_truth().in_view
    assert not perception.perceive(world.render()).found


def test_car_from_behind_and_from_the_side_have_different_axes(world, perception):
    """A camera too low makes a car seen from behind a horizontal blob (facts.md):
    from behind the axis must be near vertical, from the side near horizontal."""
    world.start_trial("car", 0, relative_yaw_deg=0)
    behind = perception.perceive(world.render())
    world.start_trial("car", 0, relative_yaw_deg=90)
    side = perception.perceive(world.render())
    assert abs(behind.theta_deg) > 60 and behind.elongation > 1.3
    assert abs(side.theta_deg) < 30 and side.elongation > 1.3
