"""Label association policy, section 2.6: every branch of steps (iv)-(vi)."""

import math

import numpy as np
import pytest

from lexlcm.core.hebbian import HebbianNetwork
from lexlcm.core.label_policy import BehaviorFirst, LabelDecision, LabelPolicy, VisualOnly
from lexlcm.errors import ConfigError
from lexlcm.plugins import build


def linked_network() -> HebbianNetwork:
    """2 behaviours x 3 labels after update(0, 2) and update(1, 0):

    update(0, 2): W_02 = 0.1; W_00 = W_01 = -0.1; W_12 = -0.1
    update(1, 0): W_10 = 0.1; W_11 = -0.1, W_12 = -0.2; W_00 = -0.2
      -> [[-0.2, -0.1, 0.1], [0.1, -0.1, -0.2]]
    Behaviour 0's strongest label is 2 (0.1), behaviour 1's is 0 (0.1).
    """
    net = HebbianNetwork(n_behaviors=2, n_labels=3)
    net.update(0, 2)
    net.update(1, 0)
    np.testing.assert_allclose(net.weights, [[-0.2, -0.1, 0.1], [0.1, -0.1, -0.2]],
                               rtol=0, atol=1e-12)
    return net


def test_iv_true_takes_the_behavior_path():
    # (iv): y_behaviour 0.8 > y_label 0.3 and W_02 = 0.1 > W_limit 0 -> (v) label 2
    d = BehaviorFirst().decide((0, 0.8), (1, 0.3), linked_network())
    assert d == LabelDecision(label=2, path="behavior", behavior=0, behavior_output=0.8,
                              label_output=0.3, hebbian_weight=pytest.approx(0.1, abs=1e-12))


@pytest.mark.parametrize("y_behavior, y_label", [(0.3, 0.8), (0.5, 0.5)],
                         ids=["smaller", "equal"])
def test_iv_false_by_outputs_takes_the_label_path(y_behavior, y_label):
    # (iv) needs y_behaviour > y_label strictly; else (vi): the label network's label 1
    d = BehaviorFirst().decide((0, y_behavior), (1, y_label), linked_network())
    assert (d.label, d.path, d.behavior) == (1, "label", 0)
    assert (d.behavior_output, d.label_output) == (y_behavior, y_label)
    assert d.hebbian_weight == pytest.approx(0.1, abs=1e-12)


@pytest.mark.parametrize("w_limit", [0.1, 0.5], ids=["at-limit", "above-limit"])
def test_iv_false_by_w_limit_takes_the_label_path(w_limit):
    # The strongest link of behaviour 0 is W_02 = 0 + 0.1 (exactly 0.1 in float64, no
    # later update touches it), not > w_limit -> (vi) label 1
    net = linked_network()
    assert net.weights[0, 2] == 0.1
    net_weights_before = net.weights.copy()
    d = BehaviorFirst(w_limit=w_limit).decide((0, 0.8), (1, 0.3), net)
    assert (d.label, d.path) == (1, "label")
    np.testing.assert_array_equal(net.weights, net_weights_before)  # decide learns nothing


def test_iv_false_when_all_links_are_zero_or_negative():
    # A behaviour with no positive link at W_limit = 0: row [0, 0, 0] after resize -> (vi)
    net = linked_network()
    net.resize(3, 3)
    d = BehaviorFirst().decide((2, 0.9), (0, 0.1), net)
    assert (d.label, d.path, d.hebbian_weight) == (0, "label", 0.0)


def test_a_negative_w_limit_accepts_negative_links():
    # W_limit = -0.5: behaviour 2's strongest link W_20 = 0 > -0.5 -> (v) label 0
    net = linked_network()
    net.resize(3, 3)
    d = BehaviorFirst(w_limit=-0.5).decide((2, 0.9), (1, 0.1), net)
    assert (d.label, d.path) == (0, "behavior")


def test_behavior_path_without_a_label_match():
    # The label network knows nothing (output taken as 0): 0.2 > 0 and W_10 = 0.1 > 0 -> (v)
    d = BehaviorFirst().decide((1, 0.2), None, linked_network())
    assert (d.label, d.path, d.label_output) == (0, "behavior", 0.0)


def test_label_path_without_a_behavior_match():
    d = BehaviorFirst().decide(None, (2, 0.4), linked_network())
    assert (d.label, d.path, d.behavior, d.behavior_output) == (2, "label", None, 0.0)
    assert math.isnan(d.hebbian_weight)


def test_behavior_without_label_nodes_falls_back_to_the_label_network():
    net = HebbianNetwork(n_behaviors=2, n_labels=0)
    d = BehaviorFirst().decide((0, 0.9), None, net)
    assert (d.label, d.path) == (None, "none")
    assert math.isnan(d.hebbian_weight)


@pytest.mark.parametrize("policy", [BehaviorFirst(), VisualOnly()], ids=["behavior_first",
                                                                        "visual_only"])
def test_nothing_known(policy):
    d = policy.decide(None, None, HebbianNetwork())
    assert d == LabelDecision(label=None, path="none", behavior=None, behavior_output=0.0,
                              label_output=0.0, hebbian_weight=d.hebbian_weight)
    assert math.isnan(d.hebbian_weight)


def test_visual_only_ignores_the_behavior():
    # the case where behavior_first says 2 by behaviour (first test): visual_only says 1
    d = VisualOnly().decide((0, 0.8), (1, 0.3), linked_network())
    assert (d.label, d.path, d.behavior, d.behavior_output, d.label_output) == (
        1, "label", 0, 0.8, 0.3)
    assert d.hebbian_weight == pytest.approx(0.1, abs=1e-12)
    assert VisualOnly().decide((0, 0.8), None, linked_network()).path == "none"


def test_build_policies():
    p = build("label_policy", {"type": "behavior_first"}, key_path="learner.label_policy")
    assert isinstance(p, LabelPolicy) and p.w_limit == 0.0
    assert build("label_policy", {"type": "behavior_first", "w_limit": 0.2},
                 key_path="x").to_dict() == {"type": "behavior_first", "w_limit": 0.2}
    assert isinstance(build("label_policy", {"type": "visual_only"}, key_path="x"), VisualOnly)


@pytest.mark.parametrize("raw, key", [
    ({"type": "behavior_first", "w_limit": "low"}, "w_limit"),
    ({"type": "visual_only", "w_limit": 0.1}, "w_limit"),
], ids=["w-limit-string", "visual-only-has-no-w-limit"])
def test_bad_params_name_the_key_path(raw, key):
    with pytest.raises(ConfigError) as info:
        build("label_policy", raw, key_path="learner.label_policy")
    assert info.value.key_path == f"learner.label_policy.{key}"
