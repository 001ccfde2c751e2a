r"""Obstacle ellipses from LIDAR points -- SPEC §6.7 (reconstruction; SYROCO'12 not available).

The pipeline has three pure stages:

1. :func:`segment_scan` cuts one scan, ordered by beam, into clusters of consecutive
   returns (SPEC §6.7 step 2).
2. :func:`enclosing_ellipse` fits an ellipse ``(xc, yc, a_o, b_o, Ω)`` with ``a_o ≥ b_o``
   (SPEC §6.2) around each cluster: principal axes of the point covariance, bounding box
   in that frame, and the ellipse through the box corners (SPEC §6.7 step 3).
3. :func:`update_tracks` associates the clusters with the obstacles already known and
   refits each one on its *accumulated* world-frame points, so the ellipse is stable and
   never shrinks (SPEC §6.7 step 4).

:func:`detect` chains the three.  Tracks are immutable data (:class:`TrackedObstacle`);
nothing here keeps state between calls.

All points are world-frame ``(x, y)`` in metres.  Turning ranges and beam angles into
world points is the caller's job (the lidar module).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
from scipy.spatial import cKDTree

from formnav._typing import BoolArray, FloatArray

__all__ = [
    "Ellipse",
    "TrackedObstacle",
    "detect",
    "ellipse_contains",
    "enclosing_ellipse",
    "reduce_points",
    "segment_scan",
    "update_tracks",
]

from formnav.sensing.perception import Ellipse, TrackedObstacle

_SQRT2 = math.sqrt(2.0)


def _as_points(points: npt.ArrayLike) -> FloatArray:
    arr = np.asarray(points, dtype=np.float64)
    if arr.ndim == 1 and arr.size == 2:
        arr = arr.reshape(1, 2)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"points must have shape (K, 2), got {arr.shape}")
    return arr


def _wrap_half_pi(angle: float) -> float:
    """Wrap an axis direction into ``(-π/2, π/2]`` (an ellipse is symmetric under π).

    Just above π/2, ``%`` of the tiny negative ``π/2 − angle`` rounds to π and the formula
    gives −π/2, outside the interval: that case returns π/2 (the same axis).
    """
    wrapped = float(0.5 * math.pi - (0.5 * math.pi - angle) % math.pi)
    return wrapped if wrapped > -0.5 * math.pi else 0.5 * math.pi


# ------------------------------------------------------------------------ segmentation


def segment_scan(
    points: npt.ArrayLike,
    gap: float = 0.5,
    min_points: int = 3,
    wrap: bool = False,
) -> list[FloatArray]:
    """Split one scan into clusters of consecutive returns -- SPEC §6.7 step 2.

    Beams ``k - 1`` and ``k`` belong to the same cluster when both returned and
    ``|p_k - p_{k-1}| < gap``.  A no-return beam (a NaN row) always ends a cluster.

    Parameters
    ----------
    points : (R, 2) float array
        World-frame hit points ordered by beam; rows with a NaN (or inf) are beams
        without a return.
    gap : float
        Largest distance [m] between consecutive hits of one cluster (strict ``<``).
    min_points : int
        Clusters with fewer points are dropped (after the wrap-around merge).
    wrap : bool
        The scan covers 360°, so beam ``R - 1`` is adjacent to beam 0: the last and
        first clusters merge when both beams returned and they are closer than ``gap``.

    Returns
    -------
    list of (K, 2) float arrays
        The clusters in beam order (a merged wrap-around cluster comes last, its points
        in angular order: the end of the scan, then its start).  Each is a fresh array.

    Examples
    --------
    >>> pts = np.array([[0.0, 0.0], [0.1, 0.0], [0.2, 0.0], [np.nan, np.nan],
    ...                 [2.0, 0.0], [2.1, 0.0], [2.2, 0.0], [5.0, 0.0]])
    >>> [c.shape[0] for c in segment_scan(pts)]
    [3, 3]
    >>> [c.shape[0] for c in segment_scan(pts, min_points=1)]
    [3, 3, 1]
    """
    if gap <= 0.0:
        raise ValueError(f"gap must be > 0, got {gap}")
    pts = _as_points(points)
    n = pts.shape[0]
    if n == 0:
        return []
    valid = np.all(np.isfinite(pts), axis=1)
    clean = np.where(valid[:, None], pts, 0.0)  # no NaN arithmetic (RuntimeWarning-free)
    step_len = np.hypot(*(clean[1:] - clean[:-1]).T)
    linked = valid[1:] & valid[:-1] & (step_len < gap)  # beam k linked to beam k-1
    starts = valid & ~np.concatenate(([False], linked))
    ends = valid & ~np.concatenate((linked, [False]))
    first_idx = np.flatnonzero(starts)
    last_idx = np.flatnonzero(ends)
    clusters = [pts[i : j + 1].copy() for i, j in zip(first_idx, last_idx, strict=True)]
    if (
        wrap
        and len(clusters) >= 2
        and first_idx[0] == 0
        and last_idx[-1] == n - 1
        and float(np.hypot(*(pts[n - 1] - pts[0]))) < gap
    ):
        head = clusters.pop(0)
        clusters[-1] = np.concatenate((clusters[-1], head))
    return [c for c in clusters if c.shape[0] >= min_points]


# --------------------------------------------------------------------------- ellipse


def enclosing_ellipse(points: npt.ArrayLike, b_min: float = 0.2) -> Ellipse:
    r"""Ellipse through the corners of the principal-axis bounding box -- SPEC §6.7 step 3.

    With ``Ω`` the angle of the principal eigenvector of the point covariance and
    ``[x_-, x_+] × [y_-, y_+]`` the bounding box of the points in the frame rotated by
    ``Ω``:

    .. math:: c = \text{box centre},\quad a = \frac{x_+ - x_-}{\sqrt 2},\quad
              b = \frac{y_+ - y_-}{\sqrt 2}

    The corners satisfy ``(x'/a)² + (y'/b)² = 1/2 + 1/2 = 1``; the ellipse is convex, so
    it contains the whole box and every point.  Then ``a, b ≥ b_min`` (which only grows
    the ellipse) and, when ``b > a``, the axes are swapped and ``π/2`` is added to ``Ω``.

    Degenerate inputs are fine: one point gives the circle of radius ``b_min`` around
    it; two or collinear points give ``b = b_min``.

    Parameters
    ----------
    points : (K, 2) float array
        Finite world-frame points, ``K ≥ 1``.
    b_min : float
        Smallest semi-axis [m], ``> 0``.

    Returns
    -------
    Ellipse
        ``(xc, yc, a, b, omega)`` with ``a ≥ b ≥ b_min`` and ``omega ∈ (-π/2, π/2]``.

    Examples
    --------
    >>> e = enclosing_ellipse([[-1.0, 0.0], [1.0, 0.0], [0.0, 0.5], [0.0, -0.5]])
    >>> [round(v, 6) for v in e]
    [0.0, 0.0, 1.414214, 0.707107, 0.0]
    >>> enclosing_ellipse([[3.0, 4.0]])
    Ellipse(cx=3.0, cy=4.0, a=0.2, b=0.2, omega=1.5707963267948966)
    """
    if not b_min > 0.0:
        raise ValueError(f"b_min must be > 0, got {b_min}")
    pts = _as_points(points)
    if pts.shape[0] == 0:
        raise ValueError("enclosing_ellipse needs at least one point")
    if not np.all(np.isfinite(pts)):
        raise ValueError("enclosing_ellipse needs finite points (drop no-return beams first)")
    mean = pts.mean(axis=0)
    q = pts - mean  # centred coordinates keep the precision for far-away obstacles
    cov = q.T @ q / pts.shape[0]
    _, vecs = np.linalg.eigh(cov)  # ascending eigenvalues: the last column is principal
    ux, uy = float(vecs[0, 1]), float(vecs[1, 1])
    theta = math.atan2(uy, ux)
    c, s = math.cos(theta), math.sin(theta)
    xp = q[:, 0] * c + q[:, 1] * s  # principal frame: x' along u, y' along u rotated +90°
    yp = -q[:, 0] * s + q[:, 1] * c
    x_lo, x_hi = float(xp.min()), float(xp.max())
    y_lo, y_hi = float(yp.min()), float(yp.max())
    xm, ym = 0.5 * (x_lo + x_hi), 0.5 * (y_lo + y_hi)
    cx = float(mean[0]) + xm * c - ym * s
    cy = float(mean[1]) + xm * s + ym * c
    a = max((x_hi - x_lo) / _SQRT2, b_min)
    b = max((y_hi - y_lo) / _SQRT2, b_min)
    if b > a:
        a, b, theta = b, a, theta + 0.5 * math.pi
    return Ellipse(cx, cy, a, b, _wrap_half_pi(theta))


def ellipse_contains(
    ellipse: tuple[float, float, float, float, float],
    points: npt.ArrayLike,
    tol: float = 1e-9,
) -> BoolArray:
    r"""Whether points lie in the closed ellipse, up to ``tol``.

    .. math:: (x'/a)^2 + (y'/b)^2 \le 1 + \text{tol}

    with ``(x', y')`` the point in the ellipse frame (centre ``(xc, yc)``, x' along Ω).

    Parameters
    ----------
    ellipse : (xc, yc, a, b, omega)
        The ellipse, as returned by :func:`enclosing_ellipse`.
    points : (..., 2) float array
        Points [m].
    tol : float
        Relative slack on the normalised radius squared.

    Returns
    -------
    (...) bool array
        ``True`` inside or on the ellipse.  NaN points are outside.

    Examples
    --------
    >>> ellipse_contains((0.0, 0.0, 2.0, 1.0, 0.0), [[2.0, 0.0], [0.0, 1.01], [1.0, 0.5]])
    array([ True, False,  True])
    """
    cx, cy, a, b, omega = (float(v) for v in ellipse)
    p = np.asarray(points, dtype=np.float64)
    dx, dy = p[..., 0] - cx, p[..., 1] - cy
    c, s = math.cos(omega), math.sin(omega)
    xp = (dx * c + dy * s) / a
    yp = (-dx * s + dy * c) / b
    inside: BoolArray = np.asarray(xp * xp + yp * yp <= 1.0 + tol)
    return inside


# ----------------------------------------------------------------- bounded point memory


def _convex_hull(pts: FloatArray) -> FloatArray:
    """Hull vertices (Andrew's monotone chain), counter-clockwise, collinear points dropped.

    Works for any ``K ≥ 1`` (duplicates, collinear sets): it returns 1 or 2 vertices then.
    """
    uniq = np.unique(pts, axis=0)  # lexicographic sort by x then y
    if uniq.shape[0] <= 2:
        return uniq

    def chain(seq: FloatArray) -> list[int]:
        out: list[int] = []
        for i in range(seq.shape[0]):
            while len(out) >= 2:
                o, p1 = seq[out[-2]], seq[out[-1]]
                cross = (p1[0] - o[0]) * (seq[i, 1] - o[1]) - (p1[1] - o[1]) * (seq[i, 0] - o[0])
                if cross > 0.0:
                    break
                out.pop()
            out.append(i)
        return out

    lower = chain(uniq)
    rev = uniq[::-1]
    upper = chain(rev)
    hull = np.concatenate((uniq[lower[:-1]], rev[upper[:-1]]))
    return hull if hull.shape[0] > 0 else uniq[:1]


def _support_polygon(pts: FloatArray, n_dirs: int) -> FloatArray:
    """Vertices of ``∩_j {x : u_j·x ≤ max_k u_j·p_k}`` for ``n_dirs`` fixed directions.

    The directions ``u_j = (cos 2πj/n, sin 2πj/n)`` do not depend on the data, so the
    polygon contains ``pts`` and, fed its own vertices (plus points inside), reproduces
    itself exactly.
    """
    ang = 2.0 * math.pi * np.arange(n_dirs) / n_dirs
    u = np.stack((np.cos(ang), np.sin(ang)), axis=1)  # (n, 2)
    h = (pts @ u.T).max(axis=0)  # (n,) support values
    u_next, h_next = np.roll(u, -1, axis=0), np.roll(h, -1)
    # vertex j solves u_j·x = h_j and u_{j+1}·x = h_{j+1} (Cramer's rule)
    det = u[:, 0] * u_next[:, 1] - u[:, 1] * u_next[:, 0]
    vx = (h * u_next[:, 1] - h_next * u[:, 1]) / det
    vy = (u[:, 0] * h_next - u_next[:, 0] * h) / det
    return np.stack((vx, vy), axis=1)


def reduce_points(
    kept: npt.ArrayLike,
    new: npt.ArrayLike,
    dedup_dist: float = 0.01,
    max_points: int = 2000,
) -> FloatArray:
    """Add ``new`` points to a bounded point memory without losing its convex hull.

    1. A new point closer than ``dedup_dist`` to a kept point is dropped, and the new
       points are thinned to one per ``dedup_dist`` grid cell.  Re-scanning what was
       already seen therefore changes nothing.
    2. If more than ``max_points`` remain, keep every convex-hull vertex and thin the
       other points evenly to fill the budget.  If the hull alone has more than
       ``max_points`` vertices, replace everything by the ``max_points`` vertices of the
       polygon bounded by the support lines in fixed directions, which *contains* the hull.

    In every case the convex hull of the result contains every point of ``kept`` and
    ``new``: dropped points lie within ``dedup_dist`` of a kept point (step 1, a
    ≤ 1 cm blur) or inside the hull of the result (step 2, exactly).

    Parameters
    ----------
    kept : (K, 2) float array
        Current memory (may be empty).
    new : (M, 2) float array
        Points to add.
    dedup_dist : float
        Deduplication distance [m]; ``0`` disables step 1.
    max_points : int
        Size cap, ``≥ 8``.

    Returns
    -------
    (L, 2) float array
        The new memory, ``L ≤ max_points``.  Below the cap it is ``kept`` followed by
        the surviving new points, in order.

    Examples
    --------
    >>> old = np.array([[0.0, 0.0], [1.0, 0.0]])
    >>> reduce_points(old, [[0.001, 0.0], [0.0, 1.0]])
    array([[0., 0.],
           [1., 0.],
           [0., 1.]])
    """
    if max_points < 8:
        raise ValueError(f"max_points must be >= 8, got {max_points}")
    old = _as_points(kept) if np.size(kept) else np.empty((0, 2))
    add = _as_points(new) if np.size(new) else np.empty((0, 2))
    add = add[np.all(np.isfinite(add), axis=1)]
    if dedup_dist > 0.0 and add.shape[0]:
        cells = np.floor(add / dedup_dist).astype(np.int64)
        _, first = np.unique(cells, axis=0, return_index=True)
        add = add[np.sort(first)]
        if old.shape[0]:
            dist, _ = cKDTree(old).query(add, k=1)
            add = add[np.asarray(dist) >= dedup_dist]
    pts = np.concatenate((old, add))
    if pts.shape[0] <= max_points:
        return pts
    hull = _convex_hull(pts)
    if hull.shape[0] > max_points:
        return _support_polygon(pts, max_points)
    on_hull = np.zeros(pts.shape[0], dtype=bool)
    hull_rows = {(float(x), float(y)) for x, y in hull}
    for i, (x, y) in enumerate(pts):
        row = (float(x), float(y))
        if row in hull_rows:  # first copy of each vertex only (exact duplicates possible)
            on_hull[i] = True
            hull_rows.discard(row)
    rest = np.flatnonzero(~on_hull)
    budget = max_points - int(on_hull.sum())
    keep = on_hull.copy()
    if budget > 0 and rest.size:
        keep[rest[np.unique(np.linspace(0, rest.size - 1, budget).round().astype(np.int64))]] = True
    return pts[keep]


# --------------------------------------------------------------------------- tracking


def _frozen(arr: FloatArray) -> FloatArray:
    out = np.array(arr, dtype=np.float64, copy=True)
    out.setflags(write=False)
    return out


def update_tracks(
    tracks: tuple[TrackedObstacle, ...],
    clusters: list[FloatArray],
    step: int,
    assoc_dist: float = 1.0,
    max_points: int = 2000,
    *,
    dedup_dist: float = 0.01,
    b_min: float = 0.2,
    match_points: bool = True,
    max_age: int | None = None,
) -> tuple[TrackedObstacle, ...]:
    """Associate clusters with tracks and refit on accumulated points -- SPEC §6.7 step 4.

    **Association.**  A cluster matches a track when the centre of its own
    :func:`enclosing_ellipse` is within ``assoc_dist`` of the track's ellipse centre
    (SPEC: centre distance < 1 m) or, with ``match_points``, when one of its points is
    within ``assoc_dist`` of one of the track's accumulated points.  The second test
    keeps the id of a large obstacle whose visible side changes as the sensor drives
    past: the centre of a partial view can lie more than 1 m from the track centre
    (about ``a_o/2`` for a side view).  Matching is transitive: a cluster that
    matches several tracks merges them, and several clusters that match one track are
    all added to it.  Each connected group keeps the smallest id among its tracks; a
    group without a track starts a new one with the id ``max(current ids) + 1``.  An
    id therefore never changes; it can only be reissued if the track that held the
    largest id was merged away or aged out (``max_age``).

    **Never shrinks.**  The group's points (old tracks' memory plus the new clusters)
    go through :func:`reduce_points`, which keeps every convex-hull vertex (or a
    containing polygon) of everything seen, and the ellipse is refitted on the result.
    :func:`enclosing_ellipse` contains every point it is fitted on, the ellipse is
    convex, so it contains their hull, hence every point ever seen by the track (and
    by any track merged into it), up to the ``dedup_dist`` blur of points dropped as
    duplicates.  The ellipse can change orientation as the view improves, but it
    always covers all earlier evidence, so the obstacle never appears to get smaller.
    Re-scanning the same points changes nothing: they are all duplicates.

    Parameters
    ----------
    tracks : tuple of TrackedObstacle
        Tracks after the previous step.
    clusters : list of (K, 2) float arrays
        World-frame clusters of this step (:func:`segment_scan`).
    step : int
        Current step index, stored as ``last_seen_step`` of updated tracks.
    assoc_dist : float
        Association gate [m].
    max_points : int
        Memory cap per track (see :func:`reduce_points`).
    dedup_dist : float
        Points closer than this [m] to a stored point are not stored again.
    b_min : float
        Smallest semi-axis [m] of the fitted ellipses.
    match_points : bool
        Also match on the point-to-point gap (see above); ``False`` is the literal
        centre-distance rule.
    max_age : int or None
        Drop tracks not seen for more than this many steps (``None``: keep forever;
        obstacles are static in SPEC).

    Returns
    -------
    tuple of TrackedObstacle
        All current tracks, sorted by id.  Unmatched tracks are returned unchanged.

    Examples
    --------
    >>> arc = np.array([[np.cos(t), np.sin(t)] for t in np.linspace(-1.0, 1.0, 20)])
    >>> tracks = update_tracks((), [arc], step=0)
    >>> tracks = update_tracks(tracks, [arc + [0.0, 5.0], arc + [0.01, 0.0]], step=1)
    >>> [(t.id, t.last_seen_step) for t in tracks]
    [(0, 1), (1, 1)]
    """
    n_t, n_c = len(tracks), len(clusters)
    cl_pts = [_as_points(c) for c in clusters]
    cl_pts = [c[np.all(np.isfinite(c), axis=1)] for c in cl_pts]
    keep_c = [i for i, c in enumerate(cl_pts) if c.shape[0] > 0]
    cl_centres = {i: enclosing_ellipse(cl_pts[i], b_min)[:2] for i in keep_c}

    # union-find over nodes 0..n_t-1 (tracks) and n_t..n_t+n_c-1 (clusters)
    parent = list(range(n_t + n_c))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    trees = [cKDTree(t.points) if match_points and t.points.shape[0] else None for t in tracks]
    for ci in keep_c:
        cxy = np.asarray(cl_centres[ci])
        for ti, trk in enumerate(tracks):
            hit = math.hypot(*(cxy - np.asarray(trk.ellipse[:2]))) < assoc_dist
            tree = trees[ti]
            if not hit and tree is not None:
                dist, _ = tree.query(cl_pts[ci], k=1, distance_upper_bound=assoc_dist)
                hit = bool(np.any(np.asarray(dist) < assoc_dist))
            if hit:
                parent[find(n_t + ci)] = find(ti)

    groups: dict[int, tuple[list[int], list[int]]] = {}
    for ci in keep_c:
        groups.setdefault(find(n_t + ci), ([], []))[1].append(ci)
    for ti in range(n_t):
        root = find(ti)
        if root in groups:
            groups[root][0].append(ti)

    next_id = max((t.id for t in tracks), default=-1) + 1
    touched: set[int] = set()
    out: list[TrackedObstacle] = []
    # deterministic order: groups with tracks by smallest id, then new groups by cluster order
    ordered = sorted(
        groups.values(),
        key=lambda g: (0, min(tracks[i].id for i in g[0])) if g[0] else (1, min(g[1])),
    )
    for t_idx, c_idx in ordered:
        members = sorted((tracks[i] for i in t_idx), key=lambda t: t.id)
        touched.update(t_idx)
        if members:
            tid = members[0].id
            memory = members[0].points
            for other in members[1:]:
                memory = reduce_points(memory, other.points, dedup_dist, max_points)
        else:
            tid, next_id = next_id, next_id + 1
            memory = np.empty((0, 2))
        for ci in c_idx:
            memory = reduce_points(memory, cl_pts[ci], dedup_dist, max_points)
        out.append(TrackedObstacle(tid, _frozen(memory), enclosing_ellipse(memory, b_min), step))
    for ti, trk in enumerate(tracks):
        if ti in touched:
            continue
        if max_age is not None and step - trk.last_seen_step > max_age:
            continue
        out.append(trk)
    return tuple(sorted(out, key=lambda t: t.id))


def detect(
    points: npt.ArrayLike,
    tracks: tuple[TrackedObstacle, ...],
    step: int,
    *,
    gap: float = 0.5,
    min_points: int = 3,
    wrap: bool = False,
    assoc_dist: float = 1.0,
    max_points: int = 2000,
    dedup_dist: float = 0.01,
    b_min: float = 0.2,
    match_points: bool = True,
    max_age: int | None = None,
) -> tuple[tuple[TrackedObstacle, ...], list[Ellipse]]:
    """Segment one scan and update the tracks -- SPEC §6.7 steps 2-4.

    Parameters
    ----------
    points : (R, 2) float array
        World-frame hit points by beam, NaN rows for no return.
    tracks : tuple of TrackedObstacle
        Tracks after the previous step (``()`` at the start).
    step : int
        Current step index.
    gap, min_points, wrap
        See :func:`segment_scan`.
    assoc_dist, max_points, dedup_dist, b_min, match_points, max_age
        See :func:`update_tracks`.

    Returns
    -------
    tracks : tuple of TrackedObstacle
        Updated tracks, sorted by id.
    ellipses : list of Ellipse
        ``tracks[i].ellipse`` for every current track.

    Examples
    --------
    >>> t = np.linspace(0.0, np.pi, 31)
    >>> scan = np.stack((5.0 + np.cos(t), np.sin(t)), axis=1)
    >>> tracks, ellipses = detect(scan, (), step=0)
    >>> len(tracks), round(ellipses[0].a, 3), round(ellipses[0].b, 3)
    (1, 1.414, 0.707)
    """
    clusters = segment_scan(points, gap=gap, min_points=min_points, wrap=wrap)
    new_tracks = update_tracks(
        tracks,
        clusters,
        step,
        assoc_dist,
        max_points,
        dedup_dist=dedup_dist,
        b_min=b_min,
        match_points=match_points,
        max_age=max_age,
    )
    return new_tracks, [t.ellipse for t in new_tracks]
