"""Hebbian network between behaviours and labels, eqs. (12)-(13), checked by hand."""

import numpy as np
import pytest

from lexlcm.core.hebbian import AssociationNetwork, HebbianNetwork
from lexlcm.errors import CheckpointError, ConfigError
from lexlcm.plugins import build


def test_eqs_12_13_on_a_2x3_network():
    net = HebbianNetwork(n_behaviors=2, n_labels=3)  # delta_inc = delta_dec = 0.1
    np.testing.assert_array_equal(net.weights, np.zeros((2, 3)))

    # update(0, 1): eq. (12) W_01 += 0.1; eq. (13) the rest of row 0 (W_00, W_02) and of
    # column 1 (W_11) -= 0.1; W_10 and W_12 touch neither node and stay 0.
    net.update(0, 1)
    np.testing.assert_allclose(net.weights, [[-0.1, 0.1, -0.1],
                                             [0.0, -0.1, 0.0]], rtol=0, atol=1e-12)

    # update(1, 2): W_12: 0 + 0.1 = 0.1; row 1: W_10: 0 - 0.1 = -0.1, W_11: -0.1 - 0.1 = -0.2;
    # column 2: W_02: -0.1 - 0.1 = -0.2; W_00 and W_01 untouched.
    net.update(1, 2)
    np.testing.assert_allclose(net.weights, [[-0.1, 0.1, -0.2],
                                             [-0.1, -0.2, 0.1]], rtol=0, atol=1e-12)

    # update(0, 1) again: W_01: 0.1 + 0.1 = 0.2; W_00: -0.2, W_02: -0.3; W_11: -0.3
    net.update(0, 1)
    np.testing.assert_allclose(net.weights, [[-0.2, 0.2, -0.3],
                                             [-0.1, -0.3, 0.1]], rtol=0, atol=1e-12)
    assert net.strongest_label(0) == pytest.approx((1, 0.2), abs=1e-12)
    assert net.strongest_label(1) == pytest.approx((2, 0.1), abs=1e-12)


def test_unequal_increments():
    # delta_inc = 0.3, delta_dec = 0.05 on a 2x2 network, update(1, 0):
    #   W_10 = 0.3; W_11 = -0.05; W_00 = -0.05; W_01 = 0
    net = HebbianNetwork(delta_inc=0.3, delta_dec=0.05, n_behaviors=2, n_labels=2)
    net.update(1, 0)
    np.testing.assert_allclose(net.weights, [[-0.05, 0.0], [0.3, -0.05]], rtol=0, atol=1e-12)


def test_resize_keeps_old_weights_and_zero_fills_new_ones():
    net = HebbianNetwork(n_behaviors=2, n_labels=3)
    net.update(0, 1)
    net.update(1, 2)  # [[-0.1, 0.1, -0.2], [-0.1, -0.2, 0.1]] (see above)
    net.resize(3, 4)
    assert (net.n_behaviors, net.n_labels) == (3, 4)
    np.testing.assert_allclose(net.weights, [[-0.1, 0.1, -0.2, 0.0],
                                             [-0.1, -0.2, 0.1, 0.0],
                                             [0.0, 0.0, 0.0, 0.0]], rtol=0, atol=1e-12)
    net.resize(3, 4)  # same size: nothing changes
    assert net.weights.shape == (3, 4)
    with pytest.raises(ValueError, match="shrink"):
        net.resize(2, 4)


def test_update_grows_the_network_to_include_new_nodes():
    net = HebbianNetwork()
    assert (net.n_behaviors, net.n_labels) == (0, 0)
    assert net.strongest_label(0) is None
    # update(1, 0) on an empty network: grows to 2 x 1; W_10 = 0.1, W_00 = -0.1 (column 0)
    net.update(1, 0)
    np.testing.assert_allclose(net.weights, [[-0.1], [0.1]], rtol=0, atol=1e-12)


def test_strongest_label_edges():
    net = HebbianNetwork(n_behaviors=2, n_labels=0)
    assert net.strongest_label(0) is None  # no label nodes
    net.resize(2, 3)
    assert net.strongest_label(0) == (0, 0.0)  # all zeros: lowest index wins
    assert net.strongest_label(5) is None  # unknown behaviour
    with pytest.raises(ValueError, match=">= 0"):
        net.update(-1, 0)


def test_bounds_clip_every_weight():
    net = HebbianNetwork(w_min=-0.15, w_max=0.15, n_behaviors=1, n_labels=2)
    # update(0, 0) twice: unbounded it would be W = [[0.2, -0.2]]; clipped at +-0.15
    net.update(0, 0)
    net.update(0, 0)
    np.testing.assert_allclose(net.weights, [[0.15, -0.15]], rtol=0, atol=1e-12)


def test_weights_view_is_read_only():
    net = HebbianNetwork(n_behaviors=1, n_labels=1)
    with pytest.raises(ValueError):
        net.weights[0, 0] = 1.0


def test_build_defaults_and_learn_on():
    net = build("association", {"type": "hebbian"}, key_path="learner.association")
    assert isinstance(net, AssociationNetwork)
    assert (net.delta_inc, net.delta_dec, net.learn_on, net.w_min, net.w_max) == (
        0.1, 0.1, "label", None, None)
    capture = build("association", {"type": "hebbian", "learn_on": "capture"}, key_path="a")
    assert capture.learn_on == "capture"
    assert build("association", capture.to_dict(), key_path="a").to_dict() == capture.to_dict()


@pytest.mark.parametrize("key, value", [
    ("delta_inc", 0.0), ("delta_inc", 1.0), ("delta_dec", -0.1), ("delta_dec", 1.5),
    ("learn_on", "always"), ("w_max", "high"),
], ids=["inc-0", "inc-1", "dec-negative", "dec-1.5", "learn-on-unknown", "w-max-string"])
def test_bad_params_name_the_key_path(key, value):
    with pytest.raises(ConfigError) as info:
        build("association", {"type": "hebbian", key: value}, key_path="learner.association")
    assert info.value.key_path == f"learner.association.{key}"


def test_inverted_bounds_are_refused():
    with pytest.raises(ConfigError, match="w_min"):
        build("association", {"type": "hebbian", "w_min": 1.0, "w_max": 0.0},
              key_path="learner.association")


def test_save_load_round_trip(tmp_path):
    net = HebbianNetwork(n_behaviors=3, n_labels=2)
    for m, n in [(0, 1), (2, 0), (1, 1), (0, 1)]:
        net.update(m, n)
    np.savez(tmp_path / "h.npz", **net.state_dict())
    with np.load(tmp_path / "h.npz", allow_pickle=False) as npz:
        state = {k: npz[k] for k in npz.files}
    fresh = HebbianNetwork()
    fresh.load_state_dict(state)
    np.testing.assert_array_equal(fresh.weights, net.weights)
    for m in range(3):
        assert fresh.strongest_label(m) == net.strongest_label(m)
    fresh.update(1, 0)
    net.update(1, 0)
    np.testing.assert_array_equal(fresh.weights, net.weights)
    with pytest.raises(CheckpointError):
        fresh.load_state_dict({"weights": np.zeros(3)})
