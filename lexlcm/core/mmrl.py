"""Multi-module reinforcement learning: learning and identifying object-oriented
behaviours (paper section 2.3, eqs. 1-7, Table 1).

Each :class:`LearningModule` is one object-oriented behaviour. Its *predictor*
counts the transitions it has learnt and turns them into a state transition model
(eq. 2) and a reward prediction model (eq. 3); its *planner* computes the action
values Q by offline value iteration of eq. (4) at the end of every trial, and its
policy is eq. (5).

:class:`MultiModuleRL` (plugin ``multi_module_rl``) holds the modules and the
*gate*. For every transition of a trial it computes each module's action value
error, eq. (7); over the trial these give each module's reliability, eq. (6); the
gate acts with the most reliable module. At the end of the trial all its
transitions (one object) go to the most reliable module, or to a new module when
every reliability is below zero.

Where the paper is silent (how eq. (7) is aggregated over a trial, what a module
predicts for pairs it never tried, terminals, exploration) the choices are made in
this module and argued in ``docs/behavior_learning.md``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from lexlcm.errors import CheckpointError
from lexlcm.plugins import Param, Plugin

__all__ = ["BehaviorLearner", "LearningModule", "MultiModuleRL", "StepInfo", "TrialResult"]

# Values closer than this count as a tie (eq. 5 and the gate).
_TIE = 1e-12


@dataclass(frozen=True)
class StepInfo:
    """What the gate made of one transition (returned by ``observe``).

    Attributes:
        action_value_error: ``(M,)`` eq. (7) of every module for this transition;
            ``nan`` for a module that has never been in the transition's state.
        reliability: ``(M,)`` eq. (6) over the trial so far (see
            :class:`MultiModuleRL`); ``nan`` for a module without evidence.
        module: the module the gate acts with from now on (``None`` while no
            module exists).
    """

    action_value_error: np.ndarray
    reliability: np.ndarray
    module: int | None


@dataclass(frozen=True)
class TrialResult:
    """The outcome of one trial (returned by ``end_trial``; the numbers of Fig. 11).

    Attributes:
        module: the module the trial was assigned to; -1 for an empty trial while
            no module exists, and for a trial left unidentified (``novel_margin``):
            no module learnt it.
        created: the module was made for this trial (every reliability was < 0).
        reliability: ``(M,)`` per-module reliability of the trial, eq. (6); M counts
            the new module if one was made.
        action_value_error: ``(M,)`` per-module trial action value error (the
            largest per-pair mean of eq. (7)), measured with each module's Q
            *before* the trial was learnt, i.e. the values the gate decided on; for
            a newly made module, its error on the trial after it has learnt the
            trial and planned. ``nan`` where a module had no evidence.
        n_transitions: transitions in the trial.
    """

    module: int
    created: bool
    reliability: np.ndarray
    action_value_error: np.ndarray
    n_transitions: int


def _check_int(name: str, value: Any, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
    return int(value)


def _transition_arrays(n_states: int, n_actions: int, states, actions, rewards, next_states,
                       terminals):
    """Transitions as 1-D numpy arrays, checked against the state and action ranges.

    ``next_states`` is not checked (and may be -1) where ``terminals`` is true.
    """
    s = np.asarray(states, dtype=np.int64).reshape(-1)
    a = np.asarray(actions, dtype=np.int64).reshape(-1)
    r = np.asarray(rewards, dtype=np.float64).reshape(-1)
    s2 = np.asarray(next_states, dtype=np.int64).reshape(-1)
    term = np.asarray(terminals, dtype=bool).reshape(-1)
    if not (len(s) == len(a) == len(r) == len(s2) == len(term)):
        raise ValueError("transition arrays must have equal lengths")
    if np.any((s < 0) | (s >= n_states)):
        raise ValueError(f"state out of range 0..{n_states - 1}: {s}")
    if np.any((a < 0) | (a >= n_actions)):
        raise ValueError(f"action out of range 0..{n_actions - 1}: {a}")
    if np.any(~term & ((s2 < 0) | (s2 >= n_states))):
        raise ValueError(f"next state out of range 0..{n_states - 1}: {s2}")
    if not np.all(np.isfinite(r)):
        raise ValueError(f"rewards must be finite: {r}")
    return s, a, r, np.where(term, 0, s2), term


class LearningModule:
    """One behaviour: a predictor (eqs. 2-3) and a planner (eqs. 4-5).

    The predictor keeps the counts ``N[s, a, s']`` of the transitions it has learnt
    and their reward sums. Index ``n_states`` of the last axis is the absorbing
    terminal (the object was lost), whose value is 0. The planner runs value
    iteration of eq. (4) to convergence when :meth:`plan` is called.

    A pair (s, a) that was never tried has an all-zero model row, so eq. (4) gives
    ``Q[s, a] = 0`` and a state never visited has value 0.

    Args:
        n_states: number of (non-terminal) states S.
        n_actions: number of actions A.
        gamma: decay factor of eq. (1), in (0, 1).
        tolerance: value iteration stops when no Q changes by more than this.
        max_iterations: value iteration stops after this many sweeps regardless
            (``planning_converged`` then says False).
    """

    def __init__(self, n_states: int, n_actions: int, *, gamma: float,
                 tolerance: float = 1e-10, max_iterations: int = 1000):
        self.n_states = _check_int("n_states", n_states, 1)
        self.n_actions = _check_int("n_actions", n_actions, 1)
        if not 0.0 < gamma < 1.0:
            raise ValueError(f"gamma must be in (0, 1), got {gamma!r}")
        if not tolerance > 0.0:
            raise ValueError(f"tolerance must be > 0, got {tolerance!r}")
        self.gamma = float(gamma)
        self.tolerance = float(tolerance)
        self.max_iterations = _check_int("max_iterations", max_iterations, 1)
        self.transition_counts = np.zeros((self.n_states, self.n_actions, self.n_states + 1))
        self.reward_sums = np.zeros((self.n_states, self.n_actions))
        self.reward_square_sums = np.zeros((self.n_states, self.n_actions))
        self.q = np.zeros((self.n_states, self.n_actions))
        self.planning_iterations = 0
        self.planning_converged = True
        self.n_trials = 0

    # ------------------------------------------------------------- predictor
    @property
    def terminal(self) -> int:
        """Index of the absorbing terminal on the last axis of ``p_hat``."""
        return self.n_states

    @property
    def visits(self) -> np.ndarray:
        """``n[s, a]``: how often each pair was learnt, shape ``(S, A)``."""
        return self.transition_counts.sum(axis=2)

    @property
    def p_hat(self) -> np.ndarray:
        """State transition model, eq. (2): ``N[s, a, s'] / n[s, a]``, ``(S, A, S + 1)``.

        The last column is the probability of losing the object (the terminal).
        Rows of pairs never tried are all zero.
        """
        n = self.visits[:, :, None]
        return np.divide(self.transition_counts, n,
                         out=np.zeros_like(self.transition_counts), where=n > 0)

    @property
    def r_hat(self) -> np.ndarray:
        """Reward prediction model, eq. (3): mean reward of each pair, ``(S, A)``."""
        n = self.visits
        return np.divide(self.reward_sums, n, out=np.zeros_like(self.reward_sums), where=n > 0)

    def add_transitions(self, states, actions, rewards, next_states, terminals) -> None:
        """Count transitions into the models (then call :meth:`plan`).

        Args:
            states, actions: ``(T,)`` ints.
            rewards: ``(T,)`` floats.
            next_states: ``(T,)`` ints; ignored (may be -1) where ``terminals`` is true.
            terminals: ``(T,)`` bools: the object was lost.
        """
        s, a, r, s2, term = _transition_arrays(self.n_states, self.n_actions, states, actions,
                                               rewards, next_states, terminals)
        np.add.at(self.transition_counts, (s, a, np.where(term, self.terminal, s2)), 1.0)
        np.add.at(self.reward_sums, (s, a), r)
        np.add.at(self.reward_square_sums, (s, a), r * r)

    # --------------------------------------------------------------- planner
    def plan(self) -> np.ndarray:
        """Offline value iteration of eq. (4) until Q converges; returns Q ``(S, A)``.

        Starts from Q = 0 every time, so Q is a function of the counts alone.
        """
        p = self.p_hat[:, :, :self.n_states]  # the terminal's value is 0: drop its column
        r = self.r_hat
        q = np.zeros_like(r)
        self.planning_converged = False
        iterations = 0
        for iterations in range(1, self.max_iterations + 1):
            # eq. (4): Q(s,a) = sum_s' P(s'|s,a) (R(s,a) + gamma max_a' Q(s',a')); the R
            # term sums to R(s,a) over s' including the terminal (a visited row sums to 1).
            q_new = r + self.gamma * np.einsum("sat,t->sa", p, q.max(axis=1))
            change = float(np.max(np.abs(q_new - q)))
            q = q_new
            if change <= self.tolerance:
                self.planning_converged = True
                break
        self.planning_iterations = iterations
        self.q = q
        return q

    @property
    def target_spread(self) -> np.ndarray:
        """Standard deviation of the module's own eq. (7) targets per pair, ``(S, A)``.

        The target of a transition is ``r + gamma V(s')``; over the transitions a
        pair has learnt, its variance is the reward's variance plus ``gamma^2``
        times the variance of ``V(s')`` under ``P_hat`` (the terminal's value is
        0), with the current planner's values. 0 for a pair learnt fewer than
        twice. An object whose kick in one pose sometimes rolls and sometimes
        slides (a pose at the edge of its rolling window) has a large spread there.
        """
        n = self.visits
        mean_r = self.r_hat
        var_r = np.divide(self.reward_square_sums, n, out=np.zeros_like(n), where=n > 0) \
            - mean_r * mean_r
        v = np.append(self.values, 0.0)  # successors, then the terminal
        p = self.p_hat
        mean_v = np.einsum("sat,t->sa", p, v)
        var_v = np.einsum("sat,t->sa", p, v * v) - mean_v * mean_v
        var = np.maximum(var_r, 0.0) + self.gamma ** 2 * np.maximum(var_v, 0.0)
        return np.where(n >= 2, np.sqrt(var), 0.0)

    @property
    def values(self) -> np.ndarray:
        """State values ``max_a Q(s, a)``, shape ``(S,)``."""
        return self.q.max(axis=1)

    @property
    def policy(self) -> np.ndarray:
        """Eq. (5): ``argmax_a Q(s, a)`` per state (ties to the lowest action), ``(S,)``."""
        return self.q.argmax(axis=1)

    def value_range(self, spread: bool = False) -> tuple[float, float]:
        """``(lo, hi)``: the range of Q over the pairs tried, widened to include 0.

        With ``spread``, each pair's Q is widened by the spread of its own targets
        (:attr:`target_spread`) first: the range of what the module has seen its
        targets be, not of their means. A young car module that has kicked the car
        once where it rolled 2.2 m and once where it slid has Q = 1.1 there and
        spread 1.1, so its range reaches 2.2.
        """
        tried = self.visits > 0
        if not tried.any():
            return 0.0, 0.0
        q_lo = q_hi = self.q[tried]
        if spread:
            width = self.target_spread[tried]
            q_lo, q_hi = q_lo - width, q_hi + width
        return min(0.0, float(q_lo.min())), max(0.0, float(q_hi.max()))

    def action_value_errors(self, states, actions, rewards, next_states, terminals) -> np.ndarray:
        """Eq. (7), ``|r + gamma max_a' Q(s', a') - Q(s, a)|``, per transition ``(T,)``.

        The value after a terminal transition is 0. This is the plain equation with
        the planner's values; the gate's leniency for immature modules lives in
        :class:`MultiModuleRL`.
        """
        s, a, r, s2, term = _transition_arrays(self.n_states, self.n_actions, states, actions,
                                               rewards, next_states, terminals)
        v_next = np.where(term, 0.0, self.values[s2])
        return np.abs(r + self.gamma * v_next - self.q[s, a])

    # ------------------------------------------------------------ checkpoint
    def state_dict(self) -> dict[str, Any]:
        """Counts, reward sums and Q (arrays) plus planner bookkeeping."""
        return {"transition_counts": self.transition_counts.copy(),
                "reward_sums": self.reward_sums.copy(),
                "reward_square_sums": self.reward_square_sums.copy(), "q": self.q.copy(),
                "planning_iterations": int(self.planning_iterations),
                "planning_converged": bool(self.planning_converged),
                "n_trials": int(self.n_trials)}

    def load_state_dict(self, d: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` saved (shapes must match)."""
        counts = np.asarray(d["transition_counts"], dtype=np.float64)
        if counts.shape != self.transition_counts.shape:
            raise CheckpointError(f"module counts have shape {counts.shape}, "
                                  f"expected {self.transition_counts.shape}")
        self.transition_counts = counts.copy()
        self.reward_sums = np.asarray(d["reward_sums"], dtype=np.float64).reshape(
            self.reward_sums.shape).copy()
        if d.get("reward_square_sums") is not None:
            self.reward_square_sums = np.asarray(d["reward_square_sums"],
                                                 dtype=np.float64).reshape(
                self.reward_square_sums.shape).copy()
        else:
            # a checkpoint from before spread_tolerance: no spread is known, so
            # every pair's rewards are taken to have been equal (spread 0)
            n = counts.sum(axis=2)
            self.reward_square_sums = np.divide(self.reward_sums ** 2, n,
                                                out=np.zeros_like(n), where=n > 0)
        self.q = np.asarray(d["q"], dtype=np.float64).reshape(self.q.shape).copy()
        self.planning_iterations = int(d["planning_iterations"])
        self.planning_converged = bool(d["planning_converged"])
        self.n_trials = int(d["n_trials"])


class BehaviorLearner(Plugin):
    """Base of the behaviour learners (plugin kind ``behavior``).

    Call order for one trial::

        begin_trial(suggested_module, lookalikes)   # before the first action
        repeat: a = select_action(s); <act>; observe(s, a, r, s_next, terminal)
        result = end_trial(lookalikes, excluded)   # learning happens here

    ``state_dict`` / ``load_state_dict`` may be called between trials or within a
    trial (between ``observe`` and the next ``select_action``).
    """

    plugin_kind: ClassVar[str] = "behavior"

    @property
    def n_modules(self) -> int:
        """Number of behaviours learnt so far."""
        raise NotImplementedError

    def begin_trial(self, suggested_module: int | None, lookalikes: Sequence[int] = ()) -> None:
        """Start a trial; ``suggested_module`` is the photometric guess (or None) and
        ``lookalikes`` the modules the object looks like, best first."""
        raise NotImplementedError

    def select_action(self, state: int) -> int:
        """The action to take in ``state``."""
        raise NotImplementedError

    def observe(self, state: int, action: int, reward: float, next_state: int,
                terminal: bool) -> StepInfo:
        """Record one transition of the current trial."""
        raise NotImplementedError

    def end_trial(self, lookalikes: Sequence[int] = (),
                  excluded: Sequence[int] = ()) -> TrialResult:
        """Assign the trial to a behaviour and learn from it; ``lookalikes`` adds the
        modules the object looked like in the trial's later frames; ``excluded`` are
        behaviours the same object contradicted in an earlier trial, which take this
        one only when no other behaviour explains it."""
        raise NotImplementedError

    def state_dict(self) -> dict[str, Any]:
        """Numpy arrays and JSON-able values that :meth:`load_state_dict` restores."""
        raise NotImplementedError

    def load_state_dict(self, d: dict[str, Any]) -> None:
        """Continue exactly as the learner that produced ``d``."""
        raise NotImplementedError


class MultiModuleRL(BehaviorLearner):
    """The multi-module RL system of Fig. 3 with the gate of section 2.3.2.

    Per transition and module, eq. (7) is computed as follows (``nan`` = the
    module makes no prediction and the transition is no evidence about it):

    * a module that has never been in the transition's state predicts nothing;
    * any other module is judged by its planner's values (eq. 4: Q = 0 for a pair
      it never tried, V = 0 for a state it never visited), except
    * the module suggested for the trial (the photometric choice), which gets the
      benefit of the doubt while immature: where it has tried (s, a), or the
      successor state, fewer than ``min_visits`` times, the unknown value is only
      bounded by the module's value range and eq. (7) is the distance between the
      target and Q intervals (0 when they overlap). With ``lenient_all`` every
      module gets this benefit of the doubt.

    Over a trial, a module's action value error is the largest, over the trial's
    state-action pairs, of its mean eq. (7) error on that pair; its reliability is
    eq. (6), ``dq_threshold - error``. A suggested module that has learnt fewer
    than ``grace_trials`` trials and has no evidence at all in this trial has
    reliability 0 (not contradicted); any other module without evidence has no
    reliability (``nan``) and cannot be chosen. The gate acts with the most
    reliable module; at the end of the trial that module learns the trial, or a
    new module does when every reliability is below zero (or none exists).

    Args:
        gamma: decay factor of eq. (1) (Table 1: 0.3).
        dq_threshold: DQ_threshold of eq. (6) (Table 1: 1.0).
        epsilon: probability of a uniformly random action (epsilon-greedy).
        unfamiliar_epsilon: the same in a trial that starts without a suggested
            module, i.e. with an object that looks like none the learner knows
            (``None``: ``epsilon``). A novel object is explored, not handled as the
            last object was.
        action_selection: ``epsilon_greedy`` or ``most_discriminative``.
        identify_unfamiliar: in a trial without a suggested module, while two or
            more modules are plausible, act to tell them apart: plan (value
            iteration over the plausible modules' pooled transition model, decay
            ``identify_gamma``) towards the state-action pairs whose reward
            predictions, eq. (3), differ most among them, e.g. circle a car until
            it is seen end-on and kick it, where a car rolls and a box slides.
            Otherwise (one plausible module, or no pair tells them apart) the
            action is chosen as usual.
        identify_gamma: decay of that plan per step.
        explore_untried: the non-random choice in a state where the acting module
            has untried actions is one of those (ties broken at random).
        explore_visits: for ``explore_untried``, an action counts as untried in a
            state until the acting module has tried it this many times there (1:
            never tried).
        min_visits: visits below which the suggested module's value of a pair or
            state is treated as unknown (bounded by its value range).
        grace_trials: a suggested module that has learnt fewer trials than this and
            has no evidence at all in the trial gets reliability 0 instead of none.
        lenient_all: every module, not only the suggested one, is judged with the
            value-range bound where its values are learnt fewer than ``min_visits`` times.
        trial_error: ``pair_mean`` (the largest over the trial's state-action pairs
            of the mean error on the pair) or ``transition_max`` (the largest over
            its transitions: every transition must be predicted, eq. (6) per step).
        spread_tolerance: a transition's eq. (7) error counts only beyond the
            standard deviation of the module's own targets for the pair
            (:attr:`LearningModule.target_spread`): a pose in which the object
            sometimes rolls and sometimes slides is no evidence against a module
            that has seen both.
        try_lookalikes: when the object looks like several modules' objects (two
            or more ``lookalikes``), or like none (no suggestion), act with those
            modules (all of them for an unfamiliar object) in the order of the
            reward they promise (``max Q``), each while the trial does not
            contradict it; then the gate decides as usual.
        untried_lookalikes: a trial that no module explains goes to the first
            lookalike that explains it when its Q on the pairs it never tried
            (``Q = 0`` by eq. (4)) is only bounded by the range of its learnt values,
            and its error is the largest mean per pair whatever ``trial_error`` is
            (a new behaviour needs more than one outlier). Without this only a
            lookalike never in the trial's states takes it.
        range_spread: the value range of a module (which bounds the values it has
            not learnt well enough, see ``min_visits`` and ``untried_lookalikes``)
            spans each tried pair's Q plus and minus the spread of its own targets
            (:meth:`LearningModule.value_range` with ``spread``).
        immature_keeps: the suggested module keeps the trial, whatever its
            reliability, while it has learnt fewer than ``grace_trials`` trials: a
            module too immature to predict its own object (section 3.3, the reason
            for the paper's schedule) does not lose its object's trial to another
            module, or to a new one, after a surprise.
        novel_margin: in a trial of an object that looks like nothing learnt (no
            suggested module, no lookalike in any frame), the best module is only
            identified when its reliability is at least this; a trial it explains
            below that is left unidentified: no module learns it (module ``-1``), and
            a trial no module explains still makes a new module. ``None``: the
            paper's gate (any reliability >= 0 identifies).
        outlier_visits: the suggested module's one transition that contradicts it
            (eq. 7 above ``dq_threshold``) is not counted when the module has learnt
            its pair fewer than this many times and its target lies within the
            module's value range: an outcome the module knows from other poses, seen
            once where it has seen another a few times (a car that rolled three
            times when kicked obliquely, then slid), is the pose's other outcome,
            not another object. A second contradicting transition counts both.
            ``None``: every transition counts.
        outlier_shortfall: with ``outlier_visits``, the visits bound does not apply
            when the object went less far than the module predicts (the target is
            below its Q): a kick that fails to roll the object in a pose where it
            usually rolls is the common noise of the kick, however often the pose
            has rolled (a car's module that rolled the car five times in state 5
            keeps the trial of its sixth kick there, a slide).
        keep_lookalikes: in a trial without a suggested module, the modules the
            object looked like in any of its frames (``lookalikes`` of
            :meth:`begin_trial` and :meth:`end_trial`) stand for the suggestion: the
            most reliable of them whose reliability is not below zero keeps the trial,
            even if a module the object never looked like is more reliable (a
            cylinder that looked like nothing learnt at first and like the cylinder
            later in the trial, whose short kicks the box's module explains better
            than the cylinder's).
        keep_suggested: at the end of a trial, the suggested module keeps the trial
            when its reliability is not below zero, even if another module is more
            reliable (the photometric choice is the prior; only contrary evidence
            moves the trial).
        vi_tolerance: value iteration convergence tolerance (max |change| of Q).
        vi_max_iterations: value iteration sweep limit.
        n_states: number of states (runtime context, not config).
        n_actions: number of actions (runtime context, not config).
        seed: int seed or ``numpy.random.Generator`` (used as is, not copied).
    """

    plugin_name: ClassVar[str] = "multi_module_rl"
    params: ClassVar[dict[str, Param]] = {
        "gamma": Param(float, 0.3, "decay factor of eq. (1)", low=0.0, high=1.0,
                       low_open=True, high_open=True),
        "dq_threshold": Param(float, 1.0, "DQ_threshold of eq. (6)", low=0.0, low_open=True),
        "epsilon": Param(float, 0.2, "probability of a random action", low=0.0, high=1.0),
        "unfamiliar_epsilon": Param(float, None, "probability of a random action in a trial "
                                    "that starts without a suggested module (an object that "
                                    "looks like none learnt: it is explored); null = epsilon",
                                    low=0.0, high=1.0, nullable=True),
        "action_selection": Param(str, "epsilon_greedy", "how the non-random action is chosen",
                                  choices=("epsilon_greedy", "most_discriminative")),
        "identify_unfamiliar": Param(bool, False, "in a trial without a suggested module, "
                                     "while several modules are plausible, plan towards the "
                                     "pairs whose reward predictions differ most among them"),
        "identify_gamma": Param(float, 0.7, "decay per step of the identification plan",
                                low=0.0, high=1.0, high_open=True),
        "explore_untried": Param(bool, True, "prefer actions the acting module never tried"),
        "explore_visits": Param(int, 1, "with explore_untried, an action is untried until the "
                                "acting module has tried it this many times in the state",
                                low=1),
        "min_visits": Param(int, 3, "visits before the suggested module's values are trusted",
                            low=1),
        "grace_trials": Param(int, 3, "trials a module has learnt before the lack of evidence "
                              "counts against it when suggested", low=0),
        "lenient_all": Param(bool, False, "every module, not only the suggested one, gets the "
                             "immature-value leniency (values learnt fewer than min_visits "
                             "times are bounded by the module's value range)"),
        "trial_error": Param(str, "pair_mean", "a trial's action value error: the largest "
                             "over its state-action pairs of the mean eq. (7) error on the "
                             "pair, or the largest over its transitions",
                             choices=("pair_mean", "transition_max")),
        "spread_tolerance": Param(bool, False, "eq. (7) errors are counted beyond the spread "
                                  "(standard deviation) of the module's own targets for the "
                                  "pair: a pose whose outcome varies is not evidence against "
                                  "the module that has seen it vary"),
        "try_lookalikes": Param(bool, False, "when the object looks like several modules' "
                                "objects, or like none, act with them in the order of the "
                                "reward they promise, each while the trial does not "
                                "contradict it"),
        "untried_lookalikes": Param(bool, False, "a trial no module explains goes to the "
                                    "first lookalike that explains it (mean error per pair) "
                                    "when its values on pairs it never tried are only "
                                    "bounded by the range of its learnt values, instead of "
                                    "to a new module"),
        "range_spread": Param(bool, False, "a module's value range, which bounds its values "
                              "where it is immature or never tried, spans each tried pair's "
                              "Q widened by the spread of its targets (what the module has "
                              "seen, not the means)"),
        "immature_keeps": Param(bool, False, "a suggested module that has learnt fewer than "
                                "grace_trials trials keeps the trial even when the trial "
                                "contradicts it (an immature module's errors are no "
                                "evidence against it)"),
        "novel_margin": Param(float, None, "in a trial of an object that looks like nothing "
                              "learnt (no suggestion, no lookalike), the reliability a "
                              "module needs to be identified; below it the trial is left "
                              "unidentified (no module learns it); null = 0, the paper's "
                              "gate", low=0.0, nullable=True),
        "outlier_visits": Param(int, None, "the suggested module's single contradicting "
                                "transition is not counted when its pair was learnt fewer "
                                "than this many times and its target is within the "
                                "module's value range; null = every transition counts",
                                low=1, nullable=True),
        "outlier_shortfall": Param(bool, False, "with outlier_visits, a lone contradicting "
                                   "transition in which the object went less far than "
                                   "the module predicts is not counted however often the "
                                   "pair was learnt"),
        "keep_suggested": Param(bool, True, "at the end of a trial the suggested (photometric) "
                                "module keeps the trial unless its reliability is below zero"),
        "keep_lookalikes": Param(bool, False, "in a trial without a suggested module, the "
                                 "modules the object looked like in some frame are the "
                                 "photometric prior instead: the most reliable of them that "
                                 "the trial does not contradict keeps it"),
        "vi_tolerance": Param(float, 1e-10, "value iteration tolerance", low=0.0,
                              low_open=True),
        "vi_max_iterations": Param(int, 1000, "value iteration sweep limit", low=1),
    }

    def __init__(self, *, gamma: float = 0.3, dq_threshold: float = 1.0, epsilon: float = 0.2,
                 unfamiliar_epsilon: float | None = None,
                 action_selection: str = "epsilon_greedy", explore_untried: bool = True,
                 identify_unfamiliar: bool = False, identify_gamma: float = 0.7,
                 explore_visits: int = 1,
                 min_visits: int = 3, grace_trials: int = 3, lenient_all: bool = False,
                 keep_suggested: bool = True, keep_lookalikes: bool = False,
                 try_lookalikes: bool = False,
                 spread_tolerance: bool = False, untried_lookalikes: bool = False,
                 range_spread: bool = False, immature_keeps: bool = False,
                 novel_margin: float | None = None, outlier_visits: int | None = None,
                 outlier_shortfall: bool = False,
                 trial_error: str = "pair_mean",
                 vi_tolerance: float = 1e-10,
                 vi_max_iterations: int = 1000, n_states: int, n_actions: int,
                 seed: int | np.random.Generator):
        self.gamma = gamma
        self.dq_threshold = dq_threshold
        self.epsilon = epsilon
        self.unfamiliar_epsilon = unfamiliar_epsilon
        self.action_selection = action_selection
        self.explore_untried = explore_untried
        self.explore_visits = explore_visits
        self.identify_unfamiliar = identify_unfamiliar
        self.identify_gamma = identify_gamma
        self.min_visits = min_visits
        self.grace_trials = grace_trials
        self.keep_suggested = keep_suggested
        self.keep_lookalikes = keep_lookalikes
        self.try_lookalikes = try_lookalikes
        self.spread_tolerance = spread_tolerance
        self.untried_lookalikes = untried_lookalikes
        self.range_spread = range_spread
        self.immature_keeps = immature_keeps
        self.novel_margin = novel_margin
        self.outlier_visits = outlier_visits
        self.outlier_shortfall = outlier_shortfall
        self.trial_error = trial_error
        self.lenient_all = lenient_all
        self.vi_tolerance = vi_tolerance
        self.vi_max_iterations = vi_max_iterations
        self.check_params()  # direct construction gets the same checks as build()
        self.n_states = _check_int("n_states", n_states, 1)
        self.n_actions = _check_int("n_actions", n_actions, 1)
        if isinstance(seed, np.random.Generator):
            self.rng = seed
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            self.rng = np.random.default_rng(int(seed))
        else:
            raise ValueError(f"seed must be an int or a numpy Generator, got {seed!r}")
        self.modules: list[LearningModule] = []
        self.last_module: int | None = None
        self.in_trial = False
        self._clear_trial()

    # ------------------------------------------------------------ properties
    @property
    def n_modules(self) -> int:
        """Number of learning modules (behaviours) made so far."""
        return len(self.modules)

    @property
    def current_module(self) -> int | None:
        """The module the gate acts with now (None while there is none)."""
        return self._current

    @property
    def suggested_module(self) -> int | None:
        """The module suggested for the running trial (None if none was)."""
        return self._suggested

    @property
    def trial_length(self) -> int:
        """Transitions observed in the running trial."""
        return len(self._states)

    def trial_reliability(self) -> np.ndarray:
        """``(M,)`` eq. (6) of every module over the running trial so far."""
        return self._reliability(self._trial_errors())

    # ---------------------------------------------------------------- trials
    def begin_trial(self, suggested_module: int | None,
                    lookalikes: Sequence[int] = ()) -> None:
        """Start a trial.

        Before any transition the gate has no evidence, so it acts with
        ``suggested_module`` (the behaviour categoriser's photometric choice) or,
        when that is None, with the module of the previous trial. Only a module
        suggested here gets the immature-module leniency and the "not
        contradicted" reliability (see the class docstring), so pass None for an
        object that is photometrically unfamiliar.

        ``lookalikes`` are the modules whose objects the object in view looks like
        (best match first; photometric, section 2.4). They matter only when the
        trial ends with no module reliable: the trial then goes to the first
        lookalike that has *no evidence* in it (it was never in the trial's states)
        instead of a new module. A car's module made from one roll in one pose
        must not be duplicated by the car's next roll in another pose. With
        ``try_lookalikes`` they also decide which module acts first.

        Raises:
            RuntimeError: a trial is already running.
            ValueError: ``suggested_module`` or a lookalike is not an existing module.
        """
        if self.in_trial:
            raise RuntimeError("begin_trial() while a trial is running: call end_trial() first")
        if suggested_module is not None:
            if (isinstance(suggested_module, bool)
                    or not isinstance(suggested_module, (int, np.integer))
                    or not 0 <= suggested_module < self.n_modules):
                raise ValueError(f"suggested_module must be None or in 0..{self.n_modules - 1},"
                                 f" got {suggested_module!r}")
            suggested_module = int(suggested_module)
        looks = self._check_lookalikes(lookalikes)
        self._clear_trial()
        self._suggested = suggested_module
        self._lookalikes = looks
        self._current = suggested_module if suggested_module is not None else self.last_module
        if self.try_lookalikes:
            # The object may afford any of several behaviours (it looks like several
            # modules' objects, or like none): try them in the order of the reward
            # they promise, each while the trial does not contradict it.
            if len(looks) >= 2:
                candidates = looks
            elif suggested_module is None:
                candidates = list(range(self.n_modules))
            else:
                candidates = []
            # sorted() is stable: equal promises keep the photometric order
            self._candidates = sorted(candidates, key=lambda m: -float(self.modules[m].q.max()))
            if self._candidates:
                self._trying = self._candidates[0]
                self._current = self._trying
        self.in_trial = True

    def select_action(self, state: int) -> int:
        """Choose the action for ``state`` within the gated module.

        With probability ``epsilon`` (or while no module exists) the action is
        uniformly random. Otherwise, with ``most_discriminative`` and while two or
        more modules are still plausible (reliability >= 0, or no transition yet),
        it is the action over which those modules' Q values differ most (largest
        max - min of ``Q_m(s, a)`` among plausible modules that have tried (s, a)).
        Otherwise it is an action the gated module has tried fewer than
        ``explore_visits`` times in ``state`` (with ``explore_untried``) or its
        greedy action, eq. (5); ties are broken at random.
        With ``identify_unfamiliar``, in a trial without a suggested module and
        before any of that, the action of the identification plan
        (:meth:`identification_values`) while it has one.
        """
        self._require_trial("select_action")
        if isinstance(state, bool) or not isinstance(state, (int, np.integer)) \
                or not 0 <= state < self.n_states:
            raise ValueError(f"state must be in 0..{self.n_states - 1}, got {state!r}")
        epsilon = self.epsilon
        if self._suggested is None and self.unfamiliar_epsilon is not None:
            epsilon = self.unfamiliar_epsilon
        if self.identify_unfamiliar and self._suggested is None:
            action = self._identifying_action(int(state))
            if action is not None:
                return action
        if self._current is None or self.rng.random() < epsilon:
            return int(self.rng.integers(self.n_actions))
        if self.action_selection == "most_discriminative":
            action = self._most_discriminative_action(int(state))
            if action is not None:
                return action
        module = self.modules[self._current]
        if self.explore_untried:
            untried = np.flatnonzero(module.visits[state] < self.explore_visits)
            if len(untried):
                return self._pick(untried)
        q_row = module.q[state]
        return self._pick(np.flatnonzero(q_row >= q_row.max() - _TIE))

    def observe(self, state: int, action: int, reward: float, next_state: int,
                terminal: bool) -> StepInfo:
        """Record a transition, compute eqs. (7) and (6) for every module, re-gate.

        Args:
            state, action: the pair (s_t, a_t).
            reward: r_{t+1}.
            next_state: s_{t+1}; ignored (may be -1) when ``terminal``.
            terminal: the object was lost (absorbing terminal, value 0).
        """
        self._require_trial("observe")
        terminal = bool(terminal)
        s, a, r, s2, _ = _transition_arrays(self.n_states, self.n_actions, [state], [action],
                                            [reward], [next_state], [terminal])
        s, a, r, s2 = int(s[0]), int(a[0]), float(r[0]), int(s2[0])
        errors = np.array([self._step_error(m, s, a, r, s2, terminal)
                           for m in range(self.n_modules)], dtype=np.float64)
        self._states.append(s)
        self._actions.append(a)
        self._rewards.append(r)
        self._next_states.append(-1 if terminal else s2)
        self._terminals.append(terminal)
        self._errors.append(errors)
        reliability = self._reliability(self._trial_errors())
        if self._trying is not None and reliability[self._trying] < 0.0:
            # contradicted: the next most promising candidate that is not
            self._trying = next((m for m in self._candidates if not reliability[m] < 0.0),
                                None)
        if self._trying is not None:
            self._current = self._trying
        else:
            self._current = self._gate(reliability, self._current)
        return StepInfo(action_value_error=errors, reliability=reliability,
                        module=self._current)

    def end_trial(self, lookalikes: Sequence[int] = (),
                  excluded: Sequence[int] = ()) -> TrialResult:
        """Assign the trial to a module, learn its transitions and re-plan (eq. 4).

        The most reliable module gets the trial; if every module's reliability is
        below zero, or no module has one, a new module is made for it. An empty
        trial changes nothing and reports the module it started with.

        ``lookalikes`` are modules the object looked like in frames after the
        first (the robot saw it from other sides during the trial); they join
        those given to :meth:`begin_trial`, after them, for the choice of a
        lookalike when no module explains the trial (and, with ``keep_lookalikes``,
        for the module that keeps a trial that had no suggestion).

        ``excluded`` are modules that the same object contradicted (reliability
        below zero) in an earlier trial that identified nothing (the learner's
        ``unidentified_memory``). The paper takes all the data of one interaction
        to come from one object; a behaviour that one trial of the object rules
        out is not its behaviour in the next while another one explains it as well
        as would identify an object that looks like nothing learnt (reliability at
        least ``novel_margin``, or 0 without one). The gate decides among the other
        modules; when none of them does (below that, or without evidence), the two
        trials disagree and this one's evidence decides as if nothing were excluded.

        Raises:
            RuntimeError: no trial is running.
            ValueError: a lookalike or an excluded module is not an existing module.
        """
        self._require_trial("end_trial")
        later = self._check_lookalikes(lookalikes)
        ruled_out = self._check_lookalikes(excluded, "excluded")
        self._lookalikes += [m for m in later if m not in self._lookalikes]
        self.in_trial = False
        n = len(self._states)
        trial_errors = self._trial_errors()
        reliability = self._reliability(trial_errors)
        if n == 0:
            module = -1 if self._current is None else self._current
            self._clear_trial()
            return TrialResult(module=module, created=False, reliability=reliability,
                               action_value_error=trial_errors, n_transitions=0)
        candidates = reliability
        if ruled_out:
            candidates = reliability.copy()
            candidates[ruled_out] = np.nan
            others = self._gate(candidates, self._current)
            # The object looks like nothing learnt, so another module explains the
            # trial only as well as would identify it (novel_margin).
            enough = 0.0 if self.novel_margin is None else self.novel_margin
            if others is None or np.isnan(candidates[others]) or candidates[others] < enough:
                # no other module explains the trial: the two trials disagree, and the
                # evidence of this one decides as usual
                candidates, ruled_out = reliability, []
        best = self._gate(candidates, self._current)
        s = self._suggested if self._suggested not in ruled_out else None
        if self.keep_suggested and s is not None and reliability[s] >= 0.0:
            # The photometric choice (section 2.3.1) is the prior: evidence that does
            # not contradict it (reliability >= 0) does not move the trial to another
            # module that fits about as well. Evidence against it (< 0) still does.
            best = s
        if self.keep_lookalikes and self._suggested is None:
            # No module was trusted at the start, but the object looked like some
            # modules' objects in its frames (seen from another side during the
            # trial): they are the photometric prior, as the suggestion would be.
            fits = [m for m in self._lookalikes if m not in ruled_out
                    and not np.isnan(reliability[m]) and reliability[m] >= 0.0]
            if fits:
                best = max(fits, key=lambda m: reliability[m])
        immature = (self.immature_keeps and s is not None
                    and self.modules[s].n_trials < self.grace_trials)
        if immature:
            # Section 3.3: an immature module gives large errors even on its own
            # object; the photometric choice stands until the module has matured.
            best = s
        created = not immature and bool(best is None or np.isnan(reliability[best])
                                        or reliability[best] < 0.0)
        if created:
            # No module explains the trial. A module that looks like the object but
            # was never in these states is not contradicted: it takes the trial
            # (with untried_lookalikes, also one whose value range covers what it
            # saw on pairs it never tried: a car's module that never kicked in
            # this pose).
            for m in self._lookalikes:
                r = self._lookalike_reliability(m) if self.untried_lookalikes else reliability[m]
                if np.isnan(r) or (self.untried_lookalikes and r >= 0.0):
                    best, created = m, False
                    break
        if (not created and self.novel_margin is not None and self._suggested is None
                and not self._lookalikes and reliability[best] < self.novel_margin):
            # An object that looks like nothing learnt, explained only marginally (a
            # cylinder's oblique 1.2 m roll within DQ_threshold of a box's 0.2 m
            # slide): the trial identifies nothing and no module learns it.
            self._clear_trial()
            return TrialResult(module=-1, created=False, reliability=reliability,
                               action_value_error=trial_errors, n_transitions=n)
        if created:
            self.modules.append(LearningModule(self.n_states, self.n_actions, gamma=self.gamma,
                                               tolerance=self.vi_tolerance,
                                               max_iterations=self.vi_max_iterations))
            best = self.n_modules - 1
        module = self.modules[best]
        trial = (self._states, self._actions, self._rewards, self._next_states, self._terminals)
        module.add_transitions(*trial)
        module.plan()
        module.n_trials += 1
        if created:
            # Fig. 11 shows the new module on the trial it was made for: measured
            # after it has learnt that trial (plain eq. (7), no leniency).
            own = module.action_value_errors(*trial)
            new_error = self._aggregate(own[:, None])[0]
            trial_errors = np.append(trial_errors, new_error)
            reliability = np.append(reliability, self.dq_threshold - new_error)
        self.last_module = best
        self._clear_trial()
        return TrialResult(module=best, created=created, reliability=reliability,
                           action_value_error=trial_errors, n_transitions=n)

    # ------------------------------------------------------------ internals
    def _clear_trial(self) -> None:
        self._states: list[int] = []
        self._actions: list[int] = []
        self._rewards: list[float] = []
        self._next_states: list[int] = []
        self._terminals: list[bool] = []
        self._errors: list[np.ndarray] = []  # one (M,) row of eq. (7) per transition
        self._suggested: int | None = None
        self._lookalikes: list[int] = []
        self._trying: int | None = None  # the candidate being tried (try_lookalikes)
        self._candidates: list[int] = []  # in the order they are tried
        self._current: int | None = self.last_module

    def _check_lookalikes(self, lookalikes: Sequence[int], what: str = "lookalikes") -> list[int]:
        looks = []
        for m in lookalikes:
            if (isinstance(m, bool) or not isinstance(m, (int, np.integer))
                    or not 0 <= m < self.n_modules):
                raise ValueError(f"{what} must be modules in 0..{self.n_modules - 1}, "
                                 f"got {m!r}")
            looks.append(int(m))
        return looks

    def _require_trial(self, what: str) -> None:
        if not self.in_trial:
            raise RuntimeError(f"{what}() outside a trial: call begin_trial() first")

    def _pick(self, candidates: np.ndarray) -> int:
        return int(candidates[0] if len(candidates) == 1 else self.rng.choice(candidates))

    def _step_error(self, m: int, s: int, a: int, r: float, s2: int, terminal: bool) -> float:
        """Eq. (7) of module ``m`` for one transition (nan: no prediction), less the
        spread of the module's own targets for the pair with ``spread_tolerance``."""
        error = self._eq7_error(m, s, a, r, s2, terminal)
        if self.spread_tolerance and not np.isnan(error):
            error = max(0.0, error - float(self.modules[m].target_spread[s, a]))
        return error

    def _eq7_error(self, m: int, s: int, a: int, r: float, s2: int, terminal: bool) -> float:
        """Eq. (7) of module ``m`` for one transition (nan: no prediction)."""
        module = self.modules[m]
        visits = module.visits
        if visits[s].sum() == 0:
            # Never in this state: the module has no notion of it (this is what
            # keeps an object seen only in other states, e.g. the ball, apart).
            return float("nan")
        if m != self._suggested and not self.lenient_all:
            v = 0.0 if terminal else module.values[s2]
            return abs(r + self.gamma * v - module.q[s, a])  # eq. (7), planner's values
        # The suggested module while immature: a value it has not learnt well
        # enough is only bounded by the range of its values.
        lo, hi = module.value_range(self.range_spread)
        if visits[s, a] >= self.min_visits:
            q_lo = q_hi = module.q[s, a]
        else:
            q_lo, q_hi = lo, hi
        if terminal:
            v_lo = v_hi = 0.0
        elif visits[s2].max() >= self.min_visits:
            v_lo = v_hi = module.values[s2]
        else:
            v_lo, v_hi = lo, hi
        target_lo, target_hi = r + self.gamma * v_lo, r + self.gamma * v_hi
        return float(max(target_lo - q_hi, q_lo - target_hi, 0.0))

    def _trial_errors(self) -> np.ndarray:
        """``(M,)`` trial action value error of every module (nan: no evidence)."""
        if not self._errors:
            return np.full(self.n_modules, np.nan)
        errors = np.vstack(self._errors)
        if self.outlier_visits is not None and self._suggested is not None:
            errors = self._forgive_outlier(errors, self._suggested)
        return self._aggregate(errors)

    def _forgive_outlier(self, errors: np.ndarray, m: int) -> np.ndarray:
        """``errors`` with module ``m``'s lone contradicting transition dropped (nan) when
        its pair is learnt fewer than ``outlier_visits`` times and its target is within
        the module's value range (see ``outlier_visits``)."""
        column = errors[:, m]
        contradicting = np.flatnonzero(column > self.dq_threshold)
        if len(contradicting) != 1:
            return errors
        t = int(contradicting[0])
        module = self.modules[m]
        s, a = self._states[t], self._actions[t]
        target = self._trial_target(module, t)
        shortfall = self.outlier_shortfall and target < module.q[s, a]
        if module.visits[s, a] >= self.outlier_visits and not shortfall:
            return errors
        lo, hi = module.value_range(self.range_spread)
        if not lo <= target <= hi:
            return errors
        errors = errors.copy()
        errors[t, m] = np.nan
        return errors

    def _trial_target(self, module: LearningModule, t: int) -> float:
        """The eq. (7) target ``r + gamma V(s')`` of the running trial's transition ``t``
        under ``module``'s values (``V = 0`` after a terminal)."""
        v = 0.0 if self._terminals[t] else float(module.values[self._next_states[t]])
        return self._rewards[t] + self.gamma * v

    def _aggregate(self, errors: np.ndarray, mode: str | None = None) -> np.ndarray:
        """The trial error of ``errors`` ``(T, M)``: the largest per-pair mean over the
        trial's pairs (``pair_mean``) or the largest over its transitions
        (``transition_max``); nan for a module without any."""
        if (mode or self.trial_error) == "transition_max":
            out = np.max(np.where(np.isnan(errors), -np.inf, errors), axis=0)
            return np.where(np.isfinite(out), out, np.nan)
        pairs = np.asarray(self._states) * self.n_actions + np.asarray(self._actions)
        out = np.full(errors.shape[1], -np.inf)
        for p in np.unique(pairs):
            rows = errors[pairs == p]
            has = ~np.isnan(rows)
            count = has.sum(axis=0)
            mean = np.divide(np.where(has, rows, 0.0).sum(axis=0), count,
                             out=np.full(errors.shape[1], -np.inf), where=count > 0)
            out = np.maximum(out, mean)
        return np.where(np.isfinite(out), out, np.nan)

    def _lookalike_reliability(self, m: int) -> float:
        """Eq. (6) of module ``m`` over the trial, its never-tried pairs bounded by its range,
        aggregated by the mean per pair (``pair_mean``).

        On a pair it has tried, a transition's error is the usual one. On a pair it
        never tried, eq. (4) gives ``Q = 0``, but the module has no notion of the
        pair: its Q there is only taken to lie within the range of the module's
        learnt values, and the error is the target's distance from that range. A
        car's module that never kicked in a pose explains a roll there; a box's
        module, whose values stay below 0.5, does not.
        """
        module = self.modules[m]
        visits = module.visits
        lo, hi = module.value_range(self.range_spread)
        errors = np.vstack(self._errors)[:, m].copy()
        for t, (s, a) in enumerate(zip(self._states, self._actions)):
            if visits[s].sum() > 0 and visits[s, a] == 0:
                target = self._trial_target(module, t)
                errors[t] = max(target - hi, lo - target, 0.0)
        return float(self.dq_threshold - self._aggregate(errors[:, None], "pair_mean")[0])

    def _reliability(self, trial_errors: np.ndarray) -> np.ndarray:
        """Eq. (6) per module; a young suggested module without evidence gets 0."""
        reliability = self.dq_threshold - trial_errors
        s = self._suggested
        if (s is not None and np.isnan(reliability[s])
                and self.modules[s].n_trials < self.grace_trials):
            reliability[s] = 0.0
        return reliability

    @staticmethod
    def _gate(reliability: np.ndarray, current: int | None) -> int | None:
        """The most reliable module; the current one keeps a tie; unchanged if none."""
        if reliability.size == 0 or np.all(np.isnan(reliability)):
            return current
        r = np.where(np.isnan(reliability), -np.inf, reliability)
        best = float(r.max())
        if current is not None and r[current] >= best - _TIE:
            return current
        return int(np.flatnonzero(r >= best - _TIE)[0])

    def _plausible_modules(self) -> np.ndarray:
        """Modules the running trial has not contradicted (all of them before any evidence)."""
        if not self._errors:
            return np.arange(self.n_modules)
        reliability = self._reliability(self._trial_errors())
        return np.flatnonzero(~np.isnan(reliability) & (reliability >= 0.0))

    def identification_values(self, plausible: Sequence[int]) -> np.ndarray:
        """``(S, A)`` values of the identification plan among ``plausible`` modules.

        The immediate value of a pair is how much the modules' reward predictions
        of eq. (3) differ there, ``max_m R_m(s, a) - min_m R_m(s, a)`` over the
        plausible modules that have tried it (0 where fewer than two have): what a
        transition's eq. (7) error can tell apart beyond the values of the states
        it leads to. (Their Q would differ on every move around the object too,
        by the discounted value of where it leads, and the plan would circle for
        ever.) Moves between states follow the object in view: the pooled
        transition model of those modules, ``sum_m N_m(s, a, .) / sum_m n_m(s, a)``,
        counts as one observation of each pair, and every transition of the
        running trial as one more (how the objects turn when circled differs with
        their shape, and a plan that trusts the pool alone can circle back and
        forth for ever). A pair the
        running trial has already tried has no spread left. Losing the object ends
        the plan (value 0), and ``Q_id(s, a) = spread(s, a) +
        identify_gamma * sum_s' P(s'|s, a) max_a' Q_id(s', a')`` is solved by value
        iteration.
        """
        mods = [self.modules[int(m)] for m in plausible]
        s_n, a_n = self.n_states, self.n_actions
        spread = np.zeros((s_n, a_n))
        if len(mods) >= 2:
            r_hat = np.stack([m.r_hat for m in mods])
            tried = np.stack([m.visits > 0 for m in mods])
            hi = np.where(tried, r_hat, -np.inf).max(axis=0)
            lo = np.where(tried, r_hat, np.inf).min(axis=0)
            spread = np.where(tried.sum(axis=0) >= 2, hi - lo, 0.0)
            # what the running trial has already tried has told what it could
            spread[self._states, self._actions] = 0.0
        pooled = sum((m.transition_counts for m in mods), np.zeros((s_n, a_n, s_n + 1)))
        n = pooled.sum(axis=2, keepdims=True)
        counts = np.divide(pooled, n, out=np.zeros_like(pooled), where=n > 0)
        for s, a, s2 in zip(self._states, self._actions, self._next_states):
            counts[s, a, s_n if s2 < 0 else s2] += 1.0
        n = counts.sum(axis=2, keepdims=True)
        p_next = np.divide(counts[:, :, :s_n], n, out=np.zeros((s_n, a_n, s_n)), where=n > 0)
        values = spread.copy()
        for _ in range(self.vi_max_iterations):
            new = spread + self.identify_gamma * p_next @ values.max(axis=1)
            done = np.abs(new - values).max() <= self.vi_tolerance
            values = new
            if done:
                break
        return values

    def _identifying_action(self, state: int) -> int | None:
        """The action of the identification plan in ``state`` (None: nothing to tell apart)."""
        plausible = self._plausible_modules()
        if len(plausible) < 2:
            return None
        row = self.identification_values(plausible)[state].copy()
        # never the same move twice in a state: the plan that did not get there is
        # given up rather than followed round in circles
        row[[a for s, a in zip(self._states, self._actions) if s == state]] = -np.inf
        if row.max() <= _TIE:
            return None
        return self._pick(np.flatnonzero(row >= row.max() - _TIE))

    def _most_discriminative_action(self, state: int) -> int | None:
        """The action whose predicted value Q_m(s, a) differs most among plausible modules."""
        plausible = self._plausible_modules()
        if len(plausible) < 2:
            return None
        spread = np.full(self.n_actions, -np.inf)
        for a in range(self.n_actions):
            known = [self.modules[m].q[state, a] for m in plausible
                     if self.modules[m].visits[state, a] > 0]
            if len(known) >= 2:
                spread[a] = max(known) - min(known)
        if not np.isfinite(spread.max()):
            return None
        return self._pick(np.flatnonzero(spread >= spread.max() - _TIE))

    # ------------------------------------------------------------ checkpoint
    def state_dict(self) -> dict[str, Any]:
        """Modules, gate state, the running trial's buffer and the RNG state."""
        m, s, a = self.n_modules, self.n_states, self.n_actions
        mods = [mod.state_dict() for mod in self.modules]

        def stack(key: str, shape: tuple[int, ...]) -> np.ndarray:
            return np.stack([d[key] for d in mods]) if mods else np.zeros((0, *shape))

        return {
            "n_states": s, "n_actions": a, "n_modules": m,
            "transition_counts": stack("transition_counts", (s, a, s + 1)),
            "reward_sums": stack("reward_sums", (s, a)),
            "reward_square_sums": stack("reward_square_sums", (s, a)),
            "q": stack("q", (s, a)),
            "planning_iterations": [d["planning_iterations"] for d in mods],
            "planning_converged": [d["planning_converged"] for d in mods],
            "module_trials": [d["n_trials"] for d in mods],
            "last_module": self.last_module,
            "in_trial": self.in_trial,
            "suggested_module": self._suggested,
            "lookalikes": list(self._lookalikes),
            "trying_module": self._trying,
            "candidates": list(self._candidates),
            "current_module": self._current,
            "trial_states": np.asarray(self._states, dtype=np.int64),
            "trial_actions": np.asarray(self._actions, dtype=np.int64),
            "trial_rewards": np.asarray(self._rewards, dtype=np.float64),
            "trial_next_states": np.asarray(self._next_states, dtype=np.int64),
            "trial_terminals": np.asarray(self._terminals, dtype=bool),
            # Kept, not recomputed: each row was computed with the Q of its time.
            "trial_errors": np.vstack(self._errors) if self._errors else np.zeros((0, m)),
            "rng_state": self.rng.bit_generator.state,
        }

    def load_state_dict(self, d: dict[str, Any]) -> None:
        """Restore a :meth:`state_dict`; the learner then continues identically."""
        if int(d["n_states"]) != self.n_states or int(d["n_actions"]) != self.n_actions:
            raise CheckpointError(f"checkpoint is for {d['n_states']} states x "
                                  f"{d['n_actions']} actions, learner has "
                                  f"{self.n_states} x {self.n_actions}")
        m = int(d["n_modules"])
        counts = np.asarray(d["transition_counts"])
        rewards = np.asarray(d["reward_sums"])
        squares = d.get("reward_square_sums")
        q = np.asarray(d["q"])
        self.modules = []
        for i in range(m):
            mod = LearningModule(self.n_states, self.n_actions, gamma=self.gamma,
                                 tolerance=self.vi_tolerance,
                                 max_iterations=self.vi_max_iterations)
            mod.load_state_dict({"transition_counts": counts[i], "reward_sums": rewards[i],
                                 "reward_square_sums": None if squares is None
                                 else np.asarray(squares)[i],
                                 "q": q[i], "planning_iterations": d["planning_iterations"][i],
                                 "planning_converged": d["planning_converged"][i],
                                 "n_trials": d["module_trials"][i]})
            self.modules.append(mod)

        def opt(v: Any) -> int | None:
            return None if v is None else int(v)

        self.last_module = opt(d["last_module"])
        self._states = [int(v) for v in np.asarray(d["trial_states"])]
        self._actions = [int(v) for v in np.asarray(d["trial_actions"])]
        self._rewards = [float(v) for v in np.asarray(d["trial_rewards"])]
        self._next_states = [int(v) for v in np.asarray(d["trial_next_states"])]
        self._terminals = [bool(v) for v in np.asarray(d["trial_terminals"])]
        errors = np.asarray(d["trial_errors"], dtype=np.float64).reshape(len(self._states), m)
        self._errors = [row.copy() for row in errors]
        self._suggested = opt(d["suggested_module"])
        self._lookalikes = [int(m) for m in d.get("lookalikes", [])]
        self._trying = opt(d.get("trying_module"))
        self._candidates = [int(m) for m in d.get("candidates", [])]
        self._current = opt(d["current_module"])
        self.in_trial = bool(d["in_trial"])
        self.rng.bit_generator.state = d["rng_state"]
