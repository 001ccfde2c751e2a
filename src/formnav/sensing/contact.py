"""Loop forms of the exact contact tests between footprints and obstacles (one pair at a time).

A footprint is the vehicle's rectangle (``vehicle.length``, ``width``,
``rear_overhang`` behind the rear-axle point, :func:`formnav.sensing.world.footprint_corners`),
given here by its four corners ``(4, 2)`` in order.  Obstacles are the world's LIDAR
primitives: analytic ellipses ``(cx, cy, a, b, Ω)`` (circles have ``a = b``) and the
edges ``(x1, y1, x2, y2)`` of rectangles and polygons.  Closed sets: touching counts.

* :func:`quad_hits_ellipse` — the ellipse frame scaled to the unit disc (an affine map
  keeps intersections), then the distance from the origin to the mapped parallelogram;
* :func:`quad_hits_polygon` — any edge pair crossing, or one shape holding a vertex of
  the other (crossing-number test), for simple polygons, convex or not;
* :func:`quads_touch` — two footprints, the same test;
* :func:`quad_ellipse_nearest`, :func:`quad_polygon_nearest` — the distance between a
  footprint and an obstacle (0 on contact), for the footprint clearance;
* :func:`backs_away` — whether reversing straight back moves a footprint away from
  every nearby ellipse (the back-off near obstacles, ``safety.deadlock: back_off``).

They are compiled and called by the run monitor (:mod:`formnav.sim.monitor`) inside the
time loop; the metrics' shapely tests (:func:`formnav.results.metrics.obstacle_metrics`)
check them in the tests.
"""

from __future__ import annotations

import numpy as np

from formnav._jit import jit
from formnav._typing import FloatArray
from formnav.behaviour.ellipse import newton_point
from formnav.model.geometry import NEWTON_ITERATIONS


@jit(inline=True)
def footprint_into(
    out: FloatArray, x: float, y: float, theta: float, length: float, width: float, rear: float
) -> None:
    """Corners ``(4, 2)`` of the footprint at a rear-axle pose.

    Front-left, rear-left, rear-right, front-right: the order of
    :func:`formnav.sensing.world.footprint_corners`.
    """
    c, s = np.cos(theta), np.sin(theta)
    front, half = length - rear, 0.5 * width
    lx = (front, -rear, -rear, front)
    ly = (half, half, -half, -half)
    for k in range(4):
        out[k, 0] = x + c * lx[k] - s * ly[k]
        out[k, 1] = y + s * lx[k] + c * ly[k]


@jit(inline=True)
def _cross(ox: float, oy: float, ax: float, ay: float, bx: float, by: float) -> float:
    return (ax - ox) * (by - oy) - (ay - oy) * (bx - ox)


@jit(inline=True)
def _on_segment(px: float, py: float, ax: float, ay: float, bx: float, by: float) -> bool:
    return min(ax, bx) <= px <= max(ax, bx) and min(ay, by) <= py <= max(ay, by)


@jit(inline=True)
def segments_touch(
    ax: float, ay: float, bx: float, by: float, cx: float, cy: float, dx: float, dy: float
) -> bool:
    """Whether the closed segments ``AB`` and ``CD`` share a point."""
    d1 = _cross(cx, cy, dx, dy, ax, ay)
    d2 = _cross(cx, cy, dx, dy, bx, by)
    d3 = _cross(ax, ay, bx, by, cx, cy)
    d4 = _cross(ax, ay, bx, by, dx, dy)
    if ((d1 > 0.0 and d2 < 0.0) or (d1 < 0.0 and d2 > 0.0)) and (
        (d3 > 0.0 and d4 < 0.0) or (d3 < 0.0 and d4 > 0.0)
    ):
        return True
    return (
        (d1 == 0.0 and _on_segment(ax, ay, cx, cy, dx, dy))
        or (d2 == 0.0 and _on_segment(bx, by, cx, cy, dx, dy))
        or (d3 == 0.0 and _on_segment(cx, cy, ax, ay, bx, by))
        or (d4 == 0.0 and _on_segment(dx, dy, ax, ay, bx, by))
    )


@jit(inline=True)
def point_in_edges(px: float, py: float, edges: FloatArray, first: int, count: int) -> bool:
    """Crossing-number test of a point against the closed polygon ``edges[first:first+count]``."""
    inside = False
    for e in range(first, first + count):
        x1, y1, x2, y2 = edges[e, 0], edges[e, 1], edges[e, 2], edges[e, 3]
        if (y1 > py) != (y2 > py):
            xc = x1 + (py - y1) * (x2 - x1) / (y2 - y1)
            if px < xc:
                inside = not inside
    return inside


@jit(inline=True)
def point_in_quad(px: float, py: float, quad: FloatArray) -> bool:
    """Whether a point lies in the convex quadrilateral ``quad`` (either orientation, closed)."""
    pos = False
    neg = False
    for k in range(4):
        j = (k + 1) % 4
        c = _cross(quad[k, 0], quad[k, 1], quad[j, 0], quad[j, 1], px, py)
        if c > 0.0:
            pos = True
        elif c < 0.0:
            neg = True
    return not (pos and neg)


@jit(inline=True)
def _segment_origin_sq(ax: float, ay: float, bx: float, by: float) -> float:
    """Squared distance from the origin to the segment ``AB``."""
    ex, ey = bx - ax, by - ay
    len2 = ex * ex + ey * ey
    u = 0.0
    if len2 > 0.0:
        u = min(1.0, max(0.0, -(ax * ex + ay * ey) / len2))
    px, py = ax + u * ex, ay + u * ey
    return px * px + py * py


@jit
def quad_hits_ellipse(quad: FloatArray, e: FloatArray) -> bool:
    """Whether the footprint ``quad`` ``(4, 2)`` meets the closed ellipse ``e`` ``(5,)``."""
    cx, cy, a, b, om = e[0], e[1], e[2], e[3], e[4]
    c, s = np.cos(om), np.sin(om)
    u = np.empty((4, 2))
    for k in range(4):
        dx, dy = quad[k, 0] - cx, quad[k, 1] - cy
        u[k, 0] = (c * dx + s * dy) / a
        u[k, 1] = (-s * dx + c * dy) / b
    if point_in_quad(0.0, 0.0, u):
        return True
    for k in range(4):
        j = (k + 1) % 4
        if _segment_origin_sq(u[k, 0], u[k, 1], u[j, 0], u[j, 1]) <= 1.0:
            return True
    return False


@jit(inline=True)
def quad_hits_polygon(quad: FloatArray, edges: FloatArray, first: int, count: int) -> bool:
    """Whether the footprint ``quad`` meets the closed polygon ``edges[first:first+count]``."""
    for k in range(4):
        j = (k + 1) % 4
        for e in range(first, first + count):
            if segments_touch(
                quad[k, 0], quad[k, 1], quad[j, 0], quad[j, 1],
                edges[e, 0], edges[e, 1], edges[e, 2], edges[e, 3],
            ):  # fmt: skip
                return True
    if point_in_edges(quad[0, 0], quad[0, 1], edges, first, count):
        return True  # the footprint inside the polygon
    return point_in_quad(edges[first, 0], edges[first, 1], quad)  # the polygon inside it


@jit(inline=True)
def quads_touch(p: FloatArray, q: FloatArray) -> bool:
    """Whether two footprints ``(4, 2)`` share a point."""
    for k in range(4):
        kn = (k + 1) % 4
        for m in range(4):
            mn = (m + 1) % 4
            if segments_touch(
                p[k, 0], p[k, 1], p[kn, 0], p[kn, 1], q[m, 0], q[m, 1], q[mn, 0], q[mn, 1]
            ):
                return True
    return point_in_quad(p[0, 0], p[0, 1], q) or point_in_quad(q[0, 0], q[0, 1], p)


@jit(inline=True)
def _segment_foot(
    px: float, py: float, ax: float, ay: float, bx: float, by: float
) -> tuple[float, float, float]:  # fmt: skip
    """The point of the segment ``AB`` nearest ``P``, and its squared distance to ``P``."""
    ex, ey = bx - ax, by - ay
    len2 = ex * ex + ey * ey
    u = 0.0
    if len2 > 0.0:
        u = min(1.0, max(0.0, ((px - ax) * ex + (py - ay) * ey) / len2))
    fx, fy = ax + u * ex, ay + u * ey
    return fx, fy, (px - fx) ** 2 + (py - fy) ** 2


@jit(inline=True)
def quads_gap(p: FloatArray, q: FloatArray) -> float:
    """Distance between two footprints ``(4, 2)`` (0: they share a point).

    Disjoint convex polygons are closest at a vertex of one and an edge of the other.
    """
    if quads_touch(p, q):
        return 0.0
    best = np.inf
    for k in range(4):
        kn = (k + 1) % 4
        for m in range(4):
            mn = (m + 1) % 4
            best = min(
                best, _segment_foot(p[k, 0], p[k, 1], q[m, 0], q[m, 1], q[mn, 0], q[mn, 1])[2]
            )
            best = min(
                best, _segment_foot(q[m, 0], q[m, 1], p[k, 0], p[k, 1], p[kn, 0], p[kn, 1])[2]
            )
    gap: float = np.sqrt(best)
    return gap


@jit
def quad_ellipse_nearest(
    quad: FloatArray, e: FloatArray
) -> tuple[float, float, float, float, float]:  # fmt: skip
    """Distance between the footprint ``quad`` ``(4, 2)`` and the closed ellipse ``e``.

    Returns ``(distance, fx, fy, ox, oy)``: with the closest pair of points (footprint,
    ellipse); 0 and NaN points on contact.

    Two disjoint convex sets are closest either at a vertex of the footprint (the point's
    distance to the ellipse, by Newton's method unless a cheap lower bound rules the
    vertex out; exact for circles) or at an interior point of an edge facing
    the ellipse's support point along the edge's normal (the gap between the edge's
    line and that point, when its foot lies on the edge).  In the ellipse's frame.
    """
    if quad_hits_ellipse(quad, e):
        return 0.0, np.nan, np.nan, np.nan, np.nan
    cx, cy, a, b, om = e[0], e[1], e[2], e[3], e[4]
    c, s = np.cos(om), np.sin(om)
    u = np.empty((4, 2))
    for k in range(4):
        dx, dy = quad[k, 0] - cx, quad[k, 1] - cy
        u[k, 0], u[k, 1] = c * dx + s * dy, -s * dx + c * dy
    best = np.inf
    fu, fw, ou, ow = np.nan, np.nan, np.nan, np.nan  # the pair, in the ellipse's frame
    for k in range(4):
        j = (k + 1) % 4
        ex, ey = u[j, 0] - u[k, 0], u[j, 1] - u[k, 1]
        length = np.hypot(ex, ey)
        if length == 0.0:
            continue
        nx, ny = -ey / length, ex / length
        side = -(nx * u[k, 0] + ny * u[k, 1])  # the centre's signed offset from the edge's line
        if side < 0.0:
            nx, ny, side = -nx, -ny, -side
        h = np.sqrt(a * a * nx * nx + b * b * ny * ny)  # support function along the normal
        gap = side - h
        if gap <= 0.0:
            continue  # the ellipse straddles the line: a vertex is closest
        # the ellipse's point nearest the line, and its foot's parameter along the edge
        qx, qy = -a * a * nx / h, -b * b * ny / h
        f = ((qx - u[k, 0]) * ex + (qy - u[k, 1]) * ey) / (length * length)
        if 0.0 <= f <= 1.0 and gap < best:
            best = gap
            fu, fw, ou, ow = u[k, 0] + f * ex, u[k, 1] + f * ey, qx, qy
    for k in range(4):
        pu, pw = abs(u[k, 0]), abs(u[k, 1])
        r = np.hypot(pu, pw)
        if a == b:
            if r - a < best:
                best = r - a
                fu, fw = u[k, 0], u[k, 1]
                ou, ow = u[k, 0] * a / r, u[k, 1] * a / r
            continue
        lb = max(r - max(a, b), min(a, b) * (np.sqrt((pu / a) ** 2 + (pw / b) ** 2) - 1.0))
        if lb < best:
            t, dist = newton_point(pu, pw, a, b, np.arctan2(a * pw, b * pu), NEWTON_ITERATIONS)
            if dist < best:
                best = dist
                fu, fw = u[k, 0], u[k, 1]
                ou = np.copysign(a * np.cos(t), u[k, 0])
                ow = np.copysign(b * np.sin(t), u[k, 1])
    return (
        best,
        cx + c * fu - s * fw,
        cy + s * fu + c * fw,
        cx + c * ou - s * ow,
        cy + s * ou + c * ow,
    )


#: :func:`backs_away`: the rounding allowed in the sign of the distance's derivative,
#: relative to the gap (beside an edge the closest pair is square to it: exactly 0).
BACKS_AWAY_TOL = 1e-9


@jit(nrt=False)
def backs_away(
    quad: FloatArray, x: float, y: float, theta: float, length: float, width: float,
    rear: float, obs: FloatArray, n_obs: int, reach: float,
) -> bool:  # fmt: skip
    """Whether reversing straight back from the pose moves the footprint away from every ellipse.

    Only the ellipses ``obs[:n_obs]`` ``(cx, cy, a, b, Ω)`` whose bounding circle lies
    within ``reach`` of ``(x, y)`` are looked at (the others are far); ``quad`` ``(4, 2)``
    is scratch.  Straight back the footprint translates along ``−h`` (``h`` the heading).
    The distance between two convex sets, one of them translated along a line, is a
    convex function of the translation, so it never decreases once its derivative is
    ``≥ 0``: at the closest pair (footprint point ``f``, ellipse point ``o``) that is
    ``(o − f)·h ≥ 0``, the ellipse's closest point no further back than the footprint's.
    A contact is not backing away (False).
    """
    footprint_into(quad, x, y, theta, length, width, rear)
    c, s = np.cos(theta), np.sin(theta)
    for k in range(n_obs):
        dx, dy = x - obs[k, 0], y - obs[k, 1]
        r = reach + max(obs[k, 2], obs[k, 3])
        if dx * dx + dy * dy > r * r:
            continue
        gap, fx, fy, ox, oy = quad_ellipse_nearest(quad, obs[k])
        # ≥ 0 up to rounding: beside an edge the pair is square to it (derivative 0)
        if not (gap > 0.0 and (ox - fx) * c + (oy - fy) * s >= -BACKS_AWAY_TOL * gap):
            return False
    return True


@jit(inline=True)
def quad_polygon_nearest(
    quad: FloatArray, edges: FloatArray, first: int, count: int
) -> tuple[float, float, float, float, float]:  # fmt: skip
    """Distance between the footprint ``quad`` and the polygon ``edges[first:first+count]``.

    Returns ``(distance, fx, fy, ox, oy)`` with the closest pair of points (0 and NaN on
    contact): the smallest distance between an edge of each (for two disjoint segments,
    the smallest of the four endpoint-to-segment distances).
    """
    if quad_hits_polygon(quad, edges, first, count):
        return 0.0, np.nan, np.nan, np.nan, np.nan
    best = np.inf
    fx, fy, ox, oy = np.nan, np.nan, np.nan, np.nan
    for k in range(4):
        j = (k + 1) % 4
        ax, ay, bx, by = quad[k, 0], quad[k, 1], quad[j, 0], quad[j, 1]
        for m in range(first, first + count):
            x1, y1, x2, y2 = edges[m, 0], edges[m, 1], edges[m, 2], edges[m, 3]
            px, py, d2 = _segment_foot(ax, ay, x1, y1, x2, y2)
            if d2 < best:
                best, fx, fy, ox, oy = d2, ax, ay, px, py
            px, py, d2 = _segment_foot(x1, y1, ax, ay, bx, by)
            if d2 < best:
                best, fx, fy, ox, oy = d2, px, py, x1, y1
            px, py, d2 = _segment_foot(x2, y2, ax, ay, bx, by)
            if d2 < best:
                best, fx, fy, ox, oy = d2, px, py, x2, y2
    return float(np.sqrt(best)), fx, fy, ox, oy
