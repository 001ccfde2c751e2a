"""Pipeline stage 1, sense, written once for both engines.

:func:`sense_member` is one batch member's sensing at a scan step: the LIDAR
scans of its fleet (other vehicles' footprints seen), the noise rule, the
update of the fleet's track store (:func:`formnav.sensing.perception.perceive_into`)
and the free width ahead of the leader for the corridor trigger.  The time loop
(:mod:`formnav.sim.loop`) calls it per member at each scan step; between scans
the tracks hold.

The world and the work buffers cross as one named record, :class:`ScanBuffers`
(:func:`scan_buffers`); the fleets' tracks live in a stacked
:class:`~formnav.sensing.perception.TrackStore` (:func:`empty_stores`), which is
part of the simulation state.
"""

# The loop forms are annotated for arrays; mypy cannot see numba's scalar calls.
# mypy: disable-error-code="arg-type"

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from formnav._jit import jit
from formnav._typing import FloatArray, IntArray
from formnav.sensing.lidar import (
    ScanParams,
    apply_noise,
    fleet_scan_into,
    hit_points_into,
    leader_free_width,
    scan_into,
)
from formnav.sensing.perception import (
    TrackedObstacle,
    TrackStore,
    new_track_store,
    perceive_into,
    tracks_from_store,
)
from formnav.sensing.world import World


class ScanBuffers(NamedTuple):
    """The static world of each member as the scans see it, and the scans' work arrays.

    ``ellipses`` ``(B, Me, 5)`` / ``segments`` ``(B, Ms, 4)`` with their counts per
    member; ``ranges`` ``(B, N, R)`` the fleet's last scans (lidar perception, or
    scans taken for the run log);
    ``lead_range`` ``(B, 1, R)`` the leader's static-world scan (corridor trigger in
    oracle mode); ``status[b] = 1`` when member ``b``'s track store overflowed.
    """

    beams: FloatArray
    ellipses: FloatArray
    n_ellipses: IntArray
    segments: FloatArray
    n_segments: IntArray
    ranges: FloatArray
    work_segments: FloatArray
    work_owner: IntArray
    lead_range: FloatArray
    lead_owner: IntArray
    static_owner: IntArray
    status: IntArray


def scan_buffers(
    worlds: Sequence[World],
    beams: FloatArray,
    n: int,
    perception_lidar: bool,
    corridor: bool,
    fleet_scans: bool = False,
) -> ScanBuffers:
    """:class:`ScanBuffers` for a batch of ``len(worlds)`` fleets of ``n`` vehicles.

    ``fleet_scans``: room for the fleet's scans even without LIDAR perception (the
    scans stored in the run log).
    """
    fleet = perception_lidar or fleet_scans
    b_size = len(worlds)
    beams = np.ascontiguousarray(beams, dtype=np.float64)
    n_beams = beams.shape[0]
    e_max = max([w.ellipses.shape[0] for w in worlds] + [1])
    s_max = max([w.segments.shape[0] for w in worlds] + [1])
    ells, segs = np.zeros((b_size, e_max, 5)), np.zeros((b_size, s_max, 4))
    n_ell = np.zeros(b_size, dtype=np.int64)
    n_seg = np.zeros(b_size, dtype=np.int64)
    for b, world in enumerate(worlds):
        n_ell[b], n_seg[b] = world.ellipses.shape[0], world.segments.shape[0]
        ells[b, : n_ell[b]], segs[b, : n_seg[b]] = world.ellipses, world.segments
    work = s_max + 4 * n if (fleet or corridor) else 0
    return ScanBuffers(
        beams=beams,
        ellipses=ells,
        n_ellipses=n_ell,
        segments=segs,
        n_segments=n_seg,
        ranges=np.zeros((b_size, n if fleet else 0, n_beams)),
        work_segments=np.zeros((b_size, work, 4)),
        work_owner=np.zeros((b_size, work), dtype=np.int64),
        lead_range=np.zeros((b_size, 1 if corridor else 0, n_beams)),
        lead_owner=np.full(1, -1, dtype=np.int64),
        static_owner=np.full((b_size, s_max), -1, dtype=np.int64),
        status=np.zeros(b_size, dtype=np.int64),
    )


def scan_noise(rng: np.random.Generator, n: int, beams: int) -> FloatArray:
    """One scan's noise draws ``(2, N, R)`` for :func:`apply_noise`: all normals, then all uniforms.

    The only place the engines draw LIDAR noise (one scan at a time, in scan order).
    """
    out = np.empty((2, n, beams))
    out[0] = rng.standard_normal((n, beams))
    out[1] = rng.random((n, beams))
    return out


def store_capacity(n_obstacles: int) -> int:
    """Default track capacity of a fleet among ``n_obstacles``: four per obstacle and 8 more."""
    return 4 * n_obstacles + 8


def empty_stores(b_size: int, capacity: int, max_points: int = 8) -> TrackStore:
    """Stacked empty track stores ``(B, K, …)`` of ``max_points`` points per track.

    ``capacity = 0`` for no perception.
    """
    if capacity == 0:
        one = new_track_store(1, 8)
        return TrackStore(
            **{
                k: np.zeros((b_size, 0, *a.shape[1:]), dtype=a.dtype)
                for k, a in one._asdict().items()
            }
        )
    one = new_track_store(capacity, max_points)
    return TrackStore(*(np.stack([a] * b_size) for a in one))


def copy_stores(store: TrackStore) -> TrackStore:
    """A copy of every array of a stacked store."""
    return TrackStore(*(a.copy() for a in store))


def capacity(store: TrackStore) -> int:
    """Track capacity of each fleet's store."""
    return int(store.ids.shape[1])


class TrackStoreFull(Exception):
    """A fleet saw more tracks than its store holds; ``args[0]`` is the capacity."""


def member_store(store: TrackStore, b: int) -> TrackStore:
    """Member ``b``'s store (views)."""
    return TrackStore(*(a[b] for a in store))


def member_tracks(store: TrackStore, b: int) -> tuple[TrackedObstacle, ...]:
    """Member ``b``'s tracks as :class:`TrackedObstacle` records (by id)."""
    if store.ids.shape[1] == 0:
        return ()
    return tracks_from_store(member_store(store, b))


@jit
def sense_member(
    b: int,
    k: int,
    x: FloatArray,
    y: FloatArray,
    theta: FloatArray,
    scan: ScanParams,
    perception_lidar: bool,
    corridor: bool,
    lookahead: float,
    probe: float,
    buf: ScanBuffers,
    store: TrackStore,
    noise: FloatArray,
    j_scan: int,
    width: float,
) -> float:
    """Stage 1 of member ``b`` at scan step ``k``; returns the free width ahead of its leader.

    ``lidar`` perception: every vehicle scans (others' footprints seen), the noise rule
    (:func:`formnav.sensing.lidar.apply_noise`) with the member's draws
    ``noise[j_scan]`` ``(2, N, R)`` (standard normals, uniforms; not read without
    noise) and the returns
    update the fleet's tracks in ``store``.  The corridor trigger takes the leader's
    scan (its noisy fleet scan, or a static-world scan in ``oracle`` mode).  ``width``
    comes back unchanged without a corridor trigger, and when the track store is full
    (``buf.status[b] = 1``: the caller enlarges it and runs again).
    """
    max_range = scan.max_range
    e_b = buf.ellipses[b, : buf.n_ellipses[b]]
    s_b = buf.segments[b, : buf.n_segments[b]]
    r_b = buf.ranges[b]
    if perception_lidar:
        fleet_scan_member(b, x, y, theta, scan, buf)
        if scan.noise_sigma > 0.0 or scan.dropout > 0.0:
            draws = noise[j_scan]
            apply_noise(r_b, draws[0], draws[1], scan.noise_sigma, scan.dropout, max_range)
        try:
            perceive_into(
                store.ids[b], store.ellipses[b], store.last_seen[b], store.n_points[b],
                store.slot[b], store.points[b], store.meta[b], r_b, x[b], y[b], theta[b],
                buf.beams, max_range, scan.length, scan.width, scan.rear_overhang, scan.gap,
                scan.min_points, scan.full_circle, scan.assoc_dist, scan.b_min, scan.fleet_margin,
                scan.max_points, scan.dedup_dist, k,
            )  # fmt: skip
        except Exception:  # the track store is full: flag it, the caller enlarges and reruns
            buf.status[b] = 1
            return width
    if not corridor:
        return width
    if perception_lidar:
        lead = r_b[0]
    else:
        lead = buf.lead_range[b, 0]
        scan_into(
            buf.lead_range[b], x[b, 0:1], y[b, 0:1], theta[b, 0:1], buf.beams, max_range, e_b,
            s_b, buf.static_owner[b, : buf.n_segments[b]], buf.lead_owner,
        )  # fmt: skip
    return leader_free_width(
        x[b, 0], y[b, 0], theta[b, 0], lead, buf.beams, max_range, lookahead, probe
    )


@jit(inline=True)
def fleet_scan_member(
    b: int, x: FloatArray, y: FloatArray, theta: FloatArray, scan: ScanParams, buf: ScanBuffers
) -> None:
    """Noise-free scans of member ``b``'s fleet into ``buf.ranges[b]`` (others' footprints seen).

    ``x, y, theta`` are the batch's ``(B, N)`` poses.  The perception scan of
    :func:`sense_member` before its noise, and the scan stored in the run log.
    """
    n_w = buf.n_segments[b] + 4 * x.shape[1]
    fleet_scan_into(
        buf.ranges[b], x[b], y[b], theta[b], buf.beams, scan.max_range,
        buf.ellipses[b, : buf.n_ellipses[b]], buf.segments[b, : buf.n_segments[b]], scan.length,
        scan.width, scan.rear_overhang, buf.work_segments[b, :n_w], buf.work_owner[b, :n_w],
    )  # fmt: skip


def member_ellipses(store: TrackStore, b: int) -> FloatArray:
    """Member ``b``'s perceived ellipses ``(K_b, 5)``, in the store's order."""
    if store.ids.shape[1] == 0:
        return np.zeros((0, 5))
    return np.array(store.ellipses[b, : store.meta[b, 0]])


def returns(
    x: FloatArray, y: FloatArray, theta: FloatArray, beams: FloatArray, ranges: FloatArray,
    max_range: float,
) -> FloatArray:  # fmt: skip
    """World coordinates ``(N, R, 2)`` of the returns of ``ranges`` (NaN: no return)."""
    out = np.empty((*ranges.shape, 2))
    x, y, theta = (np.ascontiguousarray(a, dtype=np.float64) for a in (x, y, theta))
    hit_points_into(out, x, y, theta, beams, np.ascontiguousarray(ranges), max_range)
    return out
