"""Acting to tell behaviours apart (``identify_unfamiliar``, section 2.3.1).

"For more effective identification, the learner can choose the action which gives
the most different state value transition among the learning modules." An object
that looks like nothing learnt is handled by planning towards the pairs where the
plausible modules' reward predictions differ most.

The worked world: 3 states, actions KICK and MOVE. MOVE goes 0 -> 1 -> 2; a kick in
state 2 brings the object back to state 0. Module A (a car) gets 2.0 for that kick,
module B (a box) 0.2. With the plan's decay g = 0.5 and the spread 1.8 of the kick
in state 2 (the only pair both modules know with different rewards):

    V2 = 1.8 + g V0,  V1 = g V2,  V0 = g V1  =>  V2 = 1.8 / (1 - g^3) = 1.8 / 0.875
"""

from __future__ import annotations

import pytest

from lexlcm.core.mmrl import LearningModule, MultiModuleRL

GAMMA = 0.3
KICK, MOVE = 0, 1
G_ID = 0.5
V2 = 1.8 / 0.875
V1 = G_ID * V2
V0 = G_ID * V1


def module(kick_reward: float) -> LearningModule:
    """MOVE 0 -> 1 -> 2 and a kick in 2 (back to 0) worth ``kick_reward``, twice each."""
    m = LearningModule(3, 2, gamma=GAMMA)
    m.add_transitions([0, 1, 2] * 2, [MOVE, MOVE, KICK] * 2, [0.0, 0.0, kick_reward] * 2,
                      [1, 2, 0] * 2, [False] * 6)
    m.plan()
    return m


def learner(**params) -> MultiModuleRL:
    params = {"unfamiliar_epsilon": 1.0, "identify_unfamiliar": True,
              "identify_gamma": G_ID, **params}
    rl = MultiModuleRL(n_states=3, n_actions=2, seed=0, **params)
    rl.modules.extend([module(2.0), module(0.2)])
    return rl


def test_plan_values_worked_by_hand():
    rl = learner()
    values = rl.identification_values([0, 1])
    assert values[2, KICK] == pytest.approx(V2)
    assert values[1, MOVE] == pytest.approx(V1)
    assert values[0, MOVE] == pytest.approx(V0)
    # pairs neither module tried are worth nothing, whatever their Q
    assert values[0, KICK] == 0.0 and values[1, KICK] == 0.0 and values[2, MOVE] == 0.0


def test_moves_are_valued_by_where_they_lead_not_by_the_modules_q():
    # The modules' Q of a move differ (0.3 x their value of state 2), but a move's
    # reward is 0 for both: only its successor counts.
    rl = learner()
    assert rl.modules[0].q[1, MOVE] != pytest.approx(rl.modules[1].q[1, MOVE])
    assert rl.identification_values([0, 1])[1, MOVE] == pytest.approx(G_ID * V2)


def test_one_module_or_identical_modules_have_nothing_to_tell_apart():
    rl = learner()
    assert not rl.identification_values([0]).any()
    rl.modules[1] = module(2.0)
    assert not rl.identification_values([0, 1]).any()


def test_an_unfamiliar_object_is_moved_to_where_the_modules_differ():
    rl = learner()
    rl.begin_trial(None)
    # unfamiliar_epsilon 1.0 alone would act at random; the plan is followed instead
    assert {rl.select_action(0) for _ in range(50)} == {MOVE}
    assert {rl.select_action(2) for _ in range(50)} == {KICK}


def test_without_identification_the_unfamiliar_object_is_explored_at_random():
    rl = learner(identify_unfamiliar=False)
    rl.begin_trial(None)
    assert {rl.select_action(0) for _ in range(50)} == {KICK, MOVE}


def test_a_familiar_object_is_not_planned_for():
    # Module A also knows a kick in state 0 (worth 1.0, the object lost); B never tried
    # it, so the plan is unchanged and moves on from state 0, while A's greedy choice,
    # eq. (5), is that kick.
    rl = learner(epsilon=0.0, explore_untried=False)
    rl.modules[0].add_transitions([0], [KICK], [1.0], [-1], [True])
    rl.modules[0].plan()
    assert rl.identification_values([0, 1])[0, MOVE] == pytest.approx(V0)
    assert rl.modules[0].q[0, KICK] > rl.modules[0].q[0, MOVE]
    rl.begin_trial(0)
    assert {rl.select_action(0) for _ in range(20)} == {KICK}
    rl.end_trial()
    rl.begin_trial(None)
    assert {rl.select_action(0) for _ in range(20)} == {MOVE}


def test_once_the_trial_contradicts_all_but_one_module_the_plan_stops():
    rl = learner()
    rl.begin_trial(None)
    info = rl.observe(2, KICK, 2.0, 0, False)   # the box's module errs by 1.8 > 1.0
    assert info.reliability[1] < 0.0 <= info.reliability[0]
    assert {rl.select_action(0) for _ in range(50)} == {KICK, MOVE}   # random again


def test_the_trials_own_moves_reshape_the_plan():
    # The object in view does not turn when moved in state 0 (0 -> 0, once). The pool
    # counts as one observation of the pair: P(1 | 0, MOVE) = P(0 | 0, MOVE) = 1/2, so
    #   V0 = g (V1 + V0) / 2,  V1 = g V2,  V2 = 1.8 + g V0
    #   => V0 = V1 / 3, V2 = 1.8 / (1 - g^2 / 3) = 1.8 * 12 / 11.
    rl = learner()
    rl.begin_trial(None)
    rl.observe(0, MOVE, 0.0, 0, False)
    assert len(rl._plausible_modules()) == 2
    v2 = 1.8 * 12 / 11
    values = rl.identification_values([0, 1])
    assert values[2, KICK] == pytest.approx(v2)
    assert values[0, MOVE] == pytest.approx(G_ID * v2 / 3)


def test_a_pair_the_trial_has_tried_tells_nothing_more():
    # a kick in state 2 worth 1.1: 0.9 from both predictions, both stay plausible
    rl = learner()
    rl.begin_trial(None)
    info = rl.observe(2, KICK, 1.1, 0, False)
    assert (info.reliability >= 0.0).all()
    assert not rl.identification_values([0, 1]).any()   # the only spread is spent
    assert {rl.select_action(0) for _ in range(50)} == {KICK, MOVE}   # random again


def test_the_plan_never_takes_the_same_move_twice_in_a_state():
    # The object did not turn when moved in state 0. The plan still values the move
    # (V0 > 0 above), but it is not taken again: the only other action, the kick in
    # state 0, tells nothing, so the action is random.
    rl = learner()
    rl.begin_trial(None)
    rl.observe(0, MOVE, 0.0, 0, False)
    assert rl.identification_values([0, 1])[0, MOVE] > 0.0
    assert {rl.select_action(0) for _ in range(50)} == {KICK, MOVE}
    assert {rl.select_action(1) for _ in range(50)} == {MOVE}    # state 1 is new


def test_losing_the_object_ends_the_plan():
    rl = learner()
    for m in rl.modules:       # a move in state 1 now loses the object as often as not
        m.add_transitions([1, 1], [MOVE, MOVE], [0.0, 0.0], [-1, -1], [True, True])
        m.plan()
    values = rl.identification_values([0, 1])
    # P(2 | 1, MOVE) = 2/4: V1 = g V2 / 2, V0 = g V1, V2 = 1.8 + g V0 = 1.8 + g^3 V2 / 2
    v2 = 1.8 / (1 - G_ID ** 3 / 2)
    assert values[2, KICK] == pytest.approx(v2)
    assert values[1, MOVE] == pytest.approx(G_ID * v2 / 2)


@pytest.mark.parametrize("bad", [1.0, -0.1])
def test_identify_gamma_out_of_range_is_refused(bad):
    with pytest.raises(ValueError, match=r"identify_gamma: expected a number in \[0, 1\)"):
        learner(identify_gamma=bad)
