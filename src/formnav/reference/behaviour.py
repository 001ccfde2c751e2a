"""Vectorised forms of the action-selection tests (numpy, fancy indexing over ellipses).

Test oracles for the loop forms of :mod:`formnav.behaviour.ellipse` and
:mod:`formnav.behaviour.selection`, which both engines run.
"""

from __future__ import annotations

import numpy as np

from formnav._typing import ArrayOrFloat, BoolArray, FloatArray
from formnav.behaviour.rules import obstacle_frame
from formnav.model.geometry import ellipse_signed_distance, to_normalised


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


def boundary_distance(x: float, y: float, obs: FloatArray, detect_range: float) -> FloatArray:
    """Distance to each obstacle boundary (0 inside); ``inf`` when surely beyond range.

    ``|p − c| − a_max`` bounds the distance from below, so the exact (Newton)
    distance is only computed for obstacles that may be within ``detect_range``.
    """
    out = np.full(obs.shape[0], np.inf)
    if obs.shape[0] == 0:
        return out
    lower = np.hypot(x - obs[:, 0], y - obs[:, 1]) - np.maximum(obs[:, 2], obs[:, 3])
    near = lower <= detect_range
    if near.any():
        out[near] = np.maximum(ellipse_signed_distance(x, y, obs[near]), 0.0)
    return out
