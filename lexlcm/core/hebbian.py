"""Association of behaviours with labels (paper section 2.5, eqs. 12-13).

:class:`HebbianNetwork` (``hebbian``) holds one weight ``W_mn`` per pair of a
behaviour node ``m`` (a learning module / behaviour category) and a label node
``n`` (a label category). When behaviour ``m`` and label ``n`` are selected for the
same photometric features, ``W_mn`` grows (eq. 12) and every other connection of
``m`` or of ``n`` shrinks (eq. 13), so that one-to-one correspondences emerge.

When to learn is the learner's decision; the network only records it in
``learn_on`` (see :class:`HebbianNetwork`).
"""

from __future__ import annotations

import operator
from typing import Any, ClassVar

import numpy as np

from lexlcm.errors import CheckpointError
from lexlcm.plugins import Param, Plugin

__all__ = ["AssociationNetwork", "HebbianNetwork"]


class AssociationNetwork(Plugin):
    """Base of the networks that associate behaviour nodes with label nodes.

    Call order: construct (optionally with initial sizes); :meth:`resize` whenever
    a behaviour or label category appears; :meth:`update` with the selected pair
    each time the learner decides to learn (see ``learn_on``);
    :meth:`strongest_label` to name an object by its behaviour (section 2.6 v);
    :meth:`state_dict` / :meth:`load_state_dict` to checkpoint.
    """

    plugin_kind: ClassVar[str] = "association"

    @property
    def n_behaviors(self) -> int:
        """Number of behaviour nodes M."""
        raise NotImplementedError

    @property
    def n_labels(self) -> int:
        """Number of label nodes N."""
        raise NotImplementedError

    @property
    def weights(self) -> np.ndarray:
        """Connection weights, shape ``(M, N)`` (read-only)."""
        raise NotImplementedError

    def resize(self, n_behaviors: int, n_labels: int) -> None:
        """Grow to ``n_behaviors`` x ``n_labels`` nodes; new connections start at 0."""
        raise NotImplementedError

    def update(self, m: int, n: int) -> None:
        """Learn that behaviour ``m`` and label ``n`` were selected together."""
        raise NotImplementedError

    def strongest_label(self, m: int) -> tuple[int, float] | None:
        """The label most strongly connected to behaviour ``m`` and its weight.

        Returns:
            ``(n, W_mn)`` (ties to the lowest ``n``), or ``None`` when ``m`` is not a
            known behaviour or there are no labels.
        """
        raise NotImplementedError

    def state_dict(self) -> dict[str, Any]:
        """Learned state as numpy arrays and JSON-able scalars (no pickle)."""
        raise NotImplementedError

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict` output."""
        raise NotImplementedError


class HebbianNetwork(AssociationNetwork):
    """The paper's Hebbian network between behaviours and labels, eqs. (12)-(13).

    ``update(m, n)`` does ``W_mn += delta_inc`` (eq. 12) and ``W_st -= delta_dec`` for
    every other connection with ``s == m`` or ``t == n`` (eq. 13), then clips to
    ``[w_min, w_max]`` where those are set. The paper writes the decrement
    ``delta_inh`` in the text of eq. (13) and ``delta_dec`` in Table 1: they are one
    parameter, ``delta_dec`` here.

    ``learn_on`` says when the learner should call :meth:`update`; the network only
    records it:

    - ``"label"`` (default): when the caregiver gives a label, with ``n`` the category
      of that label and ``m`` the behaviour selected for the same features. This is
      the experiment of section 3.4 (Fig. 12 plots the weights against "the number
      of times the label was given"), and it keeps the network from confirming its
      own guesses: on a new object the label network's best match rests on visual
      similarity alone, which the paper shows is mostly wrong (about 20 %), and
      learning from it would strengthen wrong links and, through eq. (13), weaken
      the right ones.
    - ``"capture"``: the literal text of section 2.5, "whenever the learner captures
      an object": ``n`` is the label network's own best-matching category.

    Args:
        delta_inc: increment of eq. (12).
        delta_dec: decrement of eq. (13) (``delta_inh`` in the paper's text).
        learn_on: ``"label"`` or ``"capture"``, see above.
        w_min: lower bound of every weight, or ``None`` (unbounded, as in the paper).
        w_max: upper bound of every weight, or ``None`` (unbounded, as in the paper).
        n_behaviors: initial number of behaviour nodes.
        n_labels: initial number of label nodes.
    """

    plugin_name: ClassVar[str] = "hebbian"
    params: ClassVar[dict[str, Param]] = {
        "delta_inc": Param(float, 0.1, "increment delta_inc of eq. (12)", low=0.0, high=1.0,
                           low_open=True, high_open=True),
        "delta_dec": Param(float, 0.1, "decrement delta_dec of eq. (13) (delta_inh in the "
                           "text; 0 disables eq. 13)", low=0.0, high=1.0, high_open=True),
        "learn_on": Param(str, "label", "when the learner updates: on a caregiver's label "
                          "or on every capture", choices=("label", "capture")),
        "w_min": Param(float, None, "lower bound of a weight (null: none, as in the paper)",
                       nullable=True),
        "w_max": Param(float, None, "upper bound of a weight (null: none, as in the paper)",
                       nullable=True),
    }

    def __init__(self, *, delta_inc: float = 0.1, delta_dec: float = 0.1,
                 learn_on: str = "label", w_min: float | None = None,
                 w_max: float | None = None, n_behaviors: int = 0, n_labels: int = 0):
        self.delta_inc = delta_inc
        self.delta_dec = delta_dec
        self.learn_on = learn_on
        self.w_min = w_min
        self.w_max = w_max
        self.check_params()
        if self.w_min is not None and self.w_max is not None and self.w_min >= self.w_max:
            raise ValueError(f"w_min ({self.w_min}) must be smaller than w_max ({self.w_max})")
        self._weights = np.zeros((0, 0))
        self.resize(n_behaviors, n_labels)

    @property
    def n_behaviors(self) -> int:
        return self._weights.shape[0]

    @property
    def n_labels(self) -> int:
        return self._weights.shape[1]

    @property
    def weights(self) -> np.ndarray:
        view = self._weights.view()
        view.flags.writeable = False
        return view

    def resize(self, n_behaviors: int, n_labels: int) -> None:
        """Grow to ``n_behaviors`` x ``n_labels`` nodes; old weights are kept, new ones are 0.

        Raises:
            ValueError: if either size is smaller than now (nodes are never removed).
        """
        n_behaviors, n_labels = operator.index(n_behaviors), operator.index(n_labels)
        if n_behaviors < self.n_behaviors or n_labels < self.n_labels:
            raise ValueError(f"cannot shrink the Hebbian network from "
                             f"{self._weights.shape} to ({n_behaviors}, {n_labels})")
        if (n_behaviors, n_labels) == self._weights.shape:
            return
        grown = np.zeros((n_behaviors, n_labels))
        grown[:self.n_behaviors, :self.n_labels] = self._weights
        self._weights = grown

    def update(self, m: int, n: int) -> None:
        """Eqs. (12)-(13) for behaviour ``m`` and label ``n`` (growing to include them)."""
        m, n = operator.index(m), operator.index(n)
        if m < 0 or n < 0:
            raise ValueError(f"node indices must be >= 0, got behaviour {m}, label {n}")
        self.resize(max(self.n_behaviors, m + 1), max(self.n_labels, n + 1))
        w = self._weights
        selected = w[m, n]
        # eq. (13): W_st -= delta_dec for the other connections with s == m or t == n
        w[m, :] -= self.delta_dec
        w[:, n] -= self.delta_dec
        w[m, n] = selected + self.delta_inc  # eq. (12): W_mn += delta_inc
        if self.w_min is not None or self.w_max is not None:
            np.clip(w, self.w_min, self.w_max, out=w)

    def strongest_label(self, m: int) -> tuple[int, float] | None:
        m = operator.index(m)
        if not 0 <= m < self.n_behaviors or self.n_labels == 0:
            return None
        n = int(np.argmax(self._weights[m]))
        return n, float(self._weights[m, n])

    def state_dict(self) -> dict[str, Any]:
        """``weights`` (M, N)."""
        return {"weights": self._weights.copy()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        weights = np.array(state["weights"], dtype=np.float64)
        if weights.ndim != 2:
            raise CheckpointError(f"hebbian weights have shape {weights.shape}, "
                                  "expected (M, N)")
        self._weights = weights
