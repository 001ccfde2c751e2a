"""The leader's hierarchical action selection (SPEC §6.3, §6.6; check C11 direction rule).

Kernels of :mod:`formnav.behaviour.rules` on a table of hand-built situations (detection,
hindering, the closest-boundary and tie rules, direction m, deactivation), the exact
point–ellipse distance against a fine shapely polygon, and
:func:`formnav.behaviour.selection.select` stepped by hand on a batch of two fleets (activation,
frozen m, the F → Fn and Fn → F requests).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely

from formnav.behaviour.rules import (
    avoidance_direction,
    obstacle_frame,
)
from formnav.behaviour.selection import AvoidParams, AvoidState, cycle_setpoint, select
from formnav.model.geometry import ellipse_signed_distance, to_normalised
from formnav.model.limitcycle import (
    ellipse_coefficients,
    field_curvature,
    field_heading,
    field_scales,
    limit_cycle_field,
)
from formnav.reference.behaviour import (
    enlarge,
    segment_hits_ellipse,
    select_obstacle,
    should_deactivate,
)
from tolerances import SAME_FORMULA

D_MAX = 10.0
#: Mv + R_f of the paper's formation (SPEC §6.2).
ENLARGEMENT = 3.0
#: Vertices of the shapely oracle polygon; its chord sag a·(1 − cos(π/20000)) is
#: 1.2e-8·a, far below POLYGON_DISTANCE for the sampled a ≤ 8 m.
POLYGON_VERTICES = 20_000
POLYGON_DISTANCE = 1e-6


def circle(cx: float, cy: float, r: float) -> list[float]:
    return [cx, cy, r, r, 0.0]


def boundary_distance(x: float, y: float, obstacles: np.ndarray) -> np.ndarray:
    """Leader-to-boundary distance, 0 inside (as the avoidance stage computes it)."""
    return np.maximum(ellipse_signed_distance(x, y, obstacles), 0.0)


# --------------------------------------------------------------------------- selection
#: (id, leader (x, y), goal (x, y), obstacles, boundary distances or None, expected index)
#: With the leader at the origin and the goal at (30, 0).  None: computed exactly.
SELECTION_CASES = [
    ("straight-ahead", [circle(8.0, 0.0, 1.5)], None, 0),
    # |y| = 6 > 1.5 + 3: the enlarged circle stays clear of the segment (detected: 8.5 m)
    ("beside-clear", [circle(8.0, 6.0, 1.5)], None, -1),
    # |y| = 4 < 4.5: the obstacle itself is clear of the path but its enlarged ellipse is not
    ("beside-enlarged-hits", [circle(8.0, 4.0, 1.5)], None, 0),
    # centre 5 m behind the leader, enlarged radius 4.5: the segment ahead does not cross
    ("behind", [circle(-5.0, 0.0, 1.5)], None, -1),
    ("beyond-range", [circle(12.0, 0.0, 1.5)], None, -1),  # boundary 10.5 m away
    ("at-range", [circle(11.5, 0.0, 1.5)], None, 0),  # boundary exactly 10 m away: ≤
    ("at-range-given", [circle(11.5, 0.0, 1.5)], [D_MAX], 0),
    ("just-beyond-given", [circle(11.5, 0.0, 1.5)], [math.nextafter(D_MAX, 20.0)], -1),
    ("two-closer-first", [circle(6.0, 0.0, 1.0), circle(9.0, 0.5, 1.0)], None, 0),
    ("two-closer-second", [circle(9.0, 0.5, 1.0), circle(6.0, 0.0, 1.0)], None, 1),
    # mirror images: exactly equal boundary distances -> the lowest index
    ("two-equal", [circle(7.0, 1.0, 0.5), circle(7.0, -1.0, 0.5)], None, 0),
    ("two-equal-given", [circle(7.0, 1.0, 0.5), circle(7.0, -1.0, 0.5)], [4.0, 4.0], 0),
    # the closer one does not hinder: the hindering one is chosen even though farther
    ("closer-not-hindering", [circle(3.0, 7.0, 1.0), circle(9.0, 0.0, 1.0)], None, 1),
    # enlarged radius 1 + 3 = 4 = the distance from the centre to the path: tangent, a hit
    ("tangent", [circle(8.0, 4.0, 1.0)], None, 0),
    ("tangent-below", [circle(8.0, -4.0, 1.0)], None, 0),
    ("just-clear", [circle(8.0, math.nextafter(4.0, 5.0), 1.0)], None, -1),
    ("inside-obstacle", [circle(0.5, 0.0, 1.0)], None, 0),  # leader inside: distance 0
    ("none", [], None, -1),
]


@pytest.mark.parametrize(
    ("obstacles", "distances", "expected"),
    [pytest.param(o, d, e, id=name) for name, o, d, e in SELECTION_CASES],
)
def test_select_obstacle_table(
    obstacles: list[list[float]], distances: list[float] | None, expected: int
) -> None:
    enc = np.asarray(obstacles, dtype=np.float64).reshape(-1, 5)
    dist = boundary_distance(0.0, 0.0, enc) if distances is None else np.asarray(distances)
    got = select_obstacle(0.0, 0.0, 30.0, 0.0, enc, dist, D_MAX, ENLARGEMENT)
    assert got == expected


def test_table_distances_are_exact() -> None:
    """The range and tie cases rely on exactly representable boundary distances."""
    d = boundary_distance(0.0, 0.0, np.array([circle(11.5, 0.0, 1.5), circle(12.0, 0.0, 1.5)]))
    assert d.tolist() == [10.0, 10.5]
    d = boundary_distance(0.0, 0.0, np.array([circle(7.0, 1.0, 0.5), circle(7.0, -1.0, 0.5)]))
    assert d[0] == d[1]


def test_select_obstacle_rotated_segment_and_ellipse() -> None:
    """A goal off the x axis, a rotated ellipse: the selection is frame-free."""
    ang = 0.7
    c, s = math.cos(ang), math.sin(ang)

    def rot(x: float, y: float) -> tuple[float, float]:
        return 5.0 + c * x - s * y, -3.0 + s * x + c * y

    leader, goal = rot(0.0, 0.0), rot(40.0, 0.0)
    ahead = [*rot(8.0, 2.0), 3.0, 1.5, ang]  # long axis along the path, 2 m off it
    aside = [*rot(8.0, 7.0), 3.0, 1.5, ang + 0.5 * math.pi]  # 7 - (3 + 3) = 1 m clear
    enc = np.array([aside, ahead])
    dist = boundary_distance(*leader, enc)
    assert select_obstacle(*leader, *goal, enc, dist, D_MAX, ENLARGEMENT) == 1
    assert select_obstacle(*leader, *goal, enc[:1], dist[:1], D_MAX, ENLARGEMENT) == -1


# --------------------------------------------------------------------------- segment test


@pytest.mark.parametrize(
    ("seg", "hit"),
    [
        ((0.0, 0.0, 10.0, 0.0), True),  # through the centre
        ((0.0, 1.0, 10.0, 1.0), True),  # tangent to the top (b = 1)
        ((0.0, -1.0, 10.0, -1.0), True),  # tangent to the bottom
        ((0.0, 1.0 + 1e-12, 10.0, 1.0 + 1e-12), False),
        ((7.0, 0.0, 10.0, 0.0), True),  # end point on the boundary (a = 2)
        ((7.0 + 1e-12, 0.0, 10.0, 0.0), False),
        ((5.0, 0.0, 5.0, 0.0), True),  # degenerate segment at the centre
        ((9.0, 0.0, 9.0, 0.0), False),  # degenerate segment outside
        ((0.0, -3.0, 10.0, 3.0), True),  # crossing diagonally
        ((0.0, 4.0, 2.0, 2.0), False),  # the line meets the ellipse, the segment does not
        ((5.5, 0.2, 5.6, 0.3), True),  # wholly inside
    ],
)
def test_segment_hits_ellipse(seg: tuple[float, float, float, float], hit: bool) -> None:
    e = np.array([5.0, 0.0, 2.0, 1.0, 0.0])
    assert bool(segment_hits_ellipse(*seg, e)) is hit
    # direction of the segment does not matter
    assert bool(segment_hits_ellipse(seg[2], seg[3], seg[0], seg[1], e)) is hit


def test_segment_hits_ellipse_against_shapely(rng: np.random.Generator) -> None:
    """Random segments and ellipses: the same answer as shapely, except within 1e-4 m of
    tangency (decided by polygons of the ellipses shrunk and grown by 1e-4 m)."""
    n = 2000
    ell = np.column_stack(
        (
            rng.uniform(-5, 5, n),
            rng.uniform(-5, 5, n),
            rng.uniform(0.5, 4.0, n),
            rng.uniform(0.3, 3.0, n),
            rng.uniform(-math.pi, math.pi, n),
        )
    )
    p = rng.uniform(-12, 12, (n, 4))
    got = segment_hits_ellipse(p[:, 0], p[:, 1], p[:, 2], p[:, 3], ell)
    lines = shapely.linestrings(np.stack((p[:, :2], p[:, 2:]), axis=1))
    margin = np.array([0.0, 0.0, 1e-4, 1e-4, 0.0])
    inner = np.array([_ellipse_polygon(e, 1000) for e in ell - margin])
    outer = np.array([_ellipse_polygon(e, 1000) for e in ell + margin])
    hit_inner, hit_outer = shapely.intersects(inner, lines), shapely.intersects(outer, lines)
    decided = hit_inner == hit_outer
    assert decided.sum() > 0.99 * n
    np.testing.assert_array_equal(got[decided], hit_inner[decided])
    assert 0.1 * n < int(got.sum()) < 0.9 * n  # both answers well represented


def test_enlarge_and_normalised_frame() -> None:
    e = np.array([[1.0, 2.0, 3.0, 1.5, 0.5]])
    big = enlarge(e, 3.0)
    np.testing.assert_array_equal(big, [[1.0, 2.0, 6.0, 4.5, 0.5]])
    np.testing.assert_array_equal(e, [[1.0, 2.0, 3.0, 1.5, 0.5]])  # not modified
    # the ellipse maps onto the unit circle
    t = np.linspace(0, 2 * np.pi, 50)
    c, s = math.cos(0.5), math.sin(0.5)
    px = 1.0 + c * 6.0 * np.cos(t) - s * 4.5 * np.sin(t)
    py = 2.0 + s * 6.0 * np.cos(t) + c * 4.5 * np.sin(t)
    u, w = to_normalised(px, py, big[0])
    np.testing.assert_allclose(np.hypot(u, w), 1.0, atol=SAME_FORMULA)
    np.testing.assert_allclose(np.arctan2(w, u), np.angle(np.exp(1j * t)), atol=1e-12)


# --------------------------------------------------------------------------- direction


@pytest.mark.parametrize(
    ("leader", "m"),
    [
        ((0.0, 0.0), 1.0),  # on the obstacle→goal axis: the tie goes to +1
        ((35.0, 0.0), 1.0),  # on the axis beyond the obstacle
        ((0.0, 1.0), 1.0),  # left of the axis
        ((0.0, -1.0), -1.0),  # right of the axis
        ((12.0, -0.001), -1.0),
    ],
)
def test_avoidance_direction_from_the_obstacle_frame(leader: tuple[float, float], m: float) -> None:
    """Obstacle at (10, 0), goal at (30, 0): α = 0 exactly, y' = y."""
    alpha = math.atan2(0.0 - 0.0, 30.0 - 10.0)
    xp, yp = obstacle_frame(*leader, 10.0, 0.0, alpha)
    assert float(xp) == leader[0] - 10.0
    assert float(yp) == leader[1]
    assert float(avoidance_direction(yp)) == m


@pytest.mark.parametrize("side", [1.0, -1.0])
def test_avoidance_direction_with_a_tilted_axis(side: float) -> None:
    """Goal north-east of the obstacle: left of the axis is its north-west side."""
    cx, cy, gx, gy = 3.0, -2.0, 23.0, 18.0  # α = 45°
    alpha = math.atan2(gy - cy, gx - cx)
    leader = (cx - 10.0 - side * 2.0, cy - 10.0 + side * 2.0)  # behind, off the axis
    xp, yp = obstacle_frame(*leader, cx, cy, alpha)
    assert float(xp) < 0.0
    assert float(avoidance_direction(yp)) == side


# --------------------------------------------------------------------------- deactivation
CYCLE = np.array(circle(10.0, 0.0, 4.5))  # enlarged, goal (30, 0), α = 0


@pytest.mark.parametrize(
    ("leader", "expected"),
    [
        ((5.0, -5.0), False),  # x' < 0 and the segment crosses the cycle
        ((10.0, 6.0), False),  # x' = 0 (not > 0), segment clear: still orbiting
        ((3.0, 8.0), False),  # x' < 0, segment clear
        # x' > 0, a hair inside the cycle, the way to the goal leaves it: free.  Regression:
        # counting any segment from inside as blocked kept leaders orbiting for good.
        ((12.0, -2.0), True),
        ((10.5, -4.4), False),  # x' > 0, inside near the bottom, the way goes deeper
        ((16.0, -3.0), True),  # x' > 0 and clear
        ((math.nextafter(10.0, 11.0), 6.0), True),  # smallest x' > 0, segment clear
    ],
)
def test_should_deactivate(leader: tuple[float, float], expected: bool) -> None:
    assert should_deactivate(*leader, 30.0, 0.0, CYCLE, 0.0) is expected


def test_deactivation_table_premises() -> None:
    """Check the geometric premises of the table with the kernels themselves."""
    crosses = {p: bool(segment_hits_ellipse(*p, 30.0, 0.0, CYCLE)) for p in [(5.0, -5.0)]}
    crosses |= {p: bool(segment_hits_ellipse(*p, 30.0, 0.0, CYCLE)) for p in [(10.0, 6.0)]}
    crosses |= {p: bool(segment_hits_ellipse(*p, 30.0, 0.0, CYCLE)) for p in [(16.0, -3.0)]}
    assert crosses == {(5.0, -5.0): True, (10.0, 6.0): False, (16.0, -3.0): False}


# --------------------------------------------------------------------------- distance


def _ellipse_polygon(e: np.ndarray, n: int) -> shapely.Polygon:
    t = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    c, s = math.cos(e[4]), math.sin(e[4])
    ex, ey = e[2] * np.cos(t), e[3] * np.sin(t)
    return shapely.Polygon(np.column_stack((e[0] + c * ex - s * ey, e[1] + s * ex + c * ey)))


def _random_points(rng: np.random.Generator, e: np.ndarray, n: int, inside: bool) -> tuple:
    phi = rng.uniform(-math.pi, math.pi, n)
    rho = rng.uniform(0.0, 0.999, n) if inside else rng.uniform(1.001, 4.0, n)
    # a few points on the ellipse's own axes (Newton's degenerate starts)
    phi[:8] = np.array([0.0, 0.5, 1.0, 1.5, 2.0, -0.5, -1.0, -1.5]) * math.pi
    if inside:
        rho[:2] = 0.0
    u, w = rho * np.cos(phi), rho * np.sin(phi)
    c, s = math.cos(e[4]), math.sin(e[4])
    xp, yp = e[2] * u, e[3] * w
    return e[0] + c * xp - s * yp, e[1] + s * xp + c * yp


def _shapely_signed_distance(px: np.ndarray, py: np.ndarray, e: np.ndarray) -> np.ndarray:
    poly = _ellipse_polygon(e, POLYGON_VERTICES)
    pts = shapely.points(px, py)
    d = shapely.distance(pts, poly.exterior)
    return np.where(shapely.contains(poly, pts), -d, d)


@pytest.mark.parametrize("inside", [False, True], ids=["outside", "inside"])
@pytest.mark.parametrize("elongation", ["a>=b", "b>a"])
def test_ellipse_signed_distance_against_shapely(
    rng: np.random.Generator, inside: bool, elongation: str
) -> None:
    for _ in range(6):
        a = rng.uniform(0.5, 8.0)
        b = rng.uniform(0.2, 1.0) * a
        if elongation == "b>a":
            a, b = b, a
        e = np.array([rng.uniform(-50, 50), rng.uniform(-50, 50), a, b, rng.uniform(-4, 4)])
        px, py = _random_points(rng, e, 200, inside)
        got = ellipse_signed_distance(px, py, e[None, :])[:, 0]
        want = _shapely_signed_distance(px, py, e)
        assert np.all((got < 0.0) == inside)
        np.testing.assert_allclose(got, want, rtol=0.0, atol=POLYGON_DISTANCE)


def test_ellipse_signed_distance_broadcasts_over_ellipses(rng: np.random.Generator) -> None:
    ell = np.array([[0.0, 0.0, 3.0, 1.0, 0.2], [10.0, 0.0, 1.0, 1.0, 0.0], [0.0, 8.0, 2, 1, 1]])
    px, py = rng.uniform(-5, 15, (4, 5)), rng.uniform(-5, 15, (4, 5))
    got = ellipse_signed_distance(px, py, ell)
    assert got.shape == (4, 5, 3)
    for j in range(3):
        np.testing.assert_allclose(
            got[..., j], ellipse_signed_distance(px, py, ell[j : j + 1])[..., 0], atol=1e-12
        )
    # circle: exact
    np.testing.assert_allclose(got[..., 1], np.hypot(px - 10.0, py) - 1.0, atol=1e-12)
    assert ellipse_signed_distance(px, py, np.zeros((0, 5))).shape == (4, 5, 0)


# --------------------------------------------------------------------------- select (batch)
PAPER_OBSTACLE = np.array([[40.0, 0.5, 3.0, 1.5, math.radians(30.0)]])
AXIS_OBSTACLE = np.array([[60.0, 0.0, 3.0, 1.5, 0.0]])
SHAPE_F, SHAPE_FN = 0, 1
L_F = np.array([[0.0, -2.0, 2.0], [0.0, -2.0, 2.0]])  # l of F: R_f = 2
GOAL_X, GOAL_Y = np.array([90.0, 90.0]), np.array([0.0, 0.0])


def _params(**kw: object) -> AvoidParams:
    base: dict[str, object] = {
        "enabled": True,
        "margin": 1.0,
        "formation_margin": math.nan,
        "literal": False,
        "mu0": 1.0,
        "speed_factor": 0.5,
        "curvature_feedforward": True,
        "detect_range": D_MAX,
        "during": np.array([SHAPE_FN, SHAPE_FN]),
        "after": np.array([SHAPE_F, SHAPE_F]),
        "corridor": False,
        "corridor_lookahead": 10.0,
        "corridor_probe": 10.0,
        "corridor_during": np.array([-1, -1]),
        "corridor_after": np.array([-1, -1]),
        "corridor_need": np.zeros((2, 2)),
    }
    base.update(kw)
    return AvoidParams(**base)  # type: ignore[arg-type]


class Batch:
    """Two fleets stepped by hand through :func:`select`; shapes follow the requests."""

    def __init__(self, params: AvoidParams) -> None:
        self.params = params
        self.state = AvoidState.initial(2, 1)
        self.shape = np.array([SHAPE_F, SHAPE_F])
        self.obstacles = [PAPER_OBSTACLE, AXIS_OBSTACLE]
        self.ids = [np.arange(1), np.arange(1)]

    def __call__(self, poses: list[list[tuple[float, float]]]) -> np.ndarray:
        xy = np.asarray(poses, dtype=np.float64)  # (B, N, 2)
        l_nom = np.where(self.shape[:, None] == SHAPE_F, L_F, 0.0)
        self.state, req = select(
            self.state,
            xy[..., 0],
            xy[..., 1],
            GOAL_X,
            GOAL_Y,
            self.obstacles,
            self.ids,
            l_nom,
            self.shape,
            self.params,
        )
        self.shape = np.where(req >= 0, req, self.shape)
        return req


def _follow(leader: tuple[float, float]) -> list[tuple[float, float]]:
    return [leader, (leader[0] - 4.0, leader[1] - 2.0), (leader[0] - 4.0, leader[1] + 2.0)]


def test_select_batch_sequence() -> None:
    run = Batch(_params())
    alpha0 = math.atan2(0.0 - 0.5, 90.0 - 40.0)
    # 1: fleet 0 detects the paper obstacle ~6 m ahead (right of its axis: m = -1);
    #    fleet 1 is 37 m from its obstacle: nothing.
    req = run([_follow((31.0, 0.0)), _follow((20.0, 0.5))])
    st = run.state
    assert req.tolist() == [SHAPE_FN, -1]
    assert st.active.tolist() == [True, False]
    assert st.m[0] == -1.0
    assert st.alpha[0] == pytest.approx(alpha0, abs=1e-15)
    # enlarged by Mv + R_f = 1 + max|l| of F = 3
    np.testing.assert_allclose(st.cycle[0], [40.0, 0.5, 6.0, 4.5, math.radians(30.0)])
    np.testing.assert_array_equal(st.obstacle[0], PAPER_OBSTACLE[0])
    assert np.isnan(st.cycle[1]).all()
    assert st.obstacle_id.tolist() == [0, -1]
    # 2: fleet 0 now left of its axis, still behind: active, m frozen at -1, no new request.
    #    fleet 1 detects its obstacle, left of the axis: m = +1, F -> Fn.
    req = run([_follow((36.0, 6.0)), _follow((50.0, 1.0))])
    st = run.state
    assert req.tolist() == [-1, SHAPE_FN]
    assert st.active.tolist() == [True, True]
    assert st.m.tolist() == [-1.0, 1.0]
    # the cycle of fleet 1 is enlarged by Mv + R_f of F, the shape in force at activation
    np.testing.assert_array_equal(st.cycle[1], [60.0, 0.0, 6.0, 4.5, 0.0])
    # 3: fleet 0 past the obstacle (x' > 0) with [leader, goal] clear: deactivated, waiting
    #    for the followers (x' about 4 and 7 < max(a_lc, b_lc) = 6 for one of them).
    req = run([[(50.0, -3.0), (44.0, -3.0), (47.0, -3.0)], _follow((58.0, 6.0))])
    st = run.state
    assert req.tolist() == [-1, -1]
    assert st.active.tolist() == [False, True]
    assert st.return_pending.tolist() == [True, False]
    assert st.m[0] == -1.0  # kept (recorded) after deactivation
    # 4: every follower of fleet 0 past x' > 6: Fn -> F.  Fleet 1 past its obstacle.
    req = run([[(55.0, -3.0), (48.0, -3.0), (48.0, -2.0)], [(67.0, 5.0), (62.0, 5.0), (66.0, 5.0)]])
    st = run.state
    assert req.tolist() == [SHAPE_F, -1]
    assert st.active.tolist() == [False, False]
    assert st.return_pending.tolist() == [False, True]
    # 5: fleet 1's last follower exactly at x' = max(a_lc, b_lc) = 6: not yet (strict >)
    req = run([[(58.0, -3.0), (51.0, -3.0), (51.0, -2.0)], [(68.0, 5.0), (66.0, 5.0), (67.0, 4.0)]])
    assert req.tolist() == [-1, -1]
    assert run.state.return_pending.tolist() == [False, True]
    # 6: both followers beyond: Fn -> F for fleet 1
    req = run([[(60.0, -3.0), (53.0, -3.0), (53.0, -2.0)], [(69.0, 5.0), (66.5, 5.0), (67.0, 4.0)]])
    assert req.tolist() == [-1, SHAPE_F]
    st = run.state
    assert st.return_pending.tolist() == [False, False]
    assert run.shape.tolist() == [SHAPE_F, SHAPE_F]
    # 7: nothing left to do
    req = run([[(61.0, -3.0), (54.0, -3.0), (54.0, -2.0)], [(70.0, 5.0), (67.5, 5.0), (68.0, 4.0)]])
    assert req.tolist() == [-1, -1]
    assert run.state.active.tolist() == [False, False]


def test_select_sequence_premises() -> None:
    """Geometric premises of the batch sequence, checked with the kernels."""
    cyc0 = enlarge(PAPER_OBSTACLE, ENLARGEMENT)[0]
    alpha0 = math.atan2(-0.5, 50.0)
    d = boundary_distance(31.0, 0.0, PAPER_OBSTACLE)[0]
    assert 5.0 < d < D_MAX
    assert boundary_distance(20.0, 0.5, AXIS_OBSTACLE)[0] > D_MAX
    assert boundary_distance(50.0, 1.0, AXIS_OBSTACLE)[0] < D_MAX
    xp, yp = obstacle_frame(31.0, 0.0, 40.0, 0.5, alpha0)
    assert float(xp) < 0.0
    assert float(yp) < 0.0
    xp, yp = obstacle_frame(36.0, 6.0, 40.0, 0.5, alpha0)
    assert float(xp) < 0.0
    assert float(yp) > 0.0
    xp, _ = obstacle_frame(np.array([44.0, 47.0]), -3.0, 40.0, 0.5, alpha0)
    assert xp.min() < 6.0 < xp.max()
    xp, _ = obstacle_frame(np.array([48.0, 48.0]), np.array([-3.0, -2.0]), 40.0, 0.5, alpha0)
    assert xp.min() > 6.0
    assert not bool(segment_hits_ellipse(50.0, -3.0, 90.0, 0.0, cyc0))


def test_select_reactivation_keeps_direction() -> None:
    """Re-activating on the same obstacle (e.g. after deactivation, or a grown lidar
    ellipse) keeps the frozen m and α; a request is made only if the shape differs."""
    run = Batch(_params())
    run([_follow((31.0, 0.0)), _follow((0.0, 0.0))])
    assert run.state.m[0] == -1.0
    alpha = float(run.state.alpha[0])
    run([[(50.0, -3.0), (44.0, -3.0), (47.0, -3.0)], _follow((0.0, 0.0))])
    assert not run.state.active[0]
    assert run.state.return_pending[0]
    # back in front of the obstacle, now left of its axis: the same obstacle again
    req = run([_follow((33.0, 3.0)), _follow((0.0, 0.0))])
    assert run.state.active[0]
    assert run.state.m[0] == -1.0
    assert float(run.state.alpha[0]) == alpha
    assert not run.state.return_pending[0]
    assert req.tolist() == [-1, -1]  # still in Fn: no request


def test_select_without_reconfiguration_and_disabled() -> None:
    params = _params(during=np.array([-1, -1]), after=np.array([-1, -1]))
    run = Batch(params)
    req = run([_follow((31.0, 0.0)), _follow((50.0, -1.0))])
    assert req.tolist() == [-1, -1]
    assert run.state.active.tolist() == [True, True]
    assert run.state.m.tolist() == [-1.0, -1.0]
    req = run([[(50.0, -3.0), (44.0, -3.0), (47.0, -3.0)], _follow((70.0, -5.0))])
    assert req.tolist() == [-1, -1]
    assert run.state.active.tolist() == [False, False]
    assert run.state.return_pending.tolist() == [False, False]
    off = Batch(_params(enabled=False))
    assert off([_follow((31.0, 0.0)), _follow((50.0, -1.0))]).tolist() == [-1, -1]
    assert not off.state.active.any()


def test_select_explicit_formation_margin() -> None:
    run = Batch(_params(formation_margin=0.5))
    run([_follow((31.0, 0.0)), _follow((0.0, 0.0))])
    np.testing.assert_allclose(run.state.cycle[0, 2:4], [4.5, 3.0])


def test_cycle_setpoint_is_the_field_at_the_leader() -> None:
    run = Batch(_params())
    run([_follow((31.0, 0.0)), _follow((0.0, 0.0))])
    x, y = np.array([[31.0], [0.0]]), np.array([[0.0], [0.0]])
    theta_d, v_t, c_t = cycle_setpoint(x, y, np.array([[1.5], [1.5]]), run.state, run.params)
    cx, cy, a, b, om = run.state.cycle[0]
    coef = ellipse_coefficients(a, b, om)
    k, mu = field_scales(a, b, 1.0, literal=False)
    fx, fy = limit_cycle_field(31.0 - cx, 0.0 - cy, coef, -1.0, k, mu)
    assert float(theta_d[0, 0]) == pytest.approx(float(field_heading(fx, fy)), abs=1e-15)
    kappa = float(field_curvature(31.0 - cx, 0.0 - cy, coef, -1.0, k, mu))
    assert float(c_t[0, 0]) == pytest.approx(kappa, rel=1e-15, abs=1e-15)
    np.testing.assert_array_equal(v_t, [[0.75], [0.75]])
    # inactive member (NaN cycle): finite placeholder values
    assert np.isfinite(theta_d).all()
    assert np.isfinite(c_t).all()
