r"""Compiled LIDAR perception of one fleet: returns, segmentation, ellipses, tracks -- SPEC §6.7.

The pipeline of the test oracle :func:`formnav.reference.sensing.perceive` after its
scan (ranges given, possibly noisy): :func:`formnav.reference.sensing.obstacle_returns`,
then :func:`formnav.reference.perception.segment_scan` per vehicle, then
:func:`formnav.reference.perception.update_tracks` (``lidar.perception.max_points``,
``dedup_dist``, ``match_points``, no ``max_age``).
Every kernel is a ``numba`` function of plain arrays (:func:`formnav._jit.jit`), compiled
on its first call, so a compiled time loop can call :func:`perceive_into` directly.

Track store
-----------
The tracks of one fleet live in fixed-capacity arrays (:class:`TrackStore`,
``K = max_tracks``, ``P = max_points``):

``ids`` ``(K,)``, ``ellipses`` ``(K, 5)``, ``last_seen`` ``(K,)``, ``n_points`` ``(K,)``
    Row ``i < count`` is one track (int64 except ``ellipses``); rows are sorted by
    id (the order of the tuple :func:`~formnav.reference.perception.update_tracks` returns), so
    ``ellipses[:count]`` is :func:`formnav.reference.sensing.track_ellipses` of the reference.
``slot`` ``(K,) int64``
    Row ``i``'s points are ``points[slot[i], :n_points[i]]``; ``slot`` is always a
    permutation of ``0..K-1`` (rows ``≥ count`` hold the free slots), so reordering
    tracks never moves their points.
``points`` ``(K, P, 2)``
    Accumulated world-frame points of each track, in the reference's order.
``meta`` ``(2,) int64``
    ``[count, next_id]`` with ``next_id = max(ids) + 1`` (``0`` without tracks), the
    id the reference gives the next new track.

More than ``K`` tracks after an update raises ``ValueError`` naming the capacity
(checked before the store is modified); nothing is dropped silently.

Equivalence with the numpy reference
------------------------------------
Same decisions, same order of points, same ids.  Differences, all at rounding level:

- fleet returns are dropped by the exact test "distance to a footprint rectangle
  ``≤ lidar.perception.fleet_margin``" instead of shapely's buffered union, whose round corners
  are 16-segment polygons (inside the exact disc by at most ``1.2e-4`` m);
- the covariance and the support polygon are summed in plain loops (numpy uses BLAS);
  the centre-distance gate uses the C ``hypot`` (the reference, CPython's
  ``math.hypot``); both differ by an ulp at most;
- nearest-point queries use a hash grid instead of ``scipy.spatial.cKDTree``
  (same distances, same strict comparisons).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple, TypeVar

import numpy as np

from formnav._jit import jit
from formnav._typing import FloatArray, IntArray
from formnav.sensing.lidar import LidarSetup

__all__ = [
    "Ellipse",
    "TrackStore",
    "TrackedObstacle",
    "enclosing_ellipse_nb",
    "new_track_store",
    "obstacle_returns_into",
    "perceive_into",
    "perceive_store",
    "reduce_points_into",
    "segment_into",
    "store_from_tracks",
    "tracks_from_store",
    "update_tracks_into",
]


_F = TypeVar("_F", bound=Callable[..., Any])
_GRID_SLACK = 1.0 + 2.0**-20  # grid cells a hair wider than the query radius


class Ellipse(NamedTuple):
    """Obstacle ellipse ``(xc, yc, a_o, b_o, Ω)`` of SPEC §6.2, a plain 5-tuple.

    ``a`` and ``b`` are the semi-axes [m] with ``a ≥ b > 0``; ``omega`` [rad] is the
    direction of the ``a`` axis, in ``(-π/2, π/2]``.
    """

    cx: float
    cy: float
    a: float
    b: float
    omega: float


@dataclass(frozen=True, slots=True, eq=False)
class TrackedObstacle:
    """One obstacle seen over time: immutable data, replaced (never mutated) on update.

    Attributes
    ----------
    id : int
        Stable identifier.
    points : (K, 2) float array
        Accumulated world-frame points (read-only), bounded by ``max_points``.
    ellipse : Ellipse
        :func:`enclosing_ellipse` of ``points``.
    last_seen_step : int
        Step index of the last scan that saw the obstacle.
    """

    id: int
    points: FloatArray
    ellipse: Ellipse
    last_seen_step: int


class TrackStore(NamedTuple):
    """Fixed-capacity tracks of one fleet (see the module docstring for the layout)."""

    ids: IntArray
    ellipses: FloatArray
    last_seen: IntArray
    n_points: IntArray
    slot: IntArray
    points: FloatArray
    meta: IntArray


# --------------------------------------------------------------------------- ellipse


@jit
def _wrap_half_pi(angle: float) -> float:
    """An axis direction in ``(-π/2, π/2]``; just above π/2 the ``%`` rounds to π: π/2 then."""
    wrapped = 0.5 * math.pi - (0.5 * math.pi - angle) % math.pi
    return wrapped if wrapped > -0.5 * math.pi else 0.5 * math.pi


@jit
def enclosing_ellipse_nb(pts: FloatArray, b_min: float) -> tuple[float, float, float, float, float]:
    """Enclosing ellipse of finite points ``pts`` ``(K, 2)``, ``K ≥ 1``.

    SPEC §6.7 step 3: principal axes of the point covariance, bounding box in that
    frame, ellipse through the box corners, ``a ≥ b ≥ b_min``.

    Parameters
    ----------
    pts : (K, 2) float array
        Finite world-frame points.
    b_min : float
        Smallest semi-axis [m].

    Returns
    -------
    tuple of 5 floats
        ``(xc, yc, a, b, omega)``, ``omega ∈ (-π/2, π/2]``.
    """
    n = pts.shape[0]
    sx = 0.0
    sy = 0.0
    for k in range(n):  # numpy's mean over axis 0 of a C array: a sequential sum
        sx += pts[k, 0]
        sy += pts[k, 1]
    mx = sx / n
    my = sy / n
    cxx = 0.0
    cxy = 0.0
    cyy = 0.0
    for k in range(n):
        qx = pts[k, 0] - mx
        qy = pts[k, 1] - my
        cxx += qx * qx
        cxy += qx * qy
        cyy += qy * qy
    cov = np.empty((2, 2))
    cov[0, 0] = cxx / n
    cov[0, 1] = cxy / n
    cov[1, 0] = cxy / n
    cov[1, 1] = cyy / n
    _, vecs = np.linalg.eigh(cov)  # LAPACK syevd, as numpy; last column is principal
    theta = math.atan2(vecs[1, 1], vecs[0, 1])
    c = math.cos(theta)
    s = math.sin(theta)
    x_lo = math.inf
    x_hi = -math.inf
    y_lo = math.inf
    y_hi = -math.inf
    for k in range(n):
        qx = pts[k, 0] - mx
        qy = pts[k, 1] - my
        xp = qx * c + qy * s
        yp = -qx * s + qy * c
        x_lo = min(x_lo, xp)
        x_hi = max(x_hi, xp)
        y_lo = min(y_lo, yp)
        y_hi = max(y_hi, yp)
    xm = 0.5 * (x_lo + x_hi)
    ym = 0.5 * (y_lo + y_hi)
    cx = mx + xm * c - ym * s
    cy = my + xm * s + ym * c
    a = (x_hi - x_lo) / math.sqrt(2.0)
    if b_min > a:
        a = b_min
    b = (y_hi - y_lo) / math.sqrt(2.0)
    if b_min > b:
        b = b_min
    if b > a:
        a, b, theta = b, a, theta + 0.5 * math.pi
    return cx, cy, a, b, _wrap_half_pi(theta)


# ------------------------------------------------------------------ fleet returns


@jit
def obstacle_returns_into(
    ranges: FloatArray,
    x: FloatArray,
    y: FloatArray,
    theta: FloatArray,
    beams: FloatArray,
    max_range: float,
    length: float,
    width: float,
    rear_overhang: float,
    margin: float,
    out: FloatArray,
) -> None:
    r"""World points of the returns, NaN for no return or a fleet member (SPEC §6.7 step 1).

    :func:`formnav.reference.sensing.obstacle_returns`:
    ``q = (x, y) + ρ (cos(θ + β), sin(θ + β))`` for ``ρ < max_range``; a return whose
    distance to any vehicle's footprint rectangle (``[-rear_overhang,
    length - rear_overhang] × [-width/2, width/2]`` in its frame) is ``≤ margin`` is
    dropped.

    Parameters
    ----------
    ranges : (N, R) float array
        Ranges of each vehicle's beams [m].
    x, y, theta : (N,) float arrays
        Rear-axle poses of the fleet.
    beams : (R,) float array
        Beam angles relative to the heading [rad].
    max_range : float
        ``Dmax`` [m]; ``ρ ≥ max_range`` is no return.
    length, width, rear_overhang : float
        Footprint of every vehicle [m].
    margin : float
        Returns this close to a footprint are that vehicle [m].
    out : (N, R, 2) float array
        Written with the points.
    """
    n, r = ranges.shape
    front = length - rear_overhang
    half = 0.5 * width
    m2 = margin * margin
    # a return farther than this from a rear axle cannot be within margin of its footprint
    reach = math.sqrt(max(front, rear_overhang) ** 2 + half * half) + margin
    reach2 = reach * reach * (1.0 + 1e-9)
    cos_t = np.empty(n)
    sin_t = np.empty(n)
    for k in range(n):
        cos_t[k] = math.cos(theta[k])
        sin_t[k] = math.sin(theta[k])
    for i in range(n):
        for j in range(r):
            rho = ranges[i, j]
            if not rho < max_range:
                out[i, j, 0] = np.nan
                out[i, j, 1] = np.nan
                continue
            w = theta[i] + beams[j]
            px = x[i] + rho * math.cos(w)
            py = y[i] + rho * math.sin(w)
            fleet = False
            for k in range(n):
                dx = px - x[k]
                dy = py - y[k]
                if dx * dx + dy * dy > reach2:
                    continue
                c = cos_t[k]
                s = sin_t[k]
                u = c * dx + s * dy
                v = -s * dx + c * dy
                ex = max(-rear_overhang - u, u - front, 0.0)
                ey = max(abs(v) - half, 0.0)
                if ex * ex + ey * ey <= m2:
                    fleet = True
                    break
            if fleet:
                out[i, j, 0] = np.nan
                out[i, j, 1] = np.nan
            else:
                out[i, j, 0] = px
                out[i, j, 1] = py


# --------------------------------------------------------------------- segmentation


@jit
def segment_into(
    pts: FloatArray,
    gap: float,
    min_points: int,
    wrap: bool,
    cpts: FloatArray,
    coff: IntArray,
    nc: int,
) -> int:
    """Append the clusters of one scan to a flat cluster buffer -- SPEC §6.7 step 2.

    :func:`formnav.reference.perception.segment_scan`: beams ``k - 1`` and ``k`` are linked when
    both returned and ``|p_k - p_{k-1}| < gap``; with ``wrap`` the last and first
    clusters merge (the merged one last, end of the scan first); clusters with fewer
    than ``min_points`` points are dropped.

    Parameters
    ----------
    pts : (R, 2) float array
        Hit points by beam, non-finite rows for no return.
    gap : float
        Segmentation gap [m], ``> 0``.
    min_points : int
        Smallest cluster kept.
    wrap : bool
        The scan covers 360°.
    cpts : (M, 2) float array
        Cluster points; cluster ``c`` is ``cpts[coff[c]:coff[c + 1]]``.
    coff : (C + 1,) int64 array
        Cluster offsets; ``coff[nc]`` is where the next cluster starts.
    nc : int
        Clusters already in the buffer.

    Returns
    -------
    int
        Clusters in the buffer afterwards.
    """
    if not gap > 0.0:
        raise ValueError("gap must be > 0")
    n = pts.shape[0]
    if n == 0:
        return nc
    valid = np.empty(n, dtype=np.bool_)
    for k in range(n):
        valid[k] = np.isfinite(pts[k, 0]) and np.isfinite(pts[k, 1])
    linked = np.zeros(n + 1, dtype=np.bool_)  # linked[k]: beam k linked to beam k - 1
    for k in range(1, n):
        if valid[k] and valid[k - 1]:
            linked[k] = np.hypot(pts[k, 0] - pts[k - 1, 0], pts[k, 1] - pts[k - 1, 1]) < gap
    first = np.empty(n, dtype=np.int64)
    last = np.empty(n, dtype=np.int64)
    m = 0
    for k in range(n):
        if valid[k] and not linked[k]:
            first[m] = k
        if valid[k] and not linked[k + 1]:
            last[m] = k
            m += 1
    lo = 0
    merged = (
        wrap
        and m >= 2
        and first[0] == 0
        and last[m - 1] == n - 1
        and np.hypot(pts[n - 1, 0] - pts[0, 0], pts[n - 1, 1] - pts[0, 1]) < gap
    )
    if merged:
        lo = 1
    fill = coff[nc]
    for c in range(lo, m):
        size = last[c] - first[c] + 1
        if merged and c == m - 1:
            size += last[0] + 1
        if size < min_points:
            continue
        for k in range(first[c], last[c] + 1):
            cpts[fill, 0] = pts[k, 0]
            cpts[fill, 1] = pts[k, 1]
            fill += 1
        if merged and c == m - 1:
            for k in range(0, last[0] + 1):
                cpts[fill, 0] = pts[k, 0]
                cpts[fill, 1] = pts[k, 1]
                fill += 1
        nc += 1
        coff[nc] = fill
    return nc


# --------------------------------------------------------------- nearest-point grid


@jit
def _zero() -> int:
    """``0`` typed ``int64``: a literal argument would compile the callee once more."""
    return np.int64(0)  # type: ignore[return-value]


@jit
def _copy_rows(dst: FloatArray, d0: int, src: FloatArray, s0: int, n: int) -> None:
    """``dst[d0:d0 + n] = src[s0:s0 + n]`` for ``(.., 2)`` arrays, as a loop.

    (A sliced array assignment costs numba seconds of compile time.)
    """
    for k in range(n):
        dst[d0 + k, 0] = src[s0 + k, 0]
        dst[d0 + k, 1] = src[s0 + k, 1]


@jit
def _grid_build(pts: FloatArray, h: float) -> tuple[IntArray, IntArray, IntArray, IntArray]:
    """Hash grid of cell size ``h`` over ``pts``: chain heads, links and cell indices."""
    n = pts.shape[0]
    size = 16
    while size < 2 * n:
        size *= 2
    head = np.full(size, -1, dtype=np.int64)
    nxt = np.empty(n, dtype=np.int64)
    gx = np.empty(n, dtype=np.int64)
    gy = np.empty(n, dtype=np.int64)
    for k in range(n):
        ix = np.int64(math.floor(pts[k, 0] / h))
        iy = np.int64(math.floor(pts[k, 1] / h))
        gx[k] = ix
        gy[k] = iy
        b = ((ix * 73856093) ^ (iy * 19349663)) & (size - 1)
        nxt[k] = head[b]
        head[b] = k
    return head, nxt, gx, gy


@jit
def _grid_near(
    pts: FloatArray,
    head: IntArray,
    nxt: IntArray,
    gx: IntArray,
    gy: IntArray,
    h: float,
    qx: float,
    qy: float,
    r: float,
    r2_bound: float,
) -> bool:
    """Whether some grid point has ``d² < r2_bound`` and ``sqrt(d²) < r`` from ``(qx, qy)``.

    Needs ``h > r`` (every such point is in the 3 × 3 cells around the query).
    """
    size = head.shape[0]
    ix = np.int64(math.floor(qx / h))
    iy = np.int64(math.floor(qy / h))
    for cx in range(ix - 1, ix + 2):
        for cy in range(iy - 1, iy + 2):
            k = head[((cx * 73856093) ^ (cy * 19349663)) & (size - 1)]
            while k >= 0:
                if gx[k] == cx and gy[k] == cy:
                    dx = qx - pts[k, 0]
                    dy = qy - pts[k, 1]
                    d2 = dx * dx + dy * dy
                    if d2 < r2_bound and math.sqrt(d2) < r:
                        return True
                k = nxt[k]
    return False


# ------------------------------------------------------------------- point memory


@jit
def _lex_order(pts: FloatArray) -> IntArray:
    """Indices sorting the rows of ``pts`` by x, then y (stable bottom-up merge sort)."""
    n = pts.shape[0]
    order = np.arange(n)
    tmp = np.empty(n, dtype=np.int64)
    width = 1
    while width < n:
        for lo in range(0, n, 2 * width):
            mid = min(lo + width, n)
            hi = min(lo + 2 * width, n)
            i, j, k = lo, mid, lo
            while i < mid and j < hi:
                a, b = order[i], order[j]
                if pts[b, 0] < pts[a, 0] or (pts[b, 0] == pts[a, 0] and pts[b, 1] < pts[a, 1]):
                    tmp[k] = b
                    j += 1
                else:
                    tmp[k] = a
                    i += 1
                k += 1
            while i < mid:
                tmp[k] = order[i]
                i += 1
                k += 1
            while j < hi:
                tmp[k] = order[j]
                j += 1
                k += 1
        order, tmp = tmp, order
        width *= 2
    return order


@jit
def _cross(o: FloatArray, p1: FloatArray, p: FloatArray) -> float:
    return float((p1[0] - o[0]) * (p[1] - o[1]) - (p1[1] - o[1]) * (p[0] - o[0]))


@jit
def _hull_keep(pts: FloatArray, max_points: int) -> tuple[int, IntArray]:
    """Rows kept by :func:`formnav.reference.perception.reduce_points` step 2 (hull + thinning).

    Returns ``(-1, empty)`` when the hull has more than ``max_points`` vertices (the
    support polygon replaces everything), else ``(count, rows)``.
    """
    n = pts.shape[0]
    order = _lex_order(pts)
    # np.unique(pts, axis=0): one representative per distinct row; group_first[u] is the
    # earliest row of the group (the copy reduce_points marks as the hull vertex)
    uniq = np.empty(n, dtype=np.int64)
    group_first = np.empty(n, dtype=np.int64)
    nu = 0
    for k in range(n):
        r = order[k]
        if nu > 0 and pts[r, 0] == pts[uniq[nu - 1], 0] and pts[r, 1] == pts[uniq[nu - 1], 1]:
            group_first[nu - 1] = min(group_first[nu - 1], r)
            continue
        uniq[nu] = r
        group_first[nu] = r
        nu += 1
    on_hull_u = np.zeros(nu, dtype=np.bool_)
    if nu <= 2:
        for u in range(nu):
            on_hull_u[u] = True
        n_hull = nu
    else:
        chain = np.empty(nu, dtype=np.int64)
        for direction in range(2):  # lower chain on uniq, upper chain on uniq reversed
            m = 0
            for i in range(nu):
                u = i if direction == 0 else nu - 1 - i
                while m >= 2:
                    cr = _cross(pts[uniq[chain[m - 2]]], pts[uniq[chain[m - 1]]], pts[uniq[u]])
                    if cr > 0.0:
                        break
                    m -= 1
                chain[m] = u
                m += 1
            for i in range(m - 1):
                on_hull_u[chain[i]] = True
        n_hull = 0
        for u in range(nu):
            if on_hull_u[u]:
                n_hull += 1
        if n_hull == 0:
            on_hull_u[0] = True
            n_hull = 1
    if n_hull > max_points:
        return -1, np.empty(0, dtype=np.int64)
    keep = np.zeros(n, dtype=np.bool_)
    for u in range(nu):
        if on_hull_u[u]:
            keep[group_first[u]] = True
    rest = np.empty(n, dtype=np.int64)
    n_rest = 0
    for k in range(n):
        if not keep[k]:
            rest[n_rest] = k
            n_rest += 1
    budget = max_points - n_hull
    if budget > 0 and n_rest > 0:
        # rest[unique(linspace(0, n_rest - 1, budget).round())], numpy's arithmetic
        stop = float(n_rest - 1)
        step = stop / (budget - 1) if budget > 1 else 0.0
        prev = -1
        for i in range(budget):
            if budget == 1:
                v = 0.0
            elif i == budget - 1:
                v = stop
            elif step == 0.0:
                v = i / (budget - 1) * stop
            else:
                v = i * step
            v = v + 0.0
            f = math.floor(v)
            d = v - f
            idx = int(f)
            if d > 0.5 or (d == 0.5 and idx % 2 == 1):  # round half to even
                idx += 1
            if idx != prev:
                keep[rest[idx]] = True
                prev = idx
    count = 0
    rows = np.empty(n, dtype=np.int64)
    for k in range(n):
        if keep[k]:
            rows[count] = k
            count += 1
    return count, rows


@jit
def _support_polygon(pts: FloatArray, n_dirs: int, out: FloatArray) -> None:
    """Vertices of the polygon of support lines in ``n_dirs`` fixed directions."""
    ux = np.empty(n_dirs)
    uy = np.empty(n_dirs)
    hh = np.empty(n_dirs)
    for j in range(n_dirs):
        ang = 2.0 * math.pi * j / n_dirs
        ux[j] = math.cos(ang)
        uy[j] = math.sin(ang)
        best = -math.inf
        for k in range(pts.shape[0]):
            best = max(best, pts[k, 0] * ux[j] + pts[k, 1] * uy[j])
        hh[j] = best
    for j in range(n_dirs):
        jn = (j + 1) % n_dirs
        det = ux[j] * uy[jn] - uy[j] * ux[jn]
        out[j, 0] = (hh[j] * uy[jn] - hh[jn] * uy[j]) / det
        out[j, 1] = (ux[j] * hh[jn] - ux[jn] * hh[j]) / det


@jit
def reduce_points_into(
    mem: FloatArray, n_old: int, new: FloatArray, dedup_dist: float, max_points: int
) -> int:
    """A track's point memory reduced in place: ``mem[:n_old]`` plus ``new``.

    Bounded point memory of SPEC §6.7 step 4 (the ellipse never shrinks): new points
    within ``dedup_dist`` of a kept point, or in a grid cell already used by an earlier
    new point, are dropped; above ``max_points`` the convex-hull vertices are kept and
    the other points thinned evenly (or everything is replaced by a containing
    polygon).

    Parameters
    ----------
    mem : (M, 2) float array
        Memory; rows ``:n_old`` are kept, the result is written from row 0.  Needs
        ``M ≥ n_old + len(new)``.
    n_old : int
        Rows of ``mem`` in use.
    new : (L, 2) float array
        Points to add (non-finite rows ignored).
    dedup_dist : float
        Deduplication distance [m]; ``0`` disables it.
    max_points : int
        Size cap, ``≥ 8``.

    Returns
    -------
    int
        Rows of ``mem`` in use afterwards, ``≤ max(n_old, max_points)``.
    """
    if max_points < 8:
        raise ValueError("max_points must be >= 8")
    m_in = new.shape[0]
    add = np.empty((m_in, 2))
    m = _zero()
    for k in range(m_in):
        if np.isfinite(new[k, 0]) and np.isfinite(new[k, 1]):
            add[m, 0] = new[k, 0]
            add[m, 1] = new[k, 1]
            m += 1
    if dedup_dist > 0.0 and m > 0:
        # first point of each floor(p / dedup_dist) cell, in order (np.unique return_index)
        size = 16
        while size < 2 * m:
            size *= 2
        head = np.full(size, -1, dtype=np.int64)
        nxt = np.empty(m, dtype=np.int64)
        gx = np.empty(m, dtype=np.int64)
        gy = np.empty(m, dtype=np.int64)
        w = _zero()
        for k in range(m):
            ix = np.int64(math.floor(add[k, 0] / dedup_dist))
            iy = np.int64(math.floor(add[k, 1] / dedup_dist))
            b = ((ix * 73856093) ^ (iy * 19349663)) & (size - 1)
            q = head[b]
            seen = False
            while q >= 0:
                if gx[q] == ix and gy[q] == iy:
                    seen = True
                    break
                q = nxt[q]
            if seen:
                continue
            add[w, 0] = add[k, 0]
            add[w, 1] = add[k, 1]
            gx[w] = ix
            gy[w] = iy
            nxt[w] = head[b]
            head[b] = w
            w += 1
        m = w
        if n_old > 0 and m > 0:  # drop points nearer than dedup_dist to the memory
            h = dedup_dist * _GRID_SLACK
            ghead, gnxt, ggx, ggy = _grid_build(mem[:n_old], h)
            w = _zero()
            for k in range(m):
                if not _grid_near(
                    mem, ghead, gnxt, ggx, ggy, h, add[k, 0], add[k, 1], dedup_dist, math.inf
                ):
                    add[w, 0] = add[k, 0]
                    add[w, 1] = add[k, 1]
                    w += 1
            m = w
    n = n_old + m
    _copy_rows(mem, n_old, add, _zero(), m)
    if n <= max_points:
        return n
    count, rows = _hull_keep(mem[:n], max_points)
    if count < 0:
        poly = np.empty((max_points, 2))
        _support_polygon(mem[:n], max_points, poly)
        _copy_rows(mem, _zero(), poly, _zero(), max_points)
        return max_points
    for k in range(count):  # rows increase: compaction in place
        mem[k, 0] = mem[rows[k], 0]
        mem[k, 1] = mem[rows[k], 1]
    return count


# ------------------------------------------------------------------------ tracking


@jit
def _find(parent: IntArray, i: int) -> int:
    while parent[i] != i:
        parent[i] = parent[parent[i]]
        i = parent[i]
    return i


@jit
def update_tracks_into(
    ids: IntArray,
    ellipses: FloatArray,
    last_seen: IntArray,
    n_points: IntArray,
    slot: IntArray,
    points: FloatArray,
    meta: IntArray,
    cpts: FloatArray,
    coff: IntArray,
    n_clusters: int,
    step: int,
    assoc_dist: float,
    max_points: int,
    dedup_dist: float,
    b_min: float,
    match_points: bool,
    max_age: int,
) -> int:
    """Tracks of a track store updated in place -- SPEC §6.7 step 4.

    A cluster matches a track when its own ellipse centre is within ``assoc_dist`` of
    the track's centre or (``match_points``) one of its points is within ``assoc_dist``
    of a track point; connected groups keep their smallest id and refit on the
    reduced union of their points; a group without a track gets ``max(ids) + 1``,
    ``+ 2``, ... in cluster order.

    Parameters
    ----------
    ids, ellipses, last_seen, n_points, slot, points, meta
        The store (:class:`TrackStore`), updated in place.
    cpts : (M, 2) float array
        World-frame cluster points; cluster ``c`` is ``cpts[coff[c]:coff[c + 1]]``.
    coff : (C + 1,) int64 array
        Cluster offsets.
    n_clusters : int
        Clusters of this step.
    step : int
        Current step index.
    assoc_dist, max_points, dedup_dist, b_min, match_points
        As in :func:`formnav.reference.perception.update_tracks`; ``max_points ≤ P``.
    max_age : int
        Drop unmatched tracks not seen for more than this many steps; ``-1``: never.

    Returns
    -------
    int
        Number of tracks afterwards (``meta[0]``).

    Raises
    ------
    ValueError
        More tracks than the store's ``max_tracks`` (the store is left unchanged), or
        ``max_points`` larger than its point capacity.
    """
    cap = ids.shape[0]
    cap_p = points.shape[1]
    if max_points > cap_p:
        raise ValueError(
            "track store max_points capacity", cap_p, "is below the memory cap", max_points
        )
    n_t = meta[0]
    # clusters: finite rows, non-empty
    total = coff[n_clusters] - coff[0]
    cl = np.empty((total, 2))
    off = np.empty(n_clusters + 1, dtype=np.int64)
    off[0] = 0
    n_c = 0
    fill = 0
    longest = 0
    for c in range(n_clusters):
        start = fill
        for k in range(coff[c], coff[c + 1]):
            if np.isfinite(cpts[k, 0]) and np.isfinite(cpts[k, 1]):
                cl[fill, 0] = cpts[k, 0]
                cl[fill, 1] = cpts[k, 1]
                fill += 1
        if fill > start:
            n_c += 1
            off[n_c] = fill
            longest = max(longest, fill - start)
    ccx = np.empty(n_c)
    ccy = np.empty(n_c)
    bb = np.empty((n_c, 4))
    for c in range(n_c):
        seg = cl[off[c] : off[c + 1]]
        e = enclosing_ellipse_nb(seg, b_min)
        ccx[c] = e[0]
        ccy[c] = e[1]
        bb[c, 0] = np.min(seg[:, 0])
        bb[c, 1] = np.max(seg[:, 0])
        bb[c, 2] = np.min(seg[:, 1])
        bb[c, 3] = np.max(seg[:, 1])

    # association: union-find over tracks 0..n_t-1 and clusters n_t..n_t+n_c-1
    parent = np.arange(n_t + n_c)
    h = assoc_dist * _GRID_SLACK
    prune = assoc_dist * (1.0 + 1e-9)
    r2_bound = assoc_dist * assoc_dist
    for t in range(n_t):
        npt = n_points[t]
        tp = points[slot[t], :npt]
        built = False
        if npt > 0:
            tx0 = float(np.min(tp[:, 0]))
            tx1 = float(np.max(tp[:, 0]))
            ty0 = float(np.min(tp[:, 1]))
            ty1 = float(np.max(tp[:, 1]))
        else:
            tx0 = tx1 = ty0 = ty1 = 0.0
        head = nxt = gx = gy = np.empty(0, dtype=np.int64)
        for c in range(n_c):
            hit = np.hypot(ccx[c] - ellipses[t, 0], ccy[c] - ellipses[t, 1]) < assoc_dist
            if not hit and match_points and npt > 0:
                gap_x = max(bb[c, 0] - tx1, tx0 - bb[c, 1])
                gap_y = max(bb[c, 2] - ty1, ty0 - bb[c, 3])
                if gap_x <= prune and gap_y <= prune:
                    if not built:
                        head, nxt, gx, gy = _grid_build(tp, h)
                        built = True
                    for k in range(off[c], off[c + 1]):
                        if _grid_near(
                            tp, head, nxt, gx, gy, h, cl[k, 0], cl[k, 1], assoc_dist, r2_bound
                        ):
                            hit = True
                            break
            if hit:
                parent[_find(parent, n_t + c)] = _find(parent, t)

    # groups: numbered by their first cluster; tracks join the group of their root
    group_of_root = np.full(n_t + n_c, -1, dtype=np.int64)
    cluster_group = np.empty(n_c, dtype=np.int64)
    n_g = 0
    for c in range(n_c):
        root = _find(parent, n_t + c)
        if group_of_root[root] < 0:
            group_of_root[root] = n_g
            n_g += 1
        cluster_group[c] = group_of_root[root]
    track_group = np.empty(n_t, dtype=np.int64)
    leader = np.full(n_g, -1, dtype=np.int64)  # smallest-id track of each group
    for t in range(n_t):
        g = group_of_root[_find(parent, t)]
        track_group[t] = g
        if g >= 0 and leader[g] < 0:
            leader[g] = t  # rows are sorted by id
    keep_row = np.zeros(n_t, dtype=np.bool_)
    for t in range(n_t):
        g = track_group[t]
        if g >= 0:
            keep_row[t] = leader[g] == t
        else:
            keep_row[t] = max_age < 0 or step - last_seen[t] <= max_age
    n_new = 0
    for g in range(n_g):
        if leader[g] < 0:
            n_new += 1
    n_keep = 0
    for t in range(n_t):
        if keep_row[t]:
            n_keep += 1
    if n_keep + n_new > cap:
        raise ValueError(
            "track store full: max_tracks capacity", cap, "tracks needed", n_keep + n_new
        )

    mem = np.empty((cap_p + max(cap_p, longest), 2))
    # groups with tracks: merge into the leader's slot
    for g in range(n_g):
        t0 = leader[g]
        if t0 < 0:
            continue
        n = n_points[t0]
        _copy_rows(mem, _zero(), points[slot[t0]], _zero(), n)
        for t in range(t0 + 1, n_t):
            if track_group[t] == g:
                n = reduce_points_into(
                    mem, n, points[slot[t], : n_points[t]], dedup_dist, max_points
                )
        for c in range(n_c):
            if cluster_group[c] == g:
                n = reduce_points_into(mem, n, cl[off[c] : off[c + 1]], dedup_dist, max_points)
        _copy_rows(points[slot[t0]], _zero(), mem, _zero(), n)
        n_points[t0] = n
        e = enclosing_ellipse_nb(mem[:n], b_min)
        for q in range(5):
            ellipses[t0, q] = e[q]
        last_seen[t0] = step

    next_id = ids[n_t - 1] + 1 if n_t > 0 else 0  # max of the ids before this update
    # compact the kept rows (id order preserved); freed slots follow
    old_slot = slot.copy()
    w = 0
    for t in range(n_t):
        if keep_row[t]:
            ids[w] = ids[t]
            for q in range(5):
                ellipses[w, q] = ellipses[t, q]
            last_seen[w] = last_seen[t]
            n_points[w] = n_points[t]
            slot[w] = old_slot[t]
            w += 1
    f = w
    for t in range(n_t):
        if not keep_row[t]:
            slot[f] = old_slot[t]
            f += 1
    for t in range(n_t, cap):
        slot[f] = old_slot[t]
        f += 1

    # new groups, in cluster order
    for g in range(n_g):
        if leader[g] >= 0:
            continue
        n = _zero()
        for c in range(n_c):
            if cluster_group[c] == g:
                n = reduce_points_into(mem, n, cl[off[c] : off[c + 1]], dedup_dist, max_points)
        s = slot[w]
        _copy_rows(points[s], _zero(), mem, _zero(), n)
        n_points[w] = n
        e = enclosing_ellipse_nb(mem[:n], b_min)
        for q in range(5):
            ellipses[w, q] = e[q]
        last_seen[w] = step
        ids[w] = next_id
        next_id += 1
        w += 1
    meta[0] = w
    meta[1] = ids[w - 1] + 1 if w > 0 else 0
    return w


# ---------------------------------------------------------------------- perception


@jit
def perceive_into(
    ids: IntArray,
    ellipses: FloatArray,
    last_seen: IntArray,
    n_points: IntArray,
    slot: IntArray,
    points: FloatArray,
    meta: IntArray,
    ranges: FloatArray,
    x: FloatArray,
    y: FloatArray,
    theta: FloatArray,
    beams: FloatArray,
    max_range: float,
    length: float,
    width: float,
    rear_overhang: float,
    gap: float,
    min_points: int,
    wrap: bool,
    assoc_dist: float,
    b_min: float,
    fleet_margin: float,
    max_points: int,
    dedup_dist: float,
    step: int,
) -> int:
    """One LIDAR perception update of one fleet, in place -- SPEC §6.7 steps 2-4.

    :func:`formnav.reference.sensing.perceive` after its scan: the fleet's returns
    (:func:`obstacle_returns_into`, margin ``fleet_margin``), the clusters of every
    vehicle's scan in vehicle order (:func:`segment_into`), then
    :func:`update_tracks_into` with ``max_points``, ``dedup_dist``, ``match_points``
    and no ``max_age`` (``lidar.perception.*`` of the scenario).

    Parameters
    ----------
    ids, ellipses, last_seen, n_points, slot, points, meta
        The fleet's track store (:class:`TrackStore`, ``P ≥ max_points``), updated in place.
    ranges : (N, R) float array
        Ranges of every vehicle (after noise, if any) [m].
    x, y, theta : (N,) float arrays
        Rear-axle poses of the fleet.
    beams : (R,) float array
        Beam angles relative to the heading [rad].
    max_range : float
        ``Dmax`` [m].
    length, width, rear_overhang : float
        Vehicle footprint [m].
    gap, min_points, wrap
        Segmentation (``wrap``: the field of view is 360°).
    assoc_dist, b_min
        Association gate and smallest semi-axis [m].
    fleet_margin : float
        Returns this close to a fleet member's footprint are dropped [m].
    max_points : int
        Points a track keeps (``≤ P``).
    dedup_dist : float
        A return this close to a kept point is not added [m].
    step : int
        Current step index.

    Returns
    -------
    int
        Number of tracks afterwards.
    """
    n, r = ranges.shape
    pts = np.empty((n, r, 2))
    obstacle_returns_into(
        ranges, x, y, theta, beams, max_range, length, width, rear_overhang,
        fleet_margin, pts,
    )  # fmt: skip
    cpts = np.empty((n * r, 2))
    coff = np.zeros(n * r + 1, dtype=np.int64)
    nc = _zero()
    for i in range(n):
        nc = segment_into(pts[i], gap, min_points, wrap, cpts, coff, nc)
    return update_tracks_into(
        ids,
        ellipses,
        last_seen,
        n_points,
        slot,
        points,
        meta,
        cpts,
        coff,
        nc,
        step,
        assoc_dist,
        max_points,
        dedup_dist,
        b_min,
        _zero() == 0,
        _zero() - 1,
    )  # fmt: skip  (typed int64/bool, not literals: see _zero)


# ------------------------------------------------------------------ Python helpers


def new_track_store(max_tracks: int, max_points: int) -> TrackStore:
    """An empty track store for ``max_tracks`` tracks of ``max_points`` points each.

    Parameters
    ----------
    max_tracks : int
        Track capacity ``K ≥ 1``.
    max_points : int
        Point capacity ``P`` per track; :func:`perceive_into` needs ``P ≥ max_points``,
        the memory cap of a track (``lidar.perception.max_points``).

    Returns
    -------
    TrackStore
        No tracks (``meta = [0, 0]``).
    """
    if max_tracks < 1:
        raise ValueError(f"max_tracks must be >= 1, got {max_tracks}")
    if max_points < 8:
        raise ValueError(f"max_points must be >= 8, got {max_points}")
    return TrackStore(
        ids=np.zeros(max_tracks, dtype=np.int64),
        ellipses=np.zeros((max_tracks, 5)),
        last_seen=np.zeros(max_tracks, dtype=np.int64),
        n_points=np.zeros(max_tracks, dtype=np.int64),
        slot=np.arange(max_tracks, dtype=np.int64),
        points=np.zeros((max_tracks, max_points, 2)),
        meta=np.zeros(2, dtype=np.int64),
    )


def store_from_tracks(
    tracks: tuple[TrackedObstacle, ...], max_tracks: int, max_points: int
) -> TrackStore:
    """A track store holding ``tracks`` (reference tracks, any order, distinct ids).

    Raises
    ------
    ValueError
        More tracks than ``max_tracks``, a track with more than ``max_points``
        points, or duplicate ids.
    """
    if len(tracks) > max_tracks:
        raise ValueError(f"{len(tracks)} tracks do not fit a store of max_tracks={max_tracks}")
    store = new_track_store(max_tracks, max_points)
    ordered = sorted(tracks, key=lambda t: t.id)
    if len({t.id for t in ordered}) != len(ordered):
        raise ValueError("duplicate track ids")
    for i, trk in enumerate(ordered):
        pts = np.asarray(trk.points, dtype=np.float64).reshape(-1, 2)
        if pts.shape[0] > max_points:
            raise ValueError(
                f"track {trk.id} has {pts.shape[0]} points, above max_points={max_points}"
            )
        store.ids[i] = trk.id
        store.ellipses[i] = tuple(trk.ellipse)
        store.last_seen[i] = trk.last_seen_step
        store.n_points[i] = pts.shape[0]
        store.points[i, : pts.shape[0]] = pts
    store.meta[0] = len(ordered)
    store.meta[1] = ordered[-1].id + 1 if ordered else 0
    return store


def tracks_from_store(store: TrackStore) -> tuple[TrackedObstacle, ...]:
    """The store's tracks as :class:`TrackedObstacle` records (by id)."""
    out = []
    for i in range(int(store.meta[0])):
        pts = np.array(store.points[store.slot[i], : store.n_points[i]], dtype=np.float64)
        pts.setflags(write=False)
        e = store.ellipses[i]
        out.append(
            TrackedObstacle(
                int(store.ids[i]),
                pts,
                Ellipse(float(e[0]), float(e[1]), float(e[2]), float(e[3]), float(e[4])),
                int(store.last_seen[i]),
            )
        )
    return tuple(out)


def perceive_store(
    store: TrackStore,
    ranges: FloatArray,
    x: FloatArray,
    y: FloatArray,
    theta: FloatArray,
    step: int,
    lidar: LidarSetup,
) -> int:
    """:func:`perceive_into` with the settings of a :class:`~formnav.sensing.lidar.LidarSetup`.

    Returns the number of tracks; ``store`` is updated in place.  A full store raises
    ``ValueError`` with the capacity and the number of tracks needed.
    """
    try:
        count: int = _perceive(store, ranges, x, y, theta, step, lidar)
    except ValueError as err:
        if err.args and err.args[0] == "track store full: max_tracks capacity":
            raise ValueError(
                f"track store full: {err.args[3]} tracks needed, max_tracks capacity is "
                f"{err.args[1]} (make the store with a larger new_track_store(max_tracks))"
            ) from None
        raise
    return count


def _perceive(
    store: TrackStore,
    ranges: FloatArray,
    x: FloatArray,
    y: FloatArray,
    theta: FloatArray,
    step: int,
    lidar: LidarSetup,
) -> int:
    spec, per, veh = lidar.spec, lidar.perception, lidar.vehicle
    count: int = perceive_into(
        *store,
        np.ascontiguousarray(ranges, dtype=np.float64),
        np.ascontiguousarray(x, dtype=np.float64),
        np.ascontiguousarray(y, dtype=np.float64),
        np.ascontiguousarray(theta, dtype=np.float64),
        np.ascontiguousarray(lidar.beams, dtype=np.float64),
        float(spec.max_range),
        float(veh.length),
        float(veh.width),
        float(veh.rear_overhang),
        float(per.gap),
        int(per.min_points),
        bool(spec.fov >= 2 * np.pi - 1e-9),
        float(per.assoc_dist),
        float(per.b_min),
        float(per.fleet_margin),
        int(per.max_points),
        float(per.dedup_dist),
        int(step),
    )
    return count
