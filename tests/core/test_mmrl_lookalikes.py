"""Photometric help for the gate: lookalike modules and the exploration of novel objects.

* A trial that no module explains goes to a *lookalike* module (one whose object the
  object in view looks like) that has no evidence in the trial, instead of a new one.
* A trial that starts without a suggested module (an object that looks like none
  learnt) acts with ``unfamiliar_epsilon``.
"""

from __future__ import annotations

import numpy as np
import pytest

from lexlcm.core.mmrl import LearningModule, MultiModuleRL

GAMMA = 0.3
KICK = 0


def module_knowing(state: int, reward: float, n_states: int = 3) -> LearningModule:
    """A kick in ``state`` yields ``reward`` and loses the object (Q = reward), 3 times."""
    module = LearningModule(n_states, 2, gamma=GAMMA)
    module.add_transitions([state] * 3, [KICK] * 3, [reward] * 3, [-1] * 3, [True] * 3)
    module.plan()
    return module


def learner_with(*modules: LearningModule, n_states: int = 3, **params) -> MultiModuleRL:
    learner = MultiModuleRL(n_states=n_states, n_actions=2, seed=0, **params)
    learner.modules.extend(modules)
    return learner


def test_unexplained_trial_goes_to_a_lookalike_without_evidence():
    # module 0 (box) slides in state 0 and 1; module 1 (car) has rolled only in state 2
    box = module_knowing(0, 0.2)
    box.add_transitions([1] * 3, [KICK] * 3, [0.2] * 3, [-1] * 3, [True] * 3)
    box.plan()
    car = module_knowing(2, 2.0)
    learner = learner_with(box, car)
    learner.begin_trial(0, lookalikes=[1, 0])
    info = learner.observe(1, KICK, 2.0, -1, True)   # a roll in state 1: box error 1.8
    assert info.reliability[0] == pytest.approx(1.0 - 1.8)
    assert np.isnan(info.reliability[1])             # the car module was never in state 1
    result = learner.end_trial()
    assert not result.created and result.module == 1
    assert learner.n_modules == 2
    assert learner.modules[1].visits[1, KICK] == 1  # it learnt the roll


def test_without_the_lookalike_the_same_trial_makes_a_new_module():
    box = module_knowing(0, 0.2)
    box.add_transitions([1] * 3, [KICK] * 3, [0.2] * 3, [-1] * 3, [True] * 3)
    box.plan()
    learner = learner_with(box, module_knowing(2, 2.0))
    learner.begin_trial(0, lookalikes=[0])          # looks only like the box
    learner.observe(1, KICK, 2.0, -1, True)
    result = learner.end_trial()
    assert result.created and result.module == 2


def test_a_contradicted_lookalike_does_not_take_the_trial():
    # the car module knows state 1 (a roll of 2.0); a 0.2 slide there contradicts it
    box = module_knowing(0, 0.2)
    car = module_knowing(1, 2.0)
    learner = learner_with(box, car)
    learner.begin_trial(None, lookalikes=[1])
    learner.observe(1, KICK, 0.2 + 1.5, -1, True)  # 1.7: car error 0.3, box never in 1
    assert learner.end_trial().module == 1          # plainly reliable, no lookalike rule
    learner.begin_trial(None, lookalikes=[1])
    info = learner.observe(1, KICK, 4.0, -1, True)  # car error about 2
    assert info.reliability[1] < 0
    result = learner.end_trial()
    assert result.created


def test_first_lookalike_without_evidence_wins():
    learner = learner_with(module_knowing(0, 0.2), module_knowing(2, 2.0),
                           module_knowing(2, 1.0))
    learner.begin_trial(None, lookalikes=[2, 1])
    learner.observe(1, KICK, 3.0, -1, True)  # state 1: no module has been there
    result = learner.end_trial()
    assert result.module == 2 and not result.created


@pytest.mark.parametrize("bad", [[5], [-1], [True], ["0"]])
def test_bad_lookalikes_are_refused(bad):
    learner = learner_with(module_knowing(0, 0.2))
    with pytest.raises(ValueError, match="lookalikes"):
        learner.begin_trial(None, lookalikes=bad)


def test_lookalikes_survive_a_checkpoint_mid_trial():
    learner = learner_with(module_knowing(0, 0.2), module_knowing(2, 2.0))
    learner.begin_trial(None, lookalikes=[1])
    learner.observe(1, KICK, 3.0, -1, True)
    state = learner.state_dict()
    again = MultiModuleRL(n_states=3, n_actions=2, seed=0)
    again.load_state_dict(state)
    assert again.end_trial().module == learner.end_trial().module == 1


def _random_share(learner: MultiModuleRL, suggested: int | None, n: int = 2000) -> float:
    """Share of decisions in state 0 that are not the acting module's greedy kick."""
    others = 0
    for _ in range(n):
        learner.begin_trial(suggested)
        others += learner.select_action(0) != KICK
        learner.end_trial()
    return others / n


def test_a_novel_object_is_explored_with_unfamiliar_epsilon():
    module = module_knowing(0, 1.0)
    module.add_transitions([0] * 3, [1] * 3, [0.0] * 3, [-1] * 3, [True] * 3)
    module.plan()  # greedy in state 0: kick (Q 1.0 against 0.0)
    learner = learner_with(module, epsilon=0.1, unfamiliar_epsilon=1.0)
    learner.last_module = 0
    # suggested: epsilon 0.1, a random action is the other one half the time -> 0.05
    assert _random_share(learner, 0) == pytest.approx(0.05, abs=0.02)
    # no suggestion: every action is random -> the other one half the time
    assert _random_share(learner, None) == pytest.approx(0.5, abs=0.04)


def test_unfamiliar_epsilon_null_is_plain_epsilon():
    module = module_knowing(0, 1.0)
    module.add_transitions([0] * 3, [1] * 3, [0.0] * 3, [-1] * 3, [True] * 3)
    module.plan()
    learner = learner_with(module, epsilon=0.1)
    learner.last_module = 0
    assert _random_share(learner, None) == pytest.approx(0.05, abs=0.02)


def _box_and_car() -> tuple[LearningModule, LearningModule]:
    """box: kicks slide (0.2) in states 0 and 1; car: a kick rolls (2.0) in state 2."""
    box = module_knowing(0, 0.2)
    box.add_transitions([1] * 3, [KICK] * 3, [0.2] * 3, [-1] * 3, [True] * 3)
    box.plan()
    return box, module_knowing(2, 2.0)


def test_try_lookalikes_acts_first_with_the_most_promising_lookalike():
    box, car = _box_and_car()
    learner = learner_with(box, car, try_lookalikes=True, epsilon=0.0)
    learner.begin_trial(0, lookalikes=[0, 1])   # looks most like the box
    assert learner.current_module == 1           # but the car promises 2.0 against 0.2
    # a slide in state 0: the box fits, the car module has never been there (no
    # evidence): the learner goes on trying the car's behaviour
    info = learner.observe(0, KICK, 0.2, 0, False)
    assert info.reliability[0] > 0 and np.isnan(info.reliability[1])
    assert info.module == 1
    # a slide in state 2, where the car rolls: the car is contradicted, the gate takes over
    info = learner.observe(2, KICK, 0.2, -1, True)
    assert info.reliability[1] < 0
    assert info.module == 0
    result = learner.end_trial()
    assert result.module == 0 and not result.created


def test_without_try_lookalikes_the_gate_acts_with_the_most_reliable():
    box, car = _box_and_car()
    learner = learner_with(box, car, epsilon=0.0)
    learner.begin_trial(0, lookalikes=[0, 1])
    assert learner.current_module == 0
    assert learner.observe(0, KICK, 0.2, 0, False).module == 0


def test_one_lookalike_is_not_tried_against_the_suggestion():
    box, car = _box_and_car()
    learner = learner_with(box, car, try_lookalikes=True, epsilon=0.0)
    learner.begin_trial(0, lookalikes=[0])
    assert learner.current_module == 0


def test_an_unfamiliar_object_is_tried_with_every_behaviour_by_promise():
    box, car = _box_and_car()
    cylinder = module_knowing(0, 1.5)        # promises 1.5, knows state 0
    learner = learner_with(box, car, cylinder, try_lookalikes=True, epsilon=0.0)
    learner.begin_trial(None)                # looks like nothing learnt
    assert learner.current_module == 1       # the car promises most (2.0)
    # a slide in state 2 contradicts the car (error 1.8); the cylinder (1.5) is next, and
    # a kick in state 0 that moves nothing contradicts it too (1.5; the box: 0.2)
    assert learner.observe(2, KICK, 0.2, 2, False).module == 2
    info = learner.observe(0, KICK, 0.0, -1, True)
    assert info.reliability[1] < 0 and info.reliability[2] < 0
    assert info.module == 0
    assert learner.end_trial().module == 0


# --- untried_lookalikes: on pairs a lookalike never tried only its value range counts
MOVE = 1


def car_module_that_never_kicked_in_state_1() -> LearningModule:
    """Rolls (2.0) when kicked in state 2; in state 1 it has only moved (to state 2)."""
    car = module_knowing(2, 2.0)
    car.add_transitions([1] * 3, [MOVE] * 3, [0.0] * 3, [2] * 3, [False] * 3)
    car.plan()
    return car


def test_a_lookalike_whose_range_covers_an_untried_pair_takes_the_trial():
    car = car_module_that_never_kicked_in_state_1()
    # Q(1, move) = 0 + 0.3 * V(2) = 0.3 * 2.0 = 0.6; Q(1, kick) = 0 (never tried)
    assert car.q[1, MOVE] == pytest.approx(0.6)
    assert car.q[1, KICK] == 0.0
    learner = learner_with(module_knowing(1, 0.2), car, untried_lookalikes=True)
    learner.begin_trial(None, lookalikes=[1, 0])
    learner.observe(1, MOVE, 0.0, 1, False)  # car: |0 + 0.3 * V(1) - 0.6|, V(1) = 0.6: 0.42
    info = learner.observe(1, KICK, 2.5, -1, True)  # a roll where the car never kicked
    # box: |2.5 - 0.2| = 2.3; car: |2.5 - 0| = 2.5 on the untried pair
    assert info.reliability[0] == pytest.approx(1.0 - 2.3)
    assert info.reliability[1] == pytest.approx(1.0 - 2.5)
    # the car's values range over [0, 2.0]: the roll's target 2.5 is 0.5 above it,
    # and the move's error is 0.42, so the lookalike reliability is 1 - 0.5
    assert learner._lookalike_reliability(1) == pytest.approx(1.0 - 0.5)
    result = learner.end_trial()
    assert not result.created and result.module == 1
    assert learner.modules[1].visits[1, KICK] == 1


def test_without_untried_lookalikes_the_same_trial_makes_a_new_module():
    learner = learner_with(module_knowing(1, 0.2), car_module_that_never_kicked_in_state_1())
    learner.begin_trial(None, lookalikes=[1, 0])
    learner.observe(1, MOVE, 0.0, 1, False)
    learner.observe(1, KICK, 2.5, -1, True)
    result = learner.end_trial()
    assert result.created and result.module == 2


def test_a_lookalike_contradicted_on_a_pair_it_tried_makes_a_new_module():
    car = car_module_that_never_kicked_in_state_1()
    learner = learner_with(module_knowing(1, 0.2), car, untried_lookalikes=True)
    learner.begin_trial(None, lookalikes=[1, 0])
    learner.observe(2, KICK, 0.1, -1, True)  # a slide where the car rolled: error 1.9
    learner.observe(1, KICK, 2.5, -1, True)
    assert learner._lookalike_reliability(1) == pytest.approx(1.0 - 1.9)
    result = learner.end_trial()
    assert result.created and result.module == 2


def test_a_lookalike_whose_values_stay_low_is_contradicted_on_an_untried_pair():
    # a box's module: slides of 0.2 in state 0, and it has circled through state 1
    box = module_knowing(0, 0.2)
    box.add_transitions([1] * 3, [MOVE] * 3, [0.0] * 3, [0] * 3, [False] * 3)
    box.plan()
    # Q(1, move) = 0.3 * 0.2 = 0.06: its values range over [0, 0.2]
    assert box.q[1, MOVE] == pytest.approx(0.06)
    learner = learner_with(box, untried_lookalikes=True)
    learner.begin_trial(None, lookalikes=[0])
    learner.observe(1, KICK, 2.5, -1, True)   # a car's roll where the box never kicked
    assert learner._lookalike_reliability(0) == pytest.approx(1.0 - (2.5 - 0.2))
    result = learner.end_trial()
    assert result.created and result.module == 1


def test_a_module_that_is_no_lookalike_does_not_take_the_trial_through_untried_pairs():
    learner = learner_with(module_knowing(1, 0.2), car_module_that_never_kicked_in_state_1(),
                           untried_lookalikes=True)
    learner.begin_trial(None, lookalikes=[0])  # looks only like the box
    learner.observe(1, MOVE, 0.0, 1, False)
    learner.observe(1, KICK, 2.5, -1, True)
    result = learner.end_trial()
    assert result.created and result.module == 2


def test_lookalikes_are_taken_in_their_photometric_order():
    # both car modules fit on their tried pairs; the one the object looks like most wins
    learner = learner_with(module_knowing(1, 0.2), car_module_that_never_kicked_in_state_1(),
                           car_module_that_never_kicked_in_state_1(), untried_lookalikes=True)
    learner.begin_trial(None, lookalikes=[2, 1, 0])
    learner.observe(1, MOVE, 0.0, 1, False)
    learner.observe(1, KICK, 2.5, -1, True)
    assert learner.end_trial().module == 2


def test_lookalikes_seen_later_in_the_trial_join_those_of_the_first_frame():
    box = module_knowing(0, 0.2)
    box.add_transitions([1] * 3, [KICK] * 3, [0.2] * 3, [-1] * 3, [True] * 3)
    box.plan()
    learner = learner_with(box, module_knowing(2, 2.0))
    learner.begin_trial(None, lookalikes=[0])      # the first frame looks like the box
    learner.observe(1, KICK, 2.0, -1, True)         # box error 1.8; car never in state 1
    result = learner.end_trial(lookalikes=[1, 0])   # a later frame looked like the car
    assert not result.created and result.module == 1


def test_bad_later_lookalikes_are_refused_and_the_trial_goes_on():
    learner = learner_with(module_knowing(0, 0.2))
    learner.begin_trial(None)
    learner.observe(0, KICK, 0.2, -1, True)
    with pytest.raises(ValueError, match="lookalikes"):
        learner.end_trial(lookalikes=[3])
    assert learner.in_trial
    assert learner.end_trial().module == 0


# --- with trial_error transition_max, a new behaviour needs more: the lookalike rule
# judges a lookalike by its mean error per pair
def test_one_outlier_does_not_make_a_new_module_for_a_lookalike():
    car = module_knowing(0, 0.1)  # Q(0, kick) = 0.1
    trial = [(0, KICK, 0.1, -1, True), (0, KICK, 1.14, -1, True)]  # errors 0 and 1.04

    def run(lookalikes):
        learner = learner_with(car_copy(car), untried_lookalikes=True,
                               trial_error="transition_max")
        learner.begin_trial(None, lookalikes=lookalikes)
        for step in trial:
            learner.observe(*step)
        assert learner.trial_reliability()[0] == pytest.approx(1.0 - 1.04)  # contradicted
        assert learner._lookalike_reliability(0) == pytest.approx(1.0 - 1.04 / 2)
        return learner.end_trial()

    kept = run([0])
    assert not kept.created and kept.module == 0
    made = run([])  # the same trial of an object that looks like nothing learnt
    assert made.created and made.module == 1


def car_copy(module: LearningModule) -> LearningModule:
    copy = LearningModule(module.n_states, module.n_actions, gamma=GAMMA)
    copy.load_state_dict(module.state_dict())
    return copy


# --- range_spread: a module's value range spans what its targets were, not their means
def young_car_module() -> LearningModule:
    """Kicked twice in state 2: once it rolled 2.2 m, once it slid 0 m (both lost);
    in state 1 it has only moved once (to state 2)."""
    car = LearningModule(3, 2, gamma=GAMMA)
    car.add_transitions([2, 2, 1], [KICK, KICK, MOVE], [2.2, 0.0, 0.0], [-1, -1, 2],
                        [True, True, False])
    car.plan()
    return car


def test_value_range_with_spread_reaches_the_targets_seen():
    car = young_car_module()
    # Q(2, kick) = mean reward = 1.1; spread = sqrt((2.2^2 + 0^2) / 2 - 1.1^2) = 1.1
    assert car.q[2, KICK] == pytest.approx(1.1)
    assert car.target_spread[2, KICK] == pytest.approx(1.1)
    assert car.q[1, MOVE] == pytest.approx(0.3 * 1.1)  # learnt once: spread 0
    assert car.value_range() == pytest.approx((0.0, 1.1))
    assert car.value_range(spread=True) == pytest.approx((0.0, 2.2))


def test_value_range_with_spread_also_widens_downwards():
    module = LearningModule(2, 1, gamma=GAMMA)
    module.add_transitions([0, 0], [0, 0], [-1.0, -3.0], [-1, -1], [True, True])
    module.plan()
    # Q = -2, spread 1: the range is [-3, 0] (widened to include 0)
    assert module.value_range(spread=True) == pytest.approx((-3.0, 0.0))
    assert module.value_range() == pytest.approx((-2.0, 0.0))


@pytest.mark.parametrize("range_spread, lookalike_reliability, created",
                         [(True, 1.0 - (2.7 - 2.2), False), (False, 1.0 - (2.7 - 1.1), True)])
def test_range_spread_lets_a_young_lookalike_explain_a_roll_on_an_untried_pair(
        range_spread, lookalike_reliability, created):
    learner = learner_with(young_car_module(), untried_lookalikes=True,
                           range_spread=range_spread)
    learner.begin_trial(None, lookalikes=[0])
    # a roll where the car never kicked: the error is the target's distance above the
    # range, [0, 1.1] by the means and [0, 2.2] with the spread
    learner.observe(1, KICK, 2.7, -1, True)
    assert learner._lookalike_reliability(0) == pytest.approx(lookalike_reliability)
    assert learner.end_trial().created is created


# --- novel_margin: an unfamiliar object explained only marginally identifies nothing
@pytest.mark.parametrize("reward, lookalikes, expected", [
    # |1.1 - 0.2| = 0.9: reliability 0.1, below the margin 0.25: unidentified
    pytest.param(1.1, [], -1, id="marginal-unfamiliar-is-unidentified"),
    # |0.6 - 0.2| = 0.4: reliability 0.6 identifies the box's module
    pytest.param(0.6, [], 0, id="clear-fit-is-identified"),
    # the same marginal trial of an object that looks like the box's object
    pytest.param(1.1, [0], 0, id="a-lookalike-is-judged-as-usual"),
    # |2.0 - 0.2| = 1.8: contradicted, a new behaviour
    pytest.param(2.0, [], 1, id="contradicted-makes-a-new-module"),
])
def test_novel_margin(reward, lookalikes, expected):
    learner = learner_with(module_knowing(0, 0.2), novel_margin=0.25)
    learner.begin_trial(None, lookalikes=lookalikes)
    info = learner.observe(0, KICK, reward, -1, True)
    assert info.reliability[0] == pytest.approx(1.0 - abs(reward - 0.2))
    result = learner.end_trial()
    assert result.module == expected
    assert result.created is (expected == 1)
    assert learner.n_modules == (2 if expected == 1 else 1)
    # an unidentified trial is learnt by no module
    assert learner.modules[0].visits[0, KICK] == (4 if expected == 0 else 3)


def test_without_novel_margin_the_marginal_trial_joins_the_module():
    learner = learner_with(module_knowing(0, 0.2))
    learner.begin_trial(None)
    learner.observe(0, KICK, 1.1, -1, True)
    assert learner.end_trial().module == 0


# --- excluded: behaviours an earlier trial of the same object contradicted
def two_modules() -> MultiModuleRL:
    """A sliding module (a kick in state 0 is worth 0.2) and a rolling one (1.5)."""
    return learner_with(module_knowing(0, 0.2), module_knowing(0, 1.5))


@pytest.mark.parametrize("reward, excluded, expected", [
    # 1.2: the slide module 1 - 1.0 = 0.0, the roll module 1 - 0.3 = 0.7
    pytest.param(1.2, [], 1, id="the-gate-takes-the-most-reliable"),
    pytest.param(1.2, [1], 0, id="an-excluded-module-is-not-a-candidate"),
    # 1.5: slide -0.3, roll 1.0: only the excluded module explains it, and it decides
    pytest.param(1.5, [1], 1, id="only-the-excluded-explains-it-as-usual"),
    # 3.0: slide -1.8, roll -0.5: nothing explains it, a new behaviour
    pytest.param(3.0, [1], 2, id="nothing-explains-it-a-new-module"),
])
def test_excluded_modules(reward, excluded, expected):
    learner = two_modules()
    learner.begin_trial(None)
    learner.observe(0, KICK, reward, -1, True)
    result = learner.end_trial(excluded=excluded)
    assert result.module == expected
    assert result.created is (expected == 2)
    assert result.reliability[:2] == pytest.approx([1.0 - abs(reward - 0.2),
                                                    1.0 - abs(reward - 1.5)])
    # only the module the trial went to learnt it
    assert [m.visits[0, KICK] for m in learner.modules[:2]] == [
        4 if expected == 0 else 3, 4 if expected == 1 else 3]


@pytest.mark.parametrize("reward, expected", [
    # 0.9: slide 1 - 0.7 = 0.3 reaches the margin 0.25: it identifies the trial
    pytest.param(0.9, 0, id="another-module-identifies-it"),
    # 1.2: slide 0.0 explains it, but below the margin; roll 0.7: the trial's own
    # evidence decides (without the margin the slide would win, then identify nothing)
    pytest.param(1.2, 1, id="another-module-explains-it-too-weakly-to-identify"),
])
def test_excluded_modules_yield_only_to_a_module_that_identifies(reward, expected):
    learner = learner_with(module_knowing(0, 0.2), module_knowing(0, 1.5), novel_margin=0.25)
    learner.begin_trial(None)
    learner.observe(0, KICK, reward, -1, True)
    result = learner.end_trial(excluded=[1])
    assert result.reliability[:2] == pytest.approx([1.0 - abs(reward - 0.2),
                                                    1.0 - abs(reward - 1.5)])
    assert result.module == expected and not result.created
    assert [m.visits[0, KICK] for m in learner.modules] == [
        4 if expected == 0 else 3, 4 if expected == 1 else 3]


def test_an_excluded_suggestion_does_not_keep_the_trial():
    learner = two_modules()
    learner.begin_trial(1)                      # photometrically the rolling module's object
    learner.observe(0, KICK, 0.9, -1, True)     # slide 0.3, roll 0.4: both explain it
    assert learner.end_trial().module == 1      # keep_suggested
    learner.begin_trial(1)
    learner.observe(0, KICK, 0.9, -1, True)
    assert learner.end_trial(excluded=[1]).module == 0


def test_excluded_must_be_existing_modules():
    learner = two_modules()
    learner.begin_trial(None)
    learner.observe(0, KICK, 0.2, -1, True)
    with pytest.raises(ValueError, match="excluded must be modules in 0..1, got 2"):
        learner.end_trial(excluded=[2])


# --- keep_lookalikes: without a suggestion, the modules the object looked like are the prior
@pytest.mark.parametrize("keep, reward, begin, later, expected", [
    # a kick worth 1.2: slide 1 - 1.0 = 0.0, roll 1 - 0.3 = 0.7
    pytest.param(False, 1.2, [], [0], 1, id="off-the-gate-takes-the-most-reliable"),
    pytest.param(True, 1.2, [], [0], 0, id="a-later-lookalike-that-explains-it-keeps-it"),
    pytest.param(True, 1.2, [0], [], 0, id="a-first-frame-lookalike-too"),
    pytest.param(True, 1.2, [], [], 1, id="no-lookalike-the-gate-decides"),
    # 1.5: slide -0.3: the lookalike is contradicted and the gate decides
    pytest.param(True, 1.5, [], [0], 1, id="a-contradicted-lookalike-does-not"),
])
def test_keep_lookalikes(keep, reward, begin, later, expected):
    learner = learner_with(module_knowing(0, 0.2), module_knowing(0, 1.5), keep_lookalikes=keep)
    learner.begin_trial(None, lookalikes=begin)
    learner.observe(0, KICK, reward, -1, True)
    result = learner.end_trial(later)
    assert result.reliability == pytest.approx([1.0 - abs(reward - 0.2), 1.0 - abs(reward - 1.5)])
    assert result.module == expected and not result.created
    assert [m.visits[0, KICK] for m in learner.modules] == [
        4 if expected == 0 else 3, 4 if expected == 1 else 3]


def test_keep_lookalikes_takes_the_most_reliable_lookalike():
    # a kick worth 1.0: modules learnt 0.2, 0.9 and 1.5 give 0.2, 0.9 and 0.5
    learner = learner_with(module_knowing(0, 0.2), module_knowing(0, 0.9),
                           module_knowing(0, 1.5), keep_lookalikes=True)
    learner.begin_trial(None, lookalikes=[0])
    learner.observe(0, KICK, 1.0, -1, True)
    assert learner.end_trial([2]).module == 2


def test_keep_lookalikes_leaves_a_suggested_trial_to_keep_suggested():
    # a kick worth 0.3: the suggested module 1 is contradicted (1 - 1.2 = -0.2), the
    # lookalike 0 explains it (0.9), module 2 best (0.95). The trial had a suggestion,
    # so keep_lookalikes does not apply and the gate takes module 2 (were the key
    # applied, the lookalike 0 would keep it)
    learner = learner_with(module_knowing(0, 0.2), module_knowing(0, 1.5),
                           module_knowing(0, 0.35), keep_lookalikes=True)
    learner.begin_trial(1, lookalikes=[1, 0])
    learner.observe(0, KICK, 0.3, -1, True)
    result = learner.end_trial()
    assert result.reliability == pytest.approx([0.9, -0.2, 0.95])
    assert result.module == 2
