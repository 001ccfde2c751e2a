"""Planar geometry helpers shared by the kernels.

All functions are pure and broadcast over any leading axes.
"""

from __future__ import annotations

import numpy as np

from formnav._jit import jit
from formnav._kern import asf, kernel, wrap_angle
from formnav._typing import ArrayOrFloat, FloatArray

X, Y, THETA = 0, 1, 2


@kernel
def wrap_to_pi(angle: ArrayOrFloat) -> FloatArray:
    """Wrap angles into ``(-π, π]``.

    Parameters
    ----------
    angle : (...) float array
        Angles [rad].

    Returns
    -------
    (...) float array
        ``angle`` wrapped into ``(-π, π]``.

    Examples
    --------
    >>> import numpy as np
    >>> float(wrap_to_pi(3 * np.pi / 2))
    -1.5707963267948966
    >>> float(wrap_to_pi(-np.pi))
    3.141592653589793
    """
    return asf(wrap_angle(angle))


@kernel
def norm(dx: ArrayOrFloat, dy: ArrayOrFloat) -> FloatArray:
    """Euclidean norm ``√(dx² + dy²)`` of planar vectors.

    The square root of the sum of squares, not ``np.hypot``: scenario coordinates are
    bounded (``|x|, |y| ≤ 1e7`` m), so the squares cannot overflow, and in compiled code
    this costs a seventh of ``hypot``'s library call (3 ns against 21 ns on the project's
    machine), which the time loop pays several times per vehicle and step.  The two
    agree to rounding; below about 1e-154 m the squares underflow and the norm is 0
    where ``hypot`` is not (no distance the simulation acts on is that small).

    Parameters
    ----------
    dx, dy : (...) float arrays
        Components [m] (or any unit), broadcast together.

    Returns
    -------
    (...) float array
        The norms.

    Examples
    --------
    >>> float(norm(3.0, -4.0))
    5.0
    """
    return asf(np.sqrt(dx * dx + dy * dy))


#: Newton iterations of :func:`ellipse_signed_distance` (quadratic convergence).
NEWTON_ITERATIONS = 12
HALF_PI = 0.5 * np.pi


def to_normalised(
    px: ArrayOrFloat, py: ArrayOrFloat, ellipse: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Coordinates ``(u, w) = (x'/a, y'/b)`` of points in an ellipse's normalised frame.

    ``ellipse`` is ``(..., 5)``: ``[cx, cy, a, b, omega]``; the ellipse is the unit circle there.
    """
    cx, cy, a, b, om = (ellipse[..., j] for j in range(5))
    dx, dy = px - cx, py - cy
    c, s = np.cos(om), np.sin(om)
    return np.asarray((c * dx + s * dy) / a), np.asarray((-s * dx + c * dy) / b)


def ellipse_signed_distance(x: ArrayOrFloat, y: ArrayOrFloat, ellipses: FloatArray) -> FloatArray:
    """Signed distance from points ``(...)`` to each ellipse boundary ``(..., M)``: < 0 inside.

    Newton iterations on the nearest-point condition in the ellipse frame (no
    polygon approximation; agrees with a 20,000-vertex polygon to 5e-8 m).
    """
    x = np.asarray(x, dtype=np.float64)[..., None]
    y = np.asarray(y, dtype=np.float64)[..., None]
    if ellipses.shape[0] == 0:
        return np.zeros((*x.shape[:-1], 0))
    u, w = to_normalised(x, y, ellipses)
    a, b = ellipses[:, 2], ellipses[:, 3]
    px, py = np.abs(u * a), np.abs(w * b)  # first quadrant of the ellipse frame
    inside = u * u + w * w <= 1.0
    # Parameter t of the nearest point (a cos t, b sin t): Newton on f(t) = 0.  Outside the
    # ellipse f has one root in [0, π/2] and the start below converges to it; inside it can
    # have several, so the two axis starts are tried as well and the nearest kept.
    starts = [np.arctan2(a * py, b * px)]
    if np.any(inside):
        starts += [np.zeros_like(px), np.full_like(px, np.pi / 2)]
    dist = np.full(np.shape(px), np.inf)
    for t in starts:
        for _ in range(NEWTON_ITERATIONS):
            ct, st = np.cos(t), np.sin(t)
            f = (a * a - b * b) * st * ct - px * a * st + py * b * ct
            df = (a * a - b * b) * (ct * ct - st * st) - px * a * ct - py * b * st
            t = np.minimum(
                np.maximum(t - f / np.where(np.abs(df) > 1e-300, df, 1e-300), 0.0), HALF_PI
            )
        dist = np.minimum(dist, np.hypot(px - a * np.cos(t), py - b * np.sin(t)))
    return np.asarray(np.where(inside, -dist, dist))


@jit(inline=True)
def grid_sort_into(
    x: FloatArray, y: FloatArray, cell: float, keys: np.ndarray, order: np.ndarray
) -> int:
    """Points ``(N,)`` sorted by the key of their square grid cell of side ``cell``.

    ``keys[i] = (column + 1) · rows + row + 1`` (columns along x from the smallest x, rows
    along y), so the cells of one column are consecutive and the 3 × 3 cells around
    key ``c`` are the keys ``c + d · rows − 1 … c + d · rows + 1`` for ``d = −1, 0, 1``.
    ``order`` ``(N,)`` is sorted in place by an insertion sort that starts from the order
    it holds (from the last call: points that move little stay nearly sorted, so the sort
    is ``O(N)`` in practice), or from ``0 … N − 1`` when it is not a permutation.
    Returns ``rows``.  Nothing is allocated (callable without reference counting).
    """
    n = x.shape[0]
    x_min, y_min, y_max = x[0], y[0], y[0]
    for i in range(1, n):
        x_min, y_min, y_max = min(x_min, x[i]), min(y_min, y[i]), max(y_max, y[i])
    rows = int((y_max - y_min) / cell) + 3
    for i in range(n):
        keys[i] = (int((x[i] - x_min) / cell) + 1) * rows + int((y[i] - y_min) / cell) + 1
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
    return rows


@jit(inline=True)
def grid_column(
    keys: np.ndarray, order: np.ndarray, rows: int, i: int, ddx: int
) -> tuple[int, int]:
    """Positions ``lo … hi − 1`` of :func:`grid_sort_into`'s ``order`` in 3 cells near point ``i``.

    The cells of the column ``ddx`` (−1, 0, 1) away from point ``i``'s, from the row below
    its own to the row above: over ``ddx = −1, 0, 1`` the 3 × 3 cells around it.  Two
    binary searches (``O(log N)``).
    """
    first = keys[i] + ddx * rows - 1
    return _first_at_least(keys, order, first), _first_at_least(keys, order, first + 3)


@jit(inline=True)
def _first_at_least(keys: np.ndarray, order: np.ndarray, key: int) -> int:
    """The first position of a sorted ``order`` whose key is at least ``key``."""
    lo, hi = 0, order.shape[0]
    while lo < hi:
        mid = (lo + hi) // 2
        if keys[order[mid]] < key:
            lo = mid + 1
        else:
            hi = mid
    return lo
