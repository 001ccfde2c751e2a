"""Sense stage of the pipeline: the obstacles each batch member's fleet perceives.

``oracle`` perception hands over the true enclosing ellipses of the obstacles
(SPEC §9, "perfect perception", the default for reproducing the paper).
``lidar`` perception scans with every vehicle (other vehicles' footprints are
seen), removes the returns that fall on fleet members (their poses are shared
by communication), segments each scan and feeds one track set shared by the
fleet: the leader shares what it perceives, followers perceive too
(SPEC §6.7, Section 2 of [P1]).
"""

from __future__ import annotations

import numpy as np
import shapely

from formnav._typing import FloatArray
from formnav.behaviour.rules import free_width_ahead
from formnav.reference.lidar import add_noise, hit_points, scan
from formnav.reference.perception import TrackedObstacle, segment_scan, update_tracks
from formnav.sensing.lidar import LidarSetup
from formnav.sensing.world import World, footprint_corners, footprint_segments


def fleet_scan(
    x: FloatArray, y: FloatArray, theta: FloatArray, world: World, lidar: LidarSetup
) -> FloatArray:
    """Noise-free ranges ``(N, R)`` of every vehicle of one fleet (others' footprints seen)."""
    n = x.shape[0]
    feet = footprint_segments(x, y, theta, lidar.vehicle).reshape(-1, 4)
    segments = np.concatenate((world.segments, feet))
    owner = np.concatenate(
        (np.full(world.segments.shape[0], -1, dtype=np.int64), np.repeat(np.arange(n), 4))
    )
    return scan(
        x, y, theta, lidar.beams, lidar.spec.max_range, world.ellipses, segments, owner,
        np.arange(n),
    )  # fmt: skip


def obstacle_returns(
    x: FloatArray, y: FloatArray, theta: FloatArray, ranges: FloatArray, lidar: LidarSetup
) -> FloatArray:
    """World points ``(N, R, 2)`` of the returns, NaN for no return or a fleet member."""
    pts = hit_points(x, y, theta, lidar.beams, ranges, lidar.spec.max_range)
    corners = footprint_corners(x, y, theta, lidar.vehicle)
    fleet = shapely.union_all(shapely.polygons(corners)).buffer(lidar.perception.fleet_margin)
    flat = pts.reshape(-1, 2)
    valid = ~np.isnan(flat[:, 0])
    on_fleet = np.zeros(flat.shape[0], dtype=bool)
    if valid.any():
        on_fleet[valid] = shapely.contains_xy(fleet, flat[valid, 0], flat[valid, 1])
    flat = np.where(on_fleet[:, None], np.nan, flat)
    return flat.reshape(pts.shape)


def perceive(
    x: FloatArray,
    y: FloatArray,
    theta: FloatArray,
    tracks: tuple[TrackedObstacle, ...],
    step: int,
    world: World,
    lidar: LidarSetup,
    rng: np.random.Generator,
) -> tuple[tuple[TrackedObstacle, ...], FloatArray]:
    """One LIDAR perception update of one fleet: new tracks and the ranges ``(N, R)``."""
    spec = lidar.spec
    ranges = fleet_scan(x, y, theta, world, lidar)
    if spec.noise_sigma > 0.0 or spec.dropout > 0.0:
        ranges = add_noise(ranges, rng, spec.noise_sigma, spec.dropout, spec.max_range)
    points = obstacle_returns(x, y, theta, ranges, lidar)
    wrap = spec.fov >= 2 * np.pi - 1e-9
    clusters = []
    for i in range(points.shape[0]):
        clusters += segment_scan(
            points[i], gap=lidar.perception.gap, min_points=lidar.perception.min_points, wrap=wrap
        )
    tracks = update_tracks(
        tracks,
        clusters,
        step,
        assoc_dist=lidar.perception.assoc_dist,
        max_points=lidar.perception.max_points,
        dedup_dist=lidar.perception.dedup_dist,
        b_min=lidar.perception.b_min,
    )
    return tracks, ranges


def track_ellipses(tracks: tuple[TrackedObstacle, ...]) -> FloatArray:
    """Ellipses ``(K, 5)`` of the current tracks."""
    if not tracks:
        return np.zeros((0, 5))
    return np.asarray([tuple(t.ellipse) for t in tracks], dtype=np.float64)


def leader_free_width(
    x: float,
    y: float,
    theta: float,
    ranges: FloatArray,
    lidar: LidarSetup,
    lookahead: float,
    probe_width: float,
) -> float:
    """Free width ahead of a leader from its scan ``ranges`` ``(R,)`` (corridor trigger)."""
    pts = hit_points(
        np.array([x]), np.array([y]), np.array([theta]), lidar.beams, ranges[None, :],
        lidar.spec.max_range,
    )[0]  # fmt: skip
    c, s = np.cos(theta), np.sin(theta)
    dx, dy = pts[:, 0] - x, pts[:, 1] - y
    return float(free_width_ahead(c * dx + s * dy, -s * dx + c * dy, lookahead, probe_width))


def world_scan(x: float, y: float, theta: float, world: World, lidar: LidarSetup) -> FloatArray:
    """Noise-free ranges ``(R,)`` of one sensor against the static world only."""
    ranges: FloatArray = scan(
        np.array([x]), np.array([y]), np.array([theta]), lidar.beams, lidar.spec.max_range,
        world.ellipses, world.segments, np.full(world.segments.shape[0], -1, dtype=np.int64),
        np.array([-1]),
    )  # fmt: skip
    return np.asarray(ranges[0], dtype=np.float64)
