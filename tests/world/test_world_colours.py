"""Acceptance: the shipped colours keep the paper's difficulty (section 3.1, 3.5).

Computed with lexlcm.core.features' UV histogram (eq. (14) chi-square) on the
object region found by the green-carpet perception in rendered frames:

* the new ball is closer to the new cylinder seen from its cap than to the old ball;
* the new car is close in colour to the boxes;
* by colour alone (nearest training object), at most one new object gets its right label.
"""

import numpy as np
import pytest

from bullet_world import World
from lexlcm.core.features import GreenCarpetPerception, UVHistogram, chi_square

N_VIEWS = 10


@pytest.fixture(scope="module")
def histograms():
    perception = GreenCarpetPerception(features=UVHistogram(bins=16))
    out = {}
    with World(seed=5) as world:
        for spec in world.objects:
            views = []
            for i in range(N_VIEWS):
                percept = perception.perceive(world.present(spec.name, i).rgb)
                assert percept.found
                views.append(percept.features)
            out[spec.name] = np.array(views)
        # the new cylinder seen from its cap: its axis along the camera's heading
        world.start_trial("new_cylinder", 0, relative_yaw_deg=0)
        out["new_cylinder_cap"] = perception.perceive(world.render()).features[None, :]
        objects = world.objects
    return objects, out


def _mean(h, name):
    return h[name].mean(axis=0)


def test_new_ball_is_closer_to_the_new_cylinders_cap_than_to_the_old_ball(histograms):
    _, h = histograms
    to_cap = chi_square(_mean(h, "new_ball"), h["new_cylinder_cap"][0])
    to_ball = chi_square(_mean(h, "new_ball"), _mean(h, "ball"))
    print(f"\nchi2(new_ball, new_cylinder cap) = {to_cap:.2f}, "
          f"chi2(new_ball, ball) = {to_ball:.2f}")
    assert to_cap < to_ball


def test_new_car_is_closest_to_the_box(histograms):
    objects, h = histograms
    distances = {o.name: chi_square(_mean(h, "new_car"), _mean(h, o.name))
                 for o in objects.with_role("training")}
    print(f"\nchi2(new_car, training objects) = "
          f"{ {k: round(v, 2) for k, v in distances.items()} }")
    assert min(distances, key=distances.get) == "box"


def test_colour_alone_names_at_most_one_new_object_right(histograms):
    objects, h = histograms
    training = objects.with_role("training")
    centres = {o.label: _mean(h, o.name) for o in training}
    right = 0
    for spec in objects.with_role("new"):
        votes = [min(centres, key=lambda label: chi_square(view, centres[label]))
                 for view in h[spec.name]]
        named = max(sorted(set(votes)), key=votes.count)
        print(f"\n{spec.name}: colour says {named!r} ({votes.count(named)}/{len(votes)} views)")
        right += named == spec.label
    assert right <= 1
