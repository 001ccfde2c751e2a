r"""Inter-vehicle penalty on velocities -- Eqs. (22)-(23) in [P1] (SPEC §7.3).

Each vehicle i scales its speed by ``ψ_i = min_j ψ_i^j`` (or the product, an
option), where ``ψ_i^j`` uses vehicle i's own ``R_int,i`` and the common
``R_ext``.  Distances are between rear-axle reference points.  Only pairs
closer than ``R_ext`` matter (ψ = 1 beyond), so the neighbour search uses a
k-d tree (:class:`scipy.spatial.cKDTree`) for large fleets: its cost grows as
``O(N log N)``, not ``O(N²)``.  Small fleets use a dense distance matrix, which
is faster there; both give identical values.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from formnav._kern import asf, kernel
from formnav._typing import ArrayOrFloat, FloatArray

#: Fleets up to this size use the dense O(N²) distance matrix.
DENSE_MAX_N = 48

COMBINE_MIN, COMBINE_PRODUCT = 0, 1
SCOPE_ALL, SCOPE_FRONT = 0, 1


@kernel
def penalty_factor(d: ArrayOrFloat, r_int: ArrayOrFloat, r_ext: ArrayOrFloat) -> FloatArray:
    r"""Velocity penalty of vehicle i w.r.t. vehicle j -- Eq. (22) in [P1].

    .. math::
        \psi_i^j = \begin{cases} 1 & d_{ij} \ge R_{ext}\\
        (d_{ij} - R_{int,i})/(R_{ext} - R_{int,i}) & R_{int,i} < d_{ij} < R_{ext}\\
        0 & d_{ij} \le R_{int,i}\end{cases}

    using vehicle *i*'s own ``R_int`` (SPEC §7.3 index resolution); continuous
    and piecewise linear.

    Examples
    --------
    >>> [float(penalty_factor(d, 2.0, 2.7)) for d in (1.0, 2.35, 3.0)]
    [0.0, 0.5, 1.0]
    """
    ratio = (asf(d) - r_int) / (r_ext - r_int)
    return asf(np.minimum(np.maximum(ratio, 0.0), 1.0))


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
    d = np.hypot(dx, dy)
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

    Examples
    --------
    Two vehicles 2.1 m apart with R_int 2.2 and 2.0: only the first stops (SPEC C14).

    >>> x = np.array([[0.0, 2.1]]); z = np.zeros((1, 2))
    >>> psi, near = inter_vehicle_penalty(x, z, z, np.array([[2.2, 2.0]]), 2.7)
    >>> psi.round(6).tolist(), near.round(6).tolist()
    ([[0.0, 0.142857]], [[2.1, 2.1]])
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
