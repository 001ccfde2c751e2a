"""Compiled loop forms of the kernels that reduce over obstacles or vehicles.

The per-vehicle equations are the dual-use kernels of :mod:`formnav.control`,
:mod:`formnav.formation`, :mod:`formnav.limitcycle`, … compiled on scalars
(:mod:`formnav.fast.jit`).  What remains here are the reductions that numpy
writes with fancy indexing: the exact ellipse distance and hindering tests of
:mod:`formnav.behaviour` over one ellipse at a time, and the inter-vehicle
penalty of Eq. (23) over neighbours (dense, or a sorted uniform grid above
``DENSE_MAX_N`` vehicles).  Each is tested against its numpy original.
"""

from __future__ import annotations

import numpy as np

from formnav.behaviour import HALF_PI, NEWTON_ITERATIONS
from formnav.fast.jit import njit, register_kernels
from formnav.penalty import COMBINE_PRODUCT, DENSE_MAX_N, SCOPE_FRONT, penalty_factor

register_kernels()


@njit
def to_normalised(
    px: float, py: float, cx: float, cy: float, a: float, b: float, om: float
) -> tuple[float, float]:
    """:func:`formnav.behaviour.to_normalised` for one point and one ellipse."""
    dx, dy = px - cx, py - cy
    c, s = np.cos(om), np.sin(om)
    return (c * dx + s * dy) / a, (-s * dx + c * dy) / b


@njit
def segment_depths(
    x0: float, y0: float, x1: float, y1: float, e: np.ndarray, grow: float
) -> tuple[float, float]:
    """:func:`formnav.behaviour._segment_depths` against ellipse ``e`` enlarged by ``grow``."""
    u0, w0 = to_normalised(x0, y0, e[0], e[1], e[2] + grow, e[3] + grow, e[4])
    u1, w1 = to_normalised(x1, y1, e[0], e[1], e[2] + grow, e[3] + grow, e[4])
    du, dw = u1 - u0, w1 - w0
    len2 = du * du + dw * dw
    t = -(u0 * du + w0 * dw) / len2 if len2 > 0.0 else 0.0
    t = min(max(t, 0.0), 1.0)
    cu, cw = u0 + t * du, w0 + t * dw
    return u0 * u0 + w0 * w0, cu * cu + cw * cw


@njit
def way_blocked(x0: float, y0: float, x1: float, y1: float, e: np.ndarray, grow: float) -> bool:
    """:func:`formnav.behaviour.way_blocked` for one ellipse enlarged by ``grow``."""
    start, deepest = segment_depths(x0, y0, x1, y1, e, grow)
    if start > 1.0:
        return deepest <= 1.0
    return deepest < start


@njit
def _newton_distance(px: float, py: float, a: float, b: float, t: float) -> float:
    for _ in range(NEWTON_ITERATIONS):
        ct, st = np.cos(t), np.sin(t)
        f = (a * a - b * b) * st * ct - px * a * st + py * b * ct
        df = (a * a - b * b) * (ct * ct - st * st) - px * a * ct - py * b * st
        t = min(max(t - f / (df if abs(df) > 1e-300 else 1e-300), 0.0), HALF_PI)
    return float(np.hypot(px - a * np.cos(t), py - b * np.sin(t)))


@njit
def ellipse_signed_distance(x: float, y: float, e: np.ndarray, axis_starts: bool) -> float:
    """:func:`formnav.behaviour.ellipse_signed_distance` of one point to one ellipse.

    ``axis_starts`` adds the two axis starts of the Newton search, as the numpy
    version does for every ellipse of a call as soon as one of them contains the point.
    """
    a, b = e[2], e[3]
    u, w = to_normalised(x, y, e[0], e[1], a, b, e[4])
    px, py = abs(u * a), abs(w * b)
    inside = u * u + w * w <= 1.0
    dist = _newton_distance(px, py, a, b, np.arctan2(a * py, b * px))
    if axis_starts:
        dist = min(dist, _newton_distance(px, py, a, b, 0.0))
        dist = min(dist, _newton_distance(px, py, a, b, HALF_PI))
    return -dist if inside else dist


@njit
def boundary_distances(
    x: float, y: float, obs: np.ndarray, n_obs: int, detect_range: float, out: np.ndarray
) -> None:
    """:func:`formnav.avoidance._boundary_distance` into ``out[:n_obs]``."""
    any_inside = False
    for k in range(n_obs):
        lower = np.hypot(x - obs[k, 0], y - obs[k, 1]) - max(obs[k, 2], obs[k, 3])
        out[k] = lower
        if lower <= detect_range:
            u, w = to_normalised(x, y, obs[k, 0], obs[k, 1], obs[k, 2], obs[k, 3], obs[k, 4])
            if u * u + w * w <= 1.0:
                any_inside = True
    for k in range(n_obs):
        if out[k] <= detect_range:
            out[k] = max(ellipse_signed_distance(x, y, obs[k], any_inside), 0.0)
        else:
            out[k] = np.inf


@njit
def select_obstacle(
    x: float,
    y: float,
    gx: float,
    gy: float,
    obs: np.ndarray,
    n_obs: int,
    dist: np.ndarray,
    detect_range: float,
    enlargement: float,
) -> int:
    """:func:`formnav.behaviour.select_obstacle`: closest detected hindering obstacle or −1."""
    best, best_d = -1, np.inf
    for k in range(n_obs):
        if dist[k] <= detect_range and way_blocked(x, y, gx, gy, obs[k], enlargement):
            if dist[k] < best_d:
                best, best_d = k, dist[k]
    return best


@njit
def _pair(
    x: np.ndarray,
    y: np.ndarray,
    theta: np.ndarray,
    r_int: np.ndarray,
    i: int,
    j: int,
    r_ext: float,
    scope: int,
    product: bool,
    psi: np.ndarray,
    nearest: np.ndarray,
) -> None:
    dx, dy = x[j] - x[i], y[j] - y[i]
    d = np.hypot(dx, dy)
    f = penalty_factor(d, r_int[i], r_ext)
    if scope == SCOPE_FRONT and not dx * np.cos(theta[i]) + dy * np.sin(theta[i]) > 0.0:
        f = 1.0
    if d < r_ext and d < nearest[i]:
        nearest[i] = d
    if product:
        psi[i] *= f
    elif f < psi[i]:
        psi[i] = f


@njit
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
    """:func:`formnav.penalty.inter_vehicle_penalty` of one fleet ``(N,)`` into ``psi, nearest``.

    Up to ``DENSE_MAX_N`` vehicles every pair is visited; above, the vehicles are
    sorted by the key of their ``R_ext`` grid cell (``O(N log N)``) and each one
    visits the 3 × 3 cells around its own, so only pairs closer than ``R_ext``
    (whose factor may differ from 1) are formed.  ``keys``/``order`` are ``(N,)``
    work arrays.
    """
    n = x.shape[0]
    product = combine == COMBINE_PRODUCT
    for i in range(n):
        psi[i] = 1.0
        nearest[i] = np.inf
    if n < 2:
        return
    if n <= DENSE_MAX_N:
        for i in range(n):
            for j in range(n):
                if i != j:
                    _pair(x, y, theta, r_int, i, j, r_ext, scope, product, psi, nearest)
        return
    x_min, y_min, y_max = x.min(), y.min(), y.max()
    rows = int((y_max - y_min) / r_ext) + 3
    for i in range(n):
        cx = int((x[i] - x_min) / r_ext) + 1
        cy = int((y[i] - y_min) / r_ext) + 1
        keys[i] = cx * rows + cy
    order[:] = np.argsort(keys, kind="mergesort")
    sorted_keys = keys[order]
    for i in range(n):
        cx = int((x[i] - x_min) / r_ext) + 1
        cy = int((y[i] - y_min) / r_ext) + 1
        for ddx in range(-1, 2):
            lo = np.searchsorted(sorted_keys, (cx + ddx) * rows + cy - 1, side="left")
            hi = np.searchsorted(sorted_keys, (cx + ddx) * rows + cy + 1, side="right")
            for p in range(lo, hi):
                j = order[p]
                if j != i:
                    _pair(x, y, theta, r_int, i, j, r_ext, scope, product, psi, nearest)
