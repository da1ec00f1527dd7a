"""Adaptive network (eqs. 8-11) and nearest-neighbour categoriser, checked by hand."""

import json
import math

import numpy as np
import pytest

from lexlcm.core.categorize import AdaptiveNetwork, Categorizer, NearestNeighbour
from lexlcm.core.distance import chi_square_to_many
from lexlcm.errors import CheckpointError, ConfigError
from lexlcm.plugins import build

# Three 3-bin histograms used throughout:
#   A = [1, 0, 0], B = [0, 0, 1], X = [1/2, 1/2, 0]
# eq. (14):
#   d(A, X) = (1/2)^2/(3/2) + (1/2)^2/(1/2) + 0 (bin 2: 0/0) = 1/6 + 1/2 = 2/3
#   d(B, X) = (1/2)^2/(1/2) + (1/2)^2/(1/2) + 1^2/1 = 1/2 + 1/2 + 1 = 2
#   d(A, B) = 1 + 0 (bin 1: 0/0) + 1 = 2
# With sigma = 1/3, eq. (8): z = exp(-1/2 (d/sigma)^2):
#   d = 2/3 -> d/sigma = 2 -> z = e^-2;  d = 2 -> d/sigma = 6 -> z = e^-18.
A = np.array([1.0, 0.0, 0.0])
B = np.array([0.0, 0.0, 1.0])
X = np.array([0.5, 0.5, 0.0])
SIGMA = 1.0 / 3.0
E2, E18 = math.exp(-2.0), math.exp(-18.0)


def small_network(**kw) -> AdaptiveNetwork:
    """reach 7: eq. (8) untruncated at the distances above (6 widths at most); the
    reach has tests of its own."""
    return AdaptiveNetwork(sigma=SIGMA, dim=3, **{"reach": 7.0, **kw})


def naive_chi_square(a, b) -> float:
    total = 0.0
    for ai, bi in zip(a, b):
        if ai + bi != 0.0:
            total += (ai - bi) ** 2 / (ai + bi)
    return total


def save_and_load(obj, fresh, tmp_path):
    """Write a state dict as the checkpoint would (arrays to .npz, the rest to JSON)."""
    state = obj.state_dict()
    arrays = {k: v for k, v in state.items() if isinstance(v, np.ndarray)}
    scalars = {k: v for k, v in state.items() if not isinstance(v, np.ndarray)}
    np.savez(tmp_path / "state.npz", **arrays)
    (tmp_path / "state.json").write_text(json.dumps(scalars))
    with np.load(tmp_path / "state.npz", allow_pickle=False) as npz:
        loaded = {k: npz[k] for k in npz.files}
    loaded.update(json.loads((tmp_path / "state.json").read_text()))
    fresh.load_state_dict(loaded)
    return fresh


# -- eq. (14) ---------------------------------------------------------------------------

@pytest.mark.parametrize("a, b, expected", [
    (A, X, 2.0 / 3.0),
    (B, X, 2.0),
    (A, B, 2.0),
    (X, X, 0.0),
    # (0.2-0.6)^2/0.8 + (0.8-0.4)^2/1.2 = 0.2 + 0.13333... = 1/3
    (np.array([0.2, 0.8, 0.0]), np.array([0.6, 0.4, 0.0]), 1.0 / 3.0),
], ids=["partial-overlap", "disjoint-plus", "disjoint", "identical", "dense"])
def test_chi_square_by_hand(a, b, expected):
    assert chi_square_to_many(a, b[None, :]) == pytest.approx([expected], abs=1e-15)


@pytest.mark.parametrize("support", [0.1, 0.3, 0.9], ids=["sparse", "medium", "dense"])
@pytest.mark.parametrize("with_sums", [False, True], ids=["plain", "row-sums"])
def test_chi_square_to_many_matches_naive_loop_with_empty_bins(support, with_sums):
    # "row-sums" takes the path that skips the empty bins of x whenever x fills at most
    # half of its bins (sparse, medium); both must give eq. (14) exactly up to rounding.
    rng = np.random.default_rng(3)
    centres = rng.random((40, 32)) * (rng.random((40, 32)) < 0.3)
    x = rng.random(32) * (rng.random(32) < support)
    sums = centres.sum(axis=1) if with_sums else None
    expected = [naive_chi_square(x, c) for c in centres]
    np.testing.assert_allclose(chi_square_to_many(x, centres, sums), expected,
                               rtol=1e-13, atol=1e-15)
    assert chi_square_to_many(x, centres[:0], None if sums is None else sums[:0]).shape == (0,)


@pytest.mark.parametrize("with_sums", [False, True], ids=["plain", "row-sums"])
def test_chi_square_zero_denominator_with_negative_entries(with_sums):
    # Not a histogram, but the semantics hold: bin 0 has a + b = 1 - 1 = 0 -> 0;
    # bin 1: (0 - 1/2)^2 / (1/2) = 1/2; bin 2: (0 - 0)... both 0 -> 0. Total 1/2.
    x = np.array([1.0, 0.0, 0.0])
    centres = np.array([[-1.0, 0.5, 0.0]])
    sums = centres.sum(axis=1) if with_sums else None
    assert chi_square_to_many(x, centres, sums) == pytest.approx([0.5], abs=1e-15)


def test_sparse_chi_square_path_agrees_with_the_dense_one():
    """The sparse path (row sums given) skips empty query bins; it must equal eq. (14)."""
    rng = np.random.default_rng(4)
    centres = sparse_histograms(rng, 50, 256, support=0.3)
    x = sparse_histograms(rng, 1, 256, support=0.3)[0]
    np.testing.assert_allclose(chi_square_to_many(x, centres, centres.sum(axis=1)),
                               chi_square_to_many(x, centres), rtol=1e-14, atol=0)


# -- eqs. (8)-(11) by hand --------------------------------------------------------------

def test_adaptive_network_first_unit_then_new_category():
    net = small_network()
    assert net.classify(A) is None  # no category, no unit
    # train(A, 0): category 0 appears, no unit can classify -> failure -> new unit at A
    # with w0 = 0.5, then eq. (11) decays it: 0.99 * 0.5 = 0.495 (update, then decay).
    assert net.train(A, 0) is False
    assert (net.n_categories, net.n_units) == (1, 1)
    np.testing.assert_array_equal(net.centres, [A])
    np.testing.assert_allclose(net.weights, [[0.495]], rtol=0, atol=1e-12)
    # z(A) = 1 -> y_0 = 0.495
    np.testing.assert_allclose(net.outputs(A), [0.495], rtol=0, atol=1e-12)
    assert net.classify(A) == pytest.approx((0, 0.495), abs=1e-12)

    # train(B, 1): category 1 is new (no unit, output 0); y_0(B) = 0.495 e^-18 > 0, so B
    # is classified as 0 -> failure -> new unit at B with [0, 0.5], then decay:
    #   W = 0.99 * [[0.495, 0], [0, 0.5]] = [[0.49005, 0], [0, 0.495]]
    assert net.train(B, 1) is False
    assert (net.n_categories, net.n_units) == (2, 2)
    np.testing.assert_allclose(net.weights, [[0.49005, 0.0], [0.0, 0.495]],
                               rtol=0, atol=1e-12)
    # z(B) = [e^-18, 1] -> y = [0.49005 e^-18, 0.495]
    np.testing.assert_allclose(net.outputs(B), [0.49005 * E18, 0.495], rtol=1e-12, atol=0)
    assert net.n_updates == 2


def test_a_unit_answers_nothing_beyond_its_reach():
    """z = e^-2 at 2 widths (X from A), 0 at 6 widths (B from A) with reach 3."""
    net = small_network(reach=3.0)
    net.train(A, 0)
    np.testing.assert_allclose(net.outputs(X), [0.495 * E2], rtol=1e-12, atol=0)
    np.testing.assert_array_equal(net.outputs(B), [0.0])
    assert net.classify(B) is None


def test_an_input_far_from_every_unit_gets_a_unit_of_its_own():
    """B is 6 widths from A's unit, which is category 0's. Untruncated, y_0(B) = 0.495
    e^-18 > 0 classifies B as 0, so training B as 0 is a success that adds nothing
    (0.495 e^-18 more weight) and B stays unknown; with reach 3 it is a failure and B
    gets a unit: y_0(B) = 0.99 * 0.5."""
    untruncated = small_network()
    untruncated.train(A, 0)
    assert untruncated.train(B, 0) is True and untruncated.n_units == 1
    assert untruncated.outputs(B)[0] < 1e-8
    net = small_network(reach=3.0)
    net.train(A, 0)
    assert net.train(B, 0) is False and net.n_units == 2
    np.testing.assert_allclose(net.outputs(B), [0.495], rtol=1e-12, atol=0)


@pytest.mark.parametrize("cover, units", [(0.0, 1), (0.1, 1), (0.2, 2)])
def test_cover_makes_a_unit_for_a_success_its_category_reaches_weakly(cover, units):
    """X is won by category 0, the only one (a success either way); A's unit answers X
    with e^-2 = 0.1353. Below cover 0.2 that makes X a unit of its own (weight 0.99 x
    0.5, A's unit keeps 0.99 x 0.495); at cover 0.1 or 0 (the paper's rule) A's unit is
    reinforced instead: (0.495 + e^-2) x 0.99 (eq. 10, then eq. 11)."""
    net = small_network(cover=cover)
    net.train(A, 0)
    assert net.train(X, 0) is True
    assert net.n_units == units
    expected = [0.99 * 0.495, 0.99 * 0.5] if units == 2 else [0.99 * (0.495 + E2)]
    np.testing.assert_allclose(net.weights[0], expected, rtol=1e-12, atol=0)


def test_cover_outside_0_1_is_refused():
    with pytest.raises(ConfigError, match=r"learner\.behavior_categorizer\.cover"):
        build("categorizer", {"type": "adaptive_network", "cover": 1.5},
              key_path="learner.behavior_categorizer", dim=3)


def test_adaptive_network_success_failure_and_decay_order():
    net = small_network()
    net.train(A, 0)
    net.train(B, 1)  # W = [[0.49005, 0], [0, 0.495]] (previous test)

    # Success: z(X) = [e^-2, e^-18]; y(X) = [0.49005 e^-2, 0.495 e^-18] -> category 0.
    # eq. (10) on row 0: [0.49005 + e^-2, 0 + e^-18]; then eq. (11) on everything:
    #   W = [[0.99 (0.49005 + e^-2), 0.99 e^-18], [0, 0.99 * 0.495 = 0.49005]]
    np.testing.assert_allclose(net.responses(X), [E2, E18], rtol=1e-12, atol=0)
    assert net.train(X, 0) is True
    assert net.n_units == 2  # success adds no unit
    w00 = 0.99 * (0.49005 + E2)
    np.testing.assert_allclose(net.weights, [[w00, 0.99 * E18], [0.0, 0.49005]],
                               rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(net.outputs(X),
                               [w00 * E2 + 0.99 * E18 * E18, 0.49005 * E18], rtol=1e-12)

    # Failure: X is still classified as 0, we say 1 -> new unit at X with [0, 0.5], then
    # decay: W = [[0.99 w00, 0.99^2 e^-18, 0], [0, 0.99 * 0.49005 = 0.4851495, 0.495]]
    assert net.train(X, 1) is False
    assert net.n_units == 3
    np.testing.assert_array_equal(net.centres[2], X)
    np.testing.assert_allclose(
        net.weights, [[0.99 * w00, 0.9801 * E18, 0.0], [0.0, 0.4851495, 0.495]],
        rtol=1e-12, atol=1e-12)
    # z(X) = [e^-2, e^-18, 1]: y_1 = 0.4851495 e^-18 + 0.495 beats y_0 ~ 0.0786
    y = net.outputs(X)
    np.testing.assert_allclose(y, [0.99 * w00 * E2 + 0.9801 * E18 * E18,
                                   0.4851495 * E18 + 0.495], rtol=1e-12)
    assert net.classify(X)[0] == 1
    assert net.n_updates == 4


def test_adding_categories_changes_no_weight_and_outputs_zero():
    net = small_network()
    net.train(A, 0)
    assert net.add_category() == 1
    net.ensure_categories(4)
    net.ensure_categories(2)  # never shrinks
    assert net.n_categories == 4
    # no decay: the weight is still 0.495 from the training step
    np.testing.assert_allclose(net.weights, [[0.495], [0], [0], [0]], rtol=0, atol=1e-12)
    np.testing.assert_allclose(net.outputs(A), [0.495, 0, 0, 0], rtol=0, atol=1e-12)


def test_training_a_far_category_grows_all_categories_below_it():
    net = small_network()
    assert net.train(A, 2) is False
    assert net.n_categories == 3
    np.testing.assert_allclose(net.weights, [[0.0], [0.0], [0.495]], rtol=0, atol=1e-12)


def test_classify_is_none_without_units_or_response():
    net = small_network()
    net.ensure_categories(2)
    np.testing.assert_array_equal(net.outputs(A), [0.0, 0.0])
    assert net.classify(A) is None
    # A unit whose response underflows to 0 gives no answer either:
    # sigma = 0.01, d(A, B) = 2 -> z = exp(-20000) = 0.0 in float64
    far = AdaptiveNetwork(sigma=0.01, dim=3)
    far.train(A, 0)
    assert far.classify(B) is None
    assert far.train(B, 0) is False  # so training B makes a second unit
    assert far.n_units == 2


def test_ties_go_to_the_lowest_category():
    net = small_network()
    net.train(A, 1)  # unit at A for category 1, weight 0.495
    net.train(B, 0)  # B is classified as 1 (0.495 e^-18) -> unit at B for 0
    # X' = [1/2, 0, 1/2] is at d = 2/3 from both A and B (z = e^-2); with weights
    # [[0, 0.3], [0.3, 0]] both categories output 0.3 e^-2, and 0 wins the tie:
    state = net.state_dict()
    state["weights"] = np.array([[0.0, 0.3], [0.3, 0.0]])
    net.load_state_dict(state)
    assert net.classify(np.array([0.5, 0.0, 0.5])) == pytest.approx((0, 0.3 * E2), rel=1e-12)


def test_beta_zero_and_alpha_one_keep_weights():
    # With beta = 0 a success changes nothing but the decay; alpha = 1 disables decay.
    net = AdaptiveNetwork(beta=0.0, alpha=1.0, w0=0.25, sigma=SIGMA, dim=3)
    net.train(A, 0)
    assert net.train(A, 0) is True
    np.testing.assert_allclose(net.weights, [[0.25]], rtol=0, atol=1e-15)


def test_max_units_replaces_the_least_weighted_unit():
    net = small_network(max_units=2)
    net.train(A, 0)
    net.train(B, 1)  # W = [[0.49005, 0], [0, 0.495]]
    # C = [0, 1, 0] is at d = 2 from A and from B: y = [0.49005, 0.495] e^-18 -> 1, we say
    # 0 -> failure with the network full. Column sums are [0.49005, 0.495]: unit 0 (A) is
    # replaced by a unit at C with [0.5, 0], then decay:
    #   W = [[0.495, 0], [0, 0.49005]], centres = [C, B]
    c = np.array([0.0, 1.0, 0.0])
    assert net.train(c, 0) is False
    assert net.n_units == 2
    np.testing.assert_array_equal(net.centres, [c, B])
    np.testing.assert_allclose(net.weights, [[0.495, 0.0], [0.0, 0.49005]],
                               rtol=0, atol=1e-12)


# -- vectorisation and growth -----------------------------------------------------------

def sparse_histograms(rng, n, dim, support=0.7):
    h = rng.random((n, dim)) * (rng.random((n, dim)) < support)
    return h / h.sum(axis=1, keepdims=True)


@pytest.mark.parametrize("query_support", [0.7, 0.2], ids=["dense-query", "sparse-query"])
def test_outputs_equal_a_naive_per_unit_loop_500_units_256_bins(query_support):
    rng = np.random.default_rng(20060101)
    n_units, dim, n_cat = 500, 256, 5
    centres = sparse_histograms(rng, n_units, dim)
    weights = rng.random((n_cat, n_units)) * (rng.random((n_cat, n_units)) < 0.4)
    net = AdaptiveNetwork(dim=dim, sigma=0.6)
    net.load_state_dict({"dim": dim, "centres": centres, "weights": weights, "n_updates": 0})
    for x in sparse_histograms(rng, 3, dim, support=query_support):
        expected = np.zeros(n_cat)
        for j in range(n_units):
            z = math.exp(-0.5 * (naive_chi_square(x, centres[j]) / 0.6) ** 2)  # eq. (8)
            for k in range(n_cat):
                expected[k] += weights[k, j] * z  # eq. (9)
        y = net.outputs(x)
        np.testing.assert_allclose(y, expected, rtol=1e-12, atol=0)
        assert expected.max() > 1e-3  # the test is not comparing zeros
        assert net.classify(x) == pytest.approx((int(np.argmax(expected)), expected.max()),
                                                rel=1e-12)


def test_unit_storage_grows_by_doubling_and_keeps_centres():
    """Pins amortised growth: 1000 new units fit in a capacity of 1024, not 1000 copies."""
    rng = np.random.default_rng(7)
    xs = sparse_histograms(rng, 1000, 16)
    # sigma = 1e-3: distinct histograms are ~0.1-2 apart, z = 0 -> every step adds a unit
    net = AdaptiveNetwork(sigma=1e-3, dim=16)
    for i, x in enumerate(xs):
        assert net.train(x, i % 3) is False
    assert net.n_units == 1000
    np.testing.assert_array_equal(net.centres, xs)
    assert net._units.capacity == 1024
    # unit i was made for category i % 3 with w0 = 0.5 and decayed 1000 - i times
    expected = np.zeros((3, 1000))
    i = np.arange(1000)
    expected[i % 3, i] = 0.5 * 0.99 ** (1000 - i)
    np.testing.assert_allclose(net.weights, expected, rtol=1e-12, atol=0)


def test_bad_feature_vectors_are_refused():
    net = small_network()
    with pytest.raises(ValueError, match=r"shape \(3,\)"):
        net.outputs(np.zeros(4))
    with pytest.raises(ValueError, match="NaN"):
        net.train(np.array([np.nan, 0, 1]), 0)
    with pytest.raises(ValueError, match=">= 0"):
        net.train(A, -1)


# -- nearest neighbour ------------------------------------------------------------------

def test_nearest_neighbour_uses_the_nearest_example_of_each_category():
    nn = NearestNeighbour(sigma=SIGMA, dim=3)
    assert nn.classify(A) is None
    assert nn.train(A, 0) is False  # nothing known yet
    assert nn.train(B, 1) is False  # B -> exp(-18) for 0, nothing for 1: classified 0
    # X: nearest of category 0 is A (d = 2/3 -> e^-2), of category 1 is B (d = 2 -> e^-18)
    np.testing.assert_allclose(nn.outputs(X), [E2, E18], rtol=1e-12)
    assert nn.train(X, 1) is False
    # now X itself is the nearest example of category 1: d = 0 -> 1
    np.testing.assert_allclose(nn.outputs(X), [E2, 1.0], rtol=1e-12)
    assert nn.classify(X) == (1, 1.0)
    # every example is stored, successes too
    assert nn.train(A, 0) is True
    assert nn.n_units == 4
    np.testing.assert_array_equal(nn.example_categories, [0, 1, 1, 0])
    nn.ensure_categories(3)
    assert nn.outputs(X)[2] == 0.0  # a category with no example answers 0


def test_one_mislabelled_example_flips_nearest_neighbour_but_not_adaptive_network():
    """The paper's argument for adaptive networks (section 2.4): tolerance to noise."""
    rng = np.random.default_rng(11)
    base = np.full(8, 1 / 8)
    noisy = [base + rng.uniform(-0.01, 0.01, 8) for _ in range(6)]
    noisy = [h / h.sum() for h in noisy]
    nn, net = NearestNeighbour(dim=8), AdaptiveNetwork(dim=8)
    for h in noisy[:5]:
        nn.train(h, 0)
        net.train(h, 0)
    outlier = noisy[5]
    nn.train(outlier, 1)
    net.train(outlier, 1)
    # The nearest neighbour of the outlier is itself (category 1).
    assert nn.classify(outlier)[0] == 1
    # The adaptive network: one unit for category 0 reinforced 4 times (about
    # 0.5 + 4 * z with z ~ 1, decayed: ~4.3) against 0.495 for the outlier's own unit.
    assert net.classify(outlier)[0] == 0
    assert net.outputs(outlier)[0] > 4.0


# -- plugins, parameters, state ---------------------------------------------------------

@pytest.mark.parametrize("name, cls", [("adaptive_network", AdaptiveNetwork),
                                       ("nearest_neighbour", NearestNeighbour)],
                         ids=["adaptive", "nearest"])
def test_build_with_defaults_and_to_dict_round_trip(name, cls):
    obj = build("categorizer", {"type": name}, key_path="learner.behavior_categorizer",
                dim=256)
    assert type(obj) is cls and isinstance(obj, Categorizer) and obj.dim == 256
    again = build("categorizer", obj.to_dict(), key_path="x", dim=256)
    assert again.to_dict() == obj.to_dict()


def test_build_gives_table_1_defaults():
    net = build("categorizer", {"type": "adaptive_network"}, key_path="k", dim=4)
    assert (net.beta, net.alpha, net.w0, net.sigma, net.max_units) == (1.0, 0.99, 0.5, 0.4,
                                                                       None)


@pytest.mark.parametrize("name, key, value", [
    ("adaptive_network", "sigma", -0.1),
    ("adaptive_network", "sigma", 0),
    ("adaptive_network", "alpha", 1.5),
    ("adaptive_network", "alpha", 0.0),
    ("adaptive_network", "beta", -1),
    ("adaptive_network", "w0", 0),
    ("adaptive_network", "max_units", 0),
    ("adaptive_network", "max_units", 2.5),
    ("nearest_neighbour", "sigma", -1),
], ids=["negative-sigma", "zero-sigma", "alpha-1.5", "alpha-0", "negative-beta", "w0-0",
        "max-units-0", "max-units-float", "nn-negative-sigma"])
def test_bad_params_name_the_key_path(name, key, value):
    with pytest.raises(ConfigError) as info:
        build("categorizer", {"type": name, key: value},
              key_path="learner.label_categorizer", source="run.yaml", dim=8)
    assert info.value.key_path == f"learner.label_categorizer.{key}"
    assert str(info.value).startswith(f"run.yaml: learner.label_categorizer.{key}: ")


@pytest.mark.parametrize("kw", [{"sigma": -1.0}, {"alpha": 1.5}, {"dim": 0}],
                         ids=["sigma", "alpha", "dim"])
def test_direct_construction_refuses_bad_values(kw):
    args = {"dim": 3, **kw}
    with pytest.raises(ValueError, match=next(iter(kw))):
        AdaptiveNetwork(**args)


def test_adaptive_network_save_load_round_trip(tmp_path):
    rng = np.random.default_rng(5)
    xs = sparse_histograms(rng, 60, 32)
    net = AdaptiveNetwork(dim=32)
    for i, x in enumerate(xs[:40]):
        net.train(x, i % 4)
    fresh = save_and_load(net, AdaptiveNetwork(dim=32), tmp_path)
    assert (fresh.n_units, fresh.n_categories, fresh.n_updates) == (
        net.n_units, net.n_categories, net.n_updates)
    for x in xs[40:]:
        np.testing.assert_array_equal(fresh.outputs(x), net.outputs(x))
    # and they keep learning identically
    for i, x in enumerate(xs[40:]):
        assert fresh.train(x, i % 5) == net.train(x, i % 5)
    np.testing.assert_array_equal(fresh.weights, net.weights)
    np.testing.assert_array_equal(fresh.centres, net.centres)


def test_nearest_neighbour_save_load_round_trip(tmp_path):
    rng = np.random.default_rng(6)
    xs = sparse_histograms(rng, 30, 16)
    nn = NearestNeighbour(dim=16)
    for i, x in enumerate(xs[:20]):
        nn.train(x, i % 3)
    nn.ensure_categories(5)
    fresh = save_and_load(nn, NearestNeighbour(dim=16), tmp_path)
    assert (fresh.n_units, fresh.n_categories) == (20, 5)
    for x in xs[20:]:
        np.testing.assert_array_equal(fresh.outputs(x), nn.outputs(x))


def test_empty_state_round_trip(tmp_path):
    net = small_network()
    net.ensure_categories(2)
    fresh = save_and_load(net, small_network(), tmp_path)
    assert (fresh.n_categories, fresh.n_units) == (2, 0)
    assert fresh.train(A, 1) is False
    np.testing.assert_allclose(fresh.weights, [[0.0], [0.495]], rtol=0, atol=1e-12)


@pytest.mark.parametrize("change, match", [
    ({"dim": 4}, "dim"),
    ({"centres": np.zeros((2, 4))}, "centres"),
    ({"weights": np.zeros((2, 3))}, "weights"),
], ids=["dim", "centres", "weights"])
def test_inconsistent_state_is_refused(change, match):
    net = small_network()
    net.train(A, 0)
    net.train(B, 1)
    state = {**net.state_dict(), **change}
    with pytest.raises(CheckpointError, match=match):
        small_network().load_state_dict(state)
