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
* :func:`quads_touch` — two footprints, the same test.

They are compiled and called by the run monitor (:mod:`formnav.sim.monitor`) inside the
time loop; the metrics' shapely tests (:func:`formnav.results.metrics.obstacle_metrics`)
check them in the tests.
"""

from __future__ import annotations

import numpy as np

from formnav._jit import jit
from formnav._typing import FloatArray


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


@jit(inline=True)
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
