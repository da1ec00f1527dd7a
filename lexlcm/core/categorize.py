"""Categorisation of the photometric feature space (paper section 2.4, eqs. 8-11, 14).

Two categorisers share one interface, :class:`Categorizer`:

- :class:`AdaptiveNetwork` (``adaptive_network``), the paper's modified RBF
  network: locally reactive units with chi-square distance (eq. 14), Gaussian
  response (eq. 8), per-category weighted sums (eq. 9), reinforcement of the
  matching category on success (eq. 10), a new unit on failure, and decay of
  every weight whenever the network is modified (eq. 11).
- :class:`NearestNeighbour` (``nearest_neighbour``), the baseline the paper
  argues against: every training example is kept and the nearest one decides.

The learner keeps two categorisers over the same feature space, one whose
categories are behaviours (learning modules) and one whose categories are the
caregiver's labels. See ``docs/categorization.md`` for the choices made where
the paper is silent (order of decay, sigma, capacity limit).
"""

from __future__ import annotations

import math
import operator
from typing import Any, ClassVar

import numpy as np

from lexlcm.core.distance import chi_square_to_many
from lexlcm.errors import CheckpointError
from lexlcm.plugins import Param, Plugin

__all__ = ["DEFAULT_SIGMA", "AdaptiveNetwork", "Categorizer", "NearestNeighbour"]

#: Default width of a unit (not given in the paper). Chi-square distances between
#: normalised histograms lie in [0, 2] (2 for disjoint supports); with 0.4 a unit
#: answers 0.61 at d = 0.4, 0.04 at d = 1 and 4e-6 at d = 2.
DEFAULT_SIGMA = 0.4

_INITIAL_CAPACITY = 16  # units / examples
_INITIAL_CATEGORIES = 4


def _capacity(n: int, minimum: int) -> int:
    """Buffer size for ``n`` rows: ``minimum`` doubled until it fits.

    A pure function of ``n``, so that a loaded object gets the same buffer shapes
    (and hence bit-identical BLAS results) as the one that was saved.
    """
    capacity = minimum
    while capacity < n:
        capacity *= 2
    return capacity


class _RowStore:
    """Feature vectors kept by row, grown by capacity doubling, with their sums.

    Appending is amortised O(D). The row sums are exact (``math.fsum``) so that they
    do not depend on how the rows were stored.
    """

    def __init__(self, dim: int, rows: np.ndarray | None = None):
        n = 0 if rows is None else rows.shape[0]
        self._data = np.zeros((_capacity(n, _INITIAL_CAPACITY), dim))
        self._sums = np.zeros(self._data.shape[0])
        self.n = n
        if n:
            self._data[:n] = rows
            self._sums[:n] = [math.fsum(row) for row in rows]

    @property
    def capacity(self) -> int:
        return self._data.shape[0]

    @property
    def rows(self) -> np.ndarray:
        return self._data[:self.n]

    def append(self, x: np.ndarray) -> int:
        if self.n == self.capacity:
            data = np.zeros((_capacity(self.n + 1, _INITIAL_CAPACITY), self._data.shape[1]))
            data[:self.n] = self._data
            sums = np.zeros(data.shape[0])
            sums[:self.n] = self._sums
            self._data, self._sums = data, sums
        self.n += 1
        self.replace(self.n - 1, x)
        return self.n - 1

    def replace(self, j: int, x: np.ndarray) -> None:
        self._data[j] = x
        self._sums[j] = math.fsum(x)

    def distances(self, x: np.ndarray) -> np.ndarray:
        """Eq. (14) from ``x`` to every row, ``(n,)``."""
        return chi_square_to_many(x, self._data[:self.n], self._sums[:self.n])


def _best_category(y: np.ndarray) -> int | None:
    """Index of the largest output (lowest index on ties), None if no output is > 0."""
    if y.size == 0:
        return None
    k = int(np.argmax(y))
    return k if y[k] > 0.0 else None


def _unit_response(distances: np.ndarray, sigma: float, reach: float = math.inf
                   ) -> np.ndarray:
    # eq. (8): z_j = exp(-1/2 (d(x, m_j) / sigma)^2), 0 beyond reach * sigma
    scaled = distances / sigma
    return np.where(scaled <= reach, np.exp(-0.5 * scaled * scaled), 0.0)


class Categorizer(Plugin):
    """Base of the categorisers of the photometric feature space.

    Categories are numbered 0, 1, ... in order of appearance; the learner maps them
    to behaviours (learning modules) or to labels. Call order:

    1. construct with the feature dimension ``dim``;
    2. :meth:`add_category` / :meth:`ensure_categories` when a behaviour or label
       appears (optional: :meth:`train` grows the categories it needs);
    3. :meth:`outputs` / :meth:`classify` at any time to recognise a feature vector;
    4. :meth:`train` with each feature vector whose category is known;
    5. :meth:`state_dict` / :meth:`load_state_dict` to checkpoint.

    Outputs are non-negative; a category that knows nothing about ``x`` outputs 0.

    Args:
        dim: length of the feature vectors.
    """

    plugin_kind: ClassVar[str] = "categorizer"

    def __init__(self, *, dim: int):
        dim = operator.index(dim)
        if dim < 1:
            raise ValueError(f"dim: expected a positive integer, got {dim}")
        self.dim = dim
        self._n_categories = 0

    # -- categories -------------------------------------------------------------------

    @property
    def n_categories(self) -> int:
        """Number of categories K."""
        return self._n_categories

    @property
    def n_units(self) -> int:
        """Number of stored units (adaptive network) or examples (nearest neighbour)."""
        raise NotImplementedError

    def add_category(self) -> int:
        """Append an empty category (output 0 everywhere) and return its index.

        Adding a category changes no weight, so it is not a modification in the
        sense of eq. (11) and decays nothing.
        """
        self._grow_categories(self._n_categories + 1)
        self._n_categories += 1
        return self._n_categories - 1

    def ensure_categories(self, n: int) -> None:
        """Grow to at least ``n`` categories (no-op when there are already ``n``)."""
        n = operator.index(n)
        if n < 0:
            raise ValueError(f"number of categories must be >= 0, got {n}")
        while self._n_categories < n:
            self.add_category()

    def _grow_categories(self, n: int) -> None:
        """Make room for ``n`` categories (subclasses with per-category storage)."""

    # -- recognition ------------------------------------------------------------------

    def outputs(self, x: np.ndarray) -> np.ndarray:
        """The output of every category for feature vector ``x``.

        Args:
            x: shape ``(dim,)``.

        Returns:
            ``(n_categories,)`` float64, non-negative.
        """
        raise NotImplementedError

    def classify(self, x: np.ndarray) -> tuple[int, float] | None:
        """The best-matching category and its output.

        Returns:
            ``(k, y_k)`` for the category with the largest output (ties go to the
            lowest index), or ``None`` when there is no category, no unit, or no
            category answers at all (every output is 0).
        """
        return self.best_of(self.outputs(x))

    @staticmethod
    def best_of(y: np.ndarray) -> tuple[int, float] | None:
        """:meth:`classify` on outputs already computed by :meth:`outputs`."""
        k = _best_category(y)
        return None if k is None else (k, float(y[k]))

    def train(self, x: np.ndarray, k: int) -> bool:
        """Learn that ``x`` belongs to category ``k`` (growing categories up to ``k``).

        Returns:
            True when ``x`` was already classified as ``k`` before this call.
        """
        raise NotImplementedError

    # -- state ------------------------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        """Learned state as numpy arrays and JSON-able scalars (no pickle)."""
        raise NotImplementedError

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict` output; afterwards the object behaves identically."""
        raise NotImplementedError

    # -- helpers ----------------------------------------------------------------------

    def _check_x(self, x: Any) -> np.ndarray:
        x = np.asarray(x, dtype=np.float64)
        if x.shape != (self.dim,):
            raise ValueError(f"expected a feature vector of shape ({self.dim},), "
                             f"got shape {x.shape}")
        if not np.isfinite(x).all():
            raise ValueError("feature vector contains NaN or infinity")
        return x

    @staticmethod
    def _check_k(k: Any) -> int:
        k = operator.index(k)
        if k < 0:
            raise ValueError(f"category index must be >= 0, got {k}")
        return k

    def _check_dim_state(self, state: dict[str, Any]) -> None:
        dim = int(state.get("dim", self.dim))
        if dim != self.dim:
            raise CheckpointError(f"{self.plugin_name} state has dim {dim}, "
                                  f"this categorizer has dim {self.dim}")


class AdaptiveNetwork(Categorizer):
    """The paper's adaptive network (modified RBF network), eqs. (8)-(11).

    Units ``j`` have centres ``m_j`` and one constant width ``sigma``; the distance is
    the chi-square divergence of eq. (14). Category ``k`` outputs
    ``y_k(x) = sum_j w_kj z_j(x)`` (eq. 9) with ``z_j`` from eq. (8).

    A training step with ``(x, k)`` first classifies ``x`` with the current weights,
    then modifies the network and then decays it:

    1. success (``classify(x)`` gives ``k``): ``w_kj += beta z_j(x)`` for the matching
       category ``k`` and every unit ``j`` (eq. 10; a unit has a weight to every
       category, and only row ``k`` changes);
       failure: a new unit centred on ``x`` with weight ``w0`` to ``k`` and 0 to the
       other categories. With ``cover`` > 0 (not in the paper) a success whose nearest
       unit of ``k`` (a unit whose largest weight is to ``k``) answers ``x`` below
       ``cover`` makes a unit too: a view of ``k`` that its units reach only weakly,
       won by ``k`` because nothing else is nearer, gets a unit of its own;
    2. ``w_kj *= alpha`` for every ``k`` and ``j`` (eq. 11), the new unit included.

    A unit is locally reactive: it answers 0 beyond ``reach`` widths (3: below
    exp(-4.5) = 0.011). Without a reach, an input far from every unit still gets a
    positive output of order exp(-40) from the nearest unit's category, and when that
    is its category it counts as a success (step 1) that adds nothing: the network
    never learns an object unlike everything it has seen.

    So a new unit holds ``alpha * w0`` (0.495) after its own step. The other order
    (decay, then update) multiplies every weight and every output by ``1/alpha`` and
    changes no classification (argmax is scale-free), so only output magnitudes
    depend on this choice.

    Weights are a ``(K, J)`` array and centres a ``(J, D)`` array, both grown by
    capacity doubling; a query costs one ``(J, D)`` chi-square and one ``(K, J)``
    matrix-vector product.

    Args:
        beta: learning rate of eq. (10).
        alpha: decay factor of eq. (11).
        w0: weight of a new unit to its category.
        sigma: width of every unit in eq. (8), in chi-square units.
        reach: a unit answers 0 farther than ``reach * sigma`` from its centre.
        max_units: capacity limit; when a new unit is needed and ``max_units`` exist,
            the unit with the smallest total weight ``sum_k w_kj`` (the most
            forgotten one, ties to the lowest index) is replaced. ``None``: unlimited,
            as in the paper.
        cover: the response (eq. 8) of a category's nearest own unit below which a
            success makes a unit as a failure does; 0, the paper's rule: never.
        dim: length of the feature vectors.
    """

    plugin_name: ClassVar[str] = "adaptive_network"
    params: ClassVar[dict[str, Param]] = {
        "beta": Param(float, 1.0, "learning rate beta of eq. (10)", low=0.0, high=1.0),
        "alpha": Param(float, 0.99, "decay factor alpha of eq. (11)", low=0.0, high=1.0,
                       low_open=True),
        "w0": Param(float, 0.5, "weight of a new unit to its category", low=0.0,
                    low_open=True),
        "sigma": Param(float, DEFAULT_SIGMA,
                       "width of a unit in eq. (8), in chi-square units (not in the paper)",
                       low=0.0, low_open=True),
        "reach": Param(float, 3.0, "a unit answers 0 farther than reach x sigma from its "
                       "centre (locally reactive units; not in the paper)", low=0.0,
                       low_open=True),
        "max_units": Param(int, None, "replace the least-weighted unit beyond this many "
                           "units (null: unlimited, as in the paper)", low=1, nullable=True),
        "cover": Param(float, 0.0, "a success still makes a unit when the category's "
                       "nearest own unit answers x below this (eq. 8); 0: a unit only on "
                       "failure, as in the paper", low=0.0, high=1.0),
    }

    def __init__(self, *, beta: float = 1.0, alpha: float = 0.99, w0: float = 0.5,
                 sigma: float = DEFAULT_SIGMA, reach: float = 3.0,
                 max_units: int | None = None, cover: float = 0.0, dim: int):
        super().__init__(dim=dim)
        self.beta = beta
        self.alpha = alpha
        self.w0 = w0
        self.sigma = sigma
        self.reach = reach
        self.max_units = max_units
        self.cover = cover
        self.check_params()
        self._n_updates = 0
        self._units = _RowStore(self.dim)
        # (category capacity, unit capacity); only [:K, :J] is meaningful
        self._weights = np.zeros((_INITIAL_CATEGORIES, self._units.capacity))

    # -- sizes ------------------------------------------------------------------------

    @property
    def n_units(self) -> int:
        """Number of local units J."""
        return self._units.n

    @property
    def n_updates(self) -> int:
        """Number of training steps so far (each decayed the weights once)."""
        return self._n_updates

    @property
    def centres(self) -> np.ndarray:
        """Unit centres ``m_j``, shape ``(J, dim)`` (read-only view)."""
        view = self._units.rows.view()
        view.flags.writeable = False
        return view

    @property
    def weights(self) -> np.ndarray:
        """Weights ``w_kj``, shape ``(K, J)`` (read-only view)."""
        view = self._live_weights().view()
        view.flags.writeable = False
        return view

    def _live_weights(self) -> np.ndarray:
        return self._weights[:self._n_categories, :self._units.n]

    def _grow_categories(self, n: int) -> None:
        self._resize_weights(n)

    def _resize_weights(self, n_categories: int) -> None:
        shape = (max(_capacity(n_categories, _INITIAL_CATEGORIES), self._weights.shape[0]),
                 max(self._units.capacity, self._weights.shape[1]))
        if shape != self._weights.shape:
            grown = np.zeros(shape)
            grown[:self._weights.shape[0], :self._weights.shape[1]] = self._weights
            self._weights = grown

    # -- recognition ------------------------------------------------------------------

    def responses(self, x: np.ndarray) -> np.ndarray:
        """Unit responses ``z_j(x)`` of eq. (8), shape ``(J,)``."""
        return self._responses(self._check_x(x))

    def _responses(self, x: np.ndarray) -> np.ndarray:
        return _unit_response(self._units.distances(x), self.sigma, self.reach)  # (14), (8)

    def outputs(self, x: np.ndarray) -> np.ndarray:
        return self._live_weights() @ self._responses(self._check_x(x))  # eq. (9)

    # -- learning ---------------------------------------------------------------------

    def train(self, x: np.ndarray, k: int) -> bool:
        """One training step with feature vector ``x`` of category ``k``.

        Classify, then eq. (10) or a new unit, then the decay of eq. (11) (see the
        class docstring). Categories up to ``k`` are created if missing.

        Returns:
            True on success (``x`` was already classified as ``k``).
        """
        x = self._check_x(x)
        k = self._check_k(k)
        self.ensure_categories(k + 1)
        z = self._responses(x)
        weights = self._live_weights()
        success = _best_category(weights @ z) == k  # eq. (9)
        if success and (self.cover <= 0.0 or self._own_cover(weights, z, k) >= self.cover):
            # eq. (10): w_kj <- w_kj + beta z_j(x), for the matching category only
            self._weights[k, :self._units.n] += self.beta * z
        else:
            self._add_unit(x, k)
        # eq. (11): w_kj <- alpha w_kj for all k, j, after every modification
        self._live_weights()[...] *= self.alpha
        self._n_updates += 1
        return success

    @staticmethod
    def _own_cover(weights: np.ndarray, z: np.ndarray, k: int) -> float:
        """The largest response ``z_j`` among the units whose largest weight is to ``k``."""
        own = (weights.argmax(axis=0) == k) & (weights[k] > 0)
        return float(z[own].max(initial=0.0))

    def _add_unit(self, x: np.ndarray, k: int) -> None:
        if self.max_units is not None and self._units.n >= self.max_units:
            j = int(np.argmin(self._live_weights().sum(axis=0)))  # the most forgotten unit
            self._units.replace(j, x)
        else:
            j = self._units.append(x)
            self._resize_weights(self._n_categories)
        self._weights[:, j] = 0.0
        self._weights[k, j] = self.w0

    # -- state ------------------------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        """``centres`` (J, D), ``weights`` (K, J), ``n_updates`` and ``dim``."""
        return {"dim": self.dim,
                "centres": self._units.rows.copy(),
                "weights": self._live_weights().copy(),
                "n_updates": self._n_updates}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self._check_dim_state(state)
        centres = np.array(state["centres"], dtype=np.float64)
        weights = np.array(state["weights"], dtype=np.float64)
        if centres.ndim != 2 or centres.shape[1] != self.dim:
            raise CheckpointError(f"adaptive_network centres have shape {centres.shape}, "
                                  f"expected (J, {self.dim})")
        if weights.ndim != 2 or weights.shape[1] != centres.shape[0]:
            raise CheckpointError(f"adaptive_network weights have shape {weights.shape}, "
                                  f"expected (K, {centres.shape[0]})")
        if self.max_units is not None and centres.shape[0] > self.max_units:
            raise CheckpointError(f"adaptive_network state has {centres.shape[0]} units, "
                                  f"more than max_units={self.max_units}")
        if not (np.isfinite(centres).all() and np.isfinite(weights).all()):
            raise CheckpointError("adaptive_network state contains NaN or infinity")
        n_categories, n_units = weights.shape
        self._units = _RowStore(self.dim, centres)
        self._weights = np.zeros((_capacity(n_categories, _INITIAL_CATEGORIES),
                                  self._units.capacity))
        self._weights[:n_categories, :n_units] = weights
        self._n_categories = n_categories
        self._n_updates = int(state.get("n_updates", 0))


class NearestNeighbour(Categorizer):
    """Nearest-neighbour categoriser: the baseline the paper argues against (section 2.4).

    Every training example is stored with its category. Category ``k`` outputs
    ``exp(-1/2 (d_k/sigma)^2)``, where ``d_k`` is the chi-square distance (eq. 14) from
    ``x`` to the nearest stored example of ``k`` (0 when ``k`` has none): the response
    of eq. (8) for one unit of weight 1, so outputs lie in [0, 1]. A single
    mislabelled example decides everything around it, which is why the paper calls
    it less tolerant to noise than the adaptive network.

    Args:
        sigma: width of the similarity, in chi-square units.
        dim: length of the feature vectors.
    """

    plugin_name: ClassVar[str] = "nearest_neighbour"
    params: ClassVar[dict[str, Param]] = {
        "sigma": Param(float, DEFAULT_SIGMA, "width of the similarity exp(-1/2 (d/sigma)^2)",
                       low=0.0, low_open=True),
    }

    def __init__(self, *, sigma: float = DEFAULT_SIGMA, dim: int):
        super().__init__(dim=dim)
        self.sigma = sigma
        self.check_params()
        self._examples = _RowStore(self.dim)
        self._categories = np.zeros(self._examples.capacity, dtype=np.int64)

    @property
    def n_units(self) -> int:
        """Number of stored examples."""
        return self._examples.n

    @property
    def examples(self) -> np.ndarray:
        """Stored examples, shape ``(N, dim)`` (read-only view)."""
        view = self._examples.rows.view()
        view.flags.writeable = False
        return view

    @property
    def example_categories(self) -> np.ndarray:
        """Category of each stored example, shape ``(N,)`` (read-only view)."""
        view = self._categories[:self._examples.n].view()
        view.flags.writeable = False
        return view

    def outputs(self, x: np.ndarray) -> np.ndarray:
        d = self._examples.distances(self._check_x(x))  # eq. (14)
        nearest = np.full(self._n_categories, np.inf)
        np.minimum.at(nearest, self._categories[:self._examples.n], d)
        return _unit_response(nearest, self.sigma)  # exp(-inf) = 0 for empty categories

    def train(self, x: np.ndarray, k: int) -> bool:
        """Store ``(x, k)``; returns True when ``x`` was already classified as ``k``."""
        x = self._check_x(x)
        k = self._check_k(k)
        self.ensure_categories(k + 1)
        best = self.classify(x)
        j = self._examples.append(x)
        if self._examples.capacity > self._categories.shape[0]:
            categories = np.zeros(self._examples.capacity, dtype=np.int64)
            categories[:j] = self._categories[:j]
            self._categories = categories
        self._categories[j] = k
        return best is not None and best[0] == k

    def state_dict(self) -> dict[str, Any]:
        """``examples`` (N, D), ``categories`` (N,), ``n_categories`` and ``dim``."""
        return {"dim": self.dim,
                "examples": self._examples.rows.copy(),
                "categories": self._categories[:self._examples.n].copy(),
                "n_categories": self._n_categories}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self._check_dim_state(state)
        examples = np.array(state["examples"], dtype=np.float64)
        categories = np.array(state["categories"], dtype=np.int64)
        n_categories = int(state["n_categories"])
        if examples.ndim != 2 or examples.shape[1] != self.dim:
            raise CheckpointError(f"nearest_neighbour examples have shape {examples.shape}, "
                                  f"expected (N, {self.dim})")
        if categories.shape != (examples.shape[0],):
            raise CheckpointError(f"nearest_neighbour categories have shape "
                                  f"{categories.shape}, expected ({examples.shape[0]},)")
        if categories.size and (categories.min() < 0 or categories.max() >= n_categories):
            raise CheckpointError("nearest_neighbour categories out of range "
                                  f"[0, {n_categories})")
        if not np.isfinite(examples).all():
            raise CheckpointError("nearest_neighbour examples contain NaN or infinity")
        self._examples = _RowStore(self.dim, examples)
        self._categories = np.zeros(self._examples.capacity, dtype=np.int64)
        self._categories[:categories.size] = categories
        self._n_categories = n_categories
