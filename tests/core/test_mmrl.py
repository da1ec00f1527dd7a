"""Tests of the multi-module RL system as published (paper section 2.3, eqs. 2-7, Table 1).

The four-object world of the schedule tests is ``tests/helpers/synthetic.py`` (the
``synthetic`` fixture).
"""

from __future__ import annotations

import collections
import json
import tempfile
from pathlib import Path

import numpy as np
import pytest

from lexlcm import plugins
from lexlcm.core.learner import load_tree, save_tree
from lexlcm.core.mmrl import LearningModule, MultiModuleRL, StepInfo, trial_action_value_errors
from lexlcm.errors import ConfigError

GAMMA = 0.3
# the actions of the hand-worked modules below
KICK, CIRCLE = 0, 1

# --------------------------------------------------------------------------------------
# Equations (2)-(4) on a 2-state, 2-action MDP worked out by hand.
#
# Learnt transitions (s, a, r, s'):  (0,0,1,0) (0,0,3,0) (0,0,2,1) (0,0,2,1)
#                                    (0,1,0,1) (0,1,0,1)
#                                    (1,0,1,1) (1,0,3,terminal)
#                                    (1,1,1,0)
# eq. (2): P(.|0,0) = [1/2, 1/2, 0], P(.|0,1) = [0, 1, 0], P(.|1,0) = [0, 1/2, 1/2],
#          P(.|1,1) = [1, 0, 0]   (last column: the absorbing terminal)
# eq. (3): R = [[2, 0], [2, 1]]
# eq. (4) with gamma = 0.3, guessing the greedy actions a*(0) = 0, a*(1) = 0:
#   V1 = Q(1,0) = 2 + 0.3 (V1/2 + 0)      -> 0.85 V1 = 2          -> V1 = 40/17
#   V0 = Q(0,0) = 2 + 0.3 (V0/2 + V1/2)   -> 0.85 V0 = 2 + 6/17   -> V0 = 800/289
#   Q(0,1) = 0.3 V1 = 12/17,  Q(1,1) = 1 + 0.3 V0 = 529/289
#   the guess holds: 12/17 < 800/289 and 529/289 < 680/289 = 40/17.
# --------------------------------------------------------------------------------------

HAND_TRANSITIONS = dict(states=[0, 0, 0, 0, 0, 0, 1, 1, 1], actions=[0, 0, 0, 0, 1, 1, 0, 0, 1],
                        rewards=[1, 3, 2, 2, 0, 0, 1, 3, 1],
                        next_states=[0, 0, 1, 1, 1, 1, 1, -1, 0],
                        terminals=[False] * 7 + [True, False])
HAND_Q = np.array([[800 / 289, 12 / 17], [40 / 17, 529 / 289]])


def hand_module() -> LearningModule:
    module = LearningModule(2, 2, gamma=GAMMA)
    module.add_transitions(**HAND_TRANSITIONS)
    module.plan()
    return module


def test_predictor_models_eqs_2_and_3():
    module = hand_module()
    np.testing.assert_allclose(module.p_hat, [[[0.5, 0.5, 0.0], [0.0, 1.0, 0.0]],
                                              [[0.0, 0.5, 0.5], [1.0, 0.0, 0.0]]], atol=1e-12)
    np.testing.assert_allclose(module.r_hat, [[2.0, 0.0], [2.0, 1.0]], atol=1e-12)
    np.testing.assert_array_equal(module.visits, [[4, 2], [2, 1]])


def test_value_iteration_eq_4_matches_hand_solution():
    module = hand_module()
    np.testing.assert_allclose(module.q, HAND_Q, rtol=0, atol=1e-9)
    assert module.planning_converged
    np.testing.assert_array_equal(module.policy, [0, 0])  # eq. (5)
    np.testing.assert_allclose(module.values, [800 / 289, 40 / 17], atol=1e-9)


def test_value_iteration_stops_once_converged():
    """Pins that the planner stops sweeping at the tolerance (not at the sweep limit).

    From Q = 0 the first sweep changes Q by max R = 2, and each sweep shrinks the
    change by at least gamma = 0.3, so sweep k changes Q by at most 2 * 0.3^(k-1):
    <= 1e-10 (the tolerance) by sweep 22 at the latest.
    """
    module = hand_module()
    assert module.planning_converged
    assert module.planning_iterations <= 22


def test_value_iteration_stops_at_max_iterations_and_says_so():
    module = LearningModule(2, 2, gamma=GAMMA, max_iterations=2)
    module.add_transitions(**HAND_TRANSITIONS)
    module.plan()
    assert module.planning_iterations == 2 and not module.planning_converged
    # two sweeps from Q = 0: Q1 = R, Q2 = R + 0.3 P max(R) -> Q2(0,0) = 2 + 0.3 (2+2)/2 = 2.6
    assert module.q[0, 0] == pytest.approx(2.6, abs=1e-12)


def test_unvisited_pairs_have_zero_rows_and_zero_q():
    module = LearningModule(3, 2, gamma=GAMMA)
    module.add_transitions([0], [0], [1.0], [1], [False])
    module.plan()
    # (0,0) -> 1 with r = 1; state 1 never visited, so V(1) = 0 and Q(0,0) = 1.
    assert module.q[0, 0] == pytest.approx(1.0, abs=1e-12)
    assert np.count_nonzero(module.q) == 1
    assert module.p_hat[1].sum() == 0 and module.r_hat[2].sum() == 0


def test_terminal_is_absorbing_with_value_zero():
    module = LearningModule(1, 1, gamma=GAMMA)
    # Half of the kicks lose the object: Q = 2 + 0.3 * (1/2) Q  -> Q = 2 / 0.85.
    module.add_transitions([0, 0], [0, 0], [2.0, 2.0], [0, -1], [False, True])
    module.plan()
    assert module.p_hat[0, 0, module.terminal] == 0.5
    assert module.q[0, 0] == pytest.approx(2 / 0.85, abs=1e-9)


# --------------------------------------------------------------------------------------
# Equations (6)-(7) for given transitions, numbers by hand (module above, gamma 0.3).
# --------------------------------------------------------------------------------------

def learner_with(*modules: LearningModule, n_states: int = 2, n_actions: int = 2,
                 **params) -> MultiModuleRL:
    learner = MultiModuleRL(n_states=n_states, n_actions=n_actions, seed=0, **params)
    learner.modules.extend(modules)
    return learner


@pytest.mark.parametrize(
    "transition, expected_error",
    [
        # |1.5 + 0.3 V(1) - Q(0,0)| = |1.5 + 12/17 - 800/289| = 162.5/289
        pytest.param((0, 0, 1.5, 1, False), 162.5 / 289, id="non-terminal"),
        # |3 + 0 - Q(1,0)| = |51/17 - 40/17| = 11/17 (value after loss is 0)
        pytest.param((1, 0, 3.0, -1, True), 11 / 17, id="terminal"),
        # |0 + 0.3 V(0) - Q(1,1)| = |240/289 - 529/289| = 1
        pytest.param((1, 1, 0.0, 0, False), 1.0, id="error-exactly-threshold"),
    ])
def test_action_value_error_eq_7_and_reliability_eq_6(transition, expected_error):
    learner = learner_with(hand_module())
    learner.begin_trial()
    info = learner.observe(*transition)
    assert isinstance(info, StepInfo)
    assert info.action_value_error[0] == pytest.approx(expected_error, abs=1e-9)
    assert info.reliability[0] == pytest.approx(1.0 - expected_error, abs=1e-9)  # eq. (6)


def test_reliability_over_a_trial_is_the_worst_pair_mean():
    learner = learner_with(hand_module())
    learner.begin_trial()
    learner.observe(0, 0, 1.5, 1, False)   # error 162.5/289
    learner.observe(0, 0, 3.5, 1, False)   # |3.5 + 204/289 - 800/289| = 415.5/289
    learner.observe(1, 0, 3.0, -1, True)   # 11/17 = 187/289
    # pair (0,0): mean (162.5 + 415.5)/2 = 289/289 = 1; pair (1,0): 187/289 -> max = 1
    assert learner.trial_reliability()[0] == pytest.approx(0.0, abs=1e-9)


def kick_module(mean_reward: float, n_states: int = 2) -> LearningModule:
    """A module that knows one thing: a kick in state 0 yields ``mean_reward`` and
    loses the object, so Q(0, kick) = mean_reward."""
    module = LearningModule(n_states, 2, gamma=GAMMA)
    module.add_transitions([0] * 3, [0] * 3, [mean_reward] * 3, [-1] * 3, [True] * 3)
    module.plan()
    return module


def test_trial_errors_of_several_modules_by_hand():
    # Module 0: the hand module; module 1 kicked in state 0 for 0.5 (state 1 unknown).
    # Trial: (0, kick, 1.5, 1), (0, circle, 0.4, lost), (1, kick, 3.0, lost).
    # Module 0: (0,0) 162.5/289; (0,1) |0.4 - 12/17| = 88.4/289; (1,0) 11/17 = 187/289
    #   -> the worst pair: 187/289.
    # Module 1 (V = 0 everywhere but V(0) = 0.5; never in state 1, so the third
    #   transition is no evidence): (0,0) |1.5 + 0 - 0.5| = 1; (0,1) untried, Q = 0:
    #   |0.4 - 0| = 0.4 -> 1.
    errors = trial_action_value_errors([hand_module(), kick_module(0.5)], GAMMA,
                                       [0, 0, 1], [KICK, CIRCLE, KICK], [1.5, 0.4, 3.0],
                                       [1, -1, -1], [False, True, True])
    np.testing.assert_allclose(errors, [187 / 289, 1.0], atol=1e-9)


def test_a_module_never_in_the_trials_states_has_no_error_and_an_empty_trial_none():
    errors = trial_action_value_errors([kick_module(0.5, n_states=3)], GAMMA, [2], [KICK],
                                       [0.5], [-1], [True])
    assert np.isnan(errors).all()
    assert np.isnan(trial_action_value_errors([hand_module()], GAMMA, [], [], [], [], [])).all()


# --------------------------------------------------------------------------------------
# The start of a trial, the gate and the new-module rule.
# --------------------------------------------------------------------------------------

@pytest.mark.parametrize("photometric, expected", [
    pytest.param([0.2, 0.7], 1, id="largest-output"),
    pytest.param([0.7, 0.7], 0, id="tie-to-the-first"),
    pytest.param([0.0, 0.0], None, id="no-positive-output"),
    pytest.param([-0.3, -0.1], None, id="negative-outputs"),
    pytest.param([], None, id="none"),
    pytest.param([0.1, 0.2, 0.9], 1, id="outputs-beyond-the-modules-ignored"),
])
def test_the_best_positive_photometric_output_picks_the_first_module(photometric, expected):
    # Module 0 kicks (Q(0, kick) = 0.5), module 1 circles (Q(0, circle) = 0.5).
    circler = LearningModule(2, 2, gamma=GAMMA)
    circler.add_transitions([0], [CIRCLE], [0.5], [-1], [True])
    circler.plan()
    learner = learner_with(kick_module(0.5), circler, epsilon=0.0)
    learner.begin_trial(photometric, look=7)
    assert learner.suggested_module == expected
    assert learner.current_module == expected
    if expected is not None:
        assert learner.select_action(0) == (KICK if expected == 0 else CIRCLE)  # eq. (5)


def test_without_a_positive_output_the_previous_trials_module_acts():
    learner = learner_with(kick_module(0.5), kick_module(2.0), epsilon=0.0)
    learner.begin_trial([1.0, 0.0])
    learner.observe(0, KICK, 1.9, -1, True)  # errors 1.4 / 0.1: module 1
    assert learner.end_trial().module == 1
    learner.begin_trial([0.0, 0.0])
    assert learner.suggested_module is None and learner.current_module == 1


def test_non_finite_photometric_outputs_are_refused():
    learner = learner_with(kick_module(0.5))
    with pytest.raises(ValueError, match="finite"):
        learner.begin_trial([float("nan")])
    assert not learner.in_trial


@pytest.mark.parametrize("reward, photometric, expected_module", [
    pytest.param(0.6, [], 0, id="box-like-reward-goes-to-module-0"),
    pytest.param(1.9, [], 1, id="car-like-reward-goes-to-module-1"),
    pytest.param(1.3, [], 1, id="closer-to-module-1"),  # errors 0.8 vs 0.7
    pytest.param(1.3, [1.0, 0.0], 1, id="evidence-overrides-the-photometric-choice"),
])
def test_gate_picks_the_most_reliable_module(reward, photometric, expected_module):
    learner = learner_with(kick_module(0.5), kick_module(2.0))
    learner.begin_trial(photometric)
    info = learner.observe(0, KICK, reward, -1, True)
    errors = np.abs(reward - np.array([0.5, 2.0]))  # eq. (7) with terminal value 0
    np.testing.assert_allclose(info.action_value_error, errors, atol=1e-12)
    assert info.module == expected_module
    result = learner.end_trial()
    assert result.module == expected_module and not result.created
    assert learner.modules[expected_module].visits[0, 0] == 4  # it learnt the trial


@pytest.mark.parametrize("photometric, expected_module", [
    pytest.param([1.0, 0.0], 0, id="module-0-acting-keeps-it"),
    pytest.param([0.0, 1.0], 1, id="module-1-acting-keeps-it"),
    pytest.param([], 0, id="none-acting-the-first"),
])
def test_the_acting_module_keeps_a_tie(photometric, expected_module):
    learner = learner_with(kick_module(0.5), kick_module(0.5))
    learner.begin_trial(photometric)
    assert learner.observe(0, KICK, 0.8, -1, True).module == expected_module  # both 0.7
    assert learner.end_trial().module == expected_module


@pytest.mark.parametrize("reward, created", [
    pytest.param(1.25, False, id="both-reliable-0.25"),
    pytest.param(3.0, False, id="module-1-exactly-at-threshold"),
    pytest.param(3.0 + 1e-6, True, id="both-just-below-zero"),
    pytest.param(-0.6, True, id="both-negative-low"),
    pytest.param(4.0, True, id="both-negative-high"),
])
def test_new_module_exactly_when_every_reliability_is_negative(reward, created):
    learner = learner_with(kick_module(0.5), kick_module(2.0))
    learner.begin_trial()
    info = learner.observe(0, KICK, reward, -1, True)
    assert np.all(info.reliability < 0) == created
    result = learner.end_trial()
    assert result.created == created
    assert learner.n_modules == (3 if created else 2)
    if created:
        assert result.module == 2 and len(result.reliability) == 3
        # the new module learnt the single transition: its own error is now 0
        assert result.action_value_error[2] == pytest.approx(0.0, abs=1e-12)
        assert result.reliability[2] == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("photometric", [pytest.param([], id="not-suggested"),
                                         pytest.param([1.0], id="suggested")])
def test_module_never_in_the_state_is_no_evidence_and_a_new_module_is_made(photometric):
    learner = learner_with(kick_module(0.5, n_states=3), n_states=3)
    learner.begin_trial(photometric)
    info = learner.observe(2, KICK, 0.5, -1, True)  # state 2: unknown to module 0
    assert np.isnan(info.action_value_error[0]) and np.isnan(info.reliability[0])
    result = learner.end_trial()
    assert result.created and result.module == 1
    assert learner.modules[0].visits.sum() == 3  # module 0 learnt nothing


def test_the_result_of_a_trial_is_decided_and_revises_nothing():
    learner = learner_with(kick_module(0.5))
    learner.begin_trial([1.0])
    learner.observe(0, KICK, 0.6, -1, True)
    result = learner.end_trial(look=3)
    assert result.decided and not result.revised and result.renumber is None


def test_first_trial_makes_the_first_module_and_reports_its_error():
    learner = MultiModuleRL(n_states=2, n_actions=2, seed=1)
    learner.begin_trial()
    assert learner.select_action(0) in (0, 1)  # no module yet: random
    learner.observe(0, 0, 1.0, 0, False)
    learner.observe(0, 0, 1.0, -1, True)
    result = learner.end_trial()
    assert result.created and result.module == 0 and result.n_transitions == 2
    # learnt: Q = 1 + 0.3 * 1/2 * Q -> Q = 1/0.85; errors |1 + 0.3 Q - Q| and |1 - Q|
    q = 1 / 0.85
    assert learner.modules[0].q[0, 0] == pytest.approx(q, abs=1e-9)
    assert result.action_value_error[0] == pytest.approx(q - 1, abs=1e-9)
    assert learner.modules[0].n_trials == 1


def test_empty_trial_changes_nothing():
    learner = learner_with(kick_module(0.5))
    learner.begin_trial([1.0])
    result = learner.end_trial()
    assert result.n_transitions == 0 and result.module == 0 and not result.created
    assert learner.modules[0].visits.sum() == 3
    assert learner.last_module is None  # an empty trial is not the previous trial's module


def test_call_order_is_enforced():
    learner = learner_with(kick_module(0.5))
    with pytest.raises(RuntimeError):
        learner.select_action(0)
    with pytest.raises(RuntimeError):
        learner.observe(0, 0, 1.0, 0, False)
    with pytest.raises(RuntimeError):
        learner.end_trial()
    learner.begin_trial()
    with pytest.raises(RuntimeError):
        learner.begin_trial()
    with pytest.raises(ValueError):
        learner.observe(5, 0, 1.0, 0, False)
    with pytest.raises(ValueError):
        learner.select_action(2)
    learner.end_trial()


def test_most_discriminative_picks_the_action_the_modules_disagree_on():
    # Both modules expect 1.0 from a kick in state 0; circling gives 0 in module 0
    # and 0.9 in module 1 (each ends the trial). Q_0 = [1.0, 0.0], Q_1 = [1.0, 0.9].
    modules = []
    for circle_reward in (0.0, 0.9):
        module = LearningModule(2, 2, gamma=GAMMA)
        module.add_transitions([0, 0], [0, 1], [1.0, circle_reward], [-1, -1], [True, True])
        module.plan()
        modules.append(module)
    greedy = learner_with(*modules, epsilon=0.0)
    greedy.begin_trial([1.0])
    assert greedy.select_action(0) == KICK  # eq. (5) in module 0: 1.0 > 0.0
    learner = learner_with(*modules, epsilon=0.0, action_selection="most_discriminative")
    learner.begin_trial([1.0])
    assert [learner.select_action(0) for _ in range(3)] == [CIRCLE] * 3  # spread 0.9 > 0
    learner.observe(0, CIRCLE, 0.85, -1, True)  # errors 0.85 / 0.05: both still plausible
    assert learner.select_action(0) == CIRCLE and learner.current_module == 1
    learner.observe(0, CIRCLE, 1.5, -1, True)  # pair means 1.175 / 0.325: only module 1
    assert learner.select_action(0) == KICK  # unambiguous: greedy in module 1 (1.0 > 0.9)


# --------------------------------------------------------------------------------------
# Configuration and checkpoints.
# --------------------------------------------------------------------------------------

def build(**params) -> MultiModuleRL:
    return plugins.build("behavior", {"type": "multi_module_rl", **params},
                         key_path="learner.behavior", source="test.yaml",
                         n_states=8, n_actions=3, seed=0)


@pytest.mark.parametrize("key, value", [
    pytest.param("gamma", 1.5, id="gamma-1.5"),
    pytest.param("dq_threshold", 0.0, id="dq-threshold-0"),
    pytest.param("epsilon", -0.1, id="negative-epsilon"),
    pytest.param("action_selection", "softmax", id="unknown-selection"),
    pytest.param("vi_max_iterations", 0, id="no-sweeps"),
    pytest.param("explore_visits", 3, id="not-a-key-of-the-paper"),
    pytest.param("keep_suggested", True, id="not-a-key-of-the-paper-2"),
])
def test_bad_params_raise_config_error_with_the_key_path(key, value):
    with pytest.raises(ConfigError) as info:
        build(**{key: value})
    assert info.value.key_path == f"learner.behavior.{key}"
    assert f"learner.behavior.{key}" in str(info.value)


def test_direct_construction_checks_params_too():
    with pytest.raises(ValueError, match="gamma"):
        MultiModuleRL(gamma=1.5, n_states=2, n_actions=2, seed=0)
    with pytest.raises(ValueError, match="seed"):
        MultiModuleRL(n_states=2, n_actions=2, seed="zero")


def test_build_with_defaults_is_table_1_and_round_trips_to_yaml_mapping():
    learner = plugins.build("behavior", {"type": "multi_module_rl"}, key_path="b",
                            n_states=8, n_actions=3, seed=np.random.default_rng(0))
    assert isinstance(learner, MultiModuleRL)
    assert learner.gamma == 0.3 and learner.dq_threshold == 1.0  # Table 1
    assert learner.to_dict() == {"type": "multi_module_rl", "gamma": 0.3, "dq_threshold": 1.0,
                                 "epsilon": 0.2, "action_selection": "epsilon_greedy",
                                 "vi_tolerance": 1e-10, "vi_max_iterations": 1000}
    again = plugins.build("behavior", learner.to_dict(), key_path="b", n_states=8,
                          n_actions=3, seed=0)
    assert again.to_dict() == learner.to_dict()


def through_disk(state: dict) -> dict:
    """Round-trip a state dict through the learner's checkpoint files (JSON + npz)."""
    with tempfile.TemporaryDirectory() as tmp:
        save_tree(state, Path(tmp))
        return load_tree(Path(tmp))


def decisions(synthetic, learner: MultiModuleRL, rng: np.random.Generator, world,
              state: int, n: int = 100) -> list:
    """The next ``n`` action choices (and trial outcomes) of a learner on the schedule,
    continuing ``world``'s trial if one is running."""
    names = synthetic.schedule()
    out = []
    trial = 0
    while sum(1 for d in out if d[0] == "action") < n:
        if world is None:
            world = synthetic.SyntheticObjectWorld(names[trial % len(names)], rng)
            state = world.reset()
            learner.begin_trial((), synthetic.OBJECTS.index(world.name))
        action = learner.select_action(state)
        out.append(("action", action, learner.current_module))
        nxt, reward, lost, over = world.step(action)
        info = learner.observe(state, action, reward, nxt, lost)
        out.append(("step", info.reliability.tobytes()))  # bytes: nan equals nan
        state = nxt
        if over:
            result = learner.end_trial()
            out.append(("trial", result.module, result.created))
            world, trial = None, trial + 1
    return out


@pytest.mark.parametrize("mid_trial", [pytest.param(True, id="mid-trial"),
                                       pytest.param(False, id="between-trials")])
def test_save_load_continues_identically_for_100_decisions(synthetic, mid_trial):
    learner, used, _ = synthetic.run_schedule(3)  # 60 trials: modules, counts, last module
    env_rng = np.random.default_rng(99)
    world, state = None, 0
    if mid_trial:
        world = synthetic.SyntheticObjectWorld("car", env_rng)
        state = world.reset()
        learner.begin_trial(synthetic.photometric_outputs(used["car"], learner.n_modules), 3)
        for _ in range(2):  # two steps into the trial
            action = learner.select_action(state)
            nxt, reward, lost, _ = world.step(action)
            learner.observe(state, action, reward, nxt, lost)
            state = nxt
    saved = through_disk(learner.state_dict())
    clone = MultiModuleRL(n_states=synthetic.N_STATES, n_actions=synthetic.N_ACTIONS, seed=12345)
    clone.load_state_dict(saved)
    assert (clone.in_trial, len(clone._states), clone.current_module, clone.suggested_module) \
        == (learner.in_trial, len(learner._states), learner.current_module,
            learner.suggested_module)
    rng_copy = np.random.default_rng()
    rng_copy.bit_generator.state = env_rng.bit_generator.state
    world_copy = None
    if world is not None:
        world_copy = synthetic.SyntheticObjectWorld(world.name, rng_copy)
        world_copy.state, world_copy.kicks, world_copy.steps = world.state, world.kicks, world.steps
    original = decisions(synthetic, learner, env_rng, world, state)
    restored = decisions(synthetic, clone, rng_copy, world_copy, state)
    assert sum(1 for d in original if d[0] == "action") >= 100
    assert original == restored
    assert clone.n_modules == learner.n_modules
    for a, b in zip(learner.modules, clone.modules):
        np.testing.assert_array_equal(a.q, b.q)
        np.testing.assert_array_equal(a.transition_counts, b.transition_counts)


def test_state_dict_is_arrays_and_json_only(synthetic):
    """save_tree refuses object arrays and json refuses anything else that is not plain."""
    learner, _, _ = synthetic.run_schedule(0)
    state = learner.state_dict()
    restored = through_disk(state)
    assert restored.keys() == state.keys()
    json.dumps({k: v for k, v in state.items() if k != "modules"})


# --------------------------------------------------------------------------------------
# The paper's schedule (section 3.3) and parameters (gamma 0.3, DQ 1.0) on the
# four-object world. The published gate does not give one module per object there:
# the cylinder's and the car's trials, whose small rewards overlap each other's and
# the box's, are spread over extra modules. What the gate guarantees is tested.
# --------------------------------------------------------------------------------------

SEEDS = [pytest.param(seed, id=f"seed{seed}") for seed in range(10)]
SELECTIONS = [pytest.param(s, id=s) for s in ("epsilon_greedy", "most_discriminative")]


@pytest.fixture(scope="module")
def schedule_run(synthetic):
    """``run(seed, selection)``: one run of the schedule per seed and selection, shared
    by the tests below (they only read it)."""
    runs = {}

    def run(seed: int, selection: str):
        if (seed, selection) not in runs:
            runs[seed, selection] = synthetic.run_schedule(seed, action_selection=selection)
        return runs[seed, selection]

    return run


@pytest.mark.parametrize("selection", SELECTIONS)
@pytest.mark.parametrize("seed", SEEDS)
def test_every_trial_goes_to_its_most_reliable_module_or_a_new_one(schedule_run, seed,
                                                                    selection):
    learner, _, results = schedule_run(seed, selection)
    n_modules = 0  # before each trial
    for name, result in results:
        old = result.reliability[:n_modules]
        finite = old[np.isfinite(old)]
        if result.created:
            # every module had no evidence or a reliability below zero
            assert result.module == n_modules and np.all(finite < 0.0), (name, old)
            assert len(result.reliability) == n_modules + 1
            assert np.isfinite(result.action_value_error[-1])  # Fig. 11: its own error
            n_modules += 1
        else:
            assert len(result.reliability) == n_modules
            assert result.reliability[result.module] >= 0.0
            assert result.reliability[result.module] == pytest.approx(finite.max(), abs=1e-12)
        # Fig. 11's numbers: one reliability and one error per module, eq. (6)
        assert len(result.action_value_error) == len(result.reliability)
        known = np.isfinite(result.action_value_error)
        np.testing.assert_array_equal(known, np.isfinite(result.reliability))
        np.testing.assert_allclose(result.reliability[known],
                                   1.0 - result.action_value_error[known])
    assert n_modules == learner.n_modules == max(r.module for _, r in results) + 1


@pytest.mark.parametrize("selection", SELECTIONS)
@pytest.mark.parametrize("seed", SEEDS)
def test_the_ball_gets_one_module_of_its_own(synthetic, schedule_run, seed, selection):
    """The ball is always in the uncertain-axis state, which no other object is ever
    in: no other module has evidence on its trials, nor its module on theirs (eq. 7),
    and its kicks' rewards agree within DQ_threshold."""
    learner, used, _ = schedule_run(seed, selection)
    assert used["ball"] == [0] * 15  # the schedule starts with the ball
    assert all(m != 0 for name in ("box", "cylinder", "car") for m in used[name])
    assert learner.modules[0].visits[:synthetic.UNCERTAIN].sum() == 0


@pytest.mark.parametrize("seed", SEEDS)
def test_the_box_keeps_one_module_after_its_first_block(schedule_run, seed):
    """The box slides about 0.3 in every pose, within DQ_threshold of its module once
    that has been in the pose: after its first five trials, at least 9 of its 10
    trials go to one module (so with epsilon-greedy actions on seeds 0-19; the other
    goes to the module of another object that has slid too, when that fits it better)."""
    _, used, _ = schedule_run(seed, "epsilon_greedy")
    module, count = collections.Counter(used["box"][5:]).most_common(1)[0]
    assert module != 0 and count >= 9, used["box"]
