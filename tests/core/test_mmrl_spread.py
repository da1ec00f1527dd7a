"""Spread tolerance: eq. (7) errors counted beyond the spread of a module's own targets.

Numbers worked by hand (gamma 0.3).
"""

from __future__ import annotations

import numpy as np
import pytest

from lexlcm.core.mmrl import LearningModule, MultiModuleRL

GAMMA = 0.3


def two_outcome_module() -> LearningModule:
    """A kick (action 0) in state 0 gave 1.0 once and 3.0 once, each losing the object."""
    module = LearningModule(2, 2, gamma=GAMMA)
    module.add_transitions([0, 0], [0, 0], [1.0, 3.0], [-1, -1], [True, True])
    module.plan()
    return module


def test_spread_of_rewards_is_their_standard_deviation():
    module = two_outcome_module()
    # mean 2, variance ((1-2)^2 + (3-2)^2) / 2 = 1; the terminal adds nothing
    assert module.q[0, 0] == pytest.approx(2.0)
    assert module.target_spread[0, 0] == pytest.approx(1.0)
    # pairs learnt fewer than twice have no spread
    assert module.target_spread[1, 0] == 0.0 and module.target_spread[0, 1] == 0.0


def test_spread_of_successor_values():
    # (1, 0): reward 2 and lost, twice -> Q(1,0) = 2 = V(1)
    # (0, 0): reward 0, once to state 1 and once lost -> Q(0,0) = 0.3 * 0.5 * 2 = 0.3
    module = LearningModule(2, 2, gamma=GAMMA)
    module.add_transitions([1, 1, 0, 0], [0, 0, 0, 0], [2.0, 2.0, 0.0, 0.0],
                           [-1, -1, 1, -1], [True, True, False, True])
    module.plan()
    assert module.q[0, 0] == pytest.approx(0.3)
    # V(s') is 2 or 0 with probability 1/2: variance 1, times gamma^2 -> sd 0.3
    assert module.target_spread[0, 0] == pytest.approx(0.3)
    assert module.target_spread[1, 0] == pytest.approx(0.0)


@pytest.mark.parametrize("tolerance, reliability", [
    pytest.param(False, 1.0 - 1.5, id="plain-eq-7"),    # |3.5 - 2| = 1.5 -> -0.5
    pytest.param(True, 1.0 - 0.5, id="beyond-spread"),  # 1.5 - sd 1.0 = 0.5 -> +0.5
])
def test_spread_tolerance_counts_only_the_error_beyond_the_spread(tolerance, reliability):
    learner = MultiModuleRL(n_states=2, n_actions=2, seed=0, spread_tolerance=tolerance)
    learner.modules.append(two_outcome_module())
    learner.begin_trial(None)
    info = learner.observe(0, 0, 3.5, -1, True)
    assert info.reliability[0] == pytest.approx(reliability)
    assert learner.end_trial().created == (reliability < 0)


def test_an_error_inside_the_spread_is_zero():
    learner = MultiModuleRL(n_states=2, n_actions=2, seed=0, spread_tolerance=True)
    learner.modules.append(two_outcome_module())
    learner.begin_trial(None)
    assert learner.observe(0, 0, 2.6, -1, True).action_value_error[0] == 0.0


def test_reward_squares_survive_a_checkpoint():
    learner = MultiModuleRL(n_states=2, n_actions=2, seed=0, spread_tolerance=True)
    learner.modules.append(two_outcome_module())
    again = MultiModuleRL(n_states=2, n_actions=2, seed=0, spread_tolerance=True)
    again.load_state_dict(learner.state_dict())
    assert np.array_equal(again.modules[0].target_spread, learner.modules[0].target_spread)


def test_a_checkpoint_from_before_spread_tolerance_loads_with_no_spread():
    learner = MultiModuleRL(n_states=2, n_actions=2, seed=0, spread_tolerance=True)
    learner.modules.append(two_outcome_module())
    state = learner.state_dict()
    del state["reward_square_sums"]  # as written before the key existed
    again = MultiModuleRL(n_states=2, n_actions=2, seed=0, spread_tolerance=True)
    again.load_state_dict(state)
    assert np.array_equal(again.modules[0].q, learner.modules[0].q)
    assert np.all(again.modules[0].target_spread == 0.0)
