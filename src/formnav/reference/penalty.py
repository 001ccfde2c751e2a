"""Vectorised Eq. (23) reduction (dense matrix or scipy k-d tree): the test oracle.

:func:`inter_vehicle_penalty` here is the numpy form the loop form of
:mod:`formnav.model.penalty` (which both engines run) is checked against.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from formnav._typing import FloatArray
from formnav.model.penalty import (
    COMBINE_MIN,
    COMBINE_PRODUCT,
    DENSE_MAX_N,
    SCOPE_ALL,
    SCOPE_FRONT,
    penalty_factor,
)


def _pair_factors(
    x: FloatArray,
    y: FloatArray,
    theta: FloatArray,
    i: np.ndarray,
    j: np.ndarray,
    r_int: FloatArray,
    r_ext: float,
    scope: int,
) -> tuple[FloatArray, FloatArray]:
    """ψ_i^j for directed pairs (i, j) of one batch member, and d_ij."""
    dx, dy = x[j] - x[i], y[j] - y[i]
    d = np.sqrt(dx * dx + dy * dy)  # as the loop form computes it (no overflow in range)
    psi = penalty_factor(d, r_int[i], r_ext)
    if scope == SCOPE_FRONT:
        ahead = dx * np.cos(theta[i]) + dy * np.sin(theta[i]) > 0.0
        psi = np.where(ahead, psi, 1.0)
    return psi, d


def inter_vehicle_penalty(
    x: FloatArray,
    y: FloatArray,
    theta: FloatArray,
    r_int: FloatArray,
    r_ext: float,
    combine: int = COMBINE_MIN,
    scope: int = SCOPE_ALL,
) -> tuple[FloatArray, FloatArray]:
    r"""Penalty factor of every vehicle -- Eq. (23) in [P1]: ``v̄_i = ψ_i v_i``.

    .. math:: \psi_i = \min_{j \ne i} \psi_i^j \quad(\text{or } \prod_{j\ne i}\psi_i^j)

    ``scope = SCOPE_FRONT`` counts only vehicles ahead of i
    (``(p_j − p_i)·(cos θ_i, sin θ_i) > 0``).

    Parameters
    ----------
    x, y, theta : (B, N) float arrays
        Poses at ``t_k``.
    r_int : (B, N) float array
        ``R_int,i`` of each vehicle [m].
    r_ext : float
        ``R_ext`` [m], larger than every ``R_int``.
    combine, scope : int
        ``COMBINE_MIN``/``COMBINE_PRODUCT``; ``SCOPE_ALL``/``SCOPE_FRONT``.

    Returns
    -------
    tuple of (B, N) float arrays
        ``(psi, nearest)``: the factor in ``[0, 1]`` and the distance to the
        nearest other vehicle within ``R_ext`` (``inf`` if none).

    """
    b_size, n = x.shape
    psi = np.ones((b_size, n))
    nearest = np.full((b_size, n), np.inf)
    if n < 2:
        return psi, nearest
    for b in range(b_size):
        if n <= DENSE_MAX_N:
            ii, jj = np.nonzero(~np.eye(n, dtype=bool))
        else:
            pairs = cKDTree(np.column_stack((x[b], y[b]))).query_pairs(r_ext, output_type="ndarray")
            ii = np.concatenate((pairs[:, 0], pairs[:, 1]))
            jj = np.concatenate((pairs[:, 1], pairs[:, 0]))
        f, d = _pair_factors(x[b], y[b], theta[b], ii, jj, r_int[b], r_ext, scope)
        close = d < r_ext
        np.minimum.at(nearest[b], ii[close], d[close])
        if combine == COMBINE_PRODUCT:
            np.multiply.at(psi[b], ii, f)
        else:
            np.minimum.at(psi[b], ii, f)
    return psi, nearest
