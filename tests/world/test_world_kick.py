"""Acceptance: rolling preferences are physical (paper section 3.1, Fig. 8).

The same kick, along and across each object's principal axis, from the same
trial start: a ball rolls both ways, a box slides a little both ways, a
cylinder rolls across its axis (kicked on its side) and slides along it
(kicked on a cap), a car rolls along its wheels and slides sideways.
"""

import pytest

from bullet_world.kicktable import format_kick_table, kick_table


@pytest.fixture(scope="module")
def rows():
    table = kick_table(seed=0, trial_index=0)
    print("\n" + format_kick_table(table))
    return {r.name: r for r in table}


def _shape_rows(rows, shape):
    chosen = [r for r in rows.values() if r.shape == shape]
    assert len(chosen) == 2, f"expected a training and a new {shape}"
    return chosen


def test_balls_roll_both_ways(rows):
    for r in _shape_rows(rows, "sphere"):
        assert r.along_m > 1.0 and r.across_m > 1.0, r


def test_boxes_slide_a_little_both_ways(rows):
    for r in _shape_rows(rows, "box"):
        assert 0.05 < r.along_m < 0.5 and 0.05 < r.across_m < 0.5, r


def test_cylinders_roll_across_and_slide_along(rows):
    for r in _shape_rows(rows, "cylinder"):
        assert r.across_m >= 3 * r.along_m, r


def test_cars_roll_along_and_slide_across(rows):
    for r in _shape_rows(rows, "car"):
        assert r.along_m >= 3 * r.across_m, r


def test_reward_scale_one_separates_rolling_from_sliding_by_dq_threshold(rows):
    """With reward = 1.0 x metres, every roll earns at least 1.0 more than every slide,
    so an action value learned on one kind exceeds DQ_threshold = 1.0 on the other."""
    rolls, slides = [], []
    for r in rows.values():
        if r.shape == "sphere":
            rolls += [r.along_reward, r.across_reward]
        elif r.shape == "box":
            slides += [r.along_reward, r.across_reward]
        elif r.shape == "cylinder":
            rolls.append(r.across_reward)
            slides.append(r.along_reward)
        else:
            rolls.append(r.along_reward)
            slides.append(r.across_reward)
    assert min(rolls) - max(slides) > 1.0, (rolls, slides)
