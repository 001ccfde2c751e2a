"""Static obstacles, vehicle footprints, and exact collision and clearance queries.

Obstacles come from the scenario as circles, ellipses, rectangles and polygons.
:func:`build_world` turns them into

* exact shapely geometries, for collisions and clearances (metrics, validation);
* LIDAR primitives: analytic ellipses ``(Me, 5)`` (circles and ellipses) and
  edges ``(Ms, 4)`` (rectangles and polygons), see :mod:`formnav.reference.lidar`;
* the enclosing ellipse ``(cx, cy, a, b, Ω)`` of each obstacle, ``a ≥ b`` — what
  ``oracle`` perception hands to the avoidance (SPEC §6.2, §6.7).

A vehicle's footprint is a rectangle around its rear-axle reference point:
``length`` long, ``width`` wide, ``rear_overhang`` of it behind the point.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import shapely

from formnav._typing import FloatArray, IntArray
from formnav.model.geometry import ellipse_signed_distance
from formnav.sensing.perception import enclosing_ellipse_nb

#: Smallest semi-axis of the enclosing ellipse of a polygon or rectangle obstacle [m].
ENCLOSING_B_MIN = 0.2


class Footprint(Protocol):
    """A vehicle's footprint (the scenario's ``vehicle`` block has these fields) [m]."""

    @property
    def length(self) -> float:
        """Length along the heading [m]."""

    @property
    def width(self) -> float:
        """Width [m]."""

    @property
    def rear_overhang(self) -> float:
        """Part of the length behind the rear-axle reference point [m]."""


class ObstacleSpec(Protocol):
    """One obstacle as the scenario describes it (an entry of ``obstacles``).

    ``kind`` is ``circle`` (``center``, ``radius``), ``ellipse`` (``center``, ``a``,
    ``b``, ``omega``), ``rectangle`` (``center``, ``length``, ``width``, ``omega``) or
    ``polygon`` (``vertices``); lengths in metres, angles in radians.
    """

    @property
    def kind(self) -> str:
        """``circle``, ``ellipse``, ``rectangle`` or ``polygon``."""


#: Segments used to draw an ellipse as a shapely polygon: only for collision/clearance of
#: elliptic obstacles (LIDAR is analytic); the chord error is a·(1 − cos(π/512)) ≈ 2e-5·a.
ELLIPSE_VERTICES = 512


@dataclass(frozen=True)
class World:
    """Static obstacles of one scenario.

    Attributes
    ----------
    geometries : tuple of shapely geometries
        Exact obstacles (ellipses as fine polygons).
    ellipses : (Me, 5) float array
        LIDAR ellipses ``[cx, cy, a, b, omega]`` (circles have ``a == b``).
    segments : (Ms, 4) float array
        LIDAR edges ``[x1, y1, x2, y2]`` of rectangles and polygons.
    segment_group : (Ms,) int array
        Obstacle index of each edge.
    enclosing : (M, 5) float array
        Enclosing ellipse of every obstacle, ``a ≥ b``.
    """

    geometries: tuple[shapely.Geometry, ...]
    ellipses: FloatArray
    segments: FloatArray
    segment_group: IntArray
    enclosing: FloatArray

    @property
    def union(self) -> shapely.Geometry:
        """All obstacles as one geometry (empty if none)."""
        return shapely.union_all(list(self.geometries))


def ellipse_polygon(cx: float, cy: float, a: float, b: float, omega: float) -> shapely.Polygon:
    """Fine polygon of an ellipse (vertices on the ellipse)."""
    t = np.linspace(0.0, 2.0 * np.pi, ELLIPSE_VERTICES, endpoint=False)
    c, s = math.cos(omega), math.sin(omega)
    ex, ey = a * np.cos(t), b * np.sin(t)
    return shapely.Polygon(np.column_stack((cx + c * ex - s * ey, cy + s * ex + c * ey)))


def rectangle_vertices(
    cx: float, cy: float, length: float, width: float, omega: float
) -> FloatArray:
    """Corners ``(4, 2)`` of a rectangle, counter-clockwise."""
    c, s = math.cos(omega), math.sin(omega)
    local = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]]) * [0.5 * length, 0.5 * width]
    return np.column_stack(
        (cx + c * local[:, 0] - s * local[:, 1], cy + s * local[:, 0] + c * local[:, 1])
    )


def _edges(vertices: FloatArray) -> FloatArray:
    return np.column_stack((vertices, np.roll(vertices, -1, axis=0)))


def build_world(obstacles: Sequence[ObstacleSpec]) -> World:
    """Geometries, LIDAR primitives and enclosing ellipses of the scenario's obstacles."""
    geoms: list[shapely.Geometry] = []
    ellipses: list[tuple[float, ...]] = []
    segments: list[FloatArray] = []
    groups: list[IntArray] = []
    enclosing: list[tuple[float, ...]] = []
    for k, spec in enumerate(obstacles):
        obs: Any = spec  # the fields of its kind
        if obs.kind not in ("circle", "ellipse", "rectangle", "polygon"):
            raise ValueError(f"obstacles[{k}].kind: unknown obstacle kind {obs.kind!r}")
        if obs.kind == "circle":
            cx, cy = obs.center
            geoms.append(shapely.Point(cx, cy).buffer(obs.radius, quad_segs=128))
            ellipses.append((cx, cy, obs.radius, obs.radius, 0.0))
            enclosing.append((cx, cy, obs.radius, obs.radius, 0.0))
        elif obs.kind == "ellipse":
            cx, cy = obs.center
            a, b, om = obs.a, obs.b, obs.omega
            if b > a:
                a, b, om = b, a, om + math.pi / 2
            om = math.atan(math.tan(om)) if math.cos(om) != 0.0 else math.pi / 2
            geoms.append(ellipse_polygon(cx, cy, a, b, om))
            ellipses.append((cx, cy, a, b, om))
            enclosing.append((cx, cy, a, b, om))
        else:
            if obs.kind == "rectangle":
                rx, ry = obs.center
                verts = rectangle_vertices(rx, ry, obs.length, obs.width, obs.omega)
            else:
                verts = np.asarray(obs.vertices, dtype=np.float64)
            geoms.append(shapely.Polygon(verts))
            segments.append(_edges(verts))
            groups.append(np.full(len(verts), k, dtype=np.int64))
            pts = np.ascontiguousarray(verts, dtype=np.float64)
            enclosing.append(tuple(float(v) for v in enclosing_ellipse_nb(pts, ENCLOSING_B_MIN)))
    return World(
        geometries=tuple(geoms),
        ellipses=np.asarray(ellipses, dtype=np.float64).reshape(-1, 5),
        segments=np.concatenate(segments) if segments else np.zeros((0, 4)),
        segment_group=np.concatenate(groups) if groups else np.zeros(0, dtype=np.int64),
        enclosing=np.asarray(enclosing, dtype=np.float64).reshape(-1, 5),
    )


def footprint_corners(
    x: FloatArray, y: FloatArray, theta: FloatArray, vehicle: Footprint
) -> FloatArray:
    """Footprint corners ``(..., 4, 2)`` of vehicles at rear-axle poses ``(...)``."""
    front = vehicle.length - vehicle.rear_overhang
    half = 0.5 * vehicle.width
    lx = np.array([front, -vehicle.rear_overhang, -vehicle.rear_overhang, front])
    ly = np.array([half, half, -half, -half])
    c, s = np.cos(theta)[..., None], np.sin(theta)[..., None]
    xs = np.asarray(x)[..., None] + c * lx - s * ly
    ys = np.asarray(y)[..., None] + s * lx + c * ly
    return np.stack((xs, ys), axis=-1)


def footprint_radius(vehicle: Footprint) -> float:
    """Radius around the reference point that holds the whole footprint [m]."""
    front = vehicle.length - vehicle.rear_overhang
    return float(np.hypot(max(front, vehicle.rear_overhang), 0.5 * vehicle.width))


def footprint_segments(
    x: FloatArray, y: FloatArray, theta: FloatArray, vehicle: Footprint
) -> FloatArray:
    """Footprint edges ``(..., 4, 4)`` as ``[x1, y1, x2, y2]``."""
    corners = footprint_corners(x, y, theta, vehicle)
    return np.concatenate((corners, np.roll(corners, -1, axis=-2)), axis=-1)


def footprint_polygons(
    x: FloatArray, y: FloatArray, theta: FloatArray, vehicle: Footprint
) -> np.ndarray:
    """Footprints as a shapely polygon array of shape ``(...)``."""
    return np.asarray(shapely.polygons(footprint_corners(x, y, theta, vehicle)))


def point_clearance_to_ellipses(x: FloatArray, y: FloatArray, ellipses: FloatArray) -> FloatArray:
    """Signed distance from points ``(...)`` to the nearest ellipse boundary, < 0 inside.

    The clearance of SPEC check C15 (reference point to the obstacle's enclosing ellipse).
    """
    if ellipses.shape[0] == 0:
        return np.full(np.shape(x), np.inf)
    return np.asarray(ellipse_signed_distance(x, y, ellipses).min(axis=-1))


def start_problems(
    world: World,
    vehicle: Footprint,
    starts: FloatArray,
    ids: Sequence[str],
    keys: Sequence[str],
) -> list[str]:
    """Vehicles that start inside an obstacle of ``world`` or overlapping another, as messages.

    ``starts`` ``(N, 4)``: the start poses (:func:`formnav.sim.layout.initial_poses`);
    ``ids`` the vehicles' labels and ``keys`` the scenario key that places each one
    (named in the messages).
    """
    feet = footprint_polygons(starts[:, 0], starts[:, 1], starts[:, 2], vehicle)
    problems = []
    for i, foot in enumerate(feet):
        for k, geom in enumerate(world.geometries):
            if foot.intersects(geom):
                problems.append(
                    f"{keys[i]}: vehicle {ids[i]} starts overlapping obstacles[{k}]; "
                    "move the start or the obstacle"
                )
        for j in range(i + 1, len(feet)):
            if foot.intersects(feet[j]):
                problems.append(
                    f"{keys[j]}: vehicle {ids[j]} starts overlapping vehicle {ids[i]}; "
                    "increase the formation spacing or change the offset"
                )
    return problems


def goal_problems(world: World, x: float, y: float, key: str) -> list[str]:
    """A static goal ``(x, y)`` inside an obstacle of ``world`` (the run would end in it)."""
    point = shapely.Point(x, y)
    return [
        f"{key}: the goal ({x:g}, {y:g}) lies inside obstacles[{k}]; move the goal or the obstacle"
        for k, geom in enumerate(world.geometries)
        if geom.intersects(point)
    ]
