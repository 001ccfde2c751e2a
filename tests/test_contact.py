"""The compiled contact tests (formnav.sensing.contact) against shapely on random shapes."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from formnav.sensing.contact import (
    footprint_into,
    quad_ellipse_nearest,
    quad_hits_ellipse,
    quad_hits_polygon,
    quad_polygon_nearest,
    quads_gap,
    quads_touch,
)
from formnav.sensing.world import ellipse_polygon, footprint_corners

shapely = pytest.importorskip("shapely", minversion="2.0")


class _Car:
    length, width, rear_overhang = 1.4, 0.8, 0.3


coord = st.floats(-4.0, 4.0)
angle = st.floats(-np.pi, np.pi)


def _quad(x: float, y: float, th: float) -> np.ndarray:
    out = np.empty((4, 2))
    footprint_into(out, x, y, th, _Car.length, _Car.width, _Car.rear_overhang)
    return out


@settings(max_examples=300, deadline=None)
@given(x=coord, y=coord, th=angle)
def test_footprint_corners_match_the_world_layer(x: float, y: float, th: float) -> None:
    np.testing.assert_allclose(_quad(x, y, th), footprint_corners(x, y, th, _Car), atol=1e-12)


@settings(max_examples=400, deadline=None)
@given(
    x=coord, y=coord, th=angle, a=st.floats(0.3, 3.0), b=st.floats(0.3, 3.0), om=angle,
)  # fmt: skip
def test_quad_against_ellipse_matches_shapely(
    x: float, y: float, th: float, a: float, b: float, om: float
) -> None:
    quad = _quad(x, y, th)
    ellipse = np.array([0.5, -0.2, max(a, b), min(a, b), om])
    poly = ellipse_polygon(*ellipse)  # inscribed 512-gon: within 2e-5·a of the ellipse
    gap = shapely.distance(shapely.Polygon(quad), poly)
    if gap > 1e-3 or (gap == 0.0 and shapely.Polygon(quad).intersection(poly).area > 1e-6):
        assert quad_hits_ellipse(quad, ellipse) == (gap == 0.0)


@settings(max_examples=600, deadline=None)
@given(
    x=st.floats(-8.0, 8.0), y=st.floats(-8.0, 8.0), th=angle, a=st.floats(0.3, 3.0),
    b=st.floats(0.3, 3.0), om=angle,
)  # fmt: skip
def test_quad_to_ellipse_distance_matches_shapely(
    x: float, y: float, th: float, a: float, b: float, om: float
) -> None:
    """The footprint clearance to an ellipse, bracketed by shapely's inscribed 512-gon."""
    quad = _quad(x, y, th)
    ellipse = np.array([0.5, -0.2, max(a, b), min(a, b), om])
    gap = float(shapely.distance(shapely.Polygon(quad), ellipse_polygon(*ellipse)))
    dist = quad_ellipse_nearest(quad, ellipse)[0]
    # the 512-gon lies inside the ellipse, within 2e-5·a of it
    assert gap - 2e-5 * max(a, b) - 1e-9 <= dist <= gap + 1e-9
    assert (dist == 0.0) == quad_hits_ellipse(quad, ellipse)
    if dist > 0.0:  # the closest pair: on the footprint, on the ellipse, ``dist`` apart
        _, fx, fy, ox, oy = quad_ellipse_nearest(quad, ellipse)
        assert np.hypot(fx - ox, fy - oy) == pytest.approx(dist, abs=1e-9)
        assert shapely.distance(shapely.Polygon(quad), shapely.Point(fx, fy)) < 1e-9
        c, s = np.cos(om), np.sin(om)
        u, w = c * (ox - 0.5) + s * (oy + 0.2), -s * (ox - 0.5) + c * (oy + 0.2)
        assert (u / ellipse[2]) ** 2 + (w / ellipse[3]) ** 2 == pytest.approx(1.0, abs=1e-9)


@settings(max_examples=400, deadline=None)
@given(x=st.floats(-8.0, 8.0), y=st.floats(-8.0, 8.0), th=angle, rot=angle)
def test_quad_to_polygon_distance_matches_shapely(
    x: float, y: float, th: float, rot: float
) -> None:
    c, s = np.cos(rot), np.sin(rot)
    verts = np.array([(-1.5, -1.0), (1.5, -1.0), (1.5, 1.2), (0.0, 0.1), (-1.5, 1.2)])  # a notch
    verts = verts @ np.array([[c, s], [-s, c]])
    edges = np.column_stack((verts, np.roll(verts, -1, axis=0)))
    quad = _quad(x, y, th)
    expected = float(shapely.distance(shapely.Polygon(quad), shapely.Polygon(verts)))
    assert quad_polygon_nearest(quad, edges, 0, edges.shape[0])[0] == pytest.approx(
        expected, abs=1e-12
    )
    dist, fx, fy, ox, oy = quad_polygon_nearest(quad, edges, 0, edges.shape[0])
    if dist > 0.0:  # the closest pair: on the footprint, on the polygon's boundary
        assert np.hypot(fx - ox, fy - oy) == pytest.approx(dist, abs=1e-9)
        assert shapely.distance(shapely.Polygon(quad), shapely.Point(fx, fy)) < 1e-9
        assert shapely.Polygon(verts).exterior.distance(shapely.Point(ox, oy)) < 1e-9


@settings(max_examples=400, deadline=None)
@given(x=coord, y=coord, th=angle, rot=angle)
def test_quad_against_polygon_matches_shapely(x: float, y: float, th: float, rot: float) -> None:
    c, s = np.cos(rot), np.sin(rot)
    verts = np.array([(-1.5, -1.0), (1.5, -1.0), (1.5, 1.2), (0.0, 0.1), (-1.5, 1.2)])  # a notch
    verts = verts @ np.array([[c, s], [-s, c]])
    edges = np.column_stack((verts, np.roll(verts, -1, axis=0)))
    quad = _quad(x, y, th)
    expected = bool(shapely.intersects(shapely.Polygon(quad), shapely.Polygon(verts)))
    assert quad_hits_polygon(quad, edges, 0, edges.shape[0]) == expected


@settings(max_examples=400, deadline=None)
@given(x=coord, y=coord, th=angle, th2=angle)
def test_two_footprints_match_shapely(x: float, y: float, th: float, th2: float) -> None:
    p, q = _quad(0.0, 0.0, th2), _quad(x / 2, y / 2, th)
    expected = bool(shapely.intersects(shapely.Polygon(p), shapely.Polygon(q)))
    assert quads_touch(p, q) == expected
    assert quads_touch(q, p) == expected


@settings(max_examples=400, deadline=None)
@given(x=coord, y=coord, th=angle, th2=angle)
def test_footprint_gap_matches_shapely(x: float, y: float, th: float, th2: float) -> None:
    """The distance between two footprints (the run monitor's pair contacts) is shapely's."""
    p, q = _quad(0.0, 0.0, th2), _quad(x, y, th)
    expected = shapely.distance(shapely.Polygon(p), shapely.Polygon(q))
    assert quads_gap(p, q) == pytest.approx(expected, abs=1e-9)
    assert quads_gap(q, p) == pytest.approx(expected, abs=1e-9)
    assert (quads_gap(p, q) == 0.0) == quads_touch(p, q)


def test_contained_shapes_touch() -> None:
    quad = _quad(0.0, 0.0, 0.3)
    assert quad_hits_ellipse(quad, np.array([0.2, 0.0, 5.0, 4.0, 0.0]))  # car inside
    assert quad_hits_ellipse(quad, np.array([0.2, 0.0, 0.1, 0.05, 0.0]))  # ellipse inside
    square = np.array([(-9, -9), (9, -9), (9, 9), (-9, 9)], dtype=float)
    edges = np.column_stack((square, np.roll(square, -1, axis=0)))
    assert quad_hits_polygon(quad, edges, 0, 4)  # car inside the polygon
    assert not quad_hits_ellipse(quad, np.array([5.0, 5.0, 1.0, 1.0, 0.0]))


def _every_step(px: float, py: float, a: float, b: float, t: float, n: int) -> tuple[float, float]:
    """The ellipse's nearest-point search without its early end: all ``n`` steps."""
    half_pi = 0.5 * np.pi
    for _ in range(n):
        ct, st_ = np.cos(t), np.sin(t)
        f = (a * a - b * b) * st_ * ct - px * a * st_ + py * b * ct
        df = (a * a - b * b) * (ct * ct - st_ * st_) - px * a * ct - py * b * st_
        t = min(max(t - f / (df if abs(df) > 1e-300 else 1e-300), 0.0), half_pi)
    return t, float(np.hypot(px - a * np.cos(t), py - b * np.sin(t)))


@pytest.fixture(scope="module")
def every_step():
    """``_every_step`` compiled once, with the error model the engine's functions use."""
    import numba

    return numba.njit(error_model="numpy")(_every_step)


@settings(max_examples=400, deadline=None)
@given(
    px=st.floats(0.0, 12.0), py=st.floats(0.0, 12.0), a=st.floats(0.3, 5.0),
    ratio=st.floats(0.1, 1.0), start=st.floats(0.0, np.pi / 2), iterations=st.integers(1, 12),
)  # fmt: skip
def test_newton_point_stops_only_where_every_later_step_changes_nothing(
    every_step, px: float, py: float, a: float, ratio: float, start: float, iterations: int
) -> None:
    """The search ends at a fixed point of the step: bit for bit the answer of all steps."""
    from formnav.behaviour.ellipse import newton_point

    b = a * ratio
    assert newton_point(px, py, a, b, start, iterations) == every_step(
        px, py, a, b, start, iterations
    )


component = st.floats(-1e7, 1e7).filter(lambda v: v == 0.0 or abs(v) > 1e-150)


@settings(max_examples=300, deadline=None)
@given(dx=component, dy=component)
def test_norm_is_hypot_to_rounding_within_the_scenario_range(dx: float, dy: float) -> None:
    """``model.geometry.norm`` (the loop's distance) against ``np.hypot``: a few ulps apart."""
    from formnav.model.geometry import norm

    assert float(norm(dx, dy)) == pytest.approx(float(np.hypot(dx, dy)), rel=4e-16, abs=0.0)


def test_norm_underflows_where_hypot_does_not() -> None:
    """The documented limit: below ~1e-154 the squares underflow (no scenario comes near)."""
    from formnav.model.geometry import norm

    assert float(norm(0.0, 1e-200)) == 0.0 < float(np.hypot(0.0, 1e-200))
