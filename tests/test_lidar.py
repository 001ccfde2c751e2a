"""Tests of the simulated LIDAR (formnav.reference.lidar) against independent oracles.

Polygons, rectangles and vehicle footprints are checked with shapely 2 (beams as
``LineString`` intersected with ``Polygon`` boundaries); circles and ellipses with a
closed form written here independently (the implicit function sampled at three ray
parameters, ``numpy.roots`` and a Newton polish).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from formnav.reference.lidar import add_noise, beam_angles, hit_points, scan

shapely = pytest.importorskip("shapely", minversion="2.0")

TOL = 1e-9
NO_SEGMENTS = np.zeros((0, 4))
NO_OWNERS = np.zeros(0, dtype=np.int64)
NO_ELLIPSES = np.zeros((0, 5))

PENTAGON = np.array([(-1.5, -1.0), (1.5, -1.2), (1.8, 1.0), (0.0, 1.8), (-1.6, 0.9)])
CAR_LENGTH, CAR_WIDTH, CAR_REAR = 1.0, 0.5, 0.2  # footprint; rear axle 0.2 m from the back


# ----------------------------------------------------------------------------- helpers


def _rotate(points: np.ndarray, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return points @ np.array([[c, s], [-s, c]])


def _edges(vertices: np.ndarray) -> np.ndarray:
    return np.hstack([vertices, np.roll(vertices, -1, axis=0)])


def _rectangle(cx: float, cy: float, w: float, h: float, angle: float) -> np.ndarray:
    local = np.array([(-w, -h), (w, -h), (w, h), (-w, h)]) / 2.0
    return _rotate(local, angle) + np.array([cx, cy])


def _footprint(x: float, y: float, theta: float) -> np.ndarray:
    back, front = -CAR_REAR, CAR_LENGTH - CAR_REAR
    local = np.array(
        [
            (back, -CAR_WIDTH / 2),
            (front, -CAR_WIDTH / 2),
            (front, CAR_WIDTH / 2),
            (back, CAR_WIDTH / 2),
        ]
    )
    return _rotate(local, theta) + np.array([x, y])


def _segments_of(polygons: list[tuple[np.ndarray, int]]) -> tuple[np.ndarray, np.ndarray]:
    if not polygons:
        return NO_SEGMENTS, NO_OWNERS
    segs = np.vstack([_edges(v) for v, _ in polygons])
    owners = np.concatenate([np.full(len(v), o, dtype=np.int64) for v, o in polygons])
    return segs, owners


def _ellipse_oracle(ox: float, oy: float, angle: float, ell: np.ndarray) -> float:
    """First root t >= 0 of the ellipse's implicit function along the ray, else inf."""
    cx, cy, a, b, om = ell
    u = np.array([math.cos(angle), math.sin(angle)])
    rot = np.array([[math.cos(om), -math.sin(om)], [math.sin(om), math.cos(om)]])

    def f(t: float) -> float:
        q = rot.T @ (np.array([ox, oy]) + t * u - (cx, cy))
        return float((q[0] / a) ** 2 + (q[1] / b) ** 2 - 1.0)

    f0, f1, fm = f(0.0), f(1.0), f(-1.0)
    c2, c1 = 0.5 * (f1 + fm) - f0, 0.5 * (f1 - fm)
    best = math.inf
    for root in np.roots([c2, c1, f0]):
        if abs(root.imag) > 1e-7:
            continue
        t = float(root.real)
        for _ in range(3):  # Newton polish on the fitted quadratic's slope
            slope = 2.0 * c2 * t + c1
            if slope != 0.0:
                t -= f(t) / slope
        if t >= -1e-12:
            best = min(best, max(t, 0.0))
    return best


def _oracle(
    poses: np.ndarray,
    owners: np.ndarray,
    beams: np.ndarray,
    max_range: float,
    ellipses: np.ndarray,
    polygons: list[tuple[np.ndarray, int]],
) -> np.ndarray:
    out = np.full((len(poses), len(beams)), max_range)
    shapes = [(shapely.Polygon(v).boundary, o) for v, o in polygons]
    for p, ((ox, oy, th), own) in enumerate(zip(poses, owners, strict=True)):
        angles = th + beams
        ends = np.stack([ox + max_range * np.cos(angles), oy + max_range * np.sin(angles)], -1)
        starts = np.broadcast_to([ox, oy], ends.shape)
        rays = shapely.linestrings(np.stack([starts, ends], axis=1))
        origin = shapely.Point(ox, oy)
        for boundary, o in shapes:
            if o >= 0 and o == own:
                continue
            inter = shapely.intersection(rays, boundary)
            hit = ~shapely.is_empty(inter)
            dist = np.where(hit, shapely.distance(origin, inter), np.inf)
            out[p] = np.minimum(out[p], dist)
        for j, ang in enumerate(angles):
            for ell in ellipses:
                out[p, j] = min(out[p, j], _ellipse_oracle(ox, oy, ang, ell))
    return out


def _random_scene(seed: int, n_cars: int = 5, n_sensors: int = 4):
    rng = np.random.default_rng(seed)
    side = 16.0
    ellipses = []
    for _ in range(3):  # circles
        r = rng.uniform(0.3, 1.5)
        ellipses.append([*rng.uniform(0, side, 2), r, r, 0.0])
    for _ in range(3):  # rotated ellipses
        ellipses.append([*rng.uniform(0, side, 2), *rng.uniform(0.3, 2.0, 2), rng.uniform(-4, 4)])
    polygons: list[tuple[np.ndarray, int]] = []
    for _ in range(2):
        cx, cy = rng.uniform(0, side, 2)
        w, h = rng.uniform(0.3, 3.0, 2)
        polygons.append((_rectangle(cx, cy, w, h, rng.uniform(-4, 4)), -1))
    for _ in range(2):
        scale = rng.uniform(0.4, 1.2)
        polygons.append(
            (_rotate(PENTAGON * scale, rng.uniform(-4, 4)) + rng.uniform(0, side, 2), -1)
        )
    poses = np.column_stack([rng.uniform(0, side, (n_cars, 2)), rng.uniform(-4, 4, n_cars)])
    polygons += [(_footprint(*pose), i) for i, pose in enumerate(poses)]
    return np.array(ellipses), polygons, poses[:n_sensors], np.arange(n_sensors)


# ----------------------------------------------------------------------------- beam_angles


def test_beam_angles_paper_sensor() -> None:
    beams = beam_angles(math.radians(270.0), math.radians(0.5))
    assert beams.shape == (541,)
    np.testing.assert_allclose(beams[[0, 270, -1]], np.radians([-135.0, 0.0, 135.0]), atol=1e-15)
    np.testing.assert_allclose(np.diff(beams), math.radians(0.5), rtol=1e-12)


@pytest.mark.parametrize("count", [360, 100, 7])
def test_beam_angles_full_circle_has_no_duplicate(count: int) -> None:
    beams = beam_angles(2 * math.pi, 2 * math.pi / count)
    assert beams.shape == (count,)
    assert 0.0 in beams
    assert np.all(np.diff(beams) > 0)
    assert beams[0] >= -math.pi
    assert beams[-1] < math.pi
    gaps = np.diff(np.append(beams, beams[0] + 2 * math.pi))
    np.testing.assert_allclose(gaps, 2 * math.pi / count, rtol=1e-12)


# ----------------------------------------------------------------------------- oracle agreement


@pytest.mark.parametrize("seed", range(8))
def test_random_scenes_match_oracle(seed: int) -> None:
    ellipses, polygons, poses, owners = _random_scene(seed)
    beams = beam_angles(2 * math.pi, math.radians(3.0))
    max_range = 8.0
    segs, seg_owner = _segments_of(polygons)
    got = scan(*poses.T, beams, max_range, ellipses, segs, seg_owner, owners)
    want = _oracle(poses, owners, beams, max_range, ellipses, polygons)
    assert got.shape == want.shape
    assert np.all((got >= 0) & (got <= max_range))
    assert np.sum(got < max_range) > 20  # the scenes are not empty
    np.testing.assert_allclose(got, want, rtol=0, atol=TOL)


def test_workload_pentagon_fov_270_matches_oracle() -> None:
    polygons = [
        (PENTAGON + np.array([4.0, 1.0]), -1),
        (_rotate(PENTAGON, 0.7) + np.array([-3.0, 2.5]), -1),
    ]
    ellipses = np.array([[1.0, 5.0, 1.5, 1.5, 0.0], [-2.0, -4.0, 2.0, 0.8, 0.4]])
    poses = np.array([[0.0, 0.0, 0.3], [6.0, -1.0, 2.5], [4.0, 1.0, 0.0]])  # last inside
    owners = np.array([-1, -1, -1])
    beams = beam_angles(math.radians(270.0), math.radians(0.5))
    segs, seg_owner = _segments_of(polygons)
    got = scan(*poses.T, beams, 10.0, ellipses, segs, seg_owner, owners)
    want = _oracle(poses, owners, beams, 10.0, ellipses, polygons)
    np.testing.assert_allclose(got, want, rtol=0, atol=TOL)


# ----------------------------------------------------------------------------- grazing cases


def _one_beam(ellipses=NO_ELLIPSES, segments=NO_SEGMENTS, pose=(0.0, 0.0, 0.0), beam=0.0):
    segs = np.asarray(segments, dtype=float).reshape(-1, 4)
    owner = np.full(len(segs), -1)
    return float(
        scan([pose[0]], [pose[1]], [pose[2]], [beam], 10.0, ellipses, segs, owner, [0])[0, 0]
    )


@pytest.mark.parametrize(
    ("radius", "expected"),
    [
        (1.0, 5.0),  # tangent at (5, 0): discriminant exactly 0 counts as a hit
        (1.0 - 1e-6, 10.0),
        (1.0 + 1e-6, 5.0 - math.sqrt(2e-6 + 1e-12)),
    ],
)
def test_beam_tangent_to_circle(radius: float, expected: float) -> None:
    got = _one_beam(ellipses=np.array([[5.0, 1.0, radius, radius, 0.0]]))
    assert got == pytest.approx(expected, abs=1e-12)


def test_beam_tangent_to_rotated_ellipse() -> None:
    # ellipse with semi-axes (2, 1) rotated by 90°: its left-most point is (4, 0) + (-1, 0)
    got = _one_beam(ellipses=np.array([[4.0, 2.0, 2.0, 1.0, math.pi / 2]]))
    assert got == pytest.approx(4.0, abs=1e-6)  # grazing: position error ~ sqrt(rounding)
    assert _one_beam(ellipses=np.array([[4.0, 2.0 + 1e-6, 2.0, 1.0, math.pi / 2]])) == 10.0


def test_beam_through_polygon_vertex() -> None:
    diamond = np.array([(5.0, 0.0), (6.0, -1.0), (7.0, 0.0), (6.0, 1.0)])
    assert _one_beam(segments=_edges(diamond)) == pytest.approx(5.0, abs=1e-12)
    grazing = np.array([(5.0, 0.0), (6.0, -1.0), (7.0, -0.5)])  # touches the beam at one vertex
    assert _one_beam(segments=_edges(grazing)) == pytest.approx(5.0, abs=1e-12)
    shapely_range = _oracle(np.zeros((1, 3)), np.array([0]), np.zeros(1), 10.0, [], [(grazing, -1)])
    assert shapely_range[0, 0] == pytest.approx(5.0, abs=1e-12)


def test_beam_along_an_edge() -> None:
    square = np.array([(5.0, -1.0), (6.0, -1.0), (6.0, 0.0), (5.0, 0.0)])  # top edge on y = 0
    assert _one_beam(segments=_edges(square)) == pytest.approx(5.0, abs=1e-12)
    # a lone wall collinear with the beam: nearest end ahead; 0 when the sensor is on it
    assert _one_beam(segments=[[7.0, 0.0, 3.0, 0.0]]) == pytest.approx(3.0, abs=1e-12)
    assert _one_beam(segments=[[-1.0, 0.0, 3.0, 0.0]]) == 0.0
    assert _one_beam(segments=[[-3.0, 0.0, -1.0, 0.0]]) == 10.0  # behind the sensor


def test_beams_with_no_hit_and_far_sensor() -> None:
    ellipses, polygons, _, _ = _random_scene(3)
    segs, seg_owner = _segments_of(polygons)
    beams = beam_angles(2 * math.pi, math.radians(1.0))
    far = scan(
        [500.0, -300.0], [500.0, 0.0], [0.1, 2.0], beams, 10.0, ellipses, segs, seg_owner, [-1, -1]
    )
    np.testing.assert_array_equal(far, 10.0)
    assert _one_beam(ellipses=np.array([[5.0, 0.0, 1.0, 1.0, 0.0]]), beam=math.pi) == 10.0


def test_sensor_inside_an_obstacle_sees_the_exit() -> None:
    circle = np.array([[0.0, 0.0, 2.0, 2.0, 0.0]])
    assert _one_beam(ellipses=circle, pose=(0.5, 0.0, 0.0)) == pytest.approx(1.5, abs=1e-12)
    box = _edges(_rectangle(0.0, 0.0, 4.0, 2.0, 0.0))
    assert _one_beam(segments=box, pose=(0.5, 0.0, math.pi)) == pytest.approx(2.5, abs=1e-12)
    assert _one_beam(ellipses=circle, pose=(2.0, 0.0, 0.0)) == 0.0  # on the boundary


# ----------------------------------------------------------------------------- vehicles


def test_own_footprint_is_ignored_other_vehicle_is_seen() -> None:
    poses = np.array([[0.0, 0.0, 0.0], [3.0, 0.0, 0.0]])
    segs, seg_owner = _segments_of([(_footprint(*p), i) for i, p in enumerate(poses)])
    got = scan(*poses.T, [0.0, math.pi], 10.0, NO_ELLIPSES, segs, seg_owner, [0, 1])
    # car 0 looks ahead at car 1's back (x = 2.8) and behind at nothing; car 1 sees car 0's front
    np.testing.assert_allclose(got, [[2.8, 10.0], [10.0, 3.0 - 0.8]], atol=1e-12)
    alone = scan(*poses.T, [0.0, math.pi], 10.0, NO_ELLIPSES, segs, seg_owner, [-1, -1])
    assert alone[0, 0] < 1.0  # a free-standing sensor does see the footprint around it


# ----------------------------------------------------------------------------- culling


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("fov", [2 * math.pi, math.radians(270.0), math.radians(30.0)])
def test_culled_equals_brute_force(seed: int, fov: float) -> None:
    ellipses, polygons, poses, owners = _random_scene(100 + seed, n_cars=8, n_sensors=8)
    segs, seg_owner = _segments_of(polygons)
    beams = beam_angles(fov, math.radians(0.5))
    if seed % 2:
        beams = np.random.default_rng(seed).permutation(beams)  # any beam order is allowed
    for max_range in (3.0, 10.0, 40.0):
        args = (*poses.T, beams, max_range, ellipses, segs, seg_owner, owners)
        np.testing.assert_array_equal(scan(*args), scan(*args, cull=False))


def test_batch_invariance_and_shape_polymorphism() -> None:
    ellipses, polygons, poses, owners = _random_scene(7, n_cars=6, n_sensors=6)
    segs, seg_owner = _segments_of(polygons)
    beams = beam_angles(2 * math.pi, math.radians(2.0))
    together = scan(*poses.T, beams, 10.0, ellipses, segs, seg_owner, owners)
    for p in range(len(poses)):
        alone = scan(*poses[p : p + 1].T, beams, 10.0, ellipses, segs, seg_owner, owners[p : p + 1])
        np.testing.assert_array_equal(alone[0], together[p])
    grid = poses.reshape(2, 3, 3)
    shaped = scan(grid[..., 0], grid[..., 1], grid[..., 2], beams, 10.0, ellipses, segs, seg_owner,
                  owners.reshape(2, 3))  # fmt: skip
    assert shaped.shape == (2, 3, len(beams))
    np.testing.assert_array_equal(shaped.reshape(6, -1), together)


def test_empty_inputs() -> None:
    beams = beam_angles(2 * math.pi, math.radians(1.0))
    ellipses, polygons, poses, owners = _random_scene(1)
    segs, seg_owner = _segments_of(polygons)
    none = scan(
        np.zeros(0), np.zeros(0), np.zeros(0), beams, 10.0, ellipses, segs, seg_owner, NO_OWNERS
    )
    assert none.shape == (0, 360)
    bare = scan(*poses.T, beams, 10.0, NO_ELLIPSES, NO_SEGMENTS, NO_OWNERS, owners)
    assert bare.shape == (4, 360)
    np.testing.assert_array_equal(bare, 10.0)
    assert scan(*poses.T, np.zeros(0), 10.0, ellipses, segs, seg_owner, owners).shape == (4, 0)
    only_circles = scan(*poses.T, beams, 10.0, ellipses, NO_SEGMENTS, NO_OWNERS, owners)
    assert np.all(only_circles <= 10.0)
    assert hit_points(np.zeros(0), np.zeros(0), np.zeros(0), beams, none, 10.0).shape == (0, 360, 2)


# ----------------------------------------------------------------------------- properties

_coord = st.floats(-12.0, 12.0, allow_nan=False)
_size = st.floats(0.05, 4.0, allow_nan=False)
_angle = st.floats(-4.0, 4.0, allow_nan=False)
_circle_or_ellipse = st.tuples(_coord, _coord, _size, _size, _angle)
_segment = st.tuples(_coord, _coord, _coord, _coord)
_SENSORS = np.array([[0.0, 0.0, 0.0], [3.0, -2.0, 1.0], [-5.0, 4.0, -2.5]])
_BEAMS = beam_angles(2 * math.pi, math.radians(2.0))


@settings(max_examples=40)
@given(
    ellipses=st.lists(_circle_or_ellipse, max_size=4),
    segments=st.lists(_segment, max_size=6),
    extra_ellipse=st.none() | _circle_or_ellipse,
    extra_segment=st.none() | _segment,
)
@example(  # a subnormal rotation: a ray misses with q ~ 1e-311, whose qc / q overflowed
    ellipses=[(0.0, 0.0, 1.0, 1.0, 0.0)] * 3 + [(0.0, 1.0, 1.0, 0.5, 2.225073858507e-311)],
    segments=[], extra_ellipse=None, extra_segment=None,
)  # fmt: skip
def test_adding_an_obstacle_never_lengthens_a_range(
    ellipses, segments, extra_ellipse, extra_segment
) -> None:
    ell = np.array(ellipses, dtype=float).reshape(-1, 5)
    seg = np.array(segments, dtype=float).reshape(-1, 4)
    base = scan(*_SENSORS.T, _BEAMS, 8.0, ell, seg, np.full(len(seg), -1), [-1, -1, -1])
    assert np.all((base >= 0.0) & (base <= 8.0))
    if extra_ellipse is not None:
        ell = np.vstack([ell, extra_ellipse])
    if extra_segment is not None:
        seg = np.vstack([seg, extra_segment])
    more = scan(*_SENSORS.T, _BEAMS, 8.0, ell, seg, np.full(len(seg), -1), [-1, -1, -1])
    assert np.all((more >= 0.0) & (more <= 8.0))
    assert np.all(more <= base)


# ----------------------------------------------------------------------------- noise


def _clean_ranges() -> np.ndarray:
    ellipses, polygons, poses, owners = _random_scene(5)
    segs, seg_owner = _segments_of(polygons)
    return scan(*poses.T, beam_angles(2 * math.pi, math.radians(1.0)), 8.0, ellipses, segs,
                seg_owner, owners)  # fmt: skip


def test_noise_is_reproducible_and_seed_dependent() -> None:
    clean = _clean_ranges()
    a = add_noise(clean, np.random.default_rng(1), 0.05, 0.1, 8.0)
    b = add_noise(clean, np.random.default_rng(1), 0.05, 0.1, 8.0)
    c = add_noise(clean, np.random.default_rng(2), 0.05, 0.1, 8.0)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_noise_free_is_identity_and_input_untouched() -> None:
    clean = _clean_ranges()
    copy = clean.copy()
    out = add_noise(clean, np.random.default_rng(3), 0.0, 0.0, 8.0)
    np.testing.assert_array_equal(out, clean)
    noisy = add_noise(clean, np.random.default_rng(3), 0.5, 0.3, 8.0)
    np.testing.assert_array_equal(clean, copy)
    assert out is not clean
    assert noisy is not clean


def test_noise_stays_in_range_and_drops_to_max_range() -> None:
    clean = _clean_ranges()
    noisy = add_noise(clean, np.random.default_rng(4), 2.0, 0.0, 8.0)
    assert np.all((noisy >= 0.0) & (noisy <= 8.0))
    np.testing.assert_array_equal(noisy[clean == 8.0], 8.0)  # no return stays no return
    dropped = add_noise(clean, np.random.default_rng(4), 0.0, 1.0, 8.0)
    np.testing.assert_array_equal(dropped, 8.0)
    half = add_noise(np.zeros(20_000), np.random.default_rng(5), 0.0, 0.25, 8.0)
    assert np.mean(half == 8.0) == pytest.approx(0.25, abs=0.02)


# ----------------------------------------------------------------------------- hit points


def test_hit_points_lie_on_the_obstacles() -> None:
    circle = np.array([[3.0, 1.0, 1.2, 1.2, 0.0]])
    beams = beam_angles(2 * math.pi, math.radians(1.0))
    poses = np.array([[0.0, 0.0, 0.4], [6.0, 2.0, -2.0]])
    ranges = scan(*poses.T, beams, 10.0, circle, NO_SEGMENTS, NO_OWNERS, [0, 1])
    points = hit_points(*poses.T, beams, ranges, 10.0)
    assert points.shape == (2, len(beams), 2)
    hit = ranges < 10.0
    assert hit.any()
    assert (~hit).any()
    np.testing.assert_allclose(np.hypot(*(points[hit] - (3.0, 1.0)).T), 1.2, atol=1e-12)
    assert np.isnan(points[~hit]).all()


def test_beams_aimed_at_vertices_do_not_slip_between_edges() -> None:
    rng = np.random.default_rng(11)
    checked = 0
    for _ in range(40):
        vertices = _rotate(PENTAGON * rng.uniform(0.5, 2.0), rng.uniform(-4, 4)) + rng.uniform(
            -3, 3, 2
        )
        ox, oy = rng.uniform(-8, 8, 2)
        if shapely.Polygon(vertices).distance(shapely.Point(ox, oy)) < 0.5:
            continue
        rel = vertices - (ox, oy)
        aims = np.arctan2(rel[:, 1], rel[:, 0])
        ux, uy = np.cos(aims), np.sin(aims)
        prev, nxt = (
            np.roll(vertices, 1, axis=0) - (ox, oy),
            np.roll(vertices, -1, axis=0) - (ox, oy),
        )
        side_prev = ux * prev[:, 1] - uy * prev[:, 0]
        side_next = ux * nxt[:, 1] - uy * nxt[:, 0]
        enters = side_prev * side_next < -1e-6  # neighbours on both sides: the beam enters at v
        entry = shapely.distance(
            shapely.Point(ox, oy),
            shapely.intersection(
                shapely.linestrings(np.stack([np.broadcast_to([ox, oy], (5, 2)), vertices], 1)),
                shapely.Polygon(vertices).boundary,
            ),
        )
        enters &= np.abs(entry - np.hypot(rel[:, 0], rel[:, 1])) < 1e-9  # v is the first contact
        for k in np.flatnonzero(enters):
            got = scan([ox], [oy], [0.0], [aims[k]], 20.0, NO_ELLIPSES, _edges(vertices),
                       np.full(5, -1), [-1])  # fmt: skip
            assert got[0, 0] == pytest.approx(math.hypot(*rel[k]), abs=1e-9)
            checked += 1
    assert checked > 20
