"""outlier_visits: the suggested module's lone contradiction on a pair it knows little.

Numbers worked by hand (gamma 0.3, DQ_threshold 1.0, the trial error the largest over
its transitions, as in the shipped config). The module is a car's: in
state 0 a kick (action 0) rolled 2.0, 2.2 and 2.4 m, losing the object; in state 1
a kick slid 0.1 m three times, losing it too, and a move (action 1) came back to
state 1 three times. So Q(0, 0) = 2.2, Q(1, 0) = 0.1, V(1) = 0.1,
Q(1, 1) = 0 + 0.3 x 0.1 = 0.03, and the value range is [0, 2.2].
"""

from __future__ import annotations

import pytest

from lexlcm.core.mmrl import LearningModule, MultiModuleRL

KICK, MOVE = 0, 1


def car_module() -> LearningModule:
    module = LearningModule(2, 2, gamma=0.3)
    module.add_transitions([0, 0, 0], [KICK] * 3, [2.0, 2.2, 2.4], [-1] * 3, [True] * 3)
    module.add_transitions([1, 1, 1], [KICK] * 3, [0.1] * 3, [-1] * 3, [True] * 3)
    module.add_transitions([1, 1, 1], [MOVE] * 3, [0.0] * 3, [1, 1, 1], [False] * 3)
    module.plan()
    return module


def learner(outlier_visits, outlier_shortfall=False) -> MultiModuleRL:
    rl = MultiModuleRL(n_states=2, n_actions=2, seed=0, outlier_visits=outlier_visits,
                       outlier_shortfall=outlier_shortfall, trial_error="transition_max")
    rl.modules.append(car_module())
    return rl


def test_the_module_is_as_worked_out():
    module = car_module()
    assert module.q[0, KICK] == pytest.approx(2.2)
    assert module.q[1, KICK] == pytest.approx(0.1)
    assert module.q[1, MOVE] == pytest.approx(0.03)
    assert module.value_range() == pytest.approx((0.0, 2.2))


@pytest.mark.parametrize("outlier_visits, reliability", [
    pytest.param(None, 1.0 - 2.1, id="off"),          # |0.1 - 2.2| = 2.1 counts
    pytest.param(4, 1.0 - 0.0, id="3-visits-below-4"),  # the slide is not counted
    pytest.param(3, 1.0 - 2.1, id="3-visits-not-below-3"),
])
def test_a_lone_slide_where_the_module_rolled_three_times(outlier_visits, reliability):
    rl = learner(outlier_visits)
    rl.begin_trial(0)
    rl.observe(1, MOVE, 0.0, 1, False)       # target 0 + 0.3 x 0.1 = Q(1, 1): error 0
    info = rl.observe(0, KICK, 0.1, -1, True)  # a slide where it rolled
    assert info.reliability[0] == pytest.approx(reliability)
    result = rl.end_trial()
    assert result.created == (reliability < 0)
    assert result.module == (1 if result.created else 0)


def test_a_second_contradiction_counts_both():
    rl = learner(4)
    rl.begin_trial(0)
    rl.observe(0, KICK, 0.1, 1, False)       # slid and stayed: 0.1 + 0.3 x 0.1 = 0.13 vs 2.2
    info = rl.observe(0, KICK, 0.1, -1, True)  # and again: 2.1; the worst counts
    assert info.reliability[0] == pytest.approx(1.0 - 2.1)


def test_a_target_beyond_the_modules_range_counts():
    rl = learner(4)
    rl.begin_trial(0)
    # a 3.0 m roll where the module slid 0.1: 3.0 is beyond its range [0, 2.2]
    info = rl.observe(1, KICK, 3.0, -1, True)
    assert info.reliability[0] == pytest.approx(1.0 - 2.9)


def test_only_the_suggested_module_is_forgiven():
    rl = learner(4)
    rl.begin_trial(None)
    rl.observe(1, MOVE, 0.0, 1, False)
    info = rl.observe(0, KICK, 0.1, -1, True)
    assert info.reliability[0] == pytest.approx(1.0 - 2.1)


def test_the_kept_trial_teaches_the_module_the_poses_other_outcome():
    rl = learner(4)
    rl.begin_trial(0)
    rl.observe(1, MOVE, 0.0, 1, False)
    rl.observe(0, KICK, 0.1, -1, True)
    assert rl.end_trial().module == 0
    module = rl.modules[0]
    assert module.visits[0, KICK] == 4
    # rewards 2.0, 2.2, 2.4, 0.1: mean 1.675; the fourth visit is no longer below 4
    assert module.q[0, KICK] == pytest.approx(1.675)
    # their standard deviation sqrt(mean of squares - mean^2) = 0.9203: the spread now
    # tolerated there (spread_tolerance)
    assert module.target_spread[0, KICK] == pytest.approx(0.920258, abs=1e-6)


# --- outlier_shortfall: a failed roll is forgiven however often the pose rolled
@pytest.mark.parametrize("shortfall, reward, reliability", [
    # a slide (0.1) where the module rolled 2.2 on average: 3 visits, not below 3, but
    # the object went less far than predicted: not counted
    pytest.param(True, 0.1, 1.0 - 0.0, id="shortfall-forgiven"),
    pytest.param(False, 0.1, 1.0 - 2.1, id="without-it-the-visits-bound-holds"),
    # a 2.0 m roll in state 1, where it slid 0.1 three times: within the range [0, 2.2],
    # but the object went farther than predicted, so the visits bound holds: counted
    pytest.param(True, 2.0, 1.0 - 1.9, id="farther-than-predicted-counts"),
])
def test_outlier_shortfall(shortfall, reward, reliability):
    rl = learner(3, outlier_shortfall=shortfall)
    rl.begin_trial(0)
    rl.observe(1, MOVE, 0.0, 1, False)                 # error 0
    state = 0 if reward < 1.0 else 1
    info = rl.observe(state, KICK, reward, -1, True)
    assert info.reliability[0] == pytest.approx(reliability)


def test_outlier_shortfall_still_needs_the_target_within_range():
    # a target of -0.5 in state 0 falls short of Q = 2.2 but lies outside the module's
    # range [0, 2.2]: counted (|-0.5 - 2.2| = 2.7)
    rl = learner(3, outlier_shortfall=True)
    rl.begin_trial(0)
    info = rl.observe(0, KICK, -0.5, -1, True)
    assert info.reliability[0] == pytest.approx(1.0 - 2.7)
