"""Behaviour identification by posterior-predictive evidence (plugin ``bayesian_modules``).

The modules are the paper's (section 2.3): a predictor, eqs. (2)-(3), posterior means
of Dirichlet counts with back-off, and a planner, eqs. (4)-(5). A look's pooled trials
go to the module whose counts predict what their kicks did best, under a Chinese
restaurant process prior times the behaviour categoriser's response; a look waits
until its odds reach ``decision_log_odds``, every look is re-assigned after every trial
(revisions, merges), and a look whose odds are below that acts by the plan of largest
expected information gain. A trial acts at random while its draw, made at its start,
falls on "a behaviour not learnt yet" (posterior sampling). ``docs/behavior_learning.md``
has the rule and a worked example.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from typing import Any, ClassVar, NamedTuple

import numpy as np

from lexlcm.core.mmrl import (
    VI_PARAMS,
    BehaviorLearner,
    LearningModule,
    StepInfo,
    TrialResult,
    check_state,
    transition_arrays,
    trial_action_value_errors,
)
from lexlcm.errors import CheckpointError
from lexlcm.plugins import Param

__all__ = ["NEW", "BayesianModules", "PosteriorModule", "backed_off", "log_marginal",
           "soft_bins"]

_TIE = 1e-12
MAX_SWEEPS = 50  # re-assignment sweeps over the looks after a trial, at most
#: The identification plan's decay after a move (a kick's is gamma): a move spends no
#: kick, so the plan goes round to the pose where a kick tells the candidates apart;
#: below 1 only so that of two ways round it takes the shorter.
MOVE_DECAY = 0.9
NEW = -1  # the option "a behaviour not learnt yet"


def backed_off(counts: np.ndarray, kappa: float) -> np.ndarray:
    """Posterior means ``(S, A, K)`` of ``counts`` ``(S, A, K)``:
    ``(N[s,a,k] + kappa base[a,k]) / (n[s,a] + kappa)`` (:func:`_base`), a pair tried
    seldom or never predicting what the action does in the behaviour's other states."""
    return (counts + kappa * _base(counts, kappa)[None]) / (
        counts.sum(axis=2, keepdims=True) + kappa)


def _sum_lgamma(x: np.ndarray) -> np.ndarray:
    """``sum(lgamma(x))`` over the last axis, element by element (a few values per row,
    where a ufunc's set-up would cost more than the values)."""
    return np.add.reduce(np.array([math.lgamma(v) for v in x.ravel().tolist()]
                                  ).reshape(x.shape), axis=-1)


def _log_dm(beta: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Log Dirichlet-multinomial probability of the counts ``c`` under ``beta``, per row
    (last axis: the outcomes): the product of the sequential predictive probabilities,
    in any order."""
    b, n = np.add.reduce(beta, axis=-1), np.add.reduce(c, axis=-1)
    return (_sum_lgamma(beta + c) - _sum_lgamma(beta)
            - _sum_lgamma(b[..., None] + n[..., None]) + _sum_lgamma(b[..., None]))


def _base(counts: np.ndarray, kappa: float, top: np.ndarray | None = None) -> np.ndarray:
    """``(A, K)``: ``(T[a,k] + kappa top[a,k]) / (sum_k T[a,k] + kappa)``, ``T[a, k]``
    the number of states (first axis of ``counts``) in which outcome k of action a was
    seen, a fractional count as that fraction of one; ``top`` uniform by default."""
    t = np.minimum(counts, 1.0).sum(axis=0)
    top = np.full(t.shape, 1.0 / t.shape[1]) if top is None else top
    return (t + kappa * top) / (t.sum(axis=1, keepdims=True) + kappa)


def log_marginal(prior: np.ndarray, data: np.ndarray, kappa: float,
                 top: np.ndarray | None = None) -> float:
    """Log predictive probability of the outcome counts ``data`` ``(S, A, K)`` under a
    module with counts ``prior`` ``(S, A, K)`` (zeros: a behaviour not learnt yet).

    The pairs in turn, each a Dirichlet-multinomial under ``prior[s, a] + kappa base[a]``
    (:func:`_base` of the prior and the pairs before, backed off to ``top``, what the
    action does for behaviours in general): a behaviour not learnt yet pays for learning
    what an action does in its first pair and predicts it in the next."""
    s, a = np.nonzero(data.sum(axis=2) > 0)  # the pairs, in this order
    if not len(s):
        return 0.0
    k = prior.shape[2]
    # what pair p's base counts: the prior's states of its action, and the data of the
    # pairs of that action scored before it (those in lower states)
    before = (np.arange(prior.shape[0])[None, :] < s[:, None])[:, :, None]
    seen = prior[:, a].transpose(1, 0, 2) + data[:, a].transpose(1, 0, 2) * before
    t = np.minimum(seen, 1.0).sum(axis=1)  # (pairs, K): row a of _base(seen, kappa, top)
    base = (t + kappa * (1.0 / k if top is None else top[a])) / (
        t.sum(axis=1, keepdims=True) + kappa)
    return sum(_log_dm(prior[s, a] + kappa * base, data[s, a]).tolist())  # in pair order


def soft_bins(edges: Sequence[float], rewards: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(low, high, w)``: a reward counts ``1 - w`` in bin ``low``, ``w`` in ``high``.

    Bin 0 (below ``edges[0]``: the object did not move) is whole. Bin i >= 1 is centred
    on the geometric mean of its edges (the open last one: a ratio above its edge), and
    a reward between two centres is shared linearly in its log: near an edge it counts
    for both sides, not for whichever it fell on."""
    r, e = np.asarray(rewards, dtype=np.float64), np.asarray(edges, dtype=np.float64)
    top = e[-1] * math.sqrt(e[-1] / e[-2]) if len(e) > 1 else e[-1]
    centres = np.log(np.append(np.sqrt(e[:-1] * e[1:]), top))  # of bins 1 .. len(e)
    at = np.interp(np.log(np.maximum(r, e[0])), centres, np.arange(1.0, len(e) + 1))
    at = np.where(r >= e[0], at, 0.0)
    low = np.floor(at).astype(np.intp)
    return low, np.minimum(low + 1, len(e)), at - low


class _Counts(NamedTuple):
    """Counts of some trials: next state ``(S, A, S+1)``, reward bin ``(S, A, B)``,
    reward sums ``(S, A)`` and first states ``(S,)``; ``+`` and ``-`` element-wise."""

    next: np.ndarray
    bins: np.ndarray
    rewards: np.ndarray
    starts: np.ndarray

    @classmethod
    def of(cls, module: PosteriorModule) -> _Counts:
        return cls(module.transition_counts, module.bin_counts, module.reward_sums,
                   module.start_counts)

    @property
    def lost(self) -> np.ndarray:
        """``(S, A, 2)``: kicks that kept the object in view and that lost it."""
        return np.stack([self.next[:, :, :-1].sum(axis=2), self.next[:, :, -1]], axis=2)

    def __add__(self, other: _Counts) -> _Counts:  # type: ignore[override]
        return _Counts(*(a + b for a, b in zip(self, other)))

    def __sub__(self, other: _Counts) -> _Counts:
        return _Counts(*(a - b for a, b in zip(self, other)))


class PosteriorModule(LearningModule):
    """A learning module whose eqs. (2)-(3) are posterior means with back-off; it also
    counts its rewards' bins ``(S, A, B)`` and its trials' first states ``(S,)``."""

    def __init__(self, n_states: int, n_actions: int, n_bins: int, *, gamma: float,
                 concentration: float, **kw: Any):
        super().__init__(n_states, n_actions, gamma=gamma, **kw)
        self.concentration = float(concentration)
        self.bin_counts = np.zeros((n_states, n_actions, n_bins))
        self.start_counts = np.zeros(n_states)

    @property
    def p_hat(self) -> np.ndarray:
        """Eq. (2): the posterior mean of the next state (:func:`backed_off`)."""
        return backed_off(self.transition_counts, self.concentration)

    @property
    def r_hat(self) -> np.ndarray:
        """Eq. (3): the pair's mean reward backed off to the action's, backed off to 0."""
        kappa, n = self.concentration, self.visits
        action_mean = self.reward_sums.sum(axis=0) / (n.sum(axis=0) + kappa)
        return (self.reward_sums + kappa * action_mean[None]) / (n + kappa)

    def set_counts(self, counts: _Counts) -> None:
        """Take ``counts`` and re-plan (eq. 4)."""
        self.transition_counts, self.bin_counts, self.reward_sums, self.start_counts = (
            a.copy() for a in counts)
        self.plan()


class BayesianModules(BehaviorLearner):
    """Modules of section 2.3 identified by posterior-predictive evidence.

    The keys are those of ``params``; ``n_states``, ``n_actions`` and ``moves`` are
    runtime context (:class:`~lexlcm.core.mmrl.BehaviorLearner`), ``seed`` an int or a
    ``numpy.random.Generator`` (used as is).
    """

    plugin_name: ClassVar[str] = "bayesian_modules"
    params: ClassVar[dict[str, Param]] = {
        "gamma": Param(float, 0.3, "decay factor of eq. (1) and of the identification plan",
                       low=0.0, high=1.0, low_open=True, high_open=True),
        "concentration": Param(float, 1.0, "strength of the back-off of a pair's outcome "
                               "to what the action does in the module's other states, and "
                               "of that to what it does for behaviours in general",
                               low=0.0, low_open=True),
        "alpha": Param(float, 1.0, "Chinese restaurant process concentration: the prior "
                       "weight of a behaviour not learnt yet against one look of a module",
                       low=0.0, low_open=True),
        "look_weight": Param(float, 2.0, "a module's prior is multiplied by exp(look_weight "
                             "x r / (1 + |r|)), r the behaviour categoriser's output for "
                             "the look", low=0.0),
        "decision_log_odds": Param(float, 3.0, "log posterior odds over the runner-up that "
                                   "assign a look to a module, or move it, and under which "
                                   "the look acts to tell its options apart", low=0.0),
        "reward_bins": Param(list, [0.05, 0.1, 0.2, 0.4, 0.8, 1.6, 3.2],
                             "edges of the reward bins of the likelihood (a reward is "
                             "shared between its two nearest bins)", item=float),
        **VI_PARAMS,
    }

    def __init__(self, *, gamma: float = 0.3, concentration: float = 1.0, alpha: float = 1.0,
                 look_weight: float = 2.0, decision_log_odds: float = 3.0,
                 reward_bins: Sequence[float] = (0.05, 0.1, 0.2, 0.4, 0.8, 1.6, 3.2),
                 vi_tolerance: float = 1e-10, vi_max_iterations: int = 1000,
                 n_states: int, n_actions: int, seed: int | np.random.Generator,
                 moves: Sequence[int] = ()):
        self.gamma, self.concentration, self.alpha = gamma, concentration, alpha
        self.look_weight, self.decision_log_odds = look_weight, decision_log_odds
        self.reward_bins = [float(b) for b in reward_bins]
        self.vi_tolerance, self.vi_max_iterations = vi_tolerance, vi_max_iterations
        self.check_params()
        if not self.reward_bins or any(b <= a for a, b in zip(self.reward_bins,
                                                               self.reward_bins[1:])):
            raise ValueError(f"reward_bins must be increasing and not empty, got {reward_bins!r}")
        self._context(n_states, n_actions, seed, moves)
        self.n_bins = len(self.reward_bins) + 1
        self._kicks = np.asarray([a for a in range(self.n_actions) if a not in self.moves], np.intp)
        self.modules: list[PosteriorModule] = []
        self._trials: list[tuple[int, np.ndarray, ...]] = []  # (look, s, a, r, s' or -1)
        self._trial_counts: list[_Counts] = []
        self._looks: dict[int, list[int]] = {}       # look -> its trials, first seen first
        self._look_prior: dict[int, np.ndarray] = {}  # look -> outputs when first seen
        self._module_of: dict[int, int] = {}         # look -> module, decided looks only
        self._totals_cache: dict[int, _Counts] = {}
        self.in_trial = False
        self._clear_trial()

    def trial_modules(self, likeliest: bool = False) -> list[int]:
        """The module of every stored trial now (-1: its look is undecided); with
        ``likeliest`` an undecided look's likeliest option if it is a known module (what
        the behaviour categoriser is taught; -1: a behaviour not learnt yet is likelier)."""
        best = {g: self._module_of.get(g, NEW) for g in self._looks}
        for g in (g for g in self._looks if likeliest and g not in self._module_of):
            options, scores = self.posterior(g)
            best[g] = options[int(np.argmax(scores))]
        return [best[t[0]] for t in self._trials]

    def posterior(self, look: int, extra: _Counts | None = None,
                  label: dict[int, int] | None = None, totals: dict[int, _Counts] | None = None
                  ) -> tuple[list[int], np.ndarray]:
        """``(options, unnormalised log posterior)`` of a look given the other looks.

        The options are the modules of other looks, then "a behaviour not learnt
        yet": the look's own module if it is alone in it, else :data:`NEW`. ``extra``
        adds the counts of the running trial; ``label`` and ``totals`` (the looks'
        modules and the modules' counts) are the learner's unless given.
        """
        label = self._module_of if label is None else label
        if totals is None:
            totals = {k: _Counts.of(m) for k, m in enumerate(self.modules)}
        counts = self._look_total(look)
        own = label.get(look)
        data = counts if extra is None else counts + extra
        prior = self._look_prior.get(look, self._prior_now)
        looks_in = Counter(k for g, k in label.items() if g != look)  # the CRP's customers
        modules = {k: totals[k] - counts if own == k else totals[k] for k in sorted(looks_in)}
        tops = [self._top([m.lost for m in modules.values()]),
                self._top([m.bins for m in modules.values()])]
        r = np.append(prior, np.zeros(max(0, max(modules, default=-1) + 1 - len(prior))))
        scores = [math.log(looks_in[k]) + self.look_weight * r[k] / (1.0 + abs(r[k]))
                  + self._log_evidence(m, data, tops) for k, m in modules.items()]
        scores.append(math.log(self.alpha) + self._log_evidence(None, data, tops))
        return [*modules, own if own is not None and own not in looks_in else NEW], \
            np.asarray(scores)

    # ------------------------------------------------------------------ trials
    def begin_trial(self, photometric: Sequence[float] = (), look: int | None = None) -> None:
        """Start a trial of look ``look`` (None: a look of its own) with the behaviour
        categoriser's outputs ``photometric`` (eq. 9, one per module) for its first frame."""
        prior = np.zeros(self.n_modules)
        values = self._begin_outputs(photometric)
        prior[:len(values)] = values
        self._clear_trial()
        self._look = min([0, *self._looks]) - 1 if look is None else int(look)
        self._prior_now = prior
        self.in_trial = True
        self._draw = float(self.rng.random())
        self._regate()

    def select_action(self, state: int) -> int:
        """Random while the trial's draw falls on a behaviour not learnt yet; else, while
        the look's best option leads the next by ``decision_log_odds``, its greedy action
        (eq. 5; random for a behaviour not learnt yet); else the identification plan's."""
        self._require_trial("select_action")
        check_state(state, self.n_states)
        if self._explore or (self._settled and self._acting is None):
            return int(self.rng.integers(self.n_actions))
        if self._settled:
            row = self.modules[self._acting].q[state]
        else:
            row = self.identification_values(self._candidates, self._weights,
                                             self._new)[state]
            if row.max() <= _TIE and self._acting is not None:
                row = self.modules[self._acting].q[state]  # nothing left to tell apart
        best = np.flatnonzero(row >= row.max() - _TIE)
        return int(best[0] if len(best) == 1 else self.rng.choice(best))

    def observe(self, state: int, action: int, reward: float, next_state: int,
                terminal: bool) -> StepInfo:
        """Record one transition and update the look's posterior."""
        self._record(state, action, reward, next_state, terminal)
        self._regate()
        errors = trial_action_value_errors(self.modules, self.gamma, *self._running())
        return StepInfo(action_value_error=errors, reliability=self._probabilities,
                        module=self._acting)

    def end_trial(self, look: int | None = None, same: Sequence[int] = ()) -> TrialResult:
        """Store the trial under ``look`` (None: the one at the start), join the looks
        ``same`` into it, re-assign every look, rebuild the modules' counts from the
        stored trials and re-plan (eq. 4).
        ``module``: the trial's, or while undecided the likeliest known one (-1: a
        behaviour not learnt yet); ``reliability``: the modules' posterior for the look."""
        self._require_trial("end_trial")
        self.in_trial = False
        trial = self._running()
        errors = trial_action_value_errors(self.modules, self.gamma, *trial)
        if not self._states:
            self._clear_trial()
            return TrialResult(-1, False, np.full(self.n_modules, np.nan), errors, 0)
        look = self._look if look is None else int(look)
        before, tentative = self.trial_modules(), self.trial_modules(likeliest=True)
        self._look_prior.setdefault(look, self._prior_now)
        self._looks.setdefault(look, [])
        self._join(look, [int(g) for g in same if int(g) != look and int(g) in self._looks])
        self._looks[look].append(len(self._trials))
        self._trials.append((look, *trial[:3], np.asarray(self._next_states, dtype=np.int64)))
        self._trial_counts.append(self._counts_of(*trial))
        self._totals_cache.pop(look, None)
        old = self.n_modules
        renumber, made = self._reassign(before)
        for g, out in (self._look_prior.items() if renumber is not None else ()):
            self._look_prior[g] = np.zeros(self.n_modules)  # a look's prior follows
            for k, j in ((k, j) for k, j in enumerate(renumber[:len(out)]) if j >= 0):
                self._look_prior[g][j] = out[k]
        after, taught = self.trial_modules(), self.trial_modules(likeliest=True)
        moved = [b if b < 0 or renumber is None else renumber[b] for b in tentative]
        options, scores = self.posterior(look)
        module = taught[-1]
        shown = np.full(self.n_modules, np.nan)  # Fig. 11: errors with Q before the trial
        for k, new in enumerate(range(old) if renumber is None else renumber):
            if new >= 0:
                shown[new] = errors[k]
        for k in made:  # a module made now: its error after learning the trial
            shown[k] = trial_action_value_errors([self.modules[k]], self.gamma, *trial)[0]
        self._clear_trial()
        return TrialResult(module=module, created=module in made,
                           reliability=self._spread(options, scores), action_value_error=shown,
                           n_transitions=len(trial[0]), decided=after[-1] >= 0,
                           revised=renumber is not None or moved != taught[:-1],
                           renumber=renumber)

    # --------------------------------------------------------------- internals
    def _join(self, look: int, others: list[int]) -> None:
        """Looks ``others`` become ``look``, which keeps its first-seen prior and the
        module its parts were assigned to (none when they were assigned to two)."""
        modules = {self._module_of.pop(g) for g in [look, *others] if g in self._module_of}
        for g in others:
            for t in self._looks.pop(g):
                self._trials[t] = (look, *self._trials[t][1:])
                self._looks[look].append(t)
            del self._look_prior[g]
            self._totals_cache.pop(g, None)
        self._looks[look].sort()  # end_trial drops the look's cached total
        if len(modules) == 1:
            self._module_of[look] = modules.pop()

    def _clear_trial(self) -> None:
        self._states, self._actions, self._rewards, self._next_states = [], [], [], []
        self._look, self._prior_now = -1, np.zeros(self.n_modules)
        self._acting: int | None = None
        self._settled, self._draw, self._explore = False, 1.0, False
        self._candidates: list[int] = []
        self._new = self._zeros()
        self._seen = self._new.next
        self._weights, self._probabilities = np.zeros(0), np.zeros(0)

    def _running(self) -> tuple[np.ndarray, ...]:
        s2 = np.asarray(self._next_states, dtype=np.int64)
        return (np.asarray(self._states, dtype=np.int64),
                np.asarray(self._actions, dtype=np.int64),
                np.asarray(self._rewards, dtype=np.float64), np.where(s2 < 0, 0, s2), s2 < 0)

    def _counts_of(self, s, a, r, s2, terminal) -> _Counts:
        c = self._zeros()
        np.add.at(c.next, (s, a, np.where(terminal, self.n_states, s2)), 1.0)
        low, high, w = soft_bins(self.reward_bins, r)
        np.add.at(c.bins, (s, a, low), 1.0 - w)
        np.add.at(c.bins, (s, a, high), w)
        np.add.at(c.rewards, (s, a), r)
        if len(s):
            c.starts[s[0]] += 1.0
        return c

    def _zeros(self) -> _Counts:
        n, a = self.n_states, self.n_actions
        return _Counts(np.zeros((n, a, n + 1)), np.zeros((n, a, self.n_bins)), np.zeros((n, a)),
                       np.zeros(n))

    def _look_total(self, look: int) -> _Counts:
        """The counts of a look's stored trials (cached)."""
        if look not in self._totals_cache:
            trials = self._looks.get(look, ())
            self._totals_cache[look] = sum((self._trial_counts[t] for t in trials), self._zeros())
        return self._totals_cache[look]

    def _totals(self, label: dict[int, int], n: int) -> dict[int, _Counts]:
        """Modules 0..n-1's counts: those of the looks ``label`` assigns to them."""
        totals = {k: self._zeros() for k in range(n)}
        for look, k in label.items():
            totals[k] = totals[k] + self._look_total(look)
        return totals

    def _top(self, modules: list[np.ndarray]) -> np.ndarray | None:
        """What an action does for behaviours in general: :func:`_base` over the counts
        ``(S, A, K)`` of ``modules``, a module's states counted as one (None: none)."""
        return _base(np.stack([np.minimum(c, 1.0).sum(axis=0) for c in modules]),
                     self.concentration) if modules else None

    def _log_evidence(self, module: _Counts | None, data: _Counts,
                      tops: Sequence[np.ndarray | None] = (None, None)) -> float:
        """Log predictive probability of ``data`` under a module's counts (None: a
        behaviour not learnt yet): of each kick's outcome, lost or kept and the reward's
        bin, and of whether each trial starts seen round or along an axis. Not evidence:
        moves, which axis bin a trial starts in, and where a kept object ends up (eq. 2)."""
        module, kappa = (self._zeros() if module is None else module), self.concentration
        axis_round = [np.array([c[:-1].sum(), c[-1]]) for c in (module.starts, data.starts)]
        kicks = self._kicks  # a move shows how the view turns, not how the object rolls
        return (sum(log_marginal(m[:, kicks], d[:, kicks], kappa, None if t is None else t[kicks])
                    for m, d, t in ((module.lost, data.lost, tops[0]),
                                    (module.bins, data.bins, tops[1])))
                + float(_log_dm(axis_round[0] + kappa / 2, axis_round[1])))

    def _regate(self) -> None:
        """From the running trial's posterior: whether the trial's draw (uniform, made at
        its start) is below the probability of a behaviour not learnt yet (then it acts at
        random), whether the best option leads the next by ``decision_log_odds`` (then the
        look acts with it), else the module to act with, and the identification plan's
        weights (a behaviour not learnt yet predicting from the look's own trials)."""
        extra = self._counts_of(*self._running()) if self._states else None
        options, scores = self.posterior(self._look, extra)
        running = self._zeros() if extra is None else extra
        self._candidates, self._new = options, self._look_total(self._look) + running
        self._seen = sum((self._look_total(g).next for g in self._looks), running.next)  # moves
        weights = np.exp(scores - scores.max())
        self._weights = weights / weights.sum()
        self._probabilities = self._spread(options, scores)
        self._explore = NEW in options and self._draw < float(self._weights[options.index(NEW)])
        order = np.argsort(-scores, kind="stable")
        best = options[int(order[0])]
        self._settled = len(scores) == 1 or (
            scores[order[0]] - scores[order[1]] >= self.decision_log_odds)
        if self._settled:
            self._acting = None if best == NEW else best  # NEW: explore at random
        else:  # its module, or while it has none the likeliest known one
            ranked = [options[i] for i in order if options[i] != NEW]
            self._acting = self._module_of.get(self._look, ranked[0] if ranked else None)

    def _decide(self, options: list[int], scores: np.ndarray, current: int | None
                ) -> int | None:
        """A look's module from its options' log posteriors: an undecided look
        (``current`` None) takes the best option once it leads the next by
        ``decision_log_odds`` (else None: it waits); an assigned look keeps its module
        until another option leads it by as much: to a module of its own (a split) or,
        alone in its module, to another (a merge)."""
        order = np.argsort(-scores, kind="stable")
        best = options[int(order[0])]
        if current is None:
            lead = np.inf if len(scores) == 1 else scores[order[0]] - scores[order[1]]
            return best if lead >= self.decision_log_odds else None
        lead = scores[order[0]] - scores[options.index(current)]
        return best if lead >= self.decision_log_odds else current

    def _spread(self, options: list[int], scores: np.ndarray) -> np.ndarray:
        """``(M,)`` posterior probabilities of the modules among ``options`` (nan: not one)."""
        p = np.exp(scores - scores.max())
        out, known = np.full(self.n_modules, np.nan), [i for i, m in enumerate(options) if m != NEW]
        out[[options[i] for i in known]] = (p / p.sum())[known]
        return out

    def _reassign(self, before: list[int]) -> tuple[list[int] | None, list[int]]:
        """Re-assign every look given the others until none moves; rebuild the modules
        (``before``: each earlier trial's module, -1: none, for the renumbering). Returns
        the old-to-new module map (-1: removed; None: unchanged) and the modules made."""
        label = dict(self._module_of)
        old = self.n_modules
        totals = self._totals(label, old)
        fresh = old
        for _ in range(MAX_SWEEPS):
            moved = False
            for look in self._looks:
                options, scores = self.posterior(look, None, label, totals)
                current = label.get(look)
                decision = self._decide(options, scores, current)
                target = fresh if decision == NEW else decision
                fresh += decision == NEW
                if target == current:
                    continue
                moved = True
                counts = self._look_total(look)
                if current is not None:
                    totals[current] = totals[current] - counts
                    del label[look]
                if target is not None:
                    label[look] = target
                    totals[target] = totals.get(target, self._zeros()) + counts
            if not moved:
                break
        # an old index stays with the oldest look it held that is still assigned: with
        # the object that made the module, whichever part of a split has more trials
        heir: dict[int, int] = {}
        for look, old_index in ((t[0], b) for t, b in zip(self._trials, before) if b >= 0):
            k = label.get(look)
            if k is not None and k not in heir and old_index not in heir.values():
                heir[k] = old_index
        used = sorted(set(label.values()), key=lambda k: (k not in heir, heir.get(k, 0), k))
        self._install(label, totals, used)
        label_of_old = {old_index: k for k, old_index in heir.items()}
        renumber = [used.index(label_of_old[i]) if i in label_of_old else -1
                    for i in range(old)]
        made = [i for i, k in enumerate(used) if k not in heir]
        return (None if renumber == list(range(old)) else renumber), made

    def _install(self, label: dict[int, int], totals: dict[int, _Counts], used: list[int]
                 ) -> None:
        """Modules ``used`` (labels, in their new order) with their ``totals``, planned
        (eq. 4); looks relabelled to the new indices."""
        self._module_of = {g: used.index(k) for g, k in label.items()}
        self.modules = [PosteriorModule(
            self.n_states, self.n_actions, self.n_bins, gamma=self.gamma,
            concentration=self.concentration, tolerance=self.vi_tolerance,
            max_iterations=self.vi_max_iterations) for _ in used]
        for k, module in zip(used, self.modules):
            module.set_counts(totals[k])

    def identification_values(self, candidates: Sequence[int], weights: np.ndarray,
                              new: _Counts | None = None) -> np.ndarray:
        """``(S, A)`` values of the plan that tells ``candidates`` apart: modules, or
        :data:`NEW` (a behaviour not learnt yet, predicting from the counts ``new``).

        A kick's immediate value is the expected information gain about the candidate
        (posterior ``weights``) from its outcome (lost or not, the reward's bin), a move's
        0: ``Q_id = gain + d[a] sum_s' P(s'|s, a) max_a' Q_id(s', a')``, P the mixture's
        eq. (2) after a kick and what every trial's moves did after a move, the terminal 0,
        ``d`` gamma after a kick and :data:`MOVE_DECAY` after a move."""
        counts = [(self._zeros() if new is None else new) if m == NEW
                  else _Counts.of(self.modules[m]) for m in candidates]
        w = np.asarray(weights, dtype=np.float64)
        joint = np.stack([backed_off(c.lost, self.concentration)[:, :, :, None]
                          * backed_off(c.bins, self.concentration)[:, :, None, :]
                          for c in counts])
        mixture = np.tensordot(w, joint, axes=1)

        def entropy(p: np.ndarray) -> np.ndarray:
            return -(p * np.log(np.where(p > 0, p, 1.0))).sum(axis=(-2, -1))

        moves = list(self.moves)
        gain = np.maximum(entropy(mixture) - np.tensordot(w, entropy(joint), axes=1), 0.0)
        gain[:, moves] = 0.0  # a move shows how the view turns, not the object
        p_next = sum(wm * backed_off(c.next, self.concentration)
                     for wm, c in zip(w, counts))[:, :, :self.n_states]
        p_next[:, moves] = backed_off(self._seen, self.concentration)[:, moves, :self.n_states]
        decay = np.full(self.n_actions, self.gamma)
        decay[moves] = MOVE_DECAY
        values = gain
        for _ in range(self.vi_max_iterations):
            new_values = gain + decay * (p_next @ values.max(axis=1))
            done = float(np.abs(new_values - values).max()) <= self.vi_tolerance
            values = new_values
            if done:
                break
        return values

    # -------------------------------------------------------------- checkpoint
    def state_dict(self) -> dict[str, Any]:
        """The stored trials, the looks' priors and modules, the running trial, the RNG."""
        looks = list(self._looks)

        def column(i: int, dtype: type) -> np.ndarray:
            return np.concatenate([np.asarray(t[i], dtype=dtype) for t in self._trials]
                                  or [np.zeros(0, dtype=dtype)])

        return {
            "n_states": self.n_states, "n_actions": self.n_actions, "n_modules": self.n_modules,
            "trial_looks": np.asarray([t[0] for t in self._trials], dtype=np.int64),
            "trial_lengths": np.asarray([len(t[1]) for t in self._trials], dtype=np.int64),
            "states": column(1, np.int64), "actions": column(2, np.int64),
            "rewards": column(3, np.float64), "next_states": column(4, np.int64),
            "looks": looks, "look_priors": [self._look_prior[g] for g in looks],
            "look_modules": [self._module_of.get(g, -1) for g in looks],
            "in_trial": self.in_trial, "running_look": self._look,
            "running_prior": self._prior_now, "running_draw": self._draw,
            "running": [list(v) for v in (self._states, self._actions, self._rewards,
                                          self._next_states)],
            "rng_state": self.rng.bit_generator.state,
        }

    def load_state_dict(self, d: dict[str, Any]) -> None:
        self._check_sizes(d)
        ends = np.cumsum([0, *(int(v) for v in np.asarray(d["trial_lengths"]))])
        arrays = [np.asarray(d[k]) for k in ("states", "actions", "rewards", "next_states")]
        looks = [int(g) for g in d["looks"]]
        self._looks, self._trials, self._trial_counts = {g: [] for g in looks}, [], []
        self._totals_cache = {}
        for t, look in enumerate(int(v) for v in np.asarray(d["trial_looks"])):
            s, a, r, s2 = (x[ends[t]:ends[t + 1]] for x in arrays)
            transition_arrays(self.n_states, self.n_actions, s, a, r, s2, s2 < 0)
            if look not in self._looks:
                raise CheckpointError(f"checkpoint trial {t} has look {look}, not in its looks")
            self._looks[look].append(t)
            self._trials.append((look, s, a, r, s2))
            self._trial_counts.append(self._counts_of(s, a, r, np.where(s2 < 0, 0, s2), s2 < 0))
        self._look_prior = {g: np.asarray(p, dtype=np.float64)
                            for g, p in zip(looks, d["look_priors"])}
        label = {g: int(k) for g, k in zip(looks, d["look_modules"]) if int(k) >= 0}
        n = int(d["n_modules"])
        if sorted(set(label.values())) != list(range(n)):
            raise CheckpointError(f"checkpoint assigns looks to modules "
                                  f"{sorted(set(label.values()))}, expected 0..{n - 1}")
        self._install(label, self._totals(label, n), list(range(n)))
        self.in_trial = bool(d["in_trial"])
        self._look = int(d["running_look"])
        self._prior_now = np.asarray(d["running_prior"], dtype=np.float64)
        self._draw = float(d["running_draw"])
        self._load_running(d["running"])
        self.rng.bit_generator.state = d["rng_state"]
        if self.in_trial:
            self._regate()
