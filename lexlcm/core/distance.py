"""The chi-square divergence of eq. (14), the distance of both adaptive networks.

Plain numpy (no opencv), so that the categorisers need not load the perception.
"""

from __future__ import annotations

import numpy as np

__all__ = ["chi_square", "chi_square_to_many"]


def chi_square(a: np.ndarray, b: np.ndarray) -> float:
    """Chi-square divergence of two feature vectors, eq. (14).

    ``d(a, b) = sum_i (a_i - b_i)^2 / (a_i + b_i)``; bins where ``a_i + b_i == 0``
    contribute 0. For two normalised histograms it lies in ``[0, 2]``: 0 for
    identical ones, 2 for ones with disjoint support.

    Args:
        a: feature vector, shape ``(D,)``.
        b: feature vector, shape ``(D,)``.

    Returns:
        The divergence (symmetric in ``a`` and ``b``).

    Raises:
        ValueError: if the shapes differ or are not 1-D.
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.ndim != 1 or a.shape != b.shape:
        raise ValueError(f"chi_square needs two vectors of the same length, got shapes "
                         f"{a.shape} and {b.shape}")
    total = a + b
    diff2 = (a - b) ** 2
    return float(np.sum(np.divide(diff2, total, out=np.zeros_like(total), where=total != 0)))


def chi_square_to_many(x: np.ndarray, centres: np.ndarray,
                        centre_sums: np.ndarray | None = None) -> np.ndarray:
    """Eq. (14) from one vector to many: ``d_j = sum_i (x_i - m_ji)^2 / (x_i + m_ji)``.

    Bins where ``x_i + m_ji == 0`` contribute 0 (both empty for histograms).

    Given the row sums of ``centres``, bins where ``x_i == 0`` are not visited: there
    the term is ``m_ji^2 / m_ji = m_ji``, so together they add ``sum_j - sum_{i in S}
    m_ji`` with ``S`` the support of ``x``. A UV histogram of one object fills a few
    of its 256 bins, so this is several times faster than the dense sum; the result
    differs from it only by rounding (about 1e-16 absolute).

    Args:
        x: the query, shape ``(D,)``.
        centres: the vectors to compare with, shape ``(J, D)``.
        centre_sums: ``centres.sum(axis=1)``, or None for the dense computation.

    Returns:
        ``(J,)`` float64 distances.
    """
    x = np.asarray(x, dtype=np.float64)
    centres = np.asarray(centres, dtype=np.float64)
    if x.ndim != 1 or centres.ndim != 2 or centres.shape[1] != x.shape[0]:
        raise ValueError(f"chi_square_to_many needs x of shape (D,) and centres of shape "
                         f"(J, D), got {x.shape} and {centres.shape}")
    support = None
    if centre_sums is not None:
        support = np.flatnonzero(x)
        if 2 * support.size > x.size:  # dense enough: the gather would not pay
            support = None
    if support is not None:
        x_s = x[support]
        c_s = centres[:, support]
        rest = centre_sums - c_s.sum(axis=1)  # the terms of the bins where x_i == 0
    else:
        x_s, c_s, rest = x, centres, 0.0
    den = c_s + x_s
    diff = c_s - x_s
    np.multiply(diff, diff, out=diff)
    den[den == 0.0] = np.inf  # a finite numerator over inf contributes exactly 0
    np.divide(diff, den, out=diff)
    return diff.sum(axis=1) + rest
