"""Multi-module reinforcement learning (paper section 2.3, eqs. 1-7, Table 1).

A :class:`LearningModule` is one object-oriented behaviour: a predictor, eqs. (2)-(3),
and a planner, value iteration of eq. (4) at the end of every trial, with the policy of
eq. (5). :class:`MultiModuleRL` (plugin ``multi_module_rl``) is the paper's system
exactly, with the gate of eqs. (6)-(7); :mod:`lexlcm.core.bayes` gives trials to the
same modules by evidence. Where the paper is silent (eq. (7) over a trial, pairs never
tried, terminals) the choices are argued in ``docs/behavior_learning.md``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from lexlcm.errors import CheckpointError
from lexlcm.plugins import Param, Plugin

__all__ = ["BehaviorLearner", "LearningModule", "MultiModuleRL", "StepInfo", "TrialResult",
           "trial_action_value_errors"]

# Values closer than this count as a tie (eq. 5 and the gate).
_TIE = 1e-12


@dataclass(frozen=True)
class StepInfo:
    """What the gate made of one transition (returned by ``observe``): ``(M,)`` each
    module's trial error so far (eq. 7, :func:`trial_action_value_errors`; nan without
    evidence) and eq. (6) over the trial so far (the posterior probability of each module
    with ``bayesian_modules``); the module acted with from now on (None while none)."""

    action_value_error: np.ndarray
    reliability: np.ndarray
    module: int | None


@dataclass(frozen=True)
class TrialResult:
    """The outcome of one trial (returned by ``end_trial``; the numbers of Fig. 11).

    ``module``: the trial's (-1: none learnt it), ``created`` for it. ``reliability``
    ``(M,)``: eq. (6) of each module over the trial (the posterior probability with
    ``bayesian_modules``), M counting a new module. ``action_value_error`` ``(M,)``: eq.
    (7) with each module's Q before the trial was learnt, a new module's after it learnt
    it (nan: no evidence). ``decided`` False: a tentative guess that no module learns.
    ``revised``: earlier trials changed module (the caller re-teaches what depends on the
    assignment, :meth:`BehaviorLearner.trial_modules`). ``renumber``: when modules were
    removed or renumbered, each old module's new index (-1: removed), else None.
    """

    module: int
    created: bool
    reliability: np.ndarray
    action_value_error: np.ndarray
    n_transitions: int
    decided: bool = True
    revised: bool = False
    renumber: list[int] | None = None


def check_int(name: str, value: Any, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
    return int(value)


def check_state(state: Any, n_states: int) -> None:
    if isinstance(state, bool) or not isinstance(state, (int, np.integer)) \
            or not 0 <= state < n_states:
        raise ValueError(f"state must be in 0..{n_states - 1}, got {state!r}")


def rng_of(seed: Any) -> np.random.Generator:
    """A plugin's random stream: a Generator as is, or one seeded by an int."""
    if isinstance(seed, np.random.Generator):
        return seed
    if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
        return np.random.default_rng(int(seed))
    raise ValueError(f"seed must be an int or a numpy Generator, got {seed!r}")


def transition_arrays(n_states: int, n_actions: int, states, actions, rewards, next_states,
                      terminals):
    """Transitions as 1-D numpy arrays, checked against the state and action ranges.

    ``next_states`` is not checked (and may be -1) where ``terminals`` is true.
    """
    s, a, s2 = (np.asarray(v, dtype=np.int64).reshape(-1) for v in (states, actions, next_states))
    r = np.asarray(rewards, dtype=np.float64).reshape(-1)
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

    The predictor keeps the counts ``N[s, a, s']`` of the transitions it has learnt and
    their reward sums; index ``n_states`` of the last axis is the absorbing terminal (the
    object was lost, value 0). :meth:`plan` runs value iteration of eq. (4) until no Q
    changes by more than ``tolerance`` or for ``max_iterations`` sweeps (then
    ``planning_converged`` is False). A pair never tried has ``Q[s, a] = 0``."""

    def __init__(self, n_states: int, n_actions: int, *, gamma: float,
                 tolerance: float = 1e-10, max_iterations: int = 1000):
        self.n_states = check_int("n_states", n_states, 1)
        self.n_actions = check_int("n_actions", n_actions, 1)
        if not 0.0 < gamma < 1.0:
            raise ValueError(f"gamma must be in (0, 1), got {gamma!r}")
        if not tolerance > 0.0:
            raise ValueError(f"tolerance must be > 0, got {tolerance!r}")
        self.gamma, self.tolerance = float(gamma), float(tolerance)
        self.max_iterations = check_int("max_iterations", max_iterations, 1)
        self.transition_counts = np.zeros((self.n_states, self.n_actions, self.n_states + 1))
        self.reward_sums = np.zeros((self.n_states, self.n_actions))
        self.q = np.zeros((self.n_states, self.n_actions))
        self.planning_iterations, self.planning_converged, self.n_trials = 0, True, 0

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
        """State transition model, eq. (2): ``N[s, a, s'] / n[s, a]``, ``(S, A, S + 1)``,
        the last column losing the object (the terminal); a pair never tried all zero."""
        n = self.visits[:, :, None]
        return np.divide(self.transition_counts, n,
                         out=np.zeros_like(self.transition_counts), where=n > 0)

    @property
    def r_hat(self) -> np.ndarray:
        """Reward prediction model, eq. (3): mean reward of each pair, ``(S, A)``."""
        n = self.visits
        return np.divide(self.reward_sums, n, out=np.zeros_like(self.reward_sums), where=n > 0)

    def add_transitions(self, states, actions, rewards, next_states, terminals) -> None:
        """Count transitions ``(T,)`` into the models (then call :meth:`plan`);
        ``next_states`` is ignored (may be -1) where ``terminals`` (the object was lost)."""
        s, a, r, s2, term = transition_arrays(self.n_states, self.n_actions, states, actions,
                                               rewards, next_states, terminals)
        np.add.at(self.transition_counts, (s, a, np.where(term, self.terminal, s2)), 1.0)
        np.add.at(self.reward_sums, (s, a), r)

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
    def values(self) -> np.ndarray:
        """State values ``max_a Q(s, a)``, shape ``(S,)``."""
        return self.q.max(axis=1)

    @property
    def policy(self) -> np.ndarray:
        """Eq. (5): ``argmax_a Q(s, a)`` per state (ties to the lowest action), ``(S,)``."""
        return self.q.argmax(axis=1)

    def action_value_errors(self, states, actions, rewards, next_states, terminals) -> np.ndarray:
        """Eq. (7), ``|r + gamma max_a' Q(s', a') - Q(s, a)|``, per transition ``(T,)``.

        The value after a terminal transition is 0.
        """
        s, a, r, s2, term = transition_arrays(self.n_states, self.n_actions, states, actions,
                                              rewards, next_states, terminals)
        v_next = np.where(term, 0.0, self.values[s2])
        return np.abs(r + self.gamma * v_next - self.q[s, a])

    # ------------------------------------------------------------ checkpoint
    def state_dict(self) -> dict[str, Any]:
        """Counts, reward sums and Q (arrays) plus planner bookkeeping."""
        return {"transition_counts": self.transition_counts.copy(),
                "reward_sums": self.reward_sums.copy(), "q": self.q.copy(),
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
        self.q = np.asarray(d["q"], dtype=np.float64).reshape(self.q.shape).copy()
        self.planning_iterations = int(d["planning_iterations"])
        self.planning_converged = bool(d["planning_converged"])
        self.n_trials = int(d["n_trials"])


def trial_action_value_errors(modules: Sequence[LearningModule], gamma: float, states, actions,
                              rewards, next_states, terminals) -> np.ndarray:
    """``(M,)`` each module's action value error over a trial (nan: no evidence).

    Eq. (7) per transition with the module's planner's values; a module never in a
    transition's state predicts nothing there. The trial's error is the largest, over its
    state-action pairs, of the mean error on the pair: a module explains a trial only if
    it predicts every pair of it (the paper writes ``DQ_threshold(s, a)``), and repeated
    kicks in one pose are averaged."""
    s = np.asarray(states, dtype=np.int64).reshape(-1)
    out = np.full(len(modules), np.nan)
    for m, module in enumerate(modules):
        pairs = s * module.n_actions + np.asarray(actions, dtype=np.int64).reshape(-1)
        errors = module.action_value_errors(states, actions, rewards, next_states, terminals)
        known = module.visits[s].sum(axis=1) > 0
        means = [errors[(pairs == p) & known].mean() for p in np.unique(pairs[known])]
        if means:
            out[m] = max(means)
    return out


#: the value iteration stopping rule of eq. (4), keys of every behaviour plugin
VI_PARAMS = {
    "vi_tolerance": Param(float, 1e-10, "value iteration tolerance", low=0.0, low_open=True),
    "vi_max_iterations": Param(int, 1000, "value iteration sweep limit", low=1),
}


class BehaviorLearner(Plugin):
    """Base of the behaviour learners (plugin kind ``behavior``).

    Call order for one trial::

        begin_trial(photometric, look)   # before the first action
        repeat: a = select_action(s); <act>; observe(s, a, r, s_next, terminal)
        result = end_trial(look, same)   # learning happens here

    ``photometric`` are the behaviour categoriser's outputs (eq. 9) for the first
    frame, one per module; ``look`` is the caller's id of what the object looks like
    (trials of one look are one object), at the start from the first frame and at
    the end from all the trial's frames, which may show earlier looks ``same`` to be
    the same object: they become ``look``. ``state_dict`` / ``load_state_dict`` may be
    called between trials or within a trial (between ``observe`` and the next
    ``select_action``).

    Runtime context (not configuration): ``n_states``, ``n_actions``, ``seed``, and
    ``moves``, the actions that only take the robot round the object (they turn the
    view and spend no kick; the learner's circling actions).
    """

    plugin_kind: ClassVar[str] = "behavior"
    in_trial: bool = False
    modules: list[LearningModule]

    def _context(self, n_states: int, n_actions: int, seed: Any,
                 moves: Sequence[int] = ()) -> None:
        self.n_states = check_int("n_states", n_states, 1)
        self.n_actions = check_int("n_actions", n_actions, 1)
        self.rng = rng_of(seed)
        self.moves = tuple(sorted({int(a) for a in moves}))
        if any(not 0 <= a < self.n_actions for a in self.moves):
            raise ValueError(f"moves must be actions 0..{self.n_actions - 1}, got {list(moves)}")

    def _require_trial(self, what: str) -> None:
        if not self.in_trial:
            raise RuntimeError(f"{what}() outside a trial: call begin_trial() first")

    def _begin_outputs(self, photometric: Sequence[float]) -> np.ndarray:
        """begin_trial's checks (no trial running); the outputs, one per module, finite."""
        if self.in_trial:
            raise RuntimeError("begin_trial() while a trial is running: call end_trial() first")
        y = np.asarray(photometric, dtype=np.float64).reshape(-1)[:self.n_modules]
        if not np.all(np.isfinite(y)):
            raise ValueError(f"photometric outputs must be finite, got {y}")
        return y

    @property
    def n_modules(self) -> int:
        """Number of behaviours (learning modules) learnt so far."""
        return len(self.modules)

    def _check_sizes(self, d: dict[str, Any]) -> None:
        if int(d["n_states"]) != self.n_states or int(d["n_actions"]) != self.n_actions:
            raise CheckpointError(f"checkpoint is for {d['n_states']} states x {d['n_actions']}"
                                  f" actions, learner has {self.n_states} x {self.n_actions}")

    def _record(self, state: int, action: int, reward: float, next_state: int,
                terminal: bool) -> None:
        """observe's checks (a trial running, in range); the transition appended."""
        self._require_trial("observe")
        s, a, r, s2, term = transition_arrays(self.n_states, self.n_actions, [state], [action],
                                              [reward], [next_state], [terminal])
        self._states.append(int(s[0]))
        self._actions.append(int(a[0]))
        self._rewards.append(float(r[0]))
        self._next_states.append(-1 if term[0] else int(s2[0]))

    def _load_running(self, running: Sequence[Sequence]) -> None:
        """The running trial's states, actions, rewards and next states (-1: lost)."""
        states, actions, rewards, next_states = running
        self._states, self._actions = [int(v) for v in states], [int(v) for v in actions]
        self._rewards = [float(v) for v in rewards]
        self._next_states = [int(v) for v in next_states]

    def begin_trial(self, photometric: Sequence[float] = (), look: int | None = None) -> None:
        raise NotImplementedError

    def select_action(self, state: int) -> int:
        raise NotImplementedError

    def observe(self, state: int, action: int, reward: float, next_state: int,
                terminal: bool) -> StepInfo:
        raise NotImplementedError

    def end_trial(self, look: int | None = None, same: Sequence[int] = ()) -> TrialResult:
        raise NotImplementedError

    def trial_modules(self, likeliest: bool = False) -> list[int]:
        """The module of every trial so far, or with ``likeliest`` what the behaviour
        categoriser is taught of it (-1: nothing); needed only of learners that revise."""
        raise NotImplementedError

    def state_dict(self) -> dict[str, Any]:
        """Numpy arrays and JSON-able values that :meth:`load_state_dict` restores."""
        raise NotImplementedError

    def load_state_dict(self, d: dict[str, Any]) -> None:
        """Continue exactly as the learner that produced ``d``."""
        raise NotImplementedError


class MultiModuleRL(BehaviorLearner):
    """The multi-module RL system of Fig. 3 with the gate of section 2.3.2, as published.

    * Start of a trial: the module of the behaviour categoriser's best category for
      the first frame (the largest positive output), else the previous trial's.
    * Actions: epsilon-greedy within the gated module (eq. 5, ties at random); with
      ``action_selection: most_discriminative``, the non-random action is the one
      whose Q differs most among the modules that the trial has not contradicted
      ("the action which gives the most different state value transition among the
      learning modules", section 2.3.1).
    * Gate: after every transition, each module's trial error
      (:func:`trial_action_value_errors`) gives its reliability, eq. (6),
      ``dq_threshold - error``; the most reliable module acts (the current one keeps
      a tie); a module without evidence cannot be chosen.
    * End of a trial: the most reliable module learns it, or a new module does when
      every reliability is below zero (or no module has one).

    The keys are those of ``params`` (Table 1: gamma 0.3, DQ_threshold 1.0; epsilon is
    not in the paper); ``n_states`` and ``n_actions`` are runtime context, ``seed`` an
    int or a ``numpy.random.Generator`` (used as is).
    """

    plugin_name: ClassVar[str] = "multi_module_rl"
    params: ClassVar[dict[str, Param]] = {
        "gamma": Param(float, 0.3, "decay factor of eq. (1)", low=0.0, high=1.0,
                       low_open=True, high_open=True),
        "dq_threshold": Param(float, 1.0, "DQ_threshold of eq. (6)", low=0.0, low_open=True),
        "epsilon": Param(float, 0.2, "probability of a random action", low=0.0, high=1.0),
        "action_selection": Param(str, "epsilon_greedy", "how the non-random action is chosen",
                                  choices=("epsilon_greedy", "most_discriminative")),
        **VI_PARAMS,
    }

    def __init__(self, *, gamma: float = 0.3, dq_threshold: float = 1.0, epsilon: float = 0.2,
                 action_selection: str = "epsilon_greedy", vi_tolerance: float = 1e-10,
                 vi_max_iterations: int = 1000, n_states: int, n_actions: int,
                 seed: int | np.random.Generator, moves: Sequence[int] = ()):
        self.gamma, self.dq_threshold, self.epsilon = gamma, dq_threshold, epsilon
        self.action_selection = action_selection
        self.vi_tolerance, self.vi_max_iterations = vi_tolerance, vi_max_iterations
        self.check_params()  # direct construction gets the same checks as build()
        self._context(n_states, n_actions, seed, moves)
        self.modules: list[LearningModule] = []
        self.last_module: int | None = None
        self.in_trial = False
        self._clear_trial()

    # ------------------------------------------------------------ properties
    @property
    def current_module(self) -> int | None:
        """The module the gate acts with now (None while there is none)."""
        return self._current

    @property
    def suggested_module(self) -> int | None:
        """The module the running trial started with photometrically (None if none)."""
        return self._suggested

    def trial_reliability(self) -> np.ndarray:
        """``(M,)`` eq. (6) of every module over the running trial so far."""
        return self.dq_threshold - self._trial_errors()

    # ---------------------------------------------------------------- trials
    def begin_trial(self, photometric: Sequence[float] = (), look: int | None = None) -> None:
        """Start a trial with the module of the largest positive output of the behaviour
        categoriser for the first frame (section 2.3.1), else the previous trial's
        module; ``look`` is not used by the paper's gate."""
        y = self._begin_outputs(photometric)
        self._clear_trial()
        self._suggested = int(np.argmax(y)) if len(y) and y.max() > 0.0 else None
        self._current = self._suggested if self._suggested is not None else self.last_module
        self.in_trial = True

    def select_action(self, state: int) -> int:
        """Epsilon-greedy within the gated module (eq. 5), or ``most_discriminative``."""
        self._require_trial("select_action")
        check_state(state, self.n_states)
        if self._current is None or self.rng.random() < self.epsilon:
            return int(self.rng.integers(self.n_actions))
        if self.action_selection == "most_discriminative":
            action = self._most_discriminative_action(int(state))
            if action is not None:
                return action
        q_row = self.modules[self._current].q[state]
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
        self._record(state, action, reward, next_state, terminal)
        errors = self._trial_errors()
        reliability = self.dq_threshold - errors
        self._current = self._gate(reliability, self._current)
        return StepInfo(action_value_error=errors, reliability=reliability,
                        module=self._current)

    def end_trial(self, look: int | None = None, same: Sequence[int] = ()) -> TrialResult:
        """Assign the trial to the most reliable module, or to a new one when every
        reliability is below zero; learn its transitions and re-plan (eq. 4).

        An empty trial changes nothing and reports the module it started with.
        """
        self._require_trial("end_trial")
        self.in_trial = False
        n = len(self._states)
        errors = self._trial_errors()
        reliability = self.dq_threshold - errors
        if n == 0:
            module = -1 if self._current is None else self._current
            self._clear_trial()
            return TrialResult(module=module, created=False, reliability=reliability,
                               action_value_error=errors, n_transitions=0)
        best = self._gate(reliability, self._current)
        created = bool(best is None or np.isnan(reliability[best]) or reliability[best] < 0.0)
        if created:
            self.modules.append(self._new_module())
            best = self.n_modules - 1
        module = self.modules[best]
        trial = self._trial()
        module.add_transitions(*trial)
        module.plan()
        module.n_trials += 1
        if created:
            # Fig. 11 shows the new module on the trial it was made for: measured
            # after it has learnt that trial
            own = trial_action_value_errors([module], self.gamma, *trial)[0]
            errors = np.append(errors, own)
            reliability = np.append(reliability, self.dq_threshold - own)
        self.last_module = best
        self._clear_trial()
        return TrialResult(module=best, created=created, reliability=reliability,
                           action_value_error=errors, n_transitions=n)

    # ------------------------------------------------------------ internals
    def _clear_trial(self) -> None:
        self._states, self._actions, self._rewards, self._next_states = [], [], [], []
        self._suggested: int | None = None
        self._current: int | None = self.last_module

    def _trial(self) -> tuple[list, list, list, list, list]:
        terminals = [s2 < 0 for s2 in self._next_states]
        return self._states, self._actions, self._rewards, self._next_states, terminals

    def _trial_errors(self) -> np.ndarray:
        return trial_action_value_errors(self.modules, self.gamma, *self._trial())

    def _new_module(self) -> LearningModule:
        return LearningModule(self.n_states, self.n_actions, gamma=self.gamma,
                              tolerance=self.vi_tolerance, max_iterations=self.vi_max_iterations)

    def _pick(self, candidates: np.ndarray) -> int:
        return int(candidates[0] if len(candidates) == 1 else self.rng.choice(candidates))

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

    def _most_discriminative_action(self, state: int) -> int | None:
        """The action whose Q_m(s, a) differs most among the modules not contradicted."""
        if self._states:
            reliability = self.trial_reliability()
            plausible = np.flatnonzero(~np.isnan(reliability) & (reliability >= 0.0))
        else:
            plausible = np.arange(self.n_modules)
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
        return {
            "n_states": self.n_states, "n_actions": self.n_actions,
            "modules": [mod.state_dict() for mod in self.modules],
            "last_module": self.last_module, "in_trial": self.in_trial,
            "suggested_module": self._suggested, "current_module": self._current,
            "trial": [list(v) for v in (self._states, self._actions, self._rewards,
                                        self._next_states)],
            "rng_state": self.rng.bit_generator.state,
        }

    def load_state_dict(self, d: dict[str, Any]) -> None:
        """Restore a :meth:`state_dict`; the learner then continues identically."""
        self._check_sizes(d)
        self.modules = [self._new_module() for _ in d["modules"]]
        for module, saved in zip(self.modules, d["modules"]):
            module.load_state_dict(saved)
        self._load_running(d["trial"])
        self.last_module, self._suggested, self._current = (
            None if v is None else int(v)
            for v in (d["last_module"], d["suggested_module"], d["current_module"]))
        self.in_trial = bool(d["in_trial"])
        self.rng.bit_generator.state = d["rng_state"]
