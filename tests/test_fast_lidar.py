"""The compiled LIDAR (formnav.sensing.lidar) against the numpy reference
(formnav.reference.lidar).

Every comparison is to the reference functions themselves (``scan``, ``fleet_scan``,
``add_noise``, ``hit_points``, ``leader_free_width``) on random worlds: rotated
ellipses, rectangles and pentagons as edges, vehicle footprints with owners, sensors
inside and outside the bounding circles, beam sets over 2π, 2π minus one step, partial
fields of view, unsorted beams and beams beyond ±π. Ranges must agree to ``1e-12``
(they are in fact bit-identical on the platforms tested).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from formnav.behaviour.rules import free_width_ahead
from formnav.config import LidarConfig, PerceptionConfig, VehicleConfig
from formnav.reference.lidar import add_noise, beam_angles, hit_points, scan
from formnav.reference.sensing import LidarSetup, fleet_scan
from formnav.reference.sensing import leader_free_width as ref_leader_free_width
from formnav.sensing.lidar import (
    apply_noise,
    beam_grid,
    fleet_scan_into,
    fleet_segments_into,
    free_width_into,
    hit_points_into,
    leader_free_width,
    scan_grid_into,
    scan_into,
)
from formnav.sensing.world import World, footprint_segments

TOL = 1e-12
PENTAGON = np.array([(-1.5, -1.0), (1.5, -1.2), (1.8, 1.0), (0.0, 1.8), (-1.6, 0.9)])
CAR = VehicleConfig(wheelbase=0.6, length=1.0, width=0.5, rear_overhang=0.2)
NO_ELLIPSES = np.zeros((0, 5))
NO_SEGMENTS = np.zeros((0, 4))
NO_OWNERS = np.zeros(0, dtype=np.int64)


def _f(a: object) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64)


def _i(a: object) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.int64)


def _edges(vertices: np.ndarray) -> np.ndarray:
    return np.hstack([vertices, np.roll(vertices, -1, axis=0)])


def _rotate(points: np.ndarray, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return points @ np.array([[c, s], [-s, c]])


def _fast_scan(x, y, th, beams, max_range, ell, seg, seg_owner, owner) -> np.ndarray:
    x, y, th = _f(x), _f(y), _f(th)
    out = np.empty((x.shape[0], len(beams)))
    scan_into(out, x, y, th, _f(beams), float(max_range), _f(ell), _f(seg), _i(seg_owner),
              _i(owner))  # fmt: skip
    return out


def _beam_set(kind: str) -> np.ndarray:
    if kind == "full-360":
        return beam_angles(2 * math.pi, 2 * math.pi / 360)
    if kind == "full-odd":
        return beam_angles(2 * math.pi, 2 * math.pi / 101)
    if kind == "2pi-minus-step":
        step = 2 * math.pi / 100
        return beam_angles(2 * math.pi - step, step)
    if kind == "fov-270":
        return beam_angles(math.radians(270.0), math.radians(0.5))
    if kind == "fov-60":
        return beam_angles(math.radians(60.0), math.radians(1.0))
    if kind == "beyond-pi":  # a rear-looking fan straddling ±π, as relative angles > π
        return np.linspace(2.4, 3.9, 121)
    if kind == "unsorted":
        return np.random.default_rng(7).permutation(beam_angles(2 * math.pi, math.radians(2.0)))
    if kind == "irregular":
        return np.sort(np.random.default_rng(8).uniform(-3.0, 3.0, 150))
    raise AssertionError(kind)


BEAM_SETS = ["full-360", "full-odd", "2pi-minus-step", "fov-270", "fov-60", "beyond-pi",
             "unsorted", "irregular"]  # fmt: skip


def _random_world(seed: int, n_cars: int = 6):
    rng = np.random.default_rng(seed)
    side = 14.0
    ellipses = []
    for _ in range(3):
        r = rng.uniform(0.3, 1.5)
        ellipses.append([*rng.uniform(0, side, 2), r, r, 0.0])
    for _ in range(3):
        ellipses.append([*rng.uniform(0, side, 2), *rng.uniform(0.3, 2.5, 2), rng.uniform(-4, 4)])
    segs = []
    owners = []
    for _ in range(2):
        cx, cy = rng.uniform(0, side, 2)
        w, h = rng.uniform(0.3, 3.0, 2)
        rect = np.array([(-w, -h), (w, -h), (w, h), (-w, h)]) / 2.0
        segs.append(_edges(_rotate(rect, rng.uniform(-4, 4)) + np.array([cx, cy])))
        owners.append(np.full(4, -1))
    for _ in range(2):
        verts = _rotate(PENTAGON * rng.uniform(0.4, 1.5), rng.uniform(-4, 4))
        segs.append(_edges(verts + rng.uniform(0, side, 2)))
        owners.append(np.full(5, -1))
    poses = np.column_stack([rng.uniform(0, side, (n_cars, 2)), rng.uniform(-4, 4, n_cars)])
    feet = footprint_segments(poses[:, 0], poses[:, 1], poses[:, 2], CAR).reshape(-1, 4)
    segs.append(feet)
    owners.append(np.repeat(np.arange(n_cars), 4))
    # sensors: the cars, one inside an ellipse, one inside a rectangle's circle, one free
    ell = np.array(ellipses)
    inside_ell = (*ell[3, :2], rng.uniform(-4, 4))
    inside_rect = (*(segs[0][0, :2] * 0.7 + segs[0][2, :2] * 0.3), rng.uniform(-4, 4))
    free = (*rng.uniform(-5, side + 5, 2), rng.uniform(-4, 4))
    sensors = np.vstack([poses, [inside_ell, inside_rect, free]])
    sensor_owner = np.concatenate([np.arange(n_cars), [-1, -1, -1]])
    return ell, np.vstack(segs), np.concatenate(owners), sensors, sensor_owner


# ----------------------------------------------------------------------------- scan


@pytest.mark.parametrize("kind", BEAM_SETS)
@pytest.mark.parametrize("seed", range(4))
def test_scan_matches_reference_on_random_worlds(seed: int, kind: str) -> None:
    ell, seg, seg_owner, sensors, owner = _random_world(seed)
    beams = _beam_set(kind)
    max_range = 9.0
    args = (*sensors.T, beams, max_range, ell, seg, seg_owner, owner)
    want = scan(*args)
    got = _fast_scan(*args)
    assert np.sum(want < max_range) > 50  # the worlds are not empty
    np.testing.assert_allclose(got, want, rtol=0, atol=TOL)
    np.testing.assert_array_equal(got, scan(*args, cull=False))


@settings(max_examples=60)
@given(
    pose=st.tuples(st.floats(-6, 6), st.floats(-6, 6), st.floats(-7, 7)),
    shape=st.tuples(st.floats(0.05, 3), st.floats(0.05, 3), st.floats(-4, 4)),
    edge=st.tuples(*[st.floats(-6, 6)] * 4),
    kind=st.sampled_from(BEAM_SETS),
    max_range=st.floats(0.5, 12),
)
def test_scan_matches_reference_single_primitives(pose, shape, edge, kind, max_range) -> None:
    ell = np.array([[0.5, -0.5, *shape]])
    seg = np.array([edge])
    beams = _beam_set(kind)
    args = ([pose[0]], [pose[1]], [pose[2]], beams, max_range, ell, seg, [-1], [-1])
    np.testing.assert_allclose(_fast_scan(*args), scan(*args), rtol=0, atol=TOL)


def test_scan_tangent_collinear_and_inside() -> None:
    # sensor 0 (owner 0, its wall ignored): tangent to the circle; sensor 1: along the
    # wall (collinear); sensor 2: inside a rotated ellipse
    ell = np.array([[5.0, 1.0, 1.0, 1.0, 0.0], [-10.0, 0.2, 3.0, 1.0, 0.4]])
    seg = np.array([[2.0, 0.0, 4.0, 0.0]])
    beams = beam_angles(2 * math.pi, math.pi / 2)
    args = ([0.0, 0.0, -10.0], [0.0, 0.0, 0.0], [0.0, 0.0, 1.0], beams, 10.0, ell, seg, [0],
            [0, 1, -1])  # fmt: skip
    got = _fast_scan(*args)
    np.testing.assert_array_equal(got, scan(*args))
    assert got[0, 2] == 5.0
    assert got[1, 2] == 2.0
    assert np.all((got[2] > 0.0) & (got[2] < 3.0))


def test_sector_straddling_the_beam_seam() -> None:
    # a circle right behind the sensor: its sector wraps around the seam at ±π
    step = 2 * math.pi / 100
    beams = beam_angles(2 * math.pi - step, step)
    ell = np.array([[-4.0, 0.0, 1.0, 1.0, 0.0]])
    args = ([0.0], [0.0], [0.0], beams, 10.0, ell, NO_SEGMENTS, NO_OWNERS, [-1])
    got = _fast_scan(*args)
    want = scan(*args)
    assert np.sum(want < 10.0) >= 6
    assert want[0, 0] < 10.0  # both sides of the seam are hit
    assert want[0, -1] < 10.0
    np.testing.assert_array_equal(got, want)


def test_culling_tests_only_the_beams_a_primitive_can_hit() -> None:
    beams = beam_angles(2 * math.pi, 2 * math.pi / 360)
    step = 2 * math.pi / 360
    out = np.empty((1, 360))
    x, y, th = _f([0.0]), _f([0.0]), _f([0.3])
    far = np.array([[20.0, 0.0, 1.0, 1.0, 0.0]])
    assert scan_into(out, x, y, th, beams, 10.0, far, NO_SEGMENTS, NO_OWNERS, _i([-1])) == 0
    assert np.all(out == 10.0)
    for d in (2.0, 5.0, 9.5):
        circle = np.array([[-d, 0.0, 1.0, 1.0, 0.0]])  # behind: the sector wraps
        tests = scan_into(out, x, y, th, beams, 10.0, circle, NO_SEGMENTS, NO_OWNERS, _i([-1]))
        width = 2.0 * math.asin(1.0 / d) / step
        assert width - 1 <= tests <= width + 3
    inside = np.array([[0.5, 0.0, 1.0, 1.0, 0.0]])
    assert scan_into(out, x, y, th, beams, 10.0, inside, NO_SEGMENTS, NO_OWNERS, _i([-1])) == 360
    # own edges are never tested
    seg = _f(footprint_segments(np.zeros(1), np.zeros(1), np.zeros(1), CAR).reshape(-1, 4))
    assert scan_into(out, x, y, th, beams, 10.0, NO_ELLIPSES, seg, _i([0] * 4), _i([0])) == 0
    assert np.all(out == 10.0)


@pytest.mark.parametrize("kind", BEAM_SETS)
def test_beam_grid_and_scan_grid_into(kind: str) -> None:
    beams = _beam_set(kind)
    order, offsets, step = beam_grid(beams)
    assert np.all(np.diff(beams[order]) >= 0)
    np.testing.assert_allclose(offsets, beams[order] - beams.min(), atol=1e-15)
    uniform = kind not in ("irregular",)
    assert (step > 0) == uniform
    if uniform:
        assert step == pytest.approx(np.diff(np.sort(beams)).mean(), rel=1e-12)
    ell, seg, seg_owner, sensors, owner = _random_world(11)
    out = np.empty((sensors.shape[0], beams.size))
    scan_grid_into(out, _f(sensors[:, 0]), _f(sensors[:, 1]), _f(sensors[:, 2]), beams, order,
                   offsets, step, 9.0, ell, _f(seg), _i(seg_owner), _i(owner))  # fmt: skip
    want = scan(*sensors.T, beams, 9.0, ell, seg, seg_owner, owner)
    np.testing.assert_allclose(out, want, rtol=0, atol=TOL)


# ----------------------------------------------------------------------------- fleet


def _fleet_world(seed: int) -> World:
    rng = np.random.default_rng(seed)
    ell = np.array([[*rng.uniform(0, 12, 2), r, r, 0.0] for r in rng.uniform(0.5, 1.5, 3)])
    segs = np.vstack([_edges(PENTAGON + rng.uniform(0, 12, 2)) for _ in range(2)])
    return World(
        geometries=(),
        ellipses=ell,
        segments=segs,
        segment_group=np.zeros(len(segs), dtype=np.int64),
        enclosing=ell,
    )


@pytest.fixture(scope="module")
def lidar_setup() -> LidarSetup:
    step = 2 * math.pi / 180
    spec = LidarConfig(fov=2 * math.pi - step, resolution=step, max_range=10.0)
    beams = beam_angles(spec.fov, spec.resolution)
    return LidarSetup(beams=beams, spec=spec, perception=PerceptionConfig(), vehicle=CAR)


def _fast_fleet(x, y, th, world: World, lidar: LidarSetup) -> np.ndarray:
    n, s = x.shape[0], world.segments.shape[0]
    out = np.empty((n, lidar.beams.size))
    work_seg = np.empty((s + 4 * n, 4))
    work_own = np.empty(s + 4 * n, dtype=np.int64)
    v = lidar.vehicle
    fleet_scan_into(out, _f(x), _f(y), _f(th), lidar.beams, lidar.spec.max_range,
                    _f(world.ellipses), _f(world.segments), v.length, v.width, v.rear_overhang,
                    work_seg, work_own)  # fmt: skip
    return out


@pytest.mark.parametrize("seed", range(5))
def test_fleet_segments_match_reference(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = 4
    x, y, th = rng.uniform(-5, 5, n), rng.uniform(-5, 5, n), rng.uniform(-7, 7, n)
    static = _f(_fleet_world(seed).segments)
    seg = np.empty((static.shape[0] + 4 * n, 4))
    own = np.empty(static.shape[0] + 4 * n, dtype=np.int64)
    fleet_segments_into(seg, own, x, y, th, CAR.length, CAR.width, CAR.rear_overhang, static)
    feet = footprint_segments(x, y, th, CAR).reshape(-1, 4)
    np.testing.assert_array_equal(seg, np.concatenate((static, feet)))
    np.testing.assert_array_equal(own, np.r_[np.full(len(static), -1), np.repeat(np.arange(n), 4)])


@pytest.mark.parametrize("seed", range(6))
def test_fleet_scan_matches_reference(seed: int, lidar_setup: LidarSetup) -> None:
    rng = np.random.default_rng(100 + seed)
    n = 7
    x, y, th = rng.uniform(0, 12, n), rng.uniform(0, 12, n), rng.uniform(-4, 4, n)
    world = _fleet_world(seed)
    want = fleet_scan(x, y, th, world, lidar_setup)
    got = _fast_fleet(x, y, th, world, lidar_setup)
    assert np.sum(want < 10.0) > 100
    np.testing.assert_allclose(got, want, rtol=0, atol=TOL)


def test_fleet_scan_sees_others_not_itself(lidar_setup: LidarSetup) -> None:
    empty = World((), NO_ELLIPSES, NO_SEGMENTS, NO_OWNERS, NO_ELLIPSES)
    beams = lidar_setup.beams
    ahead = int(np.argmin(np.abs(beams)))
    behind = int(np.argmin(np.abs(np.abs(beams) - math.pi)))
    alone = _fast_fleet(_f([0.0]), _f([0.0]), _f([0.3]), empty, lidar_setup)
    assert np.all(alone == 10.0)  # its own footprint is invisible
    x, y, th = _f([0.0, 5.0]), _f([0.0, 0.0]), _f([0.0, 0.0])
    got = _fast_fleet(x, y, th, empty, lidar_setup)
    np.testing.assert_array_equal(got, fleet_scan(x, y, th, empty, lidar_setup))
    gap_0 = 5.0 - CAR.rear_overhang  # to the rear edge of the car ahead
    gap_1 = 5.0 - (CAR.length - CAR.rear_overhang)  # to the front edge of the car behind
    assert got[0, ahead] == pytest.approx(gap_0 / math.cos(beams[ahead]), abs=1e-12)
    assert got[1, behind] == pytest.approx(gap_1 / abs(math.cos(beams[behind])), abs=1e-12)


# ----------------------------------------------------------------------------- noise


@pytest.mark.parametrize(("sigma", "dropout"), [(0.05, 0.1), (0.0, 0.3), (0.2, 0.0), (0.0, 0.0)])
def test_add_noise_matches_reference_draws(sigma: float, dropout: float) -> None:
    clean = np.random.default_rng(1).uniform(0.0, 10.0, (5, 37))
    clean[:, ::6] = 10.0
    clean[0, :4] = 0.0
    ref_rng, fast_rng = np.random.default_rng(42), np.random.default_rng(42)
    want = add_noise(clean, ref_rng, sigma, dropout, 10.0)
    got = clean.copy()
    # the engines' draws: all normals of the scan, then all its uniforms
    normals, uniforms = fast_rng.standard_normal(clean.shape), fast_rng.random(clean.shape)
    apply_noise(got, normals, uniforms, sigma, dropout, 10.0)
    np.testing.assert_array_equal(got, want)
    assert fast_rng.bit_generator.state == ref_rng.bit_generator.state
    assert fast_rng.random() == ref_rng.random()


# ----------------------------------------------------------------------------- hit points, width


@pytest.mark.parametrize("seed", range(3))
def test_hit_points_match_reference(seed: int) -> None:
    ell, seg, seg_owner, sensors, owner = _random_world(seed)
    beams = _beam_set("fov-270")
    ranges = scan(*sensors.T, beams, 9.0, ell, seg, seg_owner, owner)
    want = hit_points(*sensors.T, beams, ranges, 9.0)
    got = np.empty(want.shape)
    hit_points_into(got, _f(sensors[:, 0]), _f(sensors[:, 1]), _f(sensors[:, 2]), beams, ranges,
                    9.0)  # fmt: skip
    assert np.isnan(want).any()
    assert not np.isnan(want).all()
    np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("seed", range(6))
def test_free_width_matches_reference(seed: int, lidar_setup: LidarSetup) -> None:
    rng = np.random.default_rng(200 + seed)
    n = 5
    x, y, th = rng.uniform(0, 12, n), rng.uniform(0, 12, n), rng.uniform(-4, 4, n)
    world = _fleet_world(seed)
    ranges = fleet_scan(x, y, th, world, lidar_setup)
    lookahead, probe = rng.uniform(2.0, 10.0), rng.uniform(0.5, 6.0)
    want = [ref_leader_free_width(x[i], y[i], th[i], ranges[i], lidar_setup, lookahead, probe)
            for i in range(n)]  # fmt: skip
    beams, max_range = lidar_setup.beams, lidar_setup.spec.max_range
    got = [leader_free_width(x[i], y[i], th[i], ranges[i], beams, max_range, lookahead, probe)
           for i in range(n)]  # fmt: skip
    np.testing.assert_array_equal(got, want)
    out = np.empty(n)
    free_width_into(out, x, y, th, ranges, beams, max_range, lookahead, probe)
    np.testing.assert_array_equal(out, want)
    assert np.isfinite(want).any() or seed > 2  # some corridors are closed


def test_free_width_sides() -> None:
    # returns at +1.5 (left) and -2.0 (right) ahead; one behind and one beyond lookahead
    beams = np.array([math.atan2(1.5, 2.0), math.atan2(-2.0, 3.0), math.pi, 0.05])
    ranges = np.array([math.hypot(2.0, 1.5), math.hypot(3.0, 2.0), 1.0, 20.0])
    got = leader_free_width(0.0, 0.0, 0.0, ranges, beams, 30.0, 10.0, 10.0)
    xs, ys = ranges * np.cos(beams), ranges * np.sin(beams)
    assert got == float(free_width_ahead(xs, ys, 10.0, 10.0))
    assert got == pytest.approx(3.5, abs=1e-12)
    assert leader_free_width(0.0, 0.0, 0.0, ranges[:1], beams[:1], 30.0, 10.0, 10.0) == math.inf


@pytest.mark.parametrize("beams", [[0.0], [0.3, -0.2], [-math.pi, 0.0]])
def test_scan_few_beams_and_empty_inputs(beams: list[float]) -> None:
    ell, seg, seg_owner, sensors, owner = _random_world(3)
    args = (*sensors.T, beams, 9.0, ell, seg, seg_owner, owner)
    np.testing.assert_allclose(_fast_scan(*args), scan(*args), rtol=0, atol=TOL)
    empty = (*sensors.T, beams, 9.0, NO_ELLIPSES, NO_SEGMENTS, NO_OWNERS, owner)
    np.testing.assert_array_equal(_fast_scan(*empty), np.full((len(sensors), len(beams)), 9.0))
    none = np.empty((0, len(beams)))
    assert scan_into(none, _f([]), _f([]), _f([]), _f(beams), 9.0, ell, seg, seg_owner,
                     _i([])) == 0  # fmt: skip
