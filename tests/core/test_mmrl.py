"""Tests of the multi-module RL system (paper section 2.3, eqs. 2-7, Table 1)."""

from __future__ import annotations

import collections
import io
import json

import numpy as np
import pytest

from lexlcm import plugins
from lexlcm.core.mmrl import LearningModule, MultiModuleRL, StepInfo, TrialResult
from lexlcm.errors import ConfigError

GAMMA = 0.3

# --------------------------------------------------------------------------------------
# A synthetic tabular world with four objects (test-only; the product never sees it).
#
# States: 0..6 principal-axis bins (theta from -90 to 90 degrees, 0 = axis across the
# kick direction), 7 = "uncertain axis". Actions: 0 kick, 1 circle clockwise, 2 circle
# anticlockwise. The reward is the distance the object rolled.
#
# * ball: always in state 7; a kick rolls it far (about 3).
# * box: slides a little in every pose (about 0.3).
# * cylinder: rolls (up to 1.8) when its axis is across the kick (theta near 0),
#   slides (0.4) when kicked along its axis; distance 0.4 + 1.4 cos^2(theta).
# * car: rolls (up to 2.0) when kicked along its axis (theta near +-90), slides (0.25)
#   across; distance 0.25 + 1.75 sin^2(theta) / max sin^2.
# So the box's small rewards overlap the cylinder's and the car's small ones, and the
# cylinder and car overlap in the oblique bins; that overlap is the difficulty.
#
# Noise and dynamics (modelling choices, stated so that a reader can judge them):
# * distance noise: Gaussian, 15 % of the mean;
# * an object that rolled keeps its orientation relative to the robot, which follows
#   it (same bin 60 %, one bin either way 20 % each); an object that slid turns by an
#   unpredictable amount, so the robot finds it in a new random pose; the probability
#   of rolling is the cos^2 / sin^2 share above (0 for the box);
# * the object is lost (terminal) when it rolls beyond the camera's view, 2.8: the
#   reward is then the distance seen before it left the view (2.8, 0.05 noise). The
#   ball is lost on most kicks, the car and cylinder rarely;
# * circling moves the robot by one bin (70 %), two (10 %) or none (20 %), rewards
#   are measurement jitter (|N(0, 0.02)|);
# * a trial ends after 5 kicks, on loss, or after 20 steps.
# --------------------------------------------------------------------------------------

N_AXIS = 7
UNCERTAIN = 7
N_STATES = N_AXIS + 1
KICK, CLOCKWISE, ANTICLOCKWISE = 0, 1, 2
N_ACTIONS = 3
THETA = -90.0 + (np.arange(N_AXIS) + 0.5) * 180.0 / N_AXIS
_COS2 = np.cos(np.radians(THETA)) ** 2
_SIN2 = (1.0 - _COS2) / (1.0 - _COS2).max()
ROLL_SHARE = {"box": np.zeros(N_AXIS), "cylinder": _COS2, "car": _SIN2}
MEAN_DISTANCE = {"box": np.full(N_AXIS, 0.3), "cylinder": 0.4 + 1.4 * _COS2,
                 "car": 0.25 + 1.75 * _SIN2}
BALL_DISTANCE = 3.0
OBJECTS = ("ball", "box", "cylinder", "car")
NOISE = 0.15
VIEW_RANGE = 2.8


class SyntheticObjectWorld:
    """One object in front of the robot, as the tabular world described above."""

    def __init__(self, name: str, rng: np.random.Generator):
        self.name, self.rng = name, rng
        self.state, self.kicks, self.steps = UNCERTAIN, 0, 0

    def reset(self) -> int:
        self.kicks, self.steps = 0, 0
        self.state = UNCERTAIN if self.name == "ball" else int(self.rng.integers(N_AXIS))
        return self.state

    def step(self, action: int) -> tuple[int, float, bool, bool]:
        """Returns (next_state, reward, lost, trial_over)."""
        rng, s = self.rng, self.state
        self.steps += 1
        lost = False
        if action == KICK:
            self.kicks += 1
            mean = BALL_DISTANCE if self.name == "ball" else MEAN_DISTANCE[self.name][s]
            distance = max(0.0, mean * (1.0 + NOISE * rng.standard_normal()))
            lost = distance > VIEW_RANGE
            reward = VIEW_RANGE + 0.05 * rng.standard_normal() if lost else distance
            if self.name == "ball":
                nxt = UNCERTAIN
            elif rng.random() < ROLL_SHARE[self.name][s]:
                u = rng.random()  # rolled straight: the robot follows it
                nxt = s if u < 0.6 else (s + (1 if u < 0.8 else -1)) % N_AXIS
            else:
                nxt = int(rng.integers(N_AXIS))  # slid and turned
        else:
            reward = abs(0.02 * rng.standard_normal())
            if self.name == "ball":
                nxt = UNCERTAIN
            else:
                u = rng.random()
                shift = 1 if u < 0.7 else (2 if u < 0.8 else 0)
                nxt = (s + (shift if action == CLOCKWISE else -shift)) % N_AXIS
        self.state = nxt
        over = lost or self.kicks >= 5 or self.steps >= 20
        return nxt, float(reward), lost, over


def schedule() -> list[str]:
    """Section 3.3: 5 trials of each object in the first 20, 3 in the next 12, ..."""
    out: list[str] = []
    for block in (5, 3, 2, 2, 1, 1, 1):
        for name in OBJECTS:
            out += [name] * block
    return out  # 60 trials


def photometric_suggestion(history: list[int]) -> int | None:
    """Stand-in for the behaviour categoriser: the module most used for this object.

    Ties go to the most recently used of the tied modules; None for an unseen object.
    """
    if not history:
        return None
    counts = collections.Counter(history)
    top = max(counts.values())
    return next(m for m in reversed(history) if counts[m] == top)


def run_trial(learner: MultiModuleRL, world: SyntheticObjectWorld,
              suggestion: int | None) -> TrialResult:
    state = world.reset()
    learner.begin_trial(suggestion)
    over = False
    while not over:
        action = learner.select_action(state)
        nxt, reward, lost, over = world.step(action)
        learner.observe(state, action, reward, nxt, lost)
        state = nxt
    return learner.end_trial()


def run_schedule(seed: int, **params) -> tuple[MultiModuleRL, dict[str, list[int]], list]:
    learner = MultiModuleRL(n_states=N_STATES, n_actions=N_ACTIONS, seed=seed, **params)
    rng = np.random.default_rng([seed, 2006])
    used: dict[str, list[int]] = collections.defaultdict(list)
    results = []
    for name in schedule():
        result = run_trial(learner, SyntheticObjectWorld(name, rng),
                           photometric_suggestion(used[name]))
        used[name].append(result.module)
        results.append((name, result))
    return learner, used, results


def assert_one_module_per_object(learner: MultiModuleRL, used: dict[str, list[int]]) -> None:
    assert learner.n_modules == 4, f"{learner.n_modules} modules; trials: {dict(used)}"
    majority = {}
    for name in OBJECTS:
        after_first_block = used[name][5:]
        module, count = collections.Counter(after_first_block).most_common(1)[0]
        share = count / len(after_first_block)
        assert share >= 0.9, f"{name}: module {module} on {share:.0%} of {after_first_block}"
        majority[name] = module
    assert len(set(majority.values())) == 4, f"objects share modules: {majority}"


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
    learner.begin_trial(None)  # not suggested: plain eq. (7) with the planner's values
    info = learner.observe(*transition)
    assert isinstance(info, StepInfo)
    assert info.action_value_error[0] == pytest.approx(expected_error, abs=1e-9)
    assert info.reliability[0] == pytest.approx(1.0 - expected_error, abs=1e-9)  # eq. (6)


def test_reliability_over_a_trial_is_the_worst_pair_mean():
    learner = learner_with(hand_module())
    learner.begin_trial(None)
    learner.observe(0, 0, 1.5, 1, False)   # error 162.5/289
    learner.observe(0, 0, 3.5, 1, False)   # |3.5 + 204/289 - 800/289| = 415.5/289
    learner.observe(1, 0, 3.0, -1, True)   # 11/17 = 187/289
    # pair (0,0): mean (162.5 + 415.5)/2 = 289/289 = 1; pair (1,0): 187/289 -> max = 1
    assert learner.trial_reliability()[0] == pytest.approx(0.0, abs=1e-9)


def test_with_transition_max_the_trial_error_is_the_worst_transition():
    learner = learner_with(hand_module(), trial_error="transition_max")
    learner.begin_trial(None)
    learner.observe(0, 0, 1.5, 1, False)   # error 162.5/289
    learner.observe(0, 0, 3.5, 1, False)   # 415.5/289: the worst, no longer averaged away
    learner.observe(1, 0, 3.0, -1, True)   # 187/289
    assert learner.trial_reliability()[0] == pytest.approx(1.0 - 415.5 / 289, abs=1e-9)


def test_a_roll_among_slides_of_one_pair_contradicts_a_slide_module_only_with_the_max():
    # a box's module: a kick in state 0 slides 0.1 (Q = 0.1; terminal for simplicity)
    def slide_module() -> LearningModule:
        module = LearningModule(2, 2, gamma=GAMMA)
        module.add_transitions([0] * 3, [0] * 3, [0.1] * 3, [-1] * 3, [True] * 3)
        module.plan()
        return module

    results = {}
    for mode in ("pair_mean", "transition_max"):
        learner = learner_with(slide_module(), trial_error=mode)
        learner.begin_trial(None)
        for reward in (0.1, 0.1, 2.2):   # errors 0, 0, 2.1 on the same pair
            learner.observe(0, 0, reward, -1, True)
        results[mode] = learner.trial_reliability()[0]
    assert results["pair_mean"] == pytest.approx(1.0 - 2.1 / 3)   # explained: 0.3
    assert results["transition_max"] == pytest.approx(1.0 - 2.1)  # contradicted: -1.1


def test_suggested_immature_module_gets_value_range_leniency():
    learner = learner_with(hand_module(), min_visits=3)
    learner.begin_trial(0)
    info = learner.observe(0, 0, 1.5, 1, False)
    # (0,0) was learnt 4 >= 3 times: Q(0,0) = 800/289 is trusted; state 1 only
    # 2 < 3 times, so V(1) is only known to lie in [0, max Q] = [0, 800/289]:
    # target in [1.5, 1.5 + 240/289]; error = 800/289 - 1.5 - 240/289 = 126.5/289.
    assert info.action_value_error[0] == pytest.approx(126.5 / 289, abs=1e-9)


# --------------------------------------------------------------------------------------
# The gate and the new-module rule.
# --------------------------------------------------------------------------------------

def kick_module(mean_reward: float, n_states: int = 2) -> LearningModule:
    """A module that knows one thing: a kick in state 0 yields ``mean_reward`` and
    loses the object, so Q(0, kick) = mean_reward."""
    module = LearningModule(n_states, 2, gamma=GAMMA)
    module.add_transitions([0] * 3, [0] * 3, [mean_reward] * 3, [-1] * 3, [True] * 3)
    module.plan()
    return module


@pytest.mark.parametrize("reward, expected_module", [
    pytest.param(0.6, 0, id="box-like-reward-goes-to-module-0"),
    pytest.param(1.9, 1, id="car-like-reward-goes-to-module-1"),
    pytest.param(1.3, 1, id="closer-to-module-1"),  # errors 0.8 vs 0.7
])
def test_gate_picks_the_most_reliable_module(reward, expected_module):
    learner = learner_with(kick_module(0.5), kick_module(2.0))
    learner.begin_trial(None)
    info = learner.observe(0, KICK, reward, -1, True)
    errors = np.abs(reward - np.array([0.5, 2.0]))  # eq. (7) with terminal value 0
    np.testing.assert_allclose(info.action_value_error, errors, atol=1e-12)
    assert info.module == expected_module
    result = learner.end_trial()
    assert result.module == expected_module and not result.created
    assert learner.modules[expected_module].visits[0, 0] == 4  # it learnt the trial


@pytest.mark.parametrize("reward, created", [
    pytest.param(1.25, False, id="both-reliable-0.25"),
    pytest.param(3.0, False, id="module-1-exactly-at-threshold"),
    pytest.param(3.0 + 1e-6, True, id="both-just-below-zero"),
    pytest.param(-0.6, True, id="both-negative-low"),
    pytest.param(4.0, True, id="both-negative-high"),
])
def test_new_module_exactly_when_every_reliability_is_negative(reward, created):
    learner = learner_with(kick_module(0.5), kick_module(2.0))
    learner.begin_trial(None)
    info = learner.observe(0, KICK, reward, -1, True)
    assert np.all(info.reliability < 0) == created
    result = learner.end_trial()
    assert result.created == created
    assert learner.n_modules == (3 if created else 2)
    if created:
        assert result.module == 2 and len(result.reliability) == 3
        # the new module learnt the single transition: its own error is now 0
        assert result.action_value_error[2] == pytest.approx(0.0, abs=1e-12)


def test_module_never_in_the_state_is_no_evidence_and_a_new_module_is_made():
    learner = learner_with(kick_module(0.5, n_states=3), n_states=3)
    learner.begin_trial(None)
    info = learner.observe(2, KICK, 0.5, -1, True)  # state 2: unknown to module 0
    assert np.isnan(info.action_value_error[0]) and np.isnan(info.reliability[0])
    result = learner.end_trial()
    assert result.created and result.module == 1


@pytest.mark.parametrize("trials_learnt, keeps", [
    pytest.param(0, True, id="young-module-not-contradicted"),
    pytest.param(2, True, id="two-trials-still-young"),
    pytest.param(3, False, id="mature-module-must-show-evidence"),
])
def test_suggested_module_without_evidence(trials_learnt, keeps):
    module = kick_module(0.5, n_states=3)
    module.n_trials = trials_learnt
    learner = learner_with(module, n_states=3, grace_trials=3)
    learner.begin_trial(0)
    info = learner.observe(2, KICK, 0.5, -1, True)  # state 2: unknown to module 0
    if keeps:
        assert info.reliability[0] == 0.0  # not contradicted
    else:
        assert np.isnan(info.reliability[0])
    result = learner.end_trial()
    assert result.created != keeps and result.module == (0 if keeps else 1)


@pytest.mark.parametrize("immature_keeps, trials_learnt, created", [
    pytest.param(False, 1, True, id="off-a-surprise-makes-a-new-module"),
    pytest.param(True, 1, False, id="young-module-keeps-its-object"),
    pytest.param(True, 2, False, id="two-trials-still-young"),
    pytest.param(True, 3, True, id="mature-module-is-judged"),
])
def test_immature_keeps_lets_a_young_suggested_module_keep_a_contradicting_trial(
        immature_keeps, trials_learnt, created):
    module = kick_module(0.5, n_states=3)  # Q(0, kick) = 0.5 (learnt 3 times)
    module.n_trials = trials_learnt
    learner = learner_with(module, n_states=3, grace_trials=3, min_visits=1,
                           immature_keeps=immature_keeps)
    learner.begin_trial(0)
    info = learner.observe(0, KICK, 2.5, -1, True)  # a roll: |2.5 - 0.5| = 2
    assert info.reliability[0] == pytest.approx(1.0 - 2.0)
    result = learner.end_trial()
    assert result.created is created
    assert result.module == (1 if created else 0)
    assert learner.modules[0].visits[0, KICK] == (3 if created else 4)


def test_first_trial_makes_the_first_module_and_reports_its_error():
    learner = MultiModuleRL(n_states=2, n_actions=2, seed=1)
    learner.begin_trial(None)
    assert learner.select_action(0) in (0, 1)  # no module yet: random
    learner.observe(0, 0, 1.0, 0, False)
    learner.observe(0, 0, 1.0, -1, True)
    result = learner.end_trial()
    assert result.created and result.module == 0 and result.n_transitions == 2
    # learnt: Q = 1 + 0.3 * 1/2 * Q -> Q = 1/0.85; errors |1 + 0.3 Q - Q| and |1 - Q|
    q = 1 / 0.85
    assert learner.modules[0].q[0, 0] == pytest.approx(q, abs=1e-9)
    assert result.action_value_error[0] == pytest.approx(q - 1, abs=1e-9)


def test_empty_trial_changes_nothing():
    learner = learner_with(kick_module(0.5))
    learner.begin_trial(0)
    result = learner.end_trial()
    assert result.n_transitions == 0 and result.module == 0 and not result.created
    assert learner.modules[0].visits.sum() == 3


def test_call_order_is_enforced():
    learner = learner_with(kick_module(0.5))
    with pytest.raises(RuntimeError):
        learner.select_action(0)
    with pytest.raises(RuntimeError):
        learner.end_trial()
    learner.begin_trial(None)
    with pytest.raises(RuntimeError):
        learner.begin_trial(None)
    with pytest.raises(ValueError):
        learner.observe(5, 0, 1.0, 0, False)
    learner.end_trial()
    with pytest.raises(ValueError):
        learner.begin_trial(3)


def test_most_discriminative_picks_the_action_the_modules_disagree_on():
    # Both modules expect 1.0 from a kick in state 0; circling gives 0 in module 0
    # and 0.9 in module 1 (each ends the trial). Q_0 = [1.0, 0.0], Q_1 = [1.0, 0.9].
    modules = []
    for circle_reward in (0.0, 0.9):
        module = LearningModule(2, 2, gamma=GAMMA)
        module.add_transitions([0, 0], [0, 1], [1.0, circle_reward], [-1, -1], [True, True])
        module.plan()
        modules.append(module)
    # min_visits = 1: no immature-module leniency, so the errors below are plain eq. (7)
    greedy = learner_with(*modules, epsilon=0.0, min_visits=1)
    greedy.begin_trial(0)
    assert greedy.select_action(0) == KICK  # eq. (5) in module 0: 1.0 > 0.0
    learner = learner_with(*modules, epsilon=0.0, min_visits=1,
                           action_selection="most_discriminative")
    learner.begin_trial(0)
    assert [learner.select_action(0) for _ in range(3)] == [CLOCKWISE] * 3  # spread 0.9 > 0
    learner.observe(0, CLOCKWISE, 0.85, -1, True)  # errors 0.85 / 0.05: both still plausible
    assert learner.select_action(0) == CLOCKWISE and learner.current_module == 1
    learner.observe(0, CLOCKWISE, 1.5, -1, True)  # pair means 1.175 / 0.325: only module 1
    assert learner.select_action(0) == KICK  # unambiguous: greedy in module 1 (1.0 > 0.9)


# --------------------------------------------------------------------------------------
# Configuration and checkpoints.
# --------------------------------------------------------------------------------------

@pytest.mark.parametrize("key, value", [
    pytest.param("gamma", 1.5, id="gamma-1.5"),
    pytest.param("epsilon", -0.1, id="negative-epsilon"),
    pytest.param("action_selection", "softmax", id="unknown-selection"),
    pytest.param("min_visits", 0, id="min-visits-0"),
])
def test_bad_params_raise_config_error_with_the_key_path(key, value):
    with pytest.raises(ConfigError) as info:
        plugins.build("behavior", {"type": "multi_module_rl", key: value},
                      key_path="learner.behavior", source="test.yaml",
                      n_states=N_STATES, n_actions=N_ACTIONS, seed=0)
    assert info.value.key_path == f"learner.behavior.{key}"
    assert f"learner.behavior.{key}" in str(info.value)


def test_direct_construction_checks_params_too():
    with pytest.raises(ValueError, match="gamma"):
        MultiModuleRL(gamma=1.5, n_states=2, n_actions=2, seed=0)
    with pytest.raises(ValueError, match="seed"):
        MultiModuleRL(n_states=2, n_actions=2, seed="zero")


def test_build_with_defaults_is_table_1_and_round_trips_to_yaml_mapping():
    learner = plugins.build("behavior", {"type": "multi_module_rl"}, key_path="b",
                            n_states=N_STATES, n_actions=N_ACTIONS, seed=np.random.default_rng(0))
    assert isinstance(learner, MultiModuleRL)
    assert learner.gamma == 0.3 and learner.dq_threshold == 1.0
    again = plugins.build("behavior", learner.to_dict(), key_path="b", n_states=N_STATES,
                          n_actions=N_ACTIONS, seed=0)
    assert again.to_dict() == learner.to_dict()


def through_disk(state: dict) -> dict:
    """Round-trip a state dict the way a checkpoint would: JSON plus an npz, no pickle."""
    arrays = {k: v for k, v in state.items() if isinstance(v, np.ndarray)}
    rest = {k: v for k, v in state.items() if not isinstance(v, np.ndarray)}
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    buffer.seek(0)
    with np.load(buffer, allow_pickle=False) as npz:
        loaded = {k: npz[k] for k in npz.files}
    loaded.update(json.loads(json.dumps(rest)))
    return loaded


def decisions(learner: MultiModuleRL, rng: np.random.Generator, trial: int, world,
              state: int, mid_trial: bool, n: int = 100) -> list:
    """The next ``n`` action choices (and trial outcomes) of a learner on the schedule."""
    names = schedule()
    out = []
    if not mid_trial:
        world = None
    while sum(1 for d in out if d[0] == "action") < n:
        if world is None:
            world = SyntheticObjectWorld(names[trial % len(names)], rng)
            state = world.reset()
            learner.begin_trial(None)
        action = learner.select_action(state)
        out.append(("action", action, learner.current_module))
        nxt, reward, lost, over = world.step(action)
        learner.observe(state, action, reward, nxt, lost)
        state = nxt
        if over:
            result = learner.end_trial()
            out.append(("trial", result.module, result.created))
            world, trial = None, trial + 1
    return out


@pytest.mark.parametrize("mid_trial", [pytest.param(True, id="mid-trial"),
                                       pytest.param(False, id="between-trials")])
def test_save_load_continues_identically_for_100_decisions(mid_trial):
    learner, used, _ = run_schedule(3)  # 60 trials: modules, counts, last module
    env_rng = np.random.default_rng(99)
    world, state = None, 0
    if mid_trial:
        world = SyntheticObjectWorld("car", env_rng)
        state = world.reset()
        learner.begin_trial(photometric_suggestion(used["car"]))
        for _ in range(2):  # two steps into the trial
            action = learner.select_action(state)
            nxt, reward, lost, over = world.step(action)
            learner.observe(state, action, reward, nxt, lost)
            state = nxt
    saved = through_disk(learner.state_dict())
    clone = MultiModuleRL(n_states=N_STATES, n_actions=N_ACTIONS, seed=12345)
    clone.load_state_dict(saved)
    rng_copy = np.random.default_rng()
    rng_copy.bit_generator.state = env_rng.bit_generator.state
    world_copy = None
    if world is not None:
        world_copy = SyntheticObjectWorld(world.name, rng_copy)
        world_copy.state, world_copy.kicks, world_copy.steps = world.state, world.kicks, world.steps
    original = decisions(learner, env_rng, 0, world, state, mid_trial)
    restored = decisions(clone, rng_copy, 0, world_copy, state, mid_trial)
    assert sum(1 for d in original if d[0] == "action") >= 100
    assert original == restored
    for a, b in zip(learner.modules, clone.modules):
        np.testing.assert_array_equal(a.q, b.q)


def test_state_dict_values_are_arrays_or_json():
    learner, _, _ = run_schedule(0)
    for key, value in learner.state_dict().items():
        if not isinstance(value, np.ndarray):
            json.dumps(value)  # raises if not JSON-able
        else:
            assert value.dtype != object, key


# --------------------------------------------------------------------------------------
# Acceptance: four objects, the paper's schedule and parameters (gamma 0.3, DQ 1.0).
# --------------------------------------------------------------------------------------

SEEDS = [pytest.param(seed, id=f"seed{seed}") for seed in range(10)]


@pytest.mark.parametrize("seed", SEEDS)
def test_four_objects_give_four_modules_one_per_object(seed):
    learner, used, results = run_schedule(seed)
    assert_one_module_per_object(learner, used)
    # Fig. 11's numbers: one reliability and one error per module and trial.
    name, last = results[-1]
    assert len(last.reliability) == len(last.action_value_error) == learner.n_modules
    known = np.isfinite(last.action_value_error)
    assert known[last.module]
    np.testing.assert_allclose(last.reliability[known], 1.0 - last.action_value_error[known])


@pytest.mark.parametrize("seed", SEEDS)
def test_most_discriminative_selection_keeps_four_modules(seed):
    learner, used, _ = run_schedule(seed, action_selection="most_discriminative")
    assert_one_module_per_object(learner, used)


@pytest.mark.parametrize("seed", SEEDS)
def test_four_modules_without_the_photometric_prior(seed):
    """keep_suggested off: the reliabilities alone (eqs. 6-7) decide every assignment.

    Pins that the four-module result does not rest on the suggested module being
    kept: with keep_suggested (the default) a trial stays with the photometric
    choice unless contradicted, which would hide a gate that cannot identify."""
    learner, used, _ = run_schedule(seed, keep_suggested=False)
    assert_one_module_per_object(learner, used)


def test_keep_suggested_keeps_a_not_contradicted_suggestion():
    # Two mature modules that predict the same small kick reward in state 0; the
    # suggested one keeps the trial even if the other fits slightly better.
    rl = MultiModuleRL(n_states=2, n_actions=1, seed=0, epsilon=0.0, min_visits=1)
    for reward in (0.30, 0.50):
        rl.begin_trial(None)
        rl.observe(0, 0, reward, -1, True)
        rl.end_trial()
    # the second trial (0.5 vs Q0 = 0.3: error 0.2 < 1) joined module 0: one module
    assert rl.n_modules == 1
    rl.modules.append(type(rl.modules[0])(2, 1, gamma=0.3))
    rl.modules[1].add_transitions([0], [0], [0.42], [-1], [True])
    rl.modules[1].plan()
    # Q0(0,0) = 0.4 (mean of 0.3, 0.5), Q1(0,0) = 0.42: a kick of 0.42 fits module 1 exactly
    for keep, expected in ((True, 0), (False, 1)):
        rl.keep_suggested = keep
        rl.begin_trial(0)
        rl.observe(0, 0, 0.42, -1, True)
        result = rl.end_trial()
        assert result.module == expected, keep


@pytest.mark.parametrize("lenient_all, expected", [
    # plain eq. (7): |0.7 + 0 - Q(0, 0)| = |0.7 - 2.0| = 1.3
    pytest.param(False, 1.3, id="plain"),
    # lenient: (0, 0) was tried once (< min_visits = 3), so Q is only known to lie in
    # the module's value range [min(0, Q), max(0, Q)] = [0, 2.0]; the target 0.7 lies
    # inside it, so the error is 0.
    pytest.param(True, 0.0, id="lenient"),
])
def test_lenient_all_bounds_rarely_learnt_values_of_every_module(lenient_all, expected):
    rl = MultiModuleRL(n_states=2, n_actions=1, seed=0, epsilon=0.0, min_visits=3,
                       lenient_all=lenient_all)
    rl.begin_trial(None)
    rl.observe(0, 0, 2.0, -1, True)
    rl.end_trial()                       # module 0: Q(0, 0) = 2.0 from one visit
    rl.modules.append(LearningModule(2, 1, gamma=0.3))
    rl.modules[1].add_transitions([1], [0], [0.1], [-1], [True])
    rl.modules[1].plan()
    rl.begin_trial(1)                    # the other module is the suggested one
    info = rl.observe(0, 0, 0.7, -1, True)
    assert info.action_value_error[0] == pytest.approx(expected, abs=1e-12)


@pytest.mark.parametrize("explore_visits, expected", [(1, {1}), (3, {0}), (4, {0, 1})])
def test_explore_visits_counts_an_action_untried_until_tried_that_often(explore_visits,
                                                                         expected):
    # State 0: the kick (action 0) was tried once and is worth 0; the move (action 1),
    # tried 3 times, leads to state 1, where a kick is worth 1.0: Q(0, 1) = 0.3 > 0.
    module = LearningModule(2, 2, gamma=GAMMA)
    module.add_transitions([0, 0, 0, 0, 1, 1, 1], [0, 1, 1, 1, 0, 0, 0],
                           [0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0], [-1, 1, 1, 1, -1, -1, -1],
                           [True, False, False, False, True, True, True])
    module.plan()
    assert module.q[0, 1] == pytest.approx(0.3) and module.q[0, 0] == 0.0
    rl = MultiModuleRL(n_states=2, n_actions=2, seed=0, epsilon=0.0,
                       explore_visits=explore_visits)
    rl.modules.append(module)
    rl.begin_trial(0)
    assert {rl.select_action(0) for _ in range(50)} == expected
