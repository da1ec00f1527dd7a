"""Choosing the label to say for an object in view (paper section 2.6).

A :class:`LabelPolicy` receives what the two categorisers made of the object's
photometric features (step ii: the best-matching behaviour and the best-matching
label, each with its network output) and the association network, and returns a
:class:`LabelDecision`:

- ``behavior_first`` is the paper's policy, steps (iii)-(vi): name the object by
  the label linked to its behaviour when the behaviour network is the more
  confident one and such a link exists, else by the label network;
- ``visual_only`` always uses the label network: the "existing methods" baseline
  of section 3.5, which names objects by visual similarity alone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar, Literal

from lexlcm.core.hebbian import AssociationNetwork
from lexlcm.plugins import Param, Plugin

__all__ = ["LabelDecision", "LabelPolicy", "BehaviorFirst", "VisualOnly"]

Path = Literal["behavior", "label", "none"]


@dataclass(frozen=True)
class LabelDecision:
    """The label chosen for an object and why.

    Attributes:
        label: the chosen label category, or ``None`` when nothing is known.
        path: ``"behavior"`` (step v, via the Hebbian network), ``"label"`` (step vi,
            the label network) or ``"none"``.
        behavior: the best-matching behaviour category, or ``None``.
        behavior_output: its network output (0.0 when there is no behaviour).
        label_output: the label network's output for its best match (0.0 when none).
        hebbian_weight: weight of the strongest connection of ``behavior``, or NaN
            when there is no behaviour or no label node.
    """

    label: int | None
    path: Path
    behavior: int | None
    behavior_output: float
    label_output: float
    hebbian_weight: float


class LabelPolicy(Plugin):
    """Base of the label association policies.

    :meth:`decide` is called once per object in view, after both categorisers have
    classified its features; it has no state and changes nothing.
    """

    plugin_kind: ClassVar[str] = "label_policy"

    def decide(self, behavior: tuple[int, float] | None, label: tuple[int, float] | None,
               hebbian: AssociationNetwork) -> LabelDecision:
        """Choose a label.

        Args:
            behavior: ``(m, y_m)`` from the behaviour categoriser's ``classify``, or None.
            label: ``(n, y_n)`` from the label categoriser's ``classify``, or None.
            hebbian: the behaviour-label association network.
        """
        raise NotImplementedError

    @staticmethod
    def _facts(behavior: tuple[int, float] | None, label: tuple[int, float] | None,
               hebbian: AssociationNetwork):
        """Unpack the inputs: (m, y_m, n, y_n, strongest (n', W) or None)."""
        m, y_m = (None, 0.0) if behavior is None else (int(behavior[0]), float(behavior[1]))
        n, y_n = (None, 0.0) if label is None else (int(label[0]), float(label[1]))
        strongest = None if m is None else hebbian.strongest_label(m)
        return m, y_m, n, y_n, strongest

    @staticmethod
    def _by_label(m, y_m, n, y_n, strongest) -> LabelDecision:
        weight = math.nan if strongest is None else strongest[1]
        # step (vi): the label network's best match, if it has one
        return LabelDecision(label=n, path="none" if n is None else "label", behavior=m,
                             behavior_output=y_m, label_output=y_n, hebbian_weight=weight)


class BehaviorFirst(LabelPolicy):
    """Section 2.6: prefer the label linked to the object's behaviour.

    (iii) compare the behaviour network's output ``y_m`` with the label network's
    ``y_n`` (0 when a network has no match); (iv) if ``y_m > y_n`` and some label is
    connected to behaviour ``m`` with a weight ``> w_limit``, then (v) output the label
    with the strongest connection to ``m`` (path ``"behavior"``); else (vi) output the
    label network's best match (path ``"label"``), or nothing (path ``"none"``).

    A low ``w_limit`` names objects by behaviour more often; a high one is more
    conservative. Both comparisons are strict, as in the paper ("larger", "higher").

    Args:
        w_limit: ``W_limit`` of step (iv).
    """

    plugin_name: ClassVar[str] = "behavior_first"
    params: ClassVar[dict[str, Param]] = {
        "w_limit": Param(float, 0.0, "W_limit of step (iv): a link counts when its weight "
                         "is above this"),
    }

    def __init__(self, *, w_limit: float = 0.0):
        self.w_limit = w_limit
        self.check_params()

    def decide(self, behavior, label, hebbian) -> LabelDecision:
        m, y_m, n, y_n, strongest = self._facts(behavior, label, hebbian)
        # step (iv): the behaviour network is more confident and a link above W_limit exists
        if strongest is not None and y_m > y_n and strongest[1] > self.w_limit:
            # step (v): the label with the strongest connection to behaviour m
            return LabelDecision(label=strongest[0], path="behavior", behavior=m,
                                 behavior_output=y_m, label_output=y_n,
                                 hebbian_weight=strongest[1])
        return self._by_label(m, y_m, n, y_n, strongest)


class VisualOnly(LabelPolicy):
    """The label network alone: the "existing methods" baseline (section 3.5).

    Always step (vi); behaviour and Hebbian figures are still filled in for logs.
    """

    plugin_name: ClassVar[str] = "visual_only"
    params: ClassVar[dict[str, Param]] = {}

    def decide(self, behavior, label, hebbian) -> LabelDecision:
        return self._by_label(*self._facts(behavior, label, hebbian))
