"""Loop forms of the ellipse tests of the action selection (one point, one ellipse at a time).

The exact ellipse distance (Newton), the hindering test of a segment against an
enlarged ellipse, and the choice of the obstacle to avoid (SPEC §6.3 items 1-3),
written once: the time loop inlines them (through
:func:`formnav.behaviour.selection.select_member`) and
:func:`formnav.behaviour.selection.select` calls them per member of ``(B, N)`` arrays.
The vectorised forms in :mod:`formnav.reference.behaviour` check them in the tests.
"""

from __future__ import annotations

import numpy as np

from formnav._jit import jit
from formnav.model.geometry import HALF_PI, NEWTON_ITERATIONS, norm

#: Relative slack of the squared-distance pre-tests: a pair within it of the threshold
#: takes the exact test, so the shortcut never changes a result.
SLACK = 1e-9


@jit(inline=True)
def row5(arr: np.ndarray, k: int) -> tuple[float, float, float, float, float]:
    """Row ``k`` of an ``(K, ≥5)`` ellipse array as a tuple ``(cx, cy, a, b, Ω)``."""
    return arr[k, 0], arr[k, 1], arr[k, 2], arr[k, 3], arr[k, 4]


@jit(inline=True)
def to_normalised(
    px: float, py: float, cx: float, cy: float, a: float, b: float, om: float
) -> tuple[float, float]:
    """:func:`formnav.model.geometry.to_normalised` for one point and one ellipse."""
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
    """Squared normalised radii of the segment's start and nearest point (``e`` + ``grow``)."""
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
    """Whether ellipse ``(cx, cy, a, b, Ω)`` enlarged by ``grow`` hinders the way."""
    start, deepest = segment_depths(x0, y0, x1, y1, e, grow)
    return blocked(start, deepest)


@jit(inline=True)
def blocked(start: float, deepest: float) -> bool:
    """The rule of :func:`formnav.reference.behaviour.way_blocked` on two squared normalised radii.

    From outside the ellipse the segment meets it; from inside, it goes deeper.
    """
    if start > 1.0:
        return deepest <= 1.0
    return deepest < start


@jit(inline=True)
def newton_point(
    px: float, py: float, a: float, b: float, t: float, iterations: int
) -> tuple[float, float]:
    """Nearest point ``(a cos t, b sin t)`` of the ellipse to ``(px, py)`` (first quadrant).

    ``iterations`` Newton steps on the nearest-point condition from the start ``t``;
    returns ``(t, distance)``.  A start near the answer (the previous step's, for a
    point that moved little) needs few steps.  A step that leaves ``t`` unchanged ends
    the search: each step depends on ``t`` alone, so every later one would leave it
    unchanged too, and the answer is bit for bit the one of all ``iterations`` steps.
    """
    for _ in range(iterations):
        ct, st = np.cos(t), np.sin(t)
        f = (a * a - b * b) * st * ct - px * a * st + py * b * ct
        df = (a * a - b * b) * (ct * ct - st * st) - px * a * ct - py * b * st
        t_next = min(max(t - f / (df if abs(df) > 1e-300 else 1e-300), 0.0), HALF_PI)
        if t_next == t:
            break
        t = t_next
    return t, float(np.hypot(px - a * np.cos(t), py - b * np.sin(t)))


@jit(inline=True)
def _newton_distance(px: float, py: float, a: float, b: float, t: float) -> float:
    return newton_point(px, py, a, b, t, NEWTON_ITERATIONS)[1]


@jit(inline=True)
def ellipse_signed_distance(
    x: float, y: float, e: tuple[float, float, float, float, float], axis_starts: bool
) -> float:
    """:func:`formnav.model.geometry.ellipse_signed_distance` of one point to one ellipse.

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
    """Obstacle to avoid, or −1: :func:`formnav.reference.behaviour.select_obstacle`, less work.

    The same result as on the distances of :func:`formnav.reference.behaviour.boundary_distance`.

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


@jit(inline=True)
def far_from_obstacles(x: float, y: float, obs: np.ndarray, n_obs: int, reach: float) -> bool:
    """Whether every obstacle's bounding circle (radius ``max(a, b)``) is beyond ``reach``.

    A cheap, conservative test (the bounding circle contains the ellipse).
    """
    for k in range(n_obs):
        dx, dy = x - obs[k, 0], y - obs[k, 1]
        r = reach + max(obs[k, 2], obs[k, 3])
        if dx * dx + dy * dy <= r * r:
            return False
    return True


@jit(inline=True)
def growth_room(
    obs: np.ndarray,
    n_obs: int,
    k: int,
    cx: float,
    cy: float,
    a: float,
    b: float,
    clearance: float,
) -> float:
    """How far a cycle round obstacle ``k`` can grow (``safety.drivable_cycles``).

    The gap between the cycle's bounding circle (centre ``(cx, cy)``, radius
    ``max(a, b)`` of its semi-axes) and every other obstacle's (radius
    ``max(a_j, b_j)``), less ``clearance``; ``inf`` without another obstacle (``k``
    is skipped; ``-1`` skips none).  A conservative test (bounding circles contain the
    ellipses): the grown cycle never reaches within ``clearance`` of another obstacle,
    which the paper assumes of its enlarged ellipses.  Where obstacles stand close (the
    wall segments of a corridor) the room is 0 and the cycle keeps the paper's size.
    """
    room = np.inf
    for j in range(n_obs):
        if j == k:
            continue
        gap = norm(obs[j, 0] - cx, obs[j, 1] - cy)
        room = min(room, gap - max(obs[j, 2], obs[j, 3]) - max(a, b) - clearance)
    return max(room, 0.0)
