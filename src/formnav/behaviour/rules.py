r"""Hierarchical action selection between target reaching and avoidance (SPEC §6.3).

The leader switches from the target-reaching controller (CI_T) to obstacle
avoidance (CI_O) as soon as a *detected* obstacle *hinders* its way to the
goal, and back once it has passed the obstacle (SPEC §6.3 items 1-6):

1. detected: the obstacle boundary is within ``D_max`` of the leader;
2. hindering: the segment [leader, goal] crosses the obstacle's *enlarged*
   ellipse (semi-axes + ``Mv`` + ``R_f``), tested exactly in normalised
   coordinates as a segment–unit-circle intersection (from inside the
   ellipse: only a way that goes deeper, :func:`way_blocked`);
3. activation: the closest hindering obstacle is chosen;
4. direction: ``m = +1`` (clockwise) if the leader is left of the
   obstacle→goal axis (``y' ≥ 0``), else ``−1``; frozen until deactivation;
5. deactivation: ``x' > 0`` (past the obstacle along that axis) and the segment
   no longer crosses the enlarged ellipse.

Followers never avoid: the formation width is already in the leader's cycle.
"""

from __future__ import annotations

import numpy as np

from formnav._kern import asf, kernel, where
from formnav._typing import ArrayOrFloat, BoolArray, FloatArray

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


def _segment_depths(
    x0: ArrayOrFloat, y0: ArrayOrFloat, x1: ArrayOrFloat, y1: ArrayOrFloat, ellipse: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Squared normalised radius of the segment's start and of its point nearest the centre."""
    u0, w0 = to_normalised(x0, y0, ellipse)
    u1, w1 = to_normalised(x1, y1, ellipse)
    du, dw = u1 - u0, w1 - w0
    len2 = du * du + dw * dw
    t = np.where(len2 > 0.0, -(u0 * du + w0 * dw) / np.where(len2 > 0.0, len2, 1.0), 0.0)
    t = np.minimum(np.maximum(t, 0.0), 1.0)
    cu, cw = u0 + t * du, w0 + t * dw
    return np.asarray(u0 * u0 + w0 * w0), np.asarray(cu * cu + cw * cw)


def segment_hits_ellipse(
    x0: ArrayOrFloat, y0: ArrayOrFloat, x1: ArrayOrFloat, y1: ArrayOrFloat, ellipse: FloatArray
) -> BoolArray:
    """Whether the segment ``[(x0, y0), (x1, y1)]`` meets the (closed) ellipse region.

    Exact: both ends mapped to normalised coordinates, then the distance from
    the origin to the segment is compared with 1 (tangency counts as a hit).

    Examples
    --------
    >>> e = np.array([5.0, 0.0, 2.0, 1.0, 0.0])
    >>> bool(segment_hits_ellipse(0, 0, 10, 0, e)), bool(segment_hits_ellipse(0, 1.5, 10, 1.5, e))
    (True, False)
    """
    _, deepest = _segment_depths(x0, y0, x1, y1, ellipse)
    return np.asarray(deepest <= 1.0)


def way_blocked(
    x0: ArrayOrFloat, y0: ArrayOrFloat, x1: ArrayOrFloat, y1: ArrayOrFloat, ellipse: FloatArray
) -> BoolArray:
    """Whether the way from ``(x0, y0)`` to ``(x1, y1)`` is hindered by an ellipse.

    From outside the ellipse: the segment meets it (:func:`segment_hits_ellipse`,
    tangency counts).  From inside it — a vehicle riding its limit cycle can sit
    just inside the ellipse — only if the segment goes deeper (closer to the
    centre in normalised coordinates) than the start; a way that leaves the
    ellipse is free.  Without this rule a leader a hair inside its cycle would
    never see its way free and never stop avoiding.

    Examples
    --------
    >>> e = np.array([0.0, 0.0, 2.0, 1.0, 0.0])
    >>> bool(way_blocked(1.9, 0.0, 10.0, 0.0, e)), bool(way_blocked(1.9, 0.0, -10.0, 0.0, e))
    (False, True)
    """
    start, deepest = _segment_depths(x0, y0, x1, y1, ellipse)
    return np.asarray(np.where(start > 1.0, deepest <= 1.0, deepest < start))


def enlarge(ellipse: FloatArray, margin: ArrayOrFloat) -> FloatArray:
    """Ellipse ``(..., 5)`` with both semi-axes increased by ``margin`` (SPEC §6.2)."""
    out = np.array(ellipse, dtype=np.float64, copy=True)
    out[..., 2] += margin
    out[..., 3] += margin
    return out


@kernel
def obstacle_frame(
    px: ArrayOrFloat, py: ArrayOrFloat, cx: ArrayOrFloat, cy: ArrayOrFloat, alpha: ArrayOrFloat
) -> tuple[FloatArray, FloatArray]:
    """Coordinates ``(x', y')`` in the frame centred on the obstacle, x' towards the goal.

    ``alpha = atan2(y_goal − cy, x_goal − cx)`` (SPEC §6.3 item 4).
    """
    c, s = np.cos(alpha), np.sin(alpha)
    dx, dy = px - cx, py - cy
    return asf(c * dx + s * dy), asf(-s * dx + c * dy)


@kernel
def avoidance_direction(y_prime: ArrayOrFloat) -> FloatArray:
    """``m = +1`` (clockwise) when ``y' ≥ 0``, else ``−1`` (SPEC §6.3 item 4; tie → +1).

    Examples
    --------
    >>> avoidance_direction(np.array([0.5, 0.0, -0.1])).tolist()
    [1.0, 1.0, -1.0]
    """
    return asf(where(asf(y_prime) >= 0.0, 1.0, -1.0))


def select_obstacle(
    x: float,
    y: float,
    goal_x: float,
    goal_y: float,
    enclosing: FloatArray,
    boundary_distance: FloatArray,
    detect_range: float,
    enlargement: float,
) -> int:
    """Index of the obstacle to avoid, or −1 (SPEC §6.3 items 1-3).

    Among the obstacles whose boundary is within ``detect_range`` (``≤``) of the
    leader and whose enlarged ellipse crosses [leader, goal], the one with the
    smallest boundary distance (ties: the lowest index).
    """
    if enclosing.shape[0] == 0:
        return -1
    detected = boundary_distance <= detect_range
    hinder = way_blocked(x, y, goal_x, goal_y, enlarge(enclosing, enlargement))
    candidates = np.flatnonzero(detected & hinder)
    if candidates.size == 0:
        return -1
    return int(candidates[np.argmin(boundary_distance[candidates])])


def should_deactivate(
    x: float, y: float, goal_x: float, goal_y: float, cycle: FloatArray, alpha: float
) -> bool:
    """Back to target reaching: ``x' > 0`` and [leader, goal] clear of the cycle (item 6)."""
    xp, _ = obstacle_frame(x, y, cycle[0], cycle[1], alpha)
    return bool(xp > 0.0) and not bool(way_blocked(x, y, goal_x, goal_y, cycle))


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


def free_width_ahead(
    x_local: FloatArray, y_local: FloatArray, lookahead: float, probe_width: float
) -> FloatArray:
    """Free width ahead from scan returns in the vehicle frame (corridor trigger).

    Among the returns with ``0 ≤ x' ≤ lookahead`` and ``|y'| ≤ probe_width``
    (NaN entries are no return), the nearest on the left (``y' > 0``) and on
    the right (``y' < 0``); the width is their sum, ``inf`` when a side is open.

    Parameters
    ----------
    x_local, y_local : (..., R) float arrays
        Returns in the vehicle frame [m].

    Returns
    -------
    (...) float array

    Examples
    --------
    >>> xs = np.array([2.0, 3.0, 4.0, 20.0]); ys = np.array([1.5, -2.0, np.nan, 0.1])
    >>> float(free_width_ahead(xs, ys, 10.0, 10.0))
    3.5
    """
    band = (x_local >= 0.0) & (x_local <= lookahead) & (np.abs(y_local) <= probe_width)
    left = np.where(band & (y_local > 0.0), y_local, np.inf).min(axis=-1)
    right = np.where(band & (y_local < 0.0), -y_local, np.inf).min(axis=-1)
    return np.asarray(left + right)
