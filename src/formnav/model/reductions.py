"""Compiled loop forms of the kernels that reduce over obstacles or vehicles.

The per-vehicle equations are the dual-use kernels of :mod:`formnav.model.control`,
:mod:`formnav.model.formation`, :mod:`formnav.model.limitcycle`, … compiled on scalars
(:mod:`formnav.sim.jit`).  What remains here are the reductions that numpy
writes with fancy indexing: the exact ellipse distance and hindering tests of
:mod:`formnav.behaviour.rules` over one ellipse at a time, and the inter-vehicle
penalty of Eq. (23) over neighbours (dense, or a sorted uniform grid above
``DENSE_MAX_N`` vehicles).  Each is tested against its numpy original.
"""

from __future__ import annotations

import numpy as np

from formnav._jit import jit
from formnav.behaviour.rules import HALF_PI, NEWTON_ITERATIONS
from formnav.model.penalty import COMBINE_PRODUCT, DENSE_MAX_N, SCOPE_FRONT, penalty_factor


@jit(inline=True)
def row5(arr: np.ndarray, k: int) -> tuple[float, float, float, float, float]:
    """Row ``k`` of an ``(K, ≥5)`` ellipse array as a tuple ``(cx, cy, a, b, Ω)``."""
    return arr[k, 0], arr[k, 1], arr[k, 2], arr[k, 3], arr[k, 4]


@jit(inline=True)
def to_normalised(
    px: float, py: float, cx: float, cy: float, a: float, b: float, om: float
) -> tuple[float, float]:
    """:func:`formnav.behaviour.rules.to_normalised` for one point and one ellipse."""
    dx, dy = px - cx, py - cy
    c, s = np.cos(om), np.sin(om)
    return (c * dx + s * dy) / a, (-s * dx + c * dy) / b


@jit(inline=True)
def segment_depths(
    x0: float,
    y0: float,
    x1: float,
    y1: float,
    e: tuple[float, float, float, float, float],
    grow: float,
) -> tuple[float, float]:
    """:func:`formnav.behaviour.rules._segment_depths` against ellipse ``e`` enlarged by ``grow``."""
    cx, cy, a, b, om = e
    return segment_depths_cs(x0, y0, x1, y1, cx, cy, a + grow, b + grow, np.cos(om), np.sin(om))


@jit(inline=True)
def segment_depths_cs(
    x0: float, y0: float, x1: float, y1: float, cx: float, cy: float, a: float, b: float,
    c: float, s: float,
) -> tuple[float, float]:  # fmt: skip
    """:func:`segment_depths` with the ellipse's ``cos Ω, sin Ω`` given (computed once)."""
    u0, w0 = ((x0 - cx) * c + (y0 - cy) * s) / a, (-(x0 - cx) * s + (y0 - cy) * c) / b
    u1, w1 = ((x1 - cx) * c + (y1 - cy) * s) / a, (-(x1 - cx) * s + (y1 - cy) * c) / b
    du, dw = u1 - u0, w1 - w0
    len2 = du * du + dw * dw
    t = -(u0 * du + w0 * dw) / len2 if len2 > 0.0 else 0.0
    t = min(max(t, 0.0), 1.0)
    cu, cw = u0 + t * du, w0 + t * dw
    return u0 * u0 + w0 * w0, cu * cu + cw * cw


@jit(inline=True)
def way_blocked(
    x0: float,
    y0: float,
    x1: float,
    y1: float,
    e: tuple[float, float, float, float, float],
    grow: float,
) -> bool:
    """:func:`formnav.behaviour.rules.way_blocked` for one ellipse ``(cx, cy, a, b, Ω)`` + ``grow``."""
    start, deepest = segment_depths(x0, y0, x1, y1, e, grow)
    return blocked(start, deepest)


@jit(inline=True)
def blocked(start: float, deepest: float) -> bool:
    """The rule of :func:`formnav.behaviour.rules.way_blocked` on the two squared normalised radii.

    From outside the ellipse the segment meets it; from inside, it goes deeper.
    """
    if start > 1.0:
        return deepest <= 1.0
    return deepest < start


@jit(inline=True)
def _newton_distance(px: float, py: float, a: float, b: float, t: float) -> float:
    for _ in range(NEWTON_ITERATIONS):
        ct, st = np.cos(t), np.sin(t)
        f = (a * a - b * b) * st * ct - px * a * st + py * b * ct
        df = (a * a - b * b) * (ct * ct - st * st) - px * a * ct - py * b * st
        t = min(max(t - f / (df if abs(df) > 1e-300 else 1e-300), 0.0), HALF_PI)
    return float(np.hypot(px - a * np.cos(t), py - b * np.sin(t)))


@jit(inline=True)
def ellipse_signed_distance(
    x: float, y: float, e: tuple[float, float, float, float, float], axis_starts: bool
) -> float:
    """:func:`formnav.behaviour.rules.ellipse_signed_distance` of one point to one ellipse.

    ``axis_starts`` adds the two axis starts of the Newton search, as the numpy
    version does for every ellipse of a call as soon as one of them contains the point.
    """
    cx, cy, a, b, om = e
    u, w = to_normalised(x, y, cx, cy, a, b, om)
    px, py = abs(u * a), abs(w * b)
    inside = u * u + w * w <= 1.0
    dist = _newton_distance(px, py, a, b, np.arctan2(a * py, b * px))
    if axis_starts:
        dist = min(dist, _newton_distance(px, py, a, b, 0.0))
        dist = min(dist, _newton_distance(px, py, a, b, HALF_PI))
    return -dist if inside else dist


@jit(inline=True)
def select_obstacle(
    x: float,
    y: float,
    gx: float,
    gy: float,
    obs: np.ndarray,
    n_obs: int,
    detect_range: float,
    enlargement: float,
    near: np.ndarray,
    dist: np.ndarray,
) -> int:
    """Obstacle to avoid, or −1: :func:`formnav.behaviour.rules.select_obstacle`, less work.

    The same result as on the distances of :func:`formnav.behaviour.selection._boundary_distance`.

    Among the obstacles whose boundary is within ``detect_range`` (``≤``) and whose
    ellipse enlarged by ``enlargement`` hinders [leader, goal], the closest (ties: the
    lowest index).  The exact (Newton) distance is computed only where it can change
    the answer: ``|p − c| − max(a, b)`` and ``|p − c| − min(a, b)`` bound it, so an
    obstacle surely out of range is skipped, and a single candidate surely in range
    needs no distance at all.  ``near``/``dist`` are ``(K,)`` work arrays.
    """
    any_inside = False
    n_cand = 0
    sure = True
    for k in range(n_obs):
        dx, dy = x - obs[k, 0], y - obs[k, 1]
        reach = detect_range + max(obs[k, 2], obs[k, 3])
        if dx * dx + dy * dy > reach * reach * (1.0 + SLACK):
            continue  # surely beyond the detection range
        r = np.hypot(dx, dy)
        if r - max(obs[k, 2], obs[k, 3]) > detect_range:
            continue
        c, s = np.cos(obs[k, 4]), np.sin(obs[k, 4])
        a, b = obs[k, 2], obs[k, 3]
        u, w = (dx * c + dy * s) / a, (-dx * s + dy * c) / b
        if u * u + w * w <= 1.0:
            any_inside = True
        start, deepest = segment_depths_cs(
            x, y, gx, gy, obs[k, 0], obs[k, 1], a + enlargement, b + enlargement, c, s
        )
        if blocked(start, deepest):
            near[n_cand] = k
            n_cand += 1
            sure = sure and r - min(obs[k, 2], obs[k, 3]) <= detect_range
    if n_cand == 0:
        return -1
    if n_cand == 1 and sure:
        return int(near[0])
    best, best_d = -1, np.inf
    for c in range(n_cand):
        k = int(near[c])
        d = max(ellipse_signed_distance(x, y, row5(obs, k), any_inside), 0.0)
        if d <= detect_range and d < best_d:
            best, best_d = k, d
        dist[c] = d
    return best


#: Relative slack of the squared-distance pre-tests: a pair within it of the threshold
#: takes the exact test, so the shortcut never changes a result.
SLACK = 1e-9


@jit(inline=True)
def pair_factors(
    dx: float,
    dy: float,
    th_i: float,
    th_j: float,
    r_i: float,
    r_j: float,
    r_ext: float,
    front: bool,
) -> tuple[float, float, float]:
    """``(ψ_i^j, ψ_j^i, d_ij)`` of one pair (Eq. (22)); ``(1, 1, inf)`` beyond ``R_ext``.

    ``(dx, dy) = p_j − p_i``.  The squared pre-test skips the square root for far pairs.
    """
    if dx * dx + dy * dy > r_ext * r_ext * (1.0 + SLACK):
        return 1.0, 1.0, np.inf
    d = np.hypot(dx, dy)
    f_i = float(penalty_factor(d, r_i, r_ext))
    f_j = float(penalty_factor(d, r_j, r_ext))
    if front:
        if not dx * np.cos(th_i) + dy * np.sin(th_i) > 0.0:
            f_i = 1.0
        if not -dx * np.cos(th_j) - dy * np.sin(th_j) > 0.0:
            f_j = 1.0
    return f_i, f_j, d


@jit
def inter_vehicle_penalty(
    x: np.ndarray,
    y: np.ndarray,
    theta: np.ndarray,
    r_int: np.ndarray,
    r_ext: float,
    combine: int,
    scope: int,
    psi: np.ndarray,
    nearest: np.ndarray,
    keys: np.ndarray,
    order: np.ndarray,
) -> None:
    """:func:`formnav.model.penalty.inter_vehicle_penalty` of one fleet ``(N,)`` into ``psi, nearest``.

    Up to ``DENSE_MAX_N`` vehicles every pair is visited; above, the vehicles are
    sorted by the key of their ``R_ext`` grid cell (``O(N log N)``) and each one
    visits the 3 × 3 cells around its own, so only pairs closer than ``R_ext``
    (whose factor may differ from 1) are formed.  ``keys``/``order`` are ``(N,)``
    work arrays.
    """
    n = x.shape[0]
    product = combine == COMBINE_PRODUCT
    front = scope == SCOPE_FRONT
    for i in range(n):
        psi[i] = 1.0
        nearest[i] = np.inf
    if n < 2:
        return
    if n <= DENSE_MAX_N:
        for i in range(n):
            for j in range(i + 1, n):
                f_i, f_j, d = pair_factors(
                    x[j] - x[i], y[j] - y[i], theta[i], theta[j], r_int[i], r_int[j], r_ext, front
                )
                if d < np.inf:
                    if d < r_ext:
                        nearest[i] = min(nearest[i], d)
                        nearest[j] = min(nearest[j], d)
                    if product:
                        psi[i] *= f_i
                        psi[j] *= f_j
                    else:
                        psi[i] = min(psi[i], f_i)
                        psi[j] = min(psi[j], f_j)
        return
    # Grid of R_ext cells: keys of the vehicles' cells, sorted by an insertion sort of the
    # previous step's order (vehicles move little per step, so the order is nearly sorted and
    # the sort O(N) in practice; O(N log N) for the searches below).
    x_min, y_min, y_max = x.min(), y.min(), y.max()
    rows = int((y_max - y_min) / r_ext) + 3
    for i in range(n):
        keys[i] = (int((x[i] - x_min) / r_ext) + 1) * rows + int((y[i] - y_min) / r_ext) + 1
    valid = True  # the work array holds the previous order (a permutation), or is reset
    total = 0
    for p in range(n):
        valid = valid and 0 <= order[p] < n
        total += order[p] - p
    if not valid or total != 0:
        for i in range(n):
            order[i] = i
    for p in range(1, n):
        o = order[p]
        key = keys[o]
        q = p - 1
        while q >= 0 and keys[order[q]] > key:
            order[q + 1] = order[q]
            q -= 1
        order[q + 1] = o
    for i in range(n):
        for ddx in range(-1, 2):
            first = keys[i] + ddx * rows - 1
            lo, hi = 0, n  # binary search: first position whose key is >= first
            while lo < hi:
                mid = (lo + hi) // 2
                if keys[order[mid]] < first:
                    lo = mid + 1
                else:
                    hi = mid
            p = lo
            while p < n and keys[order[p]] <= first + 2:
                j = order[p]
                if j > i:
                    f_i, f_j, d = pair_factors(
                        x[j] - x[i], y[j] - y[i], theta[i], theta[j], r_int[i], r_int[j], r_ext,
                        front,
                    )  # fmt: skip
                    if d < np.inf:
                        if d < r_ext:
                            nearest[i] = min(nearest[i], d)
                            nearest[j] = min(nearest[j], d)
                        if product:
                            psi[i] *= f_i
                            psi[j] *= f_j
                        else:
                            psi[i] = min(psi[i], f_i)
                            psi[j] = min(psi[j], f_j)
                p += 1
