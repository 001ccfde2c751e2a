"""Obstacle ellipses from LIDAR points (SPEC §6.7): segmentation, fit, tracking.

Scans are generated here by exact ray–ellipse intersection (``_scan``); the test does
not use ``formnav.reference.lidar``.

Measured recovery accuracy (full 360° scans at 0.5°, 3-12 sensor positions around the
obstacle at 1.5-2.5 semi-major axes, capped at 8 m; 5 ellipses from 1×0.5 to 4×0.6 m):

* centre error ≤ 0.32 % of ``a`` (often 1e-15 m: symmetric views);
* fitted / true semi-axis ratios in [1.4097, 1.4209]: the ``/√2`` box rule makes the
  fitted ellipse pass through the corners of the box around the true ellipse, i.e.
  exactly √2 = 1.4142 times its axes when the principal frame is exact; a slightly
  tilted principal frame (up to 4° for a near-circle 2.5×2 m) widens the box, missed
  extreme points between beams shrink it;
* the true ellipse lies well inside the fit: its boundary reaches at most 0.548 of the
  fitted normalised radius² (0.5 for a perfect fit).

The asserted bounds below leave some margin over these numbers: centre ≤ 1 % of
``a``, ratios in [1.40, 1.43], Ω within 5° for ``a/b ≥ 1.25``, true boundary ≤ 0.6.
A single view sees one side only: from 7 m the 3×1.5 m obstacle gives ratios
0.67 / 0.59 and a 2 m centre error (SPEC: "one-sided views underestimate depth").
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from formnav.reference.perception import (
    Ellipse,
    TrackedObstacle,
    detect,
    ellipse_contains,
    enclosing_ellipse,
    reduce_points,
    segment_scan,
    update_tracks,
)

PAPER_OBSTACLE = (40.0, 0.5, 3.0, 1.5, math.radians(30.0))  # SPEC §8.2
FULL = np.deg2rad(np.arange(0.0, 360.0, 0.5))  # 720 beams, 360°
FOV270 = np.deg2rad(np.arange(-135.0, 135.0 + 1e-9, 0.5))  # SPEC §6.7 step 1


def _scan(
    sensor: tuple[float, float],
    angles: np.ndarray,
    ellipses: list[tuple[float, float, float, float, float]],
    rmax: float = 10.0,
) -> np.ndarray:
    """World hit points (R, 2) of rays from ``sensor``; NaN rows for no return."""
    ux, uy = np.cos(angles), np.sin(angles)
    best = np.full(angles.shape, np.inf)
    for cx, cy, a, b, om in ellipses:
        c, s = math.cos(om), math.sin(om)
        dx, dy = sensor[0] - cx, sensor[1] - cy
        px, py = (dx * c + dy * s) / a, (-dx * s + dy * c) / b  # sensor, unit-circle frame
        qx, qy = (ux * c + uy * s) / a, (-ux * s + uy * c) / b  # ray direction, same frame
        qa, qb, qc = qx * qx + qy * qy, 2.0 * (px * qx + py * qy), px * px + py * py - 1.0
        assert qc > 0.0, "the sensor must be outside every ellipse"
        disc = qb * qb - 4.0 * qa * qc
        root = np.sqrt(np.where(disc >= 0.0, disc, 0.0))
        t = np.where(disc >= 0.0, (-qb - root) / (2.0 * qa), np.inf)  # nearer intersection
        best = np.minimum(best, np.where(t > 0.0, t, np.inf))
    hit = best <= rmax
    out = np.full((angles.size, 2), np.nan)
    out[hit, 0] = sensor[0] + best[hit] * ux[hit]
    out[hit, 1] = sensor[1] + best[hit] * uy[hit]
    return out


def _boundary(ell: tuple[float, float, float, float, float], n: int = 2000) -> np.ndarray:
    cx, cy, a, b, om = ell
    t = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    c, s = math.cos(om), math.sin(om)
    x, y = a * np.cos(t), b * np.sin(t)
    return np.stack((cx + x * c - y * s, cy + x * s + y * c), axis=1)


def _norm_radius2(ell: tuple[float, float, float, float, float], pts: np.ndarray) -> np.ndarray:
    cx, cy, a, b, om = ell
    dx, dy = pts[:, 0] - cx, pts[:, 1] - cy
    c, s = math.cos(om), math.sin(om)
    return np.asarray(((dx * c + dy * s) / a) ** 2 + ((-dx * s + dy * c) / b) ** 2)


def _axis_angle_error(a: float, b: float) -> float:
    """Angle between two axis directions (mod π), in [0, π/2]."""
    return abs((a - b + 0.5 * math.pi) % math.pi - 0.5 * math.pi)


def _views(
    ell: tuple[float, float, float, float, float], n_views: int, dist: float
) -> list[tuple[float, float]]:
    cx, cy = ell[0], ell[1]
    phis = [2.0 * math.pi * k / n_views + 0.3 for k in range(n_views)]
    return [(cx + dist * math.cos(p), cy + dist * math.sin(p)) for p in phis]


# ------------------------------------------------------------------ enclosing_ellipse

_coord = st.floats(-1e4, 1e4, allow_nan=False, allow_infinity=False)
_spread = st.sampled_from([0.0, 1e-9, 1e-3, 0.1, 1.0, 10.0, 100.0])


@st.composite
def _clouds(draw: st.DrawFn) -> np.ndarray:
    kind = draw(st.sampled_from(["random", "single", "duplicates", "collinear", "pair"]))
    origin = np.array([draw(_coord), draw(_coord)])
    scale = draw(_spread)
    n = draw(st.integers(1, 60))
    unit = st.floats(-1.0, 1.0, allow_nan=False)
    if kind == "single":
        return origin[None, :]
    if kind == "duplicates":
        return np.repeat(origin[None, :], n, axis=0)
    if kind == "pair":
        d = np.array([draw(unit), draw(unit)]) * scale
        return np.stack((origin, origin + d))
    if kind == "collinear":
        ang = draw(st.floats(-math.pi, math.pi))
        t = np.array(draw(st.lists(unit, min_size=1, max_size=n))) * scale
        return np.asarray(origin + t[:, None] * np.array([math.cos(ang), math.sin(ang)]))
    xy = draw(st.lists(st.tuples(unit, unit), min_size=1, max_size=n))
    return origin + np.array(xy) * scale


@given(_clouds(), st.sampled_from([0.2, 0.05, 1.0]))
@example(np.array([[0.0, 0.0], [-2.22044605e-25, 1e-9]]), 0.2)  # axis 1 ulp above π/2: −π/2
def test_enclosing_ellipse_contains_every_point_and_is_well_formed(
    pts: np.ndarray, b_min: float
) -> None:
    ell = enclosing_ellipse(pts, b_min=b_min)
    assert isinstance(ell, Ellipse)
    assert all(math.isfinite(v) for v in ell)
    assert ell.a >= ell.b >= b_min
    assert -0.5 * math.pi < ell.omega <= 0.5 * math.pi
    assert ellipse_contains(ell, pts).all()


def test_enclosing_ellipse_of_a_rectangle_passes_through_its_corners() -> None:
    w, h, om = 4.0, 1.0, 0.4
    c, s = math.cos(om), math.sin(om)
    local = np.array([[x, y] for x in (-w / 2, 0.0, w / 2) for y in (-h / 2, h / 2)])
    pts = local @ np.array([[c, s], [-s, c]]) + [10.0, -3.0]
    ell = enclosing_ellipse(pts)
    np.testing.assert_allclose(
        ell, (10.0, -3.0, w / math.sqrt(2), h / math.sqrt(2), om), atol=1e-12
    )
    corners = pts[[0, 1, 4, 5]]
    np.testing.assert_allclose(_norm_radius2(ell, corners), 1.0, atol=1e-12)


def test_enclosing_ellipse_swaps_axes_when_minor_is_floored_above_major() -> None:
    # spread 0.1 m along y: both box sides floor to b_min, the result is a circle
    ell = enclosing_ellipse([[0.0, 0.0], [0.0, 0.1], [0.0, 0.05]], b_min=0.2)
    assert (ell.a, ell.b) == (0.2, 0.2)
    # long along y: Ω = π/2 (in (-π/2, π/2]), not -π/2
    ell = enclosing_ellipse([[0.0, -2.0], [0.0, 2.0], [0.01, 0.0]])
    assert ell.omega == pytest.approx(0.5 * math.pi)
    assert ell.a == pytest.approx(4.0 / math.sqrt(2))


def test_enclosing_ellipse_degenerate_inputs() -> None:
    one = enclosing_ellipse([[1.0, 2.0]])
    assert one[:4] == (1.0, 2.0, 0.2, 0.2)
    two = enclosing_ellipse([[0.0, 0.0], [3.0, 4.0]])
    np.testing.assert_allclose(two[:4], (1.5, 2.0, 5.0 / math.sqrt(2), 0.2), atol=1e-12)
    assert two.omega == pytest.approx(math.atan2(4.0, 3.0))
    with pytest.raises(ValueError, match="at least one"):
        enclosing_ellipse(np.empty((0, 2)))
    with pytest.raises(ValueError, match="finite"):
        enclosing_ellipse([[0.0, 0.0], [np.nan, 1.0]])
    with pytest.raises(ValueError, match="b_min"):
        enclosing_ellipse([[0.0, 0.0]], b_min=0.0)


def test_ellipse_contains_broadcasts_and_rejects_nan() -> None:
    ell = (1.0, 1.0, 2.0, 1.0, 0.5 * math.pi)  # long axis along y
    pts = np.array([[[1.0, 3.0], [2.0, 1.0]], [[3.0, 1.0], [np.nan, 1.0]]])
    np.testing.assert_array_equal(ellipse_contains(ell, pts), [[True, True], [False, False]])


# ------------------------------------------------------------ recovery from LIDAR scans

RECOVERY_ELLIPSES = [
    PAPER_OBSTACLE,
    (75.0, -2.0, 2.0, 1.0, math.radians(-45.0)),  # SPEC §8.3 second obstacle
    (0.0, 0.0, 1.0, 0.5, math.radians(80.0)),
    (5.0, 5.0, 4.0, 0.6, 0.0),
    (1.0, 2.0, 2.5, 2.0, 1.0),
]


@pytest.mark.parametrize("ell", RECOVERY_ELLIPSES)
@pytest.mark.parametrize("n_views", [3, 4, 8, 12])
@pytest.mark.parametrize("dist_in_a", [1.5, 2.5])
def test_recovers_known_ellipse_from_accumulated_360_scans(
    ell: tuple[float, float, float, float, float], n_views: int, dist_in_a: float
) -> None:
    dist = min(dist_in_a * ell[2] + 1.0, 8.0)
    tracks: tuple[TrackedObstacle, ...] = ()
    ellipses: list[Ellipse] = []
    for k, sensor in enumerate(_views(ell, n_views, dist)):
        tracks, ellipses = detect(_scan(sensor, FULL, [ell]), tracks, k, wrap=True)
    assert len(ellipses) == 1  # all views merged into one obstacle
    fit = ellipses[0]
    assert math.hypot(fit.cx - ell[0], fit.cy - ell[1]) <= 0.01 * ell[2]
    assert 1.40 <= fit.a / ell[2] <= 1.43
    assert 1.40 <= fit.b / ell[3] <= 1.43
    if ell[2] / ell[3] >= 1.25:
        assert _axis_angle_error(fit.omega, ell[4]) <= math.radians(5.0)
    assert _norm_radius2(fit, _boundary(ell)).max() <= 0.6  # true obstacle well inside


def test_single_view_underestimates_depth_but_encloses_what_it_saw() -> None:
    pts = _scan((47.0, 0.5), FULL, [PAPER_OBSTACLE])
    _, ellipses = detect(pts, (), 0, wrap=True)
    assert len(ellipses) == 1
    fit = ellipses[0]
    assert fit.b < 0.6 * PAPER_OBSTACLE[3]  # depth seen from one side (SPEC §6.7 step 4)
    assert _norm_radius2(fit, _boundary(PAPER_OBSTACLE)).max() > 1.0  # part of it is missed
    seen = pts[np.isfinite(pts[:, 0])]
    assert ellipse_contains(ellipses[0], seen).all()


# -------------------------------------------------------------- stability / never shrinks


def test_same_scan_twice_gives_the_identical_ellipse() -> None:
    pts = _scan((33.0, -4.0), FOV270, [PAPER_OBSTACLE])
    tracks1, ell1 = detect(pts, (), 0)
    tracks2, ell2 = detect(pts, tracks1, 1)
    assert ell1 == ell2
    np.testing.assert_array_equal(tracks1[0].points, tracks2[0].points)
    assert [t.id for t in tracks2] == [0]
    assert tracks2[0].last_seen_step == 1


@pytest.mark.parametrize("max_points", [2000, 60])
def test_more_views_never_shrink_the_ellipse(max_points: int) -> None:
    """Each ellipse contains every point stored before it (exactly) and every raw hit
    seen so far (up to the 1 cm deduplication blur)."""
    tracks: tuple[TrackedObstacle, ...] = ()
    stored: list[np.ndarray] = []
    raw: list[np.ndarray] = []
    for k, x in enumerate(np.arange(28.0, 52.0, 0.75)):
        pts = _scan((float(x), -4.0 + 0.1 * k), FOV270, [PAPER_OBSTACLE])
        tracks, ellipses = detect(pts, tracks, k, max_points=max_points)
        assert len(tracks) == 1
        fit = ellipses[0]
        raw.append(pts[np.isfinite(pts[:, 0])])
        for earlier in stored:
            assert ellipse_contains(fit, earlier).all()
        cx, cy, a, b, om = fit
        blurred = (cx, cy, a + 0.03, b + 0.03, om)  # ≥ 0.93·3 cm clearance > √2·1 cm
        assert ellipse_contains(blurred, np.concatenate(raw)).all()
        assert tracks[0].points.shape[0] <= max_points
        stored.append(np.array(tracks[0].points))


# ------------------------------------------------------------------------ segmentation


def test_two_separated_objects_give_two_clusters() -> None:
    small = (5.0, 2.0, 0.6, 0.4, 0.0)
    other = (5.0, -2.0, 1.0, 0.5, 0.3)
    clusters = segment_scan(_scan((0.0, 0.0), FOV270, [small, other]))
    assert len(clusters) == 2
    for cl, ell in zip(
        sorted(clusters, key=lambda c: -c[:, 1].mean()), [small, other], strict=True
    ):
        np.testing.assert_allclose(_norm_radius2(ell, cl), 1.0, atol=1e-9)  # hits on boundary


def test_gap_is_strict_and_splits_clusters() -> None:
    x = np.array([0.0, 0.1, 0.2, 0.8, 0.9, 1.0, 1.4, 1.5, 1.6, 2.1, 2.2, 2.3])
    pts = np.stack((x, np.zeros_like(x)), axis=1)
    clusters = segment_scan(pts, gap=0.5)
    # 0.6 m jump splits, 0.4 m stays, exactly 0.5 m splits (|Δ| < gap is required)
    assert [c[:, 0].tolist() for c in clusters] == [
        [0.0, 0.1, 0.2],
        [0.8, 0.9, 1.0, 1.4, 1.5, 1.6],
        [2.1, 2.2, 2.3],
    ]
    assert len(segment_scan(pts, gap=0.7)) == 1


def test_nan_breaks_clusters_and_min_points_drops_small_ones() -> None:
    pts = np.array(
        [
            [0.0, 1.0],
            [0.1, 1.0],
            [np.nan, np.nan],
            [0.2, 1.0],
            [0.3, 1.0],
            [0.4, 1.0],
            [0.5, np.inf],
        ]
    )
    clusters = segment_scan(pts)
    assert len(clusters) == 1
    np.testing.assert_array_equal(clusters[0], pts[3:6])
    assert [len(c) for c in segment_scan(pts, min_points=1)] == [2, 3]
    assert segment_scan(np.full((5, 2), np.nan)) == []
    assert segment_scan(np.empty((0, 2))) == []


def test_wrap_around_merges_first_and_last_clusters() -> None:
    ell = (4.0, 0.0, 0.5, 1.0, 0.0)  # straddles beam 0 of a 360° scan from the origin
    pts = _scan((0.0, 0.0), FULL, [ell])
    assert np.isfinite(pts[0, 0])
    assert np.isfinite(pts[-1, 0])
    start, end = segment_scan(pts)  # unmerged: beams 0.., then ..R-1
    np.testing.assert_array_equal(start[0], pts[0])
    np.testing.assert_array_equal(end[-1], pts[-1])
    merged = segment_scan(pts, wrap=True)
    assert len(merged) == 1
    # angular order across the seam: the end of the scan, then its start
    np.testing.assert_array_equal(merged[0], np.concatenate((end, start)))
    assert np.hypot(*np.diff(merged[0], axis=0).T).max() < 0.5
    # two fragments below min_points merge into one kept cluster
    tiny = np.array([[1.0, 0.1], [np.nan, np.nan], [np.nan, np.nan], [1.0, 0.0], [1.0, 0.05]])
    assert segment_scan(tiny) == []
    assert [len(c) for c in segment_scan(tiny, wrap=True)] == [3]
    # a no-return beam at the seam breaks the merge
    broken = pts.copy()
    broken[0] = np.nan
    assert len(segment_scan(broken, wrap=True)) == 2


# ------------------------------------------------------------------------- association


def test_ids_stay_stable_while_the_sensor_drives_past() -> None:
    second = (60.0, -9.0, 2.0, 1.0, math.radians(-45.0))
    tracks: tuple[TrackedObstacle, ...] = ()
    history = []
    for k, x in enumerate(np.arange(25.0, 70.0, 0.5)):
        tracks, _ = detect(_scan((float(x), -4.0), FOV270, [PAPER_OBSTACLE, second]), tracks, k)
        history.append({t.id: t.ellipse for t in tracks})
    assert set(history[-1]) == {0, 1}
    first_seen = {tid: next(i for i, h in enumerate(history) if tid in h) for tid in (0, 1)}
    assert all(tid in h for tid in (0, 1) for h in history[first_seen[tid] :])
    assert math.hypot(history[-1][0].cx - 40.0, history[-1][0].cy - 0.5) < 0.5
    assert math.hypot(history[-1][1].cx - 60.0, history[-1][1].cy + 9.0) < 1.0


def test_literal_centre_gate_fragments_a_large_obstacle() -> None:
    """Why ``match_points`` defaults to True: the centre of a side view is > 1 m away."""
    counts = {}
    for match_points in (False, True):
        tracks: tuple[TrackedObstacle, ...] = ()
        for k, x in enumerate(np.arange(25.0, 56.0, 0.5)):
            pts = _scan((float(x), -4.0), FOV270, [PAPER_OBSTACLE])
            tracks, _ = detect(pts, tracks, k, match_points=match_points)
        counts[match_points] = len(tracks)
    assert counts == {False: 4, True: 1}


def test_cluster_bridging_two_tracks_merges_them_into_the_smaller_id() -> None:
    left = np.array([[0.0, 0.0], [0.1, 0.0], [0.2, 0.0]])
    right = left + np.array([3.0, 0.0])
    tracks = update_tracks((), [left, right], step=0)
    assert [t.id for t in tracks] == [0, 1]
    bridge = np.array([[0.8, 0.0], [1.5, 0.0], [2.2, 0.0]])
    merged = update_tracks(tracks, [bridge], step=1)
    assert [t.id for t in merged] == [0]
    assert ellipse_contains(merged[0].ellipse, np.concatenate((left, right, bridge))).all()
    fresh = update_tracks(merged, [left + np.array([0.0, 10.0])], step=2)
    assert [t.id for t in fresh] == [0, 1]


def test_unmatched_tracks_are_kept_unchanged_or_aged_out() -> None:
    arc = np.array([[math.cos(t), math.sin(t)] for t in np.linspace(-1.0, 1.0, 20)])
    tracks = update_tracks((), [arc], step=0)
    later = update_tracks(tracks, [], step=5)
    assert later[0] is tracks[0]
    assert update_tracks(tracks, [], step=5, max_age=4) == ()
    assert update_tracks(tracks, [], step=4, max_age=4)[0] is tracks[0]


def test_inputs_are_not_mutated_and_track_points_are_read_only() -> None:
    pts = _scan((33.0, -4.0), FOV270, [PAPER_OBSTACLE])
    before = pts.copy()
    tracks, _ = detect(pts, (), 0)
    np.testing.assert_array_equal(pts, before)
    with pytest.raises(ValueError, match="read-only"):
        tracks[0].points[0, 0] = 0.0


# ------------------------------------------------------------------------- memory cap


def _support(pts: np.ndarray, n_dirs: int = 720) -> np.ndarray:
    ang = np.linspace(0.0, 2.0 * math.pi, n_dirs, endpoint=False)
    return np.asarray((pts @ np.stack((np.cos(ang), np.sin(ang)))).max(axis=0))


@given(
    st.integers(0, 300),
    st.integers(1, 300),
    st.integers(8, 120),
    st.sampled_from(["disc", "circle", "line"]),
    st.integers(0, 2**32 - 1),
)
def test_reduce_points_respects_the_cap_and_keeps_the_convex_hull(
    n_old: int, n_new: int, cap: int, shape: str, seed: int
) -> None:
    rng = np.random.default_rng(seed)

    def draw(n: int) -> np.ndarray:
        if shape == "circle":
            t = rng.uniform(0.0, 2.0 * math.pi, n)
            return np.stack((np.cos(t), np.sin(t)), axis=1) * 3.0
        if shape == "line":
            return np.asarray(rng.uniform(-2.0, 2.0, n)[:, None] * np.array([[0.6, 0.8]]))
        return rng.normal(size=(n, 2))

    old = reduce_points(np.empty((0, 2)), draw(n_old), dedup_dist=0.0, max_points=cap)
    new = draw(n_new)
    out = reduce_points(old, new, dedup_dist=0.0, max_points=cap)
    assert out.shape[0] <= cap
    # hull(out) ⊇ hull(old ∪ new)  ⟺  support functions dominate in every direction
    every = np.concatenate((old, new))
    assert np.all(_support(out) >= _support(every) - 1e-9)
    assert ellipse_contains(enclosing_ellipse(out), every).all()


def test_reduce_points_cap_holds_with_exact_duplicates() -> None:
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    many = np.concatenate([square] * 10 + [np.full((20, 2), 0.5)])
    out = reduce_points(np.empty((0, 2)), many, dedup_dist=0.0, max_points=8)
    assert out.shape[0] <= 8
    assert np.all(_support(out) >= _support(square) - 1e-12)


def test_reduce_points_deduplicates_against_memory() -> None:
    old = np.array([[0.0, 0.0], [1.0, 0.0]])
    out = reduce_points(old, [[0.005, 0.0], [1.0, 0.0], [0.0, 1.0], [0.0, 1.004]])
    np.testing.assert_array_equal(out, [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    np.testing.assert_array_equal(reduce_points(out, out), out)
    with pytest.raises(ValueError, match="max_points"):
        reduce_points(old, old, max_points=3)


def test_memory_cap_is_respected_over_many_scans() -> None:
    tracks: tuple[TrackedObstacle, ...] = ()
    for k in range(40):
        phi = 0.37 * k
        sensor = (40.0 + 6.0 * math.cos(phi), 0.5 + 6.0 * math.sin(phi))
        tracks, _ = detect(
            _scan(sensor, FULL, [PAPER_OBSTACLE]), tracks, k, wrap=True, max_points=150
        )
        assert len(tracks) == 1
        assert tracks[0].points.shape[0] <= 150
    fit = tracks[0].ellipse
    assert math.hypot(fit.cx - 40.0, fit.cy - 0.5) < 0.03
    assert 1.40 <= fit.a / 3.0 <= 1.43
    assert 1.40 <= fit.b / 1.5 <= 1.43
