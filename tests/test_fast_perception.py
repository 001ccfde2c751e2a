"""Compiled LIDAR perception (``formnav.sensing.perception``) against the numpy reference.

SPEC §6.7: segmentation, enclosing ellipse, bounded point memory, track update and the
whole fleet perception step, compared with :mod:`formnav.reference.perception` and
:func:`formnav.reference.sensing.perceive`.  Ids, association, last-seen steps and the stored
points must be identical; ellipses agree to ``ORACLE`` (the covariance is summed in
another order than numpy's BLAS), ``omega`` modulo π (an axis direction).
"""

from __future__ import annotations

import math

import numba
import numpy as np
import pytest

from formnav import load_scenario
from formnav.config import PerceptionConfig
from formnav.reference.lidar import hit_points
from formnav.reference.perception import (
    TrackedObstacle,
    enclosing_ellipse,
    reduce_points,
    segment_scan,
    update_tracks,
)
from formnav.reference.sensing import (
    LidarSetup,
    fleet_scan,
    obstacle_returns,
    perceive,
)
from formnav.sensing import perception as fp
from formnav.sensing.world import World, build_world
from formnav.sim.state import build_setup
from tolerances import ORACLE, SAME_FORMULA

#: The scenario defaults of the perception settings the loop forms take as arguments.
MAX_POINTS = PerceptionConfig().max_points
FLEET_MARGIN = PerceptionConfig().fleet_margin


def _assert_same_ellipse(ref: tuple[float, ...], got: tuple[float, ...]) -> None:
    np.testing.assert_allclose(got[:4], ref[:4], rtol=0.0, atol=ORACLE)
    d_omega = (got[4] - ref[4] + 0.5 * math.pi) % math.pi - 0.5 * math.pi
    assert abs(d_omega) <= ORACLE, (ref, got)


def _assert_same_tracks(
    ref: tuple[TrackedObstacle, ...], got: tuple[TrackedObstacle, ...], points_atol: float = 0.0
) -> None:
    assert [t.id for t in got] == [t.id for t in ref]
    assert [t.last_seen_step for t in got] == [t.last_seen_step for t in ref]
    for r, g in zip(ref, got, strict=True):
        assert g.points.shape == r.points.shape
        np.testing.assert_allclose(g.points, r.points, rtol=0.0, atol=points_atol)
        _assert_same_ellipse(tuple(r.ellipse), tuple(g.ellipse))


def _pack(clusters: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    coff = np.zeros(len(clusters) + 1, dtype=np.int64)
    coff[1:] = np.cumsum([c.shape[0] for c in clusters])
    cpts = np.concatenate(clusters) if clusters else np.zeros((0, 2))
    return np.ascontiguousarray(cpts, dtype=np.float64), coff


def _store_update(
    store: fp.TrackStore,
    clusters: list[np.ndarray],
    step: int,
    *,
    max_points: int = 2000,
    max_age: int | None = None,
    match_points: bool = True,
) -> int:
    cpts, coff = _pack(clusters)
    n: int = fp.update_tracks_into(
        *store, cpts, coff, len(clusters), step, 1.0, max_points, 0.01, 0.2, match_points,
        -1 if max_age is None else max_age,
    )  # fmt: skip
    return n


# ---------------------------------------------------------------------- segmentation


def _segments(pts: np.ndarray, gap: float, min_points: int, wrap: bool) -> list[np.ndarray]:
    cpts = np.empty((pts.shape[0], 2))
    coff = np.zeros(pts.shape[0] + 1, dtype=np.int64)
    nc = fp.segment_into(pts, gap, min_points, wrap, cpts, coff, 0)
    return [cpts[coff[c] : coff[c + 1]] for c in range(nc)]


def test_segment_scan_matches_reference(rng: np.random.Generator) -> None:
    merged = 0
    for _ in range(400):
        r = int(rng.integers(1, 60))
        pts = np.cumsum(rng.normal(scale=0.3, size=(r, 2)), axis=0)
        pts[rng.random(r) < 0.15] = np.nan
        if rng.random() < 0.3:  # close the loop: last beam next to the first
            pts[-1] = pts[0] + 0.1
        wrap, min_points = bool(rng.integers(2)), int(rng.integers(1, 4))
        ref = segment_scan(pts, 0.5, min_points, wrap)
        got = _segments(pts, 0.5, min_points, wrap)
        assert len(got) == len(ref)
        for a, b in zip(ref, got, strict=True):
            np.testing.assert_array_equal(b, a)
        merged += wrap and len(segment_scan(pts, 0.5, 1, True)) < len(segment_scan(pts, 0.5, 1))
    assert merged > 10  # the wrap-around merge was exercised


def test_segment_into_appends_after_existing_clusters() -> None:
    pts = np.array([[0.0, 0.0], [0.1, 0.0], [0.2, 0.0], [np.nan, np.nan], [3.0, 0.0]] * 2)
    cpts = np.empty((20, 2))
    coff = np.zeros(21, dtype=np.int64)
    nc = fp.segment_into(pts, 0.5, 1, False, cpts, coff, 0)
    nc = fp.segment_into(pts[::-1].copy(), 0.5, 3, False, cpts, coff, nc)
    assert nc == 6
    np.testing.assert_array_equal(coff[: nc + 1], [0, 3, 4, 7, 8, 11, 14])
    np.testing.assert_array_equal(cpts[8:11], pts[2::-1])
    with pytest.raises(ValueError, match="gap"):
        fp.segment_into(pts, 0.0, 1, False, cpts, coff, 0)


# --------------------------------------------------------------------------- ellipse


def test_enclosing_ellipse_matches_reference(rng: np.random.Generator) -> None:
    sets = [
        np.array([[3.0, 4.0]]),
        np.array([[1.0, 1.0], [1.0, 1.0], [1.0, 1.0]]),
        np.array([[0.0, 0.0], [2.0, 1.0]]),
        np.array([[0.0, 0.0], [-2.22044605e-25, 1e-9]]),  # axis just above π/2
        np.array([[-1.0, 0.0], [1.0, 0.0], [0.0, 0.5], [0.0, -0.5]]),
        np.stack((np.linspace(0, 1, 7), np.linspace(0, 3, 7)), axis=1),  # collinear
        np.stack((np.cos(np.linspace(0, 2 * np.pi, 40)), np.sin(np.linspace(0, 2 * np.pi, 40))), 1),
    ]
    for _ in range(300):
        k = int(rng.integers(1, 80))
        scale = rng.uniform(0.01, 5.0, 2)
        rot = rng.uniform(-np.pi, np.pi)
        c, s = math.cos(rot), math.sin(rot)
        p = rng.normal(size=(k, 2)) * scale
        sets.append(p @ np.array([[c, s], [-s, c]]) + rng.uniform(-80.0, 80.0, 2))
    for pts in sets:
        for b_min in (0.2, 1e-3):
            ref = enclosing_ellipse(pts, b_min)
            got = fp.enclosing_ellipse_nb(np.ascontiguousarray(pts, dtype=np.float64), b_min)
            _assert_same_ellipse(tuple(ref), got)


@numba.njit(cache=True)
def _eigh_nb(cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return np.linalg.eigh(cov)  # type: ignore[no-any-return]


def test_numba_eigh_is_numpy_eigh(rng: np.random.Generator) -> None:
    """The ellipse fit's principal axis: numba's LAPACK path gives numpy's bits."""
    covs = [np.zeros((2, 2)), np.eye(2), np.diag([1.0, 1.0 + 1e-15])]
    for i in range(2000):
        a = rng.normal(size=(2, 2)) * (1e-9 if i % 3 == 0 else 1.0)
        covs.append(a @ a.T + (np.eye(2) if i % 3 == 0 else 0.0))
        covs.append(np.outer(a[0], a[0]))
    for cov in covs:
        w_ref, v_ref = np.linalg.eigh(cov)
        w, v = _eigh_nb(cov)
        np.testing.assert_array_equal(w, w_ref)
        np.testing.assert_array_equal(v, v_ref)


# ------------------------------------------------------------------ point memory


def _reduce(old: np.ndarray, new: np.ndarray, dedup: float, max_points: int) -> np.ndarray:
    mem = np.empty((old.shape[0] + new.shape[0], 2))
    mem[: old.shape[0]] = old
    n = fp.reduce_points_into(mem, old.shape[0], new, dedup, max_points)
    return mem[:n]


def test_reduce_points_matches_reference(rng: np.random.Generator) -> None:
    paths = {"below cap": 0, "hull + thinning": 0, "support polygon": 0}
    for _ in range(300):
        k, m = int(rng.integers(0, 60)), int(rng.integers(1, 60))
        max_points = int(rng.integers(8, 60))
        kind = rng.integers(3)
        if kind == 0:  # a few obstacles' arcs: small hulls
            t = rng.uniform(0, 2, k + m)
            pts = np.stack((np.cos(t), np.sin(t)), axis=1) * 0.5
        elif kind == 1:  # blob: many hull vertices
            pts = rng.uniform(0, 0.3, (k + m, 2))
        else:  # grid values with exact duplicates and shared cells
            pts = np.round(rng.uniform(0, 0.1, (k + m, 2)), 2)
        new = pts[k:].copy()
        if rng.random() < 0.2:
            new[0] = np.nan
        old = reduce_points(np.empty((0, 2)), pts[:k], 0.01, 10**6) if k else np.empty((0, 2))
        dedup = 0.01 if rng.random() < 0.8 else 0.0
        ref = reduce_points(old, new, dedup, max_points)
        got = _reduce(old, new, dedup, max_points)
        assert got.shape == ref.shape
        n_all = old.shape[0] + np.isfinite(new[:, 0]).sum()
        inputs = np.concatenate((old, new))
        if not all((inputs == p).all(axis=1).any() for p in ref):
            paths["support polygon"] += 1  # computed vertices: the containing polygon
            np.testing.assert_allclose(got, ref, rtol=0.0, atol=SAME_FORMULA)
        else:
            paths["hull + thinning" if n_all > max_points else "below cap"] += 1
            np.testing.assert_array_equal(got, ref)
    assert min(paths.values()) > 5, paths


# -------------------------------------------------------------------------- tracking


def _arc(cx: float, cy: float, r: float, t0: float, t1: float, k: int) -> np.ndarray:
    t = np.linspace(t0, t1, k)
    return np.stack((cx + r * np.cos(t), cy + r * np.sin(t)), axis=1)


def test_update_tracks_sequence_matches_reference(rng: np.random.Generator) -> None:
    """Random obstacles seen piece by piece: tracks appear, grow, merge and age out."""
    events = {"merge": 0, "aged": 0, "reissued": 0, "capped": 0}
    for trial in range(16):
        centres = rng.uniform(-6.0, 6.0, (5, 2))
        max_age = None if trial % 2 else 3
        # small caps: reduce_points' hull thinning and support polygon inside the update
        # (the polygon's vertices are computed: equal to rounding)
        max_points, atol = (2000, 0.0) if trial < 12 else (40 + 20 * (trial % 2), SAME_FORMULA)
        ref: tuple[TrackedObstacle, ...] = ()
        store = fp.new_track_store(16, 2000)
        seen: set[int] = set()
        for step in range(25):
            clusters = []
            for _ in range(int(rng.integers(0, 4))):
                cx, cy = centres[rng.integers(5)]
                r = rng.uniform(0.3, 2.5)
                t0 = rng.uniform(-np.pi, np.pi)
                arc = _arc(cx, cy, r, t0, t0 + rng.uniform(0.2, 2.0), int(rng.integers(3, 60)))
                clusters.append(arc + rng.normal(scale=0.005, size=arc.shape))
            before = {t.id: t.last_seen_step for t in ref}
            ref = update_tracks(ref, clusters, step, max_points=max_points, max_age=max_age)
            n = _store_update(store, clusters, step, max_points=max_points, max_age=max_age)
            assert n == len(ref) == store.meta[0]
            _assert_same_tracks(ref, fp.tracks_from_store(store), atol)
            events["capped"] += any(t.points.shape[0] == max_points for t in ref)
            after = {t.id for t in ref}
            lost = set(before) - after
            if max_age is None:
                events["merge"] += len(lost)  # only merging removes a track
            else:
                events["aged"] += sum(step - before[i] > max_age for i in lost)
            events["reissued"] += bool((after - set(before)) & seen)
            seen |= after
    assert min(events.values()) > 0, events


def test_update_tracks_literal_centre_rule_and_bridging_merge() -> None:
    """A cluster touching two tracks merges them under the smaller id (``match_points``)."""
    left, right = _arc(0.0, 0.0, 1.0, -1.0, 1.0, 30), _arc(4.0, 0.0, 1.0, 2.0, 4.0, 30)
    bridge = np.stack((np.linspace(0.9, 3.1, 40), np.zeros(40)), axis=1)
    for match_points in (True, False):
        ref = update_tracks((), [left, right], 0, match_points=match_points)
        store = fp.new_track_store(4, MAX_POINTS)
        _store_update(store, [left, right], 0, match_points=match_points)
        ref = update_tracks(ref, [bridge], 1, match_points=match_points)
        _store_update(store, [bridge], 1, match_points=match_points)
        _assert_same_tracks(ref, fp.tracks_from_store(store))
        assert [t.id for t in ref] == ([0] if match_points else [0, 1, 2])


# ------------------------------------------------------------------------- the world


@pytest.fixture(scope="module")
def world_lidar() -> tuple[World, LidarSetup]:
    cfg = load_scenario("avoid-formation", ["perception.mode=lidar"])
    return build_world(cfg.obstacles), build_setup([cfg]).lidar


def _trajectory(n_steps: int) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """The triangle F driving past the SPEC §8.2 obstacle, the leader swerving a little."""
    poses = []
    for k in range(n_steps):
        lx, ly, lth = 28.0 + 0.6 * k, -4.2 + 0.6 * math.sin(0.2 * k), 0.15 * math.cos(0.2 * k)
        c, s = math.cos(lth), math.sin(lth)
        h, l = np.array([0.0, -4.0, -4.0]), np.array([0.0, -2.0, 2.0])
        poses.append((lx + c * h - s * l, ly + s * h + c * l, np.full(3, lth) + 0.05 * l))
    return poses


def _distance_to_footprints(pts: np.ndarray, x, y, theta, vehicle) -> np.ndarray:  # type: ignore[no-untyped-def]
    front, half = vehicle.length - vehicle.rear_overhang, 0.5 * vehicle.width
    dx, dy = pts[..., 0, None] - x, pts[..., 1, None] - y
    u, v = np.cos(theta) * dx + np.sin(theta) * dy, -np.sin(theta) * dx + np.cos(theta) * dy
    ex = np.maximum(np.maximum(-vehicle.rear_overhang - u, u - front), 0.0)
    ey = np.maximum(np.abs(v) - half, 0.0)
    return np.asarray(np.hypot(ex, ey).min(axis=-1))


def test_obstacle_returns_drop_the_fleet(world_lidar: tuple[World, LidarSetup]) -> None:
    world, lidar = world_lidar
    veh, spec = lidar.vehicle, lidar.spec
    dropped = 0
    for x, y, th in _trajectory(40)[::4]:
        ranges = fleet_scan(x, y, th, world, lidar)
        ref = obstacle_returns(x, y, th, ranges, lidar)
        got = np.empty(ref.shape)
        fp.obstacle_returns_into(
            ranges, x, y, th, lidar.beams, spec.max_range, veh.length, veh.width,
            veh.rear_overhang, FLEET_MARGIN, got,
        )  # fmt: skip
        hit = ranges < spec.max_range
        raw = hit_points(x, y, th, lidar.beams, ranges, spec.max_range)
        fleet = hit & np.isnan(got[..., 0])
        dropped += int(fleet.sum())
        # where both keep a return, it is the same point
        both = ~np.isnan(ref[..., 0]) & ~np.isnan(got[..., 0])
        np.testing.assert_array_equal(got[both], ref[both])
        # they disagree only in the sliver between shapely's 16-segment round corners
        # and the exact margin (chord sagitta 0.1 (1 - cos(π/64)) = 1.2e-4 m)
        differ = np.isnan(ref[..., 0]) != np.isnan(got[..., 0])
        if differ.any():
            d = _distance_to_footprints(raw[differ], x, y, th, veh)
            assert np.all(np.abs(d - FLEET_MARGIN) < 1.3e-4)
        # every return on a vehicle is dropped, nothing beyond the margin is
        d = _distance_to_footprints(raw[hit], x, y, th, veh)
        np.testing.assert_array_equal(np.isnan(got[..., 0])[hit], d <= FLEET_MARGIN)
    assert dropped > 100  # the vehicles do see each other


def test_perceive_sequence_matches_reference(world_lidar: tuple[World, LidarSetup]) -> None:
    world, lidar = world_lidar
    store = fp.new_track_store(8, MAX_POINTS)
    ref: tuple[TrackedObstacle, ...] = ()
    rng = np.random.default_rng(0)  # unused: noise off
    assert lidar.spec.noise_sigma == 0.0
    assert lidar.spec.dropout == 0.0
    counts = []
    for step, (x, y, th) in enumerate(_trajectory(40)):
        ref, ranges = perceive(x, y, th, ref, step, world, lidar, rng)
        n = fp.perceive_store(store, ranges, x, y, th, step, lidar)
        assert n == len(ref)
        _assert_same_tracks(ref, fp.tracks_from_store(store))
        counts.append(sum(t.points.shape[0] for t in ref))
    assert len(ref) >= 1
    assert counts[-1] > 200  # the obstacle was tracked and its memory grew


def test_perceive_wraps_full_scans(world_lidar: tuple[World, LidarSetup]) -> None:
    """360° scans (``wrap``) with the fleet right next to the obstacle."""
    world, lidar = world_lidar
    beams = np.deg2rad(np.arange(0.0, 360.0, 0.5))
    full = LidarSetup(beams, lidar.spec.model_copy(update={"fov": 2 * np.pi}), lidar.perception,
                      lidar.vehicle)  # fmt: skip
    store = fp.new_track_store(8, MAX_POINTS)
    ref: tuple[TrackedObstacle, ...] = ()
    rng = np.random.default_rng(0)
    merges = 0
    for step, (x, y, th) in enumerate(_trajectory(30)[8:30:2]):
        ref, ranges = perceive(x, y + 1.5, th, ref, step, world, full, rng)
        fp.perceive_store(store, ranges, x, y + 1.5, th, step, full)
        _assert_same_tracks(ref, fp.tracks_from_store(store))
        for scan in obstacle_returns(x, y + 1.5, th, ranges, full):
            merges += len(segment_scan(scan, wrap=True)) < len(segment_scan(scan))
    assert len(ref) >= 1
    assert merges > 0  # an obstacle straddled the first and last beams


# ------------------------------------------------------------------------ the store


def test_store_round_trip_and_capacity(world_lidar: tuple[World, LidarSetup]) -> None:
    arcs = [_arc(5.0 * i, 0.0, 1.0, 0.0, 2.0, 20) for i in range(3)]
    ref = update_tracks((), arcs, 0)
    store = fp.store_from_tracks(ref, 3, MAX_POINTS)
    _assert_same_tracks(ref, fp.tracks_from_store(store))
    np.testing.assert_array_equal(store.meta, [3, 3])
    before = [a.copy() for a in store]
    with pytest.raises(ValueError, match="max_tracks capacity"):
        _store_update(store, [_arc(20.0, 0.0, 1.0, 0.0, 2.0, 20)], 1)
    world, lidar = world_lidar
    x, y, th = _trajectory(10)[5]
    with pytest.raises(ValueError, match="4 tracks needed, max_tracks capacity is 3"):
        fp.perceive_store(store, fleet_scan(x, y, th, world, lidar), x, y, th, 1, lidar)
    for a, b in zip(before, store, strict=True):
        np.testing.assert_array_equal(b, a)  # unchanged
    with pytest.raises(ValueError, match="max_tracks=2"):
        fp.store_from_tracks(ref, 2, MAX_POINTS)
    with pytest.raises(ValueError, match="max_points"):
        fp.store_from_tracks(ref, 3, max_points=10)
    small = fp.new_track_store(4, max_points=100)
    with pytest.raises(ValueError, match="max_points capacity"):
        _store_update(small, arcs, 0)
    assert fp.tracks_from_store(fp.new_track_store(2, MAX_POINTS)) == ()
