"""Tests of the posterior-predictive behaviour identification (``bayesian_modules``).

The numbers are worked out by hand (see docs/behavior_learning.md, "A worked example")
or by the sequential predictive probabilities written out here, independently of the
closed form in lexlcm/core/bayes.py.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from lexlcm import plugins
from lexlcm.core.bayes import (
    MOVE_DECAY,
    NEW,
    BayesianModules,
    backed_off,
    log_marginal,
    soft_bins,
)

KICK = 0
SLIDE, ROLL = 0.1, 2.0


def make(**params) -> BayesianModules:
    params = {"reward_bins": [1.0], "concentration": 1.0, "alpha": 1.0,
              "look_weight": 2.0, "decision_log_odds": 3.0, **params}
    return BayesianModules(n_states=4, n_actions=1, seed=0, **params)


def trial(learner: BayesianModules, look: int, kicks: list[tuple[int, float]],
          photometric=()):
    """One trial of ``look``: kicks as (state, reward); the object stays in its state."""
    learner.begin_trial(photometric, look)
    for s, r in kicks:
        learner.observe(s, KICK, r, s, False)
    return learner.end_trial(look)


def sequential_log_prob(outcomes: list[int], prior_counts: np.ndarray, base: np.ndarray,
                        kappa: float) -> float:
    """log prod_i P(o_i | prior + o_<i) for one pair, with a fixed base measure."""
    counts = prior_counts.astype(float).copy()
    total = 0.0
    for o in outcomes:
        total += math.log((counts[o] + kappa * base[o]) / (counts.sum() + kappa))
        counts[o] += 1
    return total


# ------------------------------------------------------------------ the likelihood

def test_worked_example_likelihood_ratios_of_a_slide_and_a_roll():
    """docs/behavior_learning.md: module A saw 5 rolls and 1 slide in a state, module B
    10 slides. kappa = 1, two bins (slide, roll); one state, one action.

    Base (what the action does in the module's states, each state counted once per
    outcome seen, backed off to uniform): A saw both in one state, ([1, 1] + 1/2) / 3 =
    [1/2, 1/2]; B only slides, ([1, 0] + 1/2) / 2 = [3/4, 1/4].
    Posterior means (eqs. 2-3): A (1 + 1/2) / 7 = 1.5/7 slide, 5.5/7 roll; B
    (10 + 3/4) / 11 = 10.75/11 slide, 0.25/11 roll. One kick's evidence is its
    posterior mean: a slide favours B 4.561 : 1, a roll favours A 34.57 : 1.
    """
    a = np.zeros((1, 1, 2))
    a[0, 0] = [1, 5]
    b = np.zeros((1, 1, 2))
    b[0, 0] = [10, 0]
    pa, pb = backed_off(a, 1.0)[0, 0], backed_off(b, 1.0)[0, 0]
    np.testing.assert_allclose(pa, [1.5 / 7, 5.5 / 7])
    np.testing.assert_allclose(pb, [10.75 / 11, 0.25 / 11])
    slide = np.zeros((1, 1, 2))
    slide[0, 0, 0] = 1
    roll = np.zeros((1, 1, 2))
    roll[0, 0, 1] = 1
    assert math.exp(log_marginal(a, slide, 1.0)) == pytest.approx(1.5 / 7)
    assert math.exp(log_marginal(b, slide, 1.0)) == pytest.approx(10.75 / 11)
    assert math.exp(log_marginal(b, slide, 1.0) - log_marginal(a, slide, 1.0)) \
        == pytest.approx(4.561, abs=0.001)
    assert math.exp(log_marginal(a, roll, 1.0) - log_marginal(b, roll, 1.0)) \
        == pytest.approx(34.57, abs=0.01)
    # two rolls: the look's first roll is part of what predicts its second
    assert math.exp(log_marginal(a, 2 * roll, 1.0) - log_marginal(b, 2 * roll, 1.0)) \
        == pytest.approx((5.5 / 7 * 6.5 / 8) / (0.25 / 11 * 1.25 / 12))
    assert (5.5 / 7 * 6.5 / 8) / (0.25 / 11 * 1.25 / 12) == pytest.approx(269.6, abs=0.1)


def test_a_reward_is_shared_between_its_two_nearest_bins():
    """Edges 0.05 ... 3.2 (bins 0-7). Centres: bin 5 (0.8-1.6) sqrt(1.28) = 1.1314, bin 6
    (1.6-3.2) 2.2627, bin 7 (open) 3.2 sqrt(2) = 4.5255, bin 1 (0.05-0.1) 0.0707.
    1.58: log(1.58 / 1.1314) / log 2 = 0.4819 of bin 6, the rest in bin 5; the edge 1.6
    halves; 0.0 (did not move) is bin 0 whole; 0.06, below bin 1's centre, is bin 1
    whole; 10, above the last centre, is bin 7 whole."""
    edges = [0.05, 0.1, 0.2, 0.4, 0.8, 1.6, 3.2]
    low, high, w = soft_bins(edges, np.array([0.0, 0.06, 1.58, 1.6, 10.0]))
    np.testing.assert_array_equal(low, [0, 1, 5, 5, 7])
    np.testing.assert_array_equal(high, [1, 2, 6, 6, 7])
    np.testing.assert_allclose(w, [0.0, 0.0, math.log(1.58 / math.sqrt(1.28)) / math.log(2),
                                   0.5, 0.0], atol=1e-12)
    assert w[2] == pytest.approx(0.4819, abs=1e-4)
    learner = BayesianModules(n_states=1, n_actions=1, seed=0, reward_bins=edges)
    counts = learner._counts_of(np.array([0, 0]), np.array([0, 0]), np.array([1.58, 1.6]),
                                np.array([0, 0]), np.array([True, True]))
    np.testing.assert_allclose(counts.bins[0, 0], [0, 0, 0, 0, 0, 1.0181, 0.9819, 0],
                               atol=1e-4)


def test_where_a_kept_object_ends_up_is_not_evidence():
    """Two modules whose slides from state 0 end in state 1 and in state 2, the same
    rewards: a look whose slides end in state 1 is explained equally by both; one
    whose kick loses the object is not."""
    learner = BayesianModules(n_states=3, n_actions=1, seed=0, reward_bins=[1.0])

    def counts(next_states):
        s = np.zeros(len(next_states), dtype=np.int64)
        s2 = np.asarray(next_states)
        return learner._counts_of(s, s, np.full(len(s), 0.1), np.where(s2 < 0, 0, s2), s2 < 0)

    to_1, to_2 = counts([1] * 6), counts([2] * 6)
    look = counts([1, 1])
    assert learner._log_evidence(to_1, look) == pytest.approx(learner._log_evidence(to_2, look))
    lost = counts([-1])
    assert learner._log_evidence(to_1, lost) < learner._log_evidence(None, lost)


def test_log_marginal_is_the_product_of_sequential_predictives():
    """Pairs in turn, (state, action) ascending; within a pair the outcomes in any order
    under prior[s, a] + base[a], the base counting each state of the prior and of the
    pairs scored before once per outcome seen there, backed off to ``top``."""
    rng = np.random.default_rng(3)
    prior = rng.integers(0, 4, size=(2, 2, 3)).astype(float)
    top = np.array([[0.5, 0.3, 0.2], [0.1, 0.1, 0.8]])
    outcomes = {(0, 1): [2, 0, 2, 2], (1, 0): [1], (1, 1): [0, 0]}
    data = np.zeros((2, 2, 3))
    for (s, a), os in outcomes.items():
        for o in os:
            data[s, a, o] += 1
    for order in (lambda v: v, lambda v: list(reversed(v))):
        seen, total = prior.copy(), 0.0
        for (s, a), os in sorted(outcomes.items()):
            tables = (seen[:, a] > 0).sum(axis=0)
            base = (tables + top[a]) / (tables.sum() + 1.0)
            total += sequential_log_prob(order(os), prior[s, a], base, 1.0)
            for o in os:
                seen[s, a, o] += 1
        assert log_marginal(prior, data, 1.0, top) == pytest.approx(total)


def test_a_module_with_few_samples_gives_weak_evidence_either_way():
    """One slide seen against ten in the same state: both bases are ([1, 0] + 1/2) / 2,
    and a roll costs the young module 0.25/2, the mature one 0.25/11."""
    young, mature = np.zeros((1, 1, 2)), np.zeros((1, 1, 2))
    young[0, 0] = [1, 0]
    mature[0, 0] = [10, 0]
    roll = np.zeros((1, 1, 2))
    roll[0, 0, 1] = 1
    assert math.exp(log_marginal(young, roll, 1.0)) == pytest.approx(0.125)
    assert math.exp(log_marginal(mature, roll, 1.0)) == pytest.approx(0.25 / 11)


def test_a_new_behaviour_is_scored_by_the_prior_predictive():
    """No counts; two slides in state 0, then one in state 1. State 0 from the top
    level, [1/2, 1/2]: 0.5 x 1.5/2 = 0.375; state 1 from a base that has seen a slide
    in one state, ([1, 0] + 1/2) / 2: 0.75. With a top level of two modules that slide
    and one that rolls, ([2, 1] + 1/2) / 4 = [0.625, 0.375], the first slide costs
    less: 0.625 x 1.625/2, then ([1, 0] + 0.625, 0.375) / 2: 0.8125."""
    data = np.zeros((2, 1, 2))
    data[0, 0] = [2, 0]
    data[1, 0] = [1, 0]
    assert math.exp(log_marginal(np.zeros((2, 1, 2)), data, 1.0)) \
        == pytest.approx(0.375 * 0.75)
    slides, rolls = np.zeros((2, 1, 2)), np.zeros((2, 1, 2))
    slides[:, 0, 0] = 3
    rolls[0, 0, 1] = 4
    learner = BayesianModules(n_states=2, n_actions=1, seed=0, reward_bins=[1.0])
    top = learner._top([slides, slides, rolls])
    np.testing.assert_allclose(top, [[0.625, 0.375]])
    assert math.exp(log_marginal(np.zeros((2, 1, 2)), data, 1.0, top)) \
        == pytest.approx(0.625 * 1.625 / 2 * 0.8125)


# ------------------------------------------------------------------ the prior

def test_crp_prior_and_look_weight_in_the_posterior():
    """A module of two looks (four trials) against a new behaviour: log 2, the looks it
    holds, vs log alpha, plus look_weight x r / (1 + |r|) of the categoriser's response
    r (0.25: 0.2), plus the evidence."""
    learner = make(alpha=0.1, look_weight=2.0)
    for _ in range(3):
        trial(learner, 0, [(0, SLIDE)] * 4)
    trial(learner, 1, [(0, SLIDE)] * 4)
    assert learner.trial_modules() == [0, 0, 0, 0]
    learner.begin_trial([0.25], 7)  # a look not stored yet, response 0.25 to module 0
    options, scores = learner.posterior(7)
    assert options == [0, NEW]
    assert scores[0] == pytest.approx(math.log(2) + 2.0 * 0.2)
    assert scores[1] == pytest.approx(math.log(0.1))


def test_first_trial_makes_the_first_module():
    learner = make()
    result = trial(learner, 0, [(0, ROLL)])
    assert (result.module, result.created, result.decided) == (0, True, True)
    assert learner.n_modules == 1
    np.testing.assert_allclose(result.reliability, [1.0])


def test_a_contradicting_object_makes_a_second_module_and_a_familiar_one_does_not():
    learner = make()
    for _ in range(3):
        trial(learner, 0, [(0, ROLL)] * 3)
    assert learner.n_modules == 1
    result = trial(learner, 1, [(0, SLIDE)] * 3)      # slides where rolls were seen
    assert result.created and learner.n_modules == 2
    result = trial(learner, 2, [(0, ROLL)] * 3)       # another look that rolls there
    assert (result.module, result.created) == (0, False)


# ------------------------------------------------------------------ pooling

def test_the_evidence_of_trials_of_one_look_is_pooled():
    """Module 0 rolled 9 times in state 0 (3 trials). A look slid twice in state 1 in two
    trials: its evidence for module 0 is that of both trials together, by hand:

    kept or lost (K = 2): the top level, module 0 alone, kept in one state: ([1, 0] +
      1/2) / 2 = [3/4, 1/4]; module 0's base ([1, 0] + [3/4, 1/4]) / 2 = [7/8, 1/8];
      pair (1, kick) never tried: 0.875, then 1.875/2;
    reward bin (K = 2, rolls in bin 1): top ([0, 1] + 1/2) / 2, base [1/8, 7/8]: 0.125,
      then 1.125/2;
    first states, with an axis (states 0, 1) or seen round (state 2): ([3, 0] + 1/2):
      3.5 / 4, then 4.5 / 5;
    the prior: log 1 (module 0's one look), no categoriser response.
    """
    learner = make()
    for _ in range(3):
        trial(learner, 0, [(0, ROLL)] * 3)
    trial(learner, 2, [(1, SLIDE)])
    trial(learner, 2, [(1, SLIDE)])
    options, scores = learner.posterior(2)
    assert options[0] == 0 and 2 not in [g for g, m in learner._module_of.items() if m == 0]
    by_hand = math.log(0.875 * 1.875 / 2          # kept or lost
                       * 0.125 * 1.125 / 2        # reward bin
                       * 3.5 / 4 * 4.5 / 5)       # first states
    assert scores[0] == pytest.approx(math.log(1) + by_hand)  # 1 look, no response


# ------------------------------------------------------------------ revision and merge

def test_a_trial_assigned_wrongly_moves_when_later_evidence_says_so():
    """A look that looks like B and slides where B and C both slide is first given to
    B (the photometric prior); its next trial rolls where C rolls and B slid, and both
    its trials move to C: B's counts are rebuilt without them, the caller is told."""
    learner = make(look_weight=8.0)  # a response of 1: 8 x 1/2 = 4 nats for B
    for _ in range(4):  # B: slides in states 0, 1 and 2
        trial(learner, 0, [(0, SLIDE), (1, SLIDE), (2, SLIDE)])
    for _ in range(6):  # C: rolls in state 2, slides in state 1
        trial(learner, 1, [(2, ROLL), (1, SLIDE), (1, SLIDE)])
    b, c = learner.trial_modules()[0], learner.trial_modules()[-1]
    assert b != c and learner.n_modules == 2
    counts_b = learner.modules[b].transition_counts.copy()
    first = trial(learner, 2, [(1, SLIDE)] * 3, photometric=np.eye(2)[b])
    assert first.module == b and first.decided
    assert learner.modules[b].transition_counts[1, KICK].sum() \
        == counts_b[1, KICK].sum() + 3
    second = trial(learner, 2, [(2, ROLL)] * 3)
    assert second.module == c and second.revised
    assert learner.trial_modules()[-2:] == [c, c]
    np.testing.assert_array_equal(learner.modules[b].transition_counts, counts_b)


def test_a_module_made_for_a_first_trial_is_merged_into_the_one_that_explains_the_rest():
    """C slides in states 0-2 and rolls in states 3-5 (six axis states). A new look's
    first trial rolls twice in state 0, where C slid ten times: a module is made for it.
    Its later trials are C's behaviour in C's other states: a module of its own has to
    learn each of those pairs again where C predicts them, and the look moves to C (the
    module made for it removed) once C leads by decision_log_odds: at its second later
    trial. C keeps its index: its look is the older."""
    learner = BayesianModules(n_states=7, n_actions=1, seed=0, reward_bins=[1.0])
    c = [(0, SLIDE), (1, SLIDE), (2, SLIDE), (3, ROLL), (4, ROLL), (5, ROLL)]
    for _ in range(10):
        trial(learner, 0, c)
    first = trial(learner, 1, [(0, ROLL), (0, ROLL)])
    assert first.created and learner.n_modules == 2
    later = trial(learner, 1, [c[0], c[1], c[3]])
    options, scores = learner.posterior(1)
    assert learner.n_modules == 2 and later.module == 1
    assert scores[options.index(0)] - scores[options.index(1)] < 3.0
    result = trial(learner, 1, [c[2], c[3], c[5]])
    assert learner.n_modules == 1
    assert result.renumber == [0, -1] and result.revised
    assert learner.trial_modules() == [0] * len(learner.trial_modules())
    # the looks' photometric priors follow the renumbering: one entry per module
    assert all(len(p) == 1 for p in learner._look_prior.values())


def test_a_split_module_keeps_its_index_with_its_oldest_look():
    """Look 0 makes module 0 (two trials rolling in state 0); look 1, the same behaviour,
    joins it with six trials. Look 0 then slides there three times: the module splits.
    Index 0 stays with look 0, which made the module, though look 1 holds more of its
    trials; look 1's part is the module made now."""
    learner = make(alpha=0.1)
    for _ in range(2):
        trial(learner, 0, [(0, ROLL)] * 3)
    for _ in range(6):
        trial(learner, 1, [(0, ROLL)] * 3)
    assert learner.trial_modules() == [0] * 8 and learner.n_modules == 1
    for _ in range(2):
        trial(learner, 0, [(0, SLIDE)] * 3)
    assert learner.n_modules == 1
    split = trial(learner, 0, [(0, SLIDE)] * 3)
    assert learner.n_modules == 2 and split.revised and split.renumber is None
    assert learner._module_of == {0: 0, 1: 1}
    assert learner.trial_modules() == [0, 0] + [1] * 6 + [0] * 3


def test_looks_joined_by_a_trial_are_one_look_assigned_by_their_pooled_evidence():
    """A rolls in state 0, B slides in states 0 and 1. Look 2 rolls three times in
    state 2 and looks like A (to A, helped by its prior's 3 nats); look 3 slides there
    and looks like B (to B). A trial that rolls and slides in state 2 shows them to be
    one object: their three trials are one look, assigned to two modules, so it is
    decided afresh by its pooled evidence. A never kicked in state 2 and predicts it
    broadly, B's slides in two states predict a slide there, and a behaviour of its own
    would learn it from nothing: A explains four rolls and four slides best. B is rebuilt
    without its trials, A with all of them, and the caller is told."""
    learner = make(look_weight=6.0)
    for _ in range(4):
        trial(learner, 0, [(0, ROLL)] * 3)
    for _ in range(4):
        trial(learner, 1, [(0, SLIDE), (1, SLIDE)])
    a = trial(learner, 2, [(2, ROLL)] * 3, photometric=[1.0, 0.0])
    b = trial(learner, 3, [(2, SLIDE)] * 3, photometric=[0.0, 1.0])
    assert (a.module, a.decided, b.module, b.decided) == (0, True, 1, True)
    assert learner.modules[0].transition_counts[2].sum() == 3
    learner.begin_trial((), 2)
    learner.observe(2, KICK, ROLL, 2, False)
    learner.observe(2, KICK, SLIDE, 2, False)
    joined = learner.end_trial(2, [3])
    assert sorted(learner._looks) == [0, 1, 2]
    assert [t[0] for t in learner._trials[8:]] == [2, 2, 2]
    assert (joined.module, joined.decided, joined.revised) == (0, True, True)
    assert learner.trial_modules() == [0] * 4 + [1] * 4 + [0] * 3
    assert learner.modules[0].transition_counts[2].sum() == 8
    assert learner.modules[1].transition_counts[2].sum() == 0


def test_looks_of_one_module_joined_keep_it():
    # alpha 0.1: a look that rolls like A in A's one pair goes to A on its first trial
    learner = make(alpha=0.1)
    for _ in range(3):
        trial(learner, 0, [(0, ROLL)] * 3)
    for _ in range(3):
        trial(learner, 1, [(0, SLIDE)] * 3)
    trial(learner, 2, [(0, ROLL)] * 3)
    trial(learner, 3, [(0, ROLL)] * 3)
    assert learner.trial_modules()[-2:] == [0, 0]
    learner.begin_trial((), 3)
    learner.observe(0, KICK, ROLL, 0, False)
    joined = learner.end_trial(3, [2])
    assert (joined.module, joined.revised) == (0, False)
    assert sorted(learner._looks) == [0, 1, 3] and learner._looks[3] == [6, 7, 8]


def test_an_undecided_look_waits_and_teaches_no_module():
    """Two modules that predict the look's one transition equally: it waits."""
    learner = make()
    for _ in range(3):
        trial(learner, 0, [(0, ROLL), (1, SLIDE)])
    for _ in range(3):
        trial(learner, 1, [(0, SLIDE), (1, SLIDE)])
    before = [m.transition_counts.copy() for m in learner.modules]
    result = trial(learner, 2, [(1, SLIDE)])
    assert not result.decided
    assert learner.trial_modules()[-1] == -1
    for m, counts in zip(learner.modules, before):
        np.testing.assert_array_equal(m.transition_counts, counts)


def test_an_undecided_look_is_taught_to_the_categoriser_as_its_likeliest_known_module():
    """A rolls in state 0, B slides there. A look that rolls once, with odds of 30 nats
    asked for, waits: no module's counts learn it (trial_modules -1), but what the
    behaviour categoriser is taught of it is A, its likeliest option; with a behaviour
    not learnt yet made likelier than any module (alpha 1e9), nothing."""
    for alpha, expected in ((1.0, 0), (1e9, -1)):
        learner = make()
        for look, r in ((0, ROLL), (1, SLIDE)):
            for _ in range(3):
                trial(learner, look, [(0, r)] * 2)
        assert learner.trial_modules() == [0] * 3 + [1] * 3
        learner.decision_log_odds, learner.alpha = 30.0, alpha
        result = trial(learner, 2, [(0, ROLL)])
        assert not result.decided and learner.trial_modules()[-1] == -1
        assert learner.trial_modules(likeliest=True)[-1] == result.module == expected


# ------------------------------------------------------------------ acting

def test_an_undecided_look_takes_the_action_that_tells_the_modules_apart():
    """States: 0 where both modules slide, 1 where A rolls the object out of view and B
    slides it; circling (action 1) leads from 0 to 1. A new look, undecided between
    them, circles from 0 and kicks in 1."""
    learner = BayesianModules(n_states=2, n_actions=2, seed=0, reward_bins=[1.0])
    for _ in range(4):
        learner.begin_trial((), 0)
        learner.observe(0, KICK, SLIDE, 0, False)
        learner.observe(0, 1, 0.0, 1, False)
        learner.observe(1, KICK, ROLL, -1, True)
        learner.end_trial(0)
    for _ in range(4):
        learner.begin_trial((), 1)
        learner.observe(0, KICK, SLIDE, 0, False)
        learner.observe(0, 1, 0.0, 1, False)
        for _ in range(3):
            learner.observe(1, KICK, SLIDE, 1, False)
        learner.end_trial(1)
    assert learner.n_modules == 2
    learner.begin_trial((), 5)
    assert learner._candidates == [0, 1, NEW] and not learner._settled
    values = learner.identification_values(learner._candidates, learner._weights, learner._new)
    assert values[1, KICK] > values[1, 1] and values[0, 1] > values[0, KICK]
    assert learner.select_action(0) == 1
    assert learner.select_action(1) == KICK


def test_a_trial_whose_draw_falls_on_a_behaviour_not_learnt_yet_acts_at_random():
    """Posterior sampling. Module A rolls the object out of view in state 1, module B
    slides it there; circling (action 1) leads from 0 to 1. A new look without evidence
    is a behaviour not learnt yet with probability w = 1/3 (the CRP: one look each,
    alpha 1). A trial whose draw (made at its start) is below w acts at random, as that
    behaviour would; one whose draw is above w by the plan (circle in 0, to kick in 1).
    The draw is kept for the trial and compared with the posterior after every step: an
    outcome that neither module predicts turns the planned trial to random actions."""
    def learner():
        lr = BayesianModules(n_states=2, n_actions=2, seed=0, reward_bins=[1.0])
        for look, far in ((0, ROLL), (1, SLIDE)):
            for _ in range(4):
                lr.begin_trial((), look)
                lr.observe(0, KICK, SLIDE, 0, False)
                lr.observe(0, 1, 0.0, 1, False)
                lr.observe(1, KICK, far, -1 if far == ROLL else 1, far == ROLL)
                lr.end_trial(look)
        lr.begin_trial((), 5)
        return lr

    probe = learner()
    w = float(probe._weights[probe._candidates.index(NEW)])
    assert w == pytest.approx(1 / 3)
    planned, random_ = learner(), learner()
    planned._draw, random_._draw = w + 0.01, w - 0.01
    planned._regate(), random_._regate()
    assert {planned.select_action(0) for _ in range(40)} == {1}
    assert {random_.select_action(0) for _ in range(40)} == {KICK, 1}
    planned.observe(0, 1, 0.0, 1, False)
    planned.observe(1, KICK, ROLL, 1, False)  # rolled far and kept: neither module's
    assert planned._weights[planned._candidates.index(NEW)] > w + 0.01
    assert {planned.select_action(0) for _ in range(40)} == {KICK, 1}


def test_the_identification_plan_circles_to_the_pose_that_tells_most():
    """States 0 -> 1 -> 2 by circling (action 1, a move). Module A rolled the object
    once in four kicks in state 0 and always in state 2; module B always slid it. A
    kick in 0 tells them apart a little, one in 2 (two moves away) much. A move spends
    no kick, so the plan decays it by MOVE_DECAY, not gamma, and circles from 0; with
    gamma after the moves too (the circling not declared a move) it kicks in 0. A move's
    own outcome is worth nothing to the plan: its value is MOVE_DECAY times where it
    leads, and where it leads is what the moves of all seven circling trials did:
    0 -> 1 seven times, 1 -> 2 seven times. By hand, the back-off of circling: outcome
    1 seen in one state, 2 in one, so base = ((0, 1, 1, 0) + 1/4) / (2 + 1) and
    P(1 | 0, circle) = (7 + 5/12) / 8."""
    circle = 1

    def learner(moves):
        lr = BayesianModules(n_states=3, n_actions=2, seed=0, reward_bins=[1.0], moves=moves)
        for look, far in ((0, ROLL), (1, SLIDE)):
            for t in range(4):
                lr.begin_trial((), look)
                if look == 0 and t == 0:
                    lr.observe(0, KICK, ROLL, -1, True)
                else:
                    lr.observe(0, KICK, SLIDE, 0, False)
                    lr.observe(0, circle, 0.0, 1, False)
                    lr.observe(1, circle, 0.0, 2, False)
                    lr.observe(2, KICK, far, -1 if far == ROLL else 2, far == ROLL)
                lr.end_trial(look)
        lr.alpha = 1e-9  # a behaviour not learnt yet as good as ruled out: A against B
        lr.begin_trial((), 5)
        assert lr._candidates == [0, 1, NEW] and not lr._settled and lr._weights[2] < 1e-8
        return lr

    moving, all_decayed = learner((circle,)), learner(())
    values = moving.identification_values(moving._candidates, moving._weights, moving._new)
    base = (np.array([0.0, 1.0, 1.0, 0.0]) + 0.25) / 3.0
    p_circle = (np.array([[0.0, 7, 0, 0], [0, 0, 7, 0], [0, 0, 0, 0]]) + base) / [[8], [8], [1]]
    assert p_circle[0, 1] == pytest.approx((7 + 5 / 12) / 8)
    np.testing.assert_allclose(values[:, circle],
                               MOVE_DECAY * p_circle[:, :3] @ values.max(axis=1), rtol=1e-8)
    assert values[2, KICK] > values[0, KICK]
    assert moving.select_action(0) == circle and moving.select_action(2) == KICK
    assert all_decayed.select_action(0) == KICK


def test_a_move_is_no_evidence_of_the_behaviour():
    """A module that kicked and circled in state 0, and a look that only circles there:
    ten circles leave its posterior where one left it (the trial's start is evidence,
    its moves are not); declared as a kick, the same circling favours the module."""
    circle = 1

    def posterior_after_circling(moves):
        lr = BayesianModules(n_states=2, n_actions=2, seed=0, reward_bins=[1.0], moves=moves)
        for _ in range(3):
            lr.begin_trial((), 0)
            lr.observe(0, circle, 0.0, 0, False)
            lr.observe(0, KICK, ROLL, -1, True)
            lr.end_trial(0)
        lr.begin_trial((), 1)
        scores = []
        for _ in range(10):
            lr.observe(0, circle, 0.0, 0, False)
            scores.append(lr.posterior(1, lr._counts_of(*lr._running()))[1])
        return scores[0], scores[-1]

    before, after = posterior_after_circling((circle,))
    np.testing.assert_allclose(after, before, rtol=1e-12)
    before, after = posterior_after_circling(())
    assert after[0] - after[1] > before[0] - before[1] + 0.5  # by 0.72 nats


def test_moves_outside_the_actions_are_refused():
    with pytest.raises(ValueError, match=r"moves must be actions 0\.\.1, got \[2\]"):
        BayesianModules(n_states=2, n_actions=2, seed=0, moves=(2,))


# ------------------------------------------------------------------ plumbing

def test_built_by_type_with_documented_defaults_and_bad_params_name_the_key():
    learner = plugins.build("behavior", {"type": "bayesian_modules"}, key_path="learner.behavior",
                            n_states=8, n_actions=3, seed=0)
    assert isinstance(learner, BayesianModules)
    assert (learner.gamma, learner.concentration, learner.alpha) == (0.3, 1.0, 1.0)
    with pytest.raises(Exception, match="learner.behavior.alpha"):
        plugins.build("behavior", {"type": "bayesian_modules", "alpha": 0},
                      key_path="learner.behavior", n_states=8, n_actions=3, seed=0)
    with pytest.raises(ValueError, match="reward_bins"):
        BayesianModules(n_states=2, n_actions=1, seed=0, reward_bins=[1.0, 0.5])


def round_trip(state):
    """Through JSON and numpy arrays, as a checkpoint would."""
    def conv(v):
        if isinstance(v, np.ndarray):
            return np.asarray(v.tolist(), dtype=v.dtype)
        if isinstance(v, dict):
            return {k: conv(x) for k, x in v.items()}
        if isinstance(v, list):
            return [conv(x) for x in v]
        return v
    for key, value in state.items():
        if not isinstance(value, np.ndarray):
            json.dumps(value, default=lambda o: o.tolist())
    return conv(state)


@pytest.mark.parametrize("mid_trial", [False, True])
def test_state_dict_round_trip_continues_identically(mid_trial):
    def drive(learner, rng, n):
        out = []
        for t in range(n):
            look = int(rng.integers(3))
            learner.begin_trial((), look)
            for _ in range(4):
                s = int(rng.integers(3))
                a = learner.select_action(s)
                learner.observe(s, a, float(rng.choice([SLIDE, ROLL])), s, False)
                out.append(a)
            out.append(learner.end_trial(look).module)
        return out

    a = make()
    rng = np.random.default_rng(1)
    drive(a, rng, 6)
    if mid_trial:
        a.begin_trial((), 1)
        a.observe(0, KICK, ROLL, 0, False)
    b = make()
    b.load_state_dict(round_trip(a.state_dict()))
    if mid_trial:
        assert a.select_action(1) == b.select_action(1)
        a.end_trial(1)
        b.end_trial(1)
    rng_a = np.random.default_rng(2)
    rng_b = np.random.default_rng(2)
    assert drive(a, rng_a, 8) == drive(b, rng_b, 8)
    assert a.trial_modules() == b.trial_modules()


# ------------------------------------------------------------------ the four-object world

@pytest.mark.parametrize("noise, seed", [(0.15, s) for s in range(20)]
                         + [(0.25, s) for s in range(10)])
def test_four_objects_give_four_modules_one_per_object(synthetic, monkeypatch, noise, seed):
    """Section 3.3's schedule in the synthetic world of tests/helpers/synthetic.py, at
    its distance noise (15 % of the mean) and at 25 %."""
    monkeypatch.setattr(synthetic, "NOISE", noise)
    learner, used, results = synthetic.run_schedule(seed, behavior="bayesian_modules")
    synthetic.assert_one_module_per_object(learner, used)
    name, last = results[-1]
    assert len(last.reliability) == len(last.action_value_error) == learner.n_modules
    assert last.reliability[last.module] == pytest.approx(np.nanmax(last.reliability))
