"""Multi-module reinforcement learning: learning and identifying object-oriented
behaviours (paper section 2.3, eqs. 1-7, Table 1).

Each :class:`LearningModule` is one object-oriented behaviour. Its *predictor*
counts the transitions it has been given and turns them into a state transition
model (eq. 2) and a reward prediction model (eq. 3); its *planner* computes the
action values Q by offline value iteration of eq. (4) at the end of every trial,
and its policy is eq. (5).

:class:`MultiModuleRL` (plugin ``multi_module_rl``) holds the modules and the
*gate*. Within a trial it computes, for every module and every transition, the
action value error of eq. (7) and from it the reliability of eq. (6); the gate
acts with the most reliable module. At the end of the trial the whole trial
(all its transitions come from one object) goes to the most reliable module, or
to a new module when every reliability is below zero. See
``docs/behavior_learning.md`` for the decisions this module takes where the
paper is silent (aggregation over a trial, unvisited pairs, terminals).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from lexlcm.errors import CheckpointError, ConfigError
from lexlcm.plugins import Param, Plugin, check_value

__all__ = ["BehaviorLearner", "LearningModule", "MultiModuleRL", "StepInfo", "TrialResult"]

# Q values closer than this count as a tie for eq. (5) and for the gate.
_TIE = 1e-12


@dataclass(frozen=True)
class StepInfo:
    """What the gate made of one transition (returned by ``observe``).

    Attributes:
        action_value_error: ``(M,)`` eq. (7) of every module for this transition;
            ``nan`` for a module that has no evidence on the pair (``s_t``, ``a_t``).
        reliability: ``(M,)`` eq. (6) aggregated over the trial so far
            (``dq_threshold`` minus the mean action value error over the module's
            evidence); ``nan`` for a module without evidence in this trial yet.
        module: the module the gate acts with from now on (``None`` when no module
            exists yet).
    """

    action_value_error: np.ndarray
    reliability: np.ndarray
    module: int | None


@dataclass(frozen=True)
class TrialResult:
    """The outcome of one trial (returned by ``end_trial``; the numbers of Fig. 11).

    Attributes:
        module: the module the trial was assigned to (-1 only for an empty trial
            while no module exists).
        created: the module was made for this trial (every reliability was < 0).
        reliability: ``(M,)`` per-module reliability of the trial, eq. (6) with the
            trial-mean action value error; M counts the new module if one was made.
        action_value_error: ``(M,)`` per-module trial-mean action value error, eq. (7),
            measured with each module's Q *before* the trial was learnt (the values
            the gate decided on); for a newly made module, its error on the trial
            after it has learnt the trial and planned. ``nan`` where a module had no
            evidence on any transition of the trial.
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
    """Transitions as 1-D numpy arrays, checked against the state and action ranges."""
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
    return s, a, r, s2, term


class LearningModule:
    """One behaviour: a predictor (eqs. 2-3) and a planner (eqs. 4-5).

    The predictor keeps, from the transitions it was given, the counts
    ``N[s, a, s']`` and the reward sums; index ``n_states`` of the last axis is the
    absorbing terminal (object lost), whose value is 0. The planner runs value
    iteration of eq. (4) to convergence whenever :meth:`plan` is called.

    A pair (s, a) that was never visited has no row in the model: ``p_hat[s, a]``
    and ``r_hat[s, a]`` are 0, so eq. (4) gives ``Q[s, a] = 0``; the gate does not
    count such pairs as evidence (see :meth:`MultiModuleRL.observe`).

    Args:
        n_states: number of (non-terminal) states S.
        n_actions: number of actions A.
        gamma: decay factor of eq. (1), in (0, 1).
        tolerance: value iteration stops when no Q changes by more than this.
        max_iterations: value iteration stops after this many sweeps regardless.
    """

    def __init__(self, n_states: int, n_actions: int, *, gamma: float,
                 tolerance: float = 1e-10, max_iterations: int = 1000):
        self.n_states = _check_int("n_states", n_states, 1)
        self.n_actions = _check_int("n_actions", n_actions, 1)
        if not 0.0 < gamma < 1.0:
            raise ValueError(f"gamma must be in (0, 1), got {gamma!r}")
        self.gamma = float(gamma)
        self.tolerance = float(tolerance)
        self.max_iterations = int(max_iterations)
        self.transition_counts = np.zeros((self.n_states, self.n_actions, self.n_states + 1))
        self.reward_sums = np.zeros((self.n_states, self.n_actions))
        self.q = np.zeros((self.n_states, self.n_actions))
        self.planning_iterations = 0
        self.planning_converged = True
        self.n_trials = 0

    # ------------------------------------------------------------- predictor
    @property
    def terminal(self) -> int:
        """Index of the absorbing terminal state on the last axis of ``p_hat``."""
        return self.n_states

    @property
    def visits(self) -> np.ndarray:
        """``n[s, a]``: how often each pair was seen, shape ``(S, A)``."""
        return self.transition_counts.sum(axis=2)

    @property
    def p_hat(self) -> np.ndarray:
        """State transition model, eq. (2): ``N[s, a, s'] / n[s, a]``, shape ``(S, A, S + 1)``.

        The last column is the probability of losing the object (the terminal).
        Rows of unvisited pairs are all zero.
        """
        n = self.visits
        return np.divide(self.transition_counts, n[:, :, None],
                         out=np.zeros_like(self.transition_counts), where=n[:, :, None] > 0)

    @property
    def r_hat(self) -> np.ndarray:
        """Reward prediction model, eq. (3): mean reward of each pair, shape ``(S, A)``."""
        n = self.visits
        return np.divide(self.reward_sums, n, out=np.zeros_like(self.reward_sums), where=n > 0)

    def add_transitions(self, states, actions, rewards, next_states, terminals) -> None:
        """Count transitions into the models (the planner is not re-run: call :meth:`plan`).

        Args:
            states, actions: ``(T,)`` ints.
            rewards: ``(T,)`` floats.
            next_states: ``(T,)`` ints; ignored where ``terminals`` is true.
            terminals: ``(T,)`` bools, the object was lost.
        """
        s, a, r, s2, term = self._as_arrays(states, actions, rewards, next_states, terminals)
        target = np.where(term, self.terminal, s2)
        np.add.at(self.transition_counts, (s, a, target), 1.0)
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
        for it in range(1, self.max_iterations + 1):
            # eq. (4): Q(s,a) = sum_s' P(s'|s,a) (R(s,a) + gamma max_a' Q(s',a')); the
            # R term sums over s' including the terminal, i.e. to R(s,a) on visited rows.
            q_new = r + self.gamma * np.einsum("sat,t->sa", p, q.max(axis=1))
            change = float(np.max(np.abs(q_new - q))) if q.size else 0.0
            q = q_new
            if change <= self.tolerance:
                self.planning_converged = True
                break
        self.planning_iterations = it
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
        """Eq. (7), ``|r + gamma max_a' Q(s', a') - Q(s, a)|``, for each transition.

        The value after a terminal transition is 0 (absorbing terminal).
        Returns a ``(T,)`` array; unvisited pairs are *not* masked here.
        """
        s, a, r, s2, term = self._as_arrays(states, actions, rewards, next_states, terminals)
        v_next = np.where(term, 0.0, self.values[np.where(term, 0, s2)])
        return np.abs(r + self.gamma * v_next - self.q[s, a])

    # --------------------------------------------------------------- helpers
    def _as_arrays(self, states, actions, rewards, next_states, terminals):
        return _transition_arrays(self.n_states, self.n_actions, states, actions, rewards,
                                  next_states, terminals)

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


class BehaviorLearner(Plugin):
    """Base of the behaviour learners (plugin kind ``behavior``).

    Call order for one trial::

        begin_trial(suggested_module)            # before the first action
        repeat:  a = select_action(s); ...; observe(s, a, r, s_next, terminal)
        result = end_trial()                     # learning happens here

    ``state_dict`` / ``load_state_dict`` may be called between trials or within
    one (between ``observe`` and the next ``select_action``).
    """

    plugin_kind: ClassVar[str] = "behavior"

    @property
    def n_modules(self) -> int:
        """Number of behaviours learnt so far."""
        raise NotImplementedError

    def begin_trial(self, suggested_module: int | None) -> None:
        """Start a trial; ``suggested_module`` is the photometric guess (or None)."""
        raise NotImplementedError

    def select_action(self, state: int) -> int:
        """The action to take in ``state``."""
        raise NotImplementedError

    def observe(self, state: int, action: int, reward: float, next_state: int,
                terminal: bool) -> StepInfo:
        """Record one transition of the current trial."""
        raise NotImplementedError

    def end_trial(self) -> TrialResult:
        """Assign the trial to a behaviour and learn from it."""
        raise NotImplementedError

    def state_dict(self) -> dict[str, Any]:
        """Numpy arrays and JSON-able values that :meth:`load_state_dict` restores."""
        raise NotImplementedError

    def load_state_dict(self, d: dict[str, Any]) -> None:
        """Continue exactly as the learner that produced ``d``."""
        raise NotImplementedError


class MultiModuleRL(BehaviorLearner):
    """The multi-module RL system of Fig. 3 with the gate of section 2.3.2.

    Reliability over a trial: a module's evidence is the set of the trial's
    transitions whose pair (s, a) it has visited at least ``min_visits`` times;
    its trial action value error is the mean of eq. (7) over that evidence and
    its reliability is eq. (6), ``dq_threshold - mean``. A module with no evidence
    has no reliability (``nan``) and cannot be selected. At the end of a trial the
    module with the largest reliability receives all the trial's transitions; if
    no reliability is >= 0, a new module is made and receives them.

    Args:
        gamma: decay factor of eq. (1) (Table 1: 0.3).
        dq_threshold: DQ_threshold of eq. (6) (Table 1: 1.0).
        epsilon: probability of a uniformly random action (epsilon-greedy).
        action_selection: ``epsilon_greedy`` or ``most_discriminative``.
        min_visits: visits of (s, a) a module needs before a transition from that
            pair counts as evidence for or against the module.
        vi_tolerance: value iteration convergence tolerance (max |change| of Q).
        vi_max_iterations: value iteration sweep limit.
        n_states: number of states (context, not config).
        n_actions: number of actions (context, not config).
        seed: int seed or ``numpy.random.Generator`` (used as is).
    """

    plugin_name: ClassVar[str] = "multi_module_rl"
    params: ClassVar[dict[str, Param]] = {
        "gamma": Param(float, 0.3, "decay factor of eq. (1)", low=0.0, high=1.0,
                       low_open=True, high_open=True),
        "dq_threshold": Param(float, 1.0, "DQ_threshold of eq. (6)", low=0.0, low_open=True),
        "epsilon": Param(float, 0.2, "probability of a random action", low=0.0, high=1.0),
        "action_selection": Param(str, "epsilon_greedy", "how actions are chosen in a module",
                                  choices=("epsilon_greedy", "most_discriminative")),
        "min_visits": Param(int, 1, "visits of (s, a) before it counts as evidence", low=1),
        "vi_tolerance": Param(float, 1e-10, "value iteration tolerance", low=0.0,
                              low_open=True),
        "vi_max_iterations": Param(int, 1000, "value iteration sweep limit", low=1),
    }

    def __init__(self, *, gamma: float = 0.3, dq_threshold: float = 1.0, epsilon: float = 0.2,
                 action_selection: str = "epsilon_greedy", min_visits: int = 1,
                 vi_tolerance: float = 1e-10, vi_max_iterations: int = 1000,
                 n_states: int, n_actions: int, seed: int | np.random.Generator):
        self.gamma = gamma
        self.dq_threshold = dq_threshold
        self.epsilon = epsilon
        self.action_selection = action_selection
        self.min_visits = min_visits
        self.vi_tolerance = vi_tolerance
        self.vi_max_iterations = vi_max_iterations
        for key, spec in self.params.items():  # direct construction gets the same checks
            try:
                setattr(self, key, check_value(spec, getattr(self, key), key_path=key,
                                               source=None))
            except ConfigError as e:
                raise ValueError(str(e)) from e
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
        self._clear_trial()
        self.in_trial = False

    # ------------------------------------------------------------ properties
    @property
    def n_modules(self) -> int:
        """Number of learning modules (behaviours) made so far."""
        return len(self.modules)

    @property
    def current_module(self) -> int | None:
        """The module the gate acts with now (None when there is none)."""
        return self._current

    @property
    def trial_length(self) -> int:
        """Transitions observed in the running trial."""
        return len(self._states)

    # ---------------------------------------------------------------- trials
    def begin_trial(self, suggested_module: int | None) -> None:
        """Start a trial.

        Before any transition the gate has no evidence, so it acts with
        ``suggested_module`` (the behaviour categoriser's photometric choice) or,
        when that is None, with the module of the previous trial.

        Raises:
            RuntimeError: a trial is already running.
            ValueError: ``suggested_module`` is not an existing module.
        """
        if self.in_trial:
            raise RuntimeError("begin_trial() while a trial is running: call end_trial() first")
        if suggested_module is not None:
            if (isinstance(suggested_module, bool)
                    or not isinstance(suggested_module, (int, np.integer))
                    or not 0 <= suggested_module < self.n_modules):
                raise ValueError(f"suggested_module must be None or in 0..{self.n_modules - 1},"
                                 f" got {suggested_module!r}")
            start = int(suggested_module)
        else:
            start = self.last_module
        self._clear_trial()
        self._suggested = None if suggested_module is None else int(suggested_module)
        self._start = start
        self._current = start
        self.in_trial = True

    def select_action(self, state: int) -> int:
        """Choose the action for ``state``: epsilon-greedy within the gated module.

        With ``most_discriminative``, the non-random choice is, while two or more
        modules are still plausible (reliability >= 0, or no transition yet), the
        action over which those modules' Q values differ most (the largest
        max - min of ``Q_m(s, a)``, among modules that have evidence on (s, a));
        once the identification is unambiguous it is the gated module's greedy
        action, eq. (5). Without any module the action is uniformly random.
        """
        self._require_trial("select_action")
        if not 0 <= state < self.n_states:
            raise ValueError(f"state out of range 0..{self.n_states - 1}: {state!r}")
        if self._current is None or self.rng.random() < self.epsilon:
            return int(self.rng.integers(self.n_actions))
        if self.action_selection == "most_discriminative":
            action = self._most_discriminative_action(state)
            if action is not None:
                return action
        module = self.modules[self._current]
        if getattr(self, "try_untried", False):
            untried = np.flatnonzero(module.visits[state] < 1)
            if len(untried):
                return int(untried[0] if len(untried) == 1 else self.rng.choice(untried))
        return self._greedy(module.q[state])

    def observe(self, state: int, action: int, reward: float, next_state: int,
                terminal: bool) -> StepInfo:
        """Record a transition; compute eqs. (7) and (6) for every module; re-gate.

        Args:
            state, action: the pair (s_t, a_t).
            reward: r_{t+1}.
            next_state: s_{t+1} (ignored, may be -1, when ``terminal``).
            terminal: the object was lost; the trial should end.
        """
        self._require_trial("observe")
        terminal = bool(terminal)
        next_state = int(next_state) if not terminal else -1
        _transition_arrays(self.n_states, self.n_actions, [state], [action], [reward],
                           [max(next_state, 0)], [terminal])
        self._states.append(int(state))
        self._actions.append(int(action))
        self._rewards.append(float(reward))
        self._next_states.append(next_state)
        self._terminals.append(terminal)
        errors = np.full(self.n_modules, np.nan)
        for m, module in enumerate(self.modules):
            if getattr(self, "interval", False):
                visits = module.visits
                if visits[state].sum() < 1:
                    continue  # never in this state: no prediction at all
                seen = visits >= 1
                q_lo_all = min(0.0, module.q[seen].min())
                q_hi_all = max(0.0, module.q[seen].max())
                um = getattr(self, "unvisited_mode", "interval")
                if visits[state, action] >= self.min_visits:
                    q_lo = q_hi = module.q[state, action]
                elif um == "exclude":
                    continue
                elif um == "zero":
                    q_lo = q_hi = 0.0
                else:
                    q_lo, q_hi = q_lo_all, q_hi_all
                if terminal:
                    v_lo = v_hi = 0.0
                elif visits[next_state].max() >= self.min_visits:
                    v_lo = v_hi = module.values[next_state]
                else:
                    v_lo, v_hi = q_lo_all, q_hi_all
                t_lo, t_hi = reward + self.gamma * v_lo, reward + self.gamma * v_hi
                errors[m] = max(t_lo - q_hi, q_lo - t_hi, 0.0)
                continue
            if getattr(self, "optimistic_successor", False):
                if module.visits[state, action] < self.min_visits:
                    continue
                q = module.q[state, action]
                if terminal or module.visits[next_state].max() >= self.min_visits:
                    v = 0.0 if terminal else module.values[next_state]
                    errors[m] = abs(reward + self.gamma * v - q)
                else:
                    lo = reward + self.gamma * min(0.0, module.values.min())
                    hi = reward + self.gamma * max(0.0, module.values.max())
                    errors[m] = max(lo - q, q - hi, 0.0)
            elif self._is_evidence(module, state, action, next_state, terminal):
                errors[m] = module.action_value_errors(
                    [state], [action], [reward], [max(next_state, 0)], [terminal])[0]
        self._errors.append(errors)
        reliability = self._reliability()
        self._current = self._gate(reliability, self._current)
        return StepInfo(action_value_error=errors, reliability=reliability,
                        module=self._current)

    def end_trial(self) -> TrialResult:
        """Assign the trial to a module, learn its transitions and re-plan (eq. 4).

        The most reliable module gets the trial; if every module's reliability is
        below zero (or no module has evidence) a new module is made for it.
        An empty trial changes nothing and reports the module it started with.
        """
        self._require_trial("end_trial")
        self.in_trial = False
        n = len(self._states)
        mean_errors = self._mean_errors()
        if n == 0:
            module = -1 if self._start is None else self._start
            self._clear_trial()
            return TrialResult(module=module, created=False,
                               reliability=self.dq_threshold - mean_errors,
                               action_value_error=mean_errors, n_transitions=0)
        reliability = self._reliability()
        best = self._gate(reliability, self._current)
        if (np.all(np.isnan(reliability)) and self._suggested is not None
                and getattr(self, "keep_suggested", True)):
            best, created = self._suggested, False
        else:
            created = best is None or not reliability[best] >= 0.0
        if created:
            self.modules.append(LearningModule(self.n_states, self.n_actions, gamma=self.gamma,
                                               tolerance=self.vi_tolerance,
                                               max_iterations=self.vi_max_iterations))
            best = self.n_modules - 1
        module = self.modules[best]
        trial = (self._states, self._actions, self._rewards,
                 [max(s, 0) for s in self._next_states], self._terminals)
        module.add_transitions(*trial)
        module.plan()
        module.n_trials += 1
        if created:
            # Fig. 11 shows the new module's error on the trial it was made for:
            # measured after it has learnt that trial.
            mean_errors = np.append(mean_errors, module.action_value_errors(*trial).mean())
            reliability = self.dq_threshold - mean_errors
        self.last_module = best
        self._clear_trial()
        return TrialResult(module=best, created=created, reliability=reliability,
                           action_value_error=mean_errors, n_transitions=n)

    # ------------------------------------------------------------ internals
    def _clear_trial(self) -> None:
        self._states: list[int] = []
        self._actions: list[int] = []
        self._rewards: list[float] = []
        self._next_states: list[int] = []
        self._terminals: list[bool] = []
        self._errors: list[np.ndarray] = []  # one (M,) row per transition, nan = no evidence
        self._start: int | None = None
        self._suggested: int | None = None
        self._current: int | None = self.last_module

    def _is_evidence(self, module: LearningModule, state: int, action: int, next_state: int,
                     terminal: bool) -> bool:
        visits = module.visits
        if visits[state, action] < self.min_visits:
            return False
        if terminal or not getattr(self, "successor_known", True):
            return True
        return bool(visits[next_state].max() >= self.min_visits)

    def _require_trial(self, what: str) -> None:
        if not self.in_trial:
            raise RuntimeError(f"{what}() outside a trial: call begin_trial() first")

    def _mean_errors(self) -> np.ndarray:
        """Trial error per module over its evidence (nan without evidence)."""
        if not self._errors:
            return np.full(self.n_modules, np.nan)
        e = np.vstack(self._errors)
        has = ~np.isnan(e)
        count = has.sum(axis=0)
        mode = getattr(self, "aggregation", "mean")
        if mode == "mean":
            total = np.where(has, e, 0.0).sum(axis=0)
            return np.divide(total, count, out=np.full(self.n_modules, np.nan), where=count > 0)
        if mode == "max":
            out = np.where(has, e, -np.inf).max(axis=0)
            return np.where(count > 0, out, np.nan)
        if mode == "pairmax":
            pairs = np.asarray(self._states) * self.n_actions + np.asarray(self._actions)
            out = np.full(self.n_modules, np.nan)
            for m in range(self.n_modules):
                vals = []
                for p in np.unique(pairs):
                    sel = (pairs == p) & has[:, m]
                    if sel.any():
                        vals.append(e[sel, m].mean())
                if vals:
                    out[m] = max(vals)
            return out
        out = np.full(self.n_modules, np.nan)
        for m in range(self.n_modules):
            v = e[has[:, m], m]
            if not len(v):
                continue
            if mode.startswith("p"):
                pw = float(mode[1:]); out[m] = ((v ** pw).mean()) ** (1 / pw)
            elif mode == "top2":
                out[m] = np.sort(v)[::-1][:2].mean()
            else:
                raise ValueError(mode)
        return out

    def _reliability(self) -> np.ndarray:
        rel = self.dq_threshold - self._mean_errors()
        if getattr(self, "coverage", False) and self._errors:
            e = np.vstack(self._errors)
            rel = rel * (~np.isnan(e)).mean(axis=0)
        if getattr(self, "suggested_neutral", False) and self._suggested is not None:
            if np.isnan(rel[self._suggested]):
                rel[self._suggested] = 0.0
        if getattr(self, "neutral_touch", False) and self._states:
            states = np.unique(self._states)
            for m, module in enumerate(self.modules):
                if np.isnan(rel[m]) and module.visits[states].sum() > 0:
                    rel[m] = 0.0
        return rel

    @staticmethod
    def _gate(reliability: np.ndarray, current: int | None) -> int | None:
        """The most reliable module; the current one keeps a tie; unchanged if no evidence."""
        if reliability.size == 0 or np.all(np.isnan(reliability)):
            return current
        r = np.where(np.isnan(reliability), -np.inf, reliability)
        best = float(r.max())
        if current is not None and r[current] >= best - _TIE:
            return current
        return int(np.flatnonzero(r >= best - _TIE)[0])

    def _greedy(self, q_row: np.ndarray) -> int:
        """Eq. (5) with random tie-breaking (unexplored states have all-zero rows)."""
        ties = np.flatnonzero(q_row >= q_row.max() - _TIE)
        return int(ties[0] if len(ties) == 1 else self.rng.choice(ties))

    def _most_discriminative_action(self, state: int) -> int | None:
        """The action whose predicted value Q_m(s, a) differs most among plausible modules."""
        if self._errors:
            reliability = self.dq_threshold - self._mean_errors()
            plausible = np.flatnonzero(~np.isnan(reliability) & (reliability >= 0.0))
        else:
            plausible = np.arange(self.n_modules)
        if len(plausible) < 2:
            return None
        spread = np.full(self.n_actions, -np.inf)
        for a in range(self.n_actions):
            known = [self.modules[m].q[state, a] for m in plausible
                     if self.modules[m].visits[state, a] >= self.min_visits]
            if len(known) >= 2:
                spread[a] = max(known) - min(known)
        if not np.isfinite(spread.max()):
            return None
        return self._greedy(spread)

    # ------------------------------------------------------------ checkpoint
    def state_dict(self) -> dict[str, Any]:
        """Modules, gate state, the running trial's buffer and the RNG state."""
        m = self.n_modules
        s, a = self.n_states, self.n_actions
        mods = [mod.state_dict() for mod in self.modules]
        return {
            "n_states": s, "n_actions": a, "n_modules": m,
            "transition_counts": (np.stack([d["transition_counts"] for d in mods]) if m
                                  else np.zeros((0, s, a, s + 1))),
            "reward_sums": (np.stack([d["reward_sums"] for d in mods]) if m
                            else np.zeros((0, s, a))),
            "q": np.stack([d["q"] for d in mods]) if m else np.zeros((0, s, a)),
            "planning_iterations": [d["planning_iterations"] for d in mods],
            "planning_converged": [d["planning_converged"] for d in mods],
            "module_trials": [d["n_trials"] for d in mods],
            "last_module": self.last_module,
            "in_trial": self.in_trial,
            "start_module": self._start,
            "current_module": self._current,
            "trial_states": np.asarray(self._states, dtype=np.int64),
            "trial_actions": np.asarray(self._actions, dtype=np.int64),
            "trial_rewards": np.asarray(self._rewards, dtype=np.float64),
            "trial_next_states": np.asarray(self._next_states, dtype=np.int64),
            "trial_terminals": np.asarray(self._terminals, dtype=bool),
            # Errors are kept, not recomputed: each row holds the M of its own time.
            "trial_errors": (np.vstack(self._errors) if self._errors
                             else np.zeros((0, m))),
            "rng_state": self.rng.bit_generator.state,
        }

    def load_state_dict(self, d: dict[str, Any]) -> None:
        """Restore a :meth:`state_dict`; the learner then continues identically."""
        if int(d["n_states"]) != self.n_states or int(d["n_actions"]) != self.n_actions:
            raise CheckpointError(f"checkpoint is for {d['n_states']} states x "
                                  f"{d['n_actions']} actions, learner has "
                                  f"{self.n_states} x {self.n_actions}")
        m = int(d["n_modules"])
        self.modules = []
        for i in range(m):
            mod = LearningModule(self.n_states, self.n_actions, gamma=self.gamma,
                                 tolerance=self.vi_tolerance,
                                 max_iterations=self.vi_max_iterations)
            mod.load_state_dict({"transition_counts": np.asarray(d["transition_counts"])[i],
                                 "reward_sums": np.asarray(d["reward_sums"])[i],
                                 "q": np.asarray(d["q"])[i],
                                 "planning_iterations": d["planning_iterations"][i],
                                 "planning_converged": d["planning_converged"][i],
                                 "n_trials": d["module_trials"][i]})
            self.modules.append(mod)
        opt = lambda v: None if v is None else int(v)  # noqa: E731
        self.last_module = opt(d["last_module"])
        self._states = [int(v) for v in np.asarray(d["trial_states"])]
        self._actions = [int(v) for v in np.asarray(d["trial_actions"])]
        self._rewards = [float(v) for v in np.asarray(d["trial_rewards"])]
        self._next_states = [int(v) for v in np.asarray(d["trial_next_states"])]
        self._terminals = [bool(v) for v in np.asarray(d["trial_terminals"])]
        errors = np.asarray(d["trial_errors"], dtype=np.float64)
        self._errors = [row.copy() for row in errors.reshape(len(self._states), m)]
        self._start = opt(d["start_module"])
        self._current = opt(d["current_module"])
        self.in_trial = bool(d["in_trial"])
        self.rng.bit_generator.state = d["rng_state"]
