r"""Simulated 2-D LIDAR: exact ray casting against ellipses and segments -- §6.7 in [SPEC].

The sensor sits at a vehicle's rear-axle point ``(x, y)`` and looks along the heading
``theta``. Beam ``j`` leaves at the world angle ``theta + beams[j]`` and returns the
distance to the first obstacle boundary it crosses, or ``max_range`` when nothing is
hit within range. The paper's sensor (§6.7) is ``beam_angles(radians(270), radians(0.5))``
(541 beams) with ``max_range = 10`` m.

Obstacles come as two flat primitive arrays, so that one world's geometry is plain
numbers (numba-ready, no Python objects in the maths):

- ``ellipses`` ``(Me, 5)``: ``[cx, cy, a, b, omega]``; a circle is an ellipse with
  ``a == b``. Intersection is analytic: the ray is mapped into the ellipse frame scaled
  to the unit circle and the quadratic in the ray parameter is solved.
- ``segments`` ``(Ms, 4)``: ``[x1, y1, x2, y2]``; rectangles, polygons and the other
  vehicles' footprints are given as their edges. ``segment_owner[k]`` is ``-1`` for a
  static edge, else the vehicle whose footprint edge ``k`` is; a sensor never sees the
  edges of the vehicle carrying it.

Conventions (tie rules)
-----------------------
- The range is the smallest ray parameter ``t >= 0`` at which the beam meets a
  boundary. A sensor inside an obstacle therefore sees that obstacle's boundary where
  the beam leaves it (it is *not* given range 0); a sensor exactly on a boundary sees 0.
- Touching counts as hitting: a beam tangent to an ellipse (discriminant exactly 0),
  through a polygon vertex, or running along an edge (collinear: the nearest point of
  the edge ahead of the sensor) returns that contact distance. Segment end points are
  accepted with a relative tolerance of ``1e-10`` of the edge length so that a beam
  through a shared vertex cannot slip between two edges through rounding.
- A hit at exactly ``max_range`` and a miss are indistinguishable (both ``max_range``).

Culling and complexity
----------------------
Every primitive has a bounding circle (the ellipse's circle of radius ``max(a, b)``; a
segment's circle on its midpoint with radius half its length). For each (sensor,
primitive) pair, with ``d`` the distance from the sensor to the circle's centre and
``r`` its radius:

1. range culling drops the pair when ``d - r > max_range``;
2. sector culling keeps only the beams within ``asin(r / d)`` of the centre's bearing
   (all beams when ``d <= r``); the beams are located with two binary searches in the
   sorted beam angles, and the ragged (pair, beam) list is built with ``np.repeat``.

Cost: ``O(P (Me + Ms) log R)`` for the culling, plus ``O(K)`` ray tests where ``K`` is
the number of (sensor, primitive, beam) triples left, roughly
``P · Σ_m (2 asin(r_m / d_m) / Δβ + 1)`` over the primitives in range, plus ``O(P R)``
for the output. Brute force (``cull=False``) is ``O(P R (Me + Ms))``; both paths run
the same per-triple arithmetic, so their results are bit-identical. Per-edge circles
are used rather than one circle per polygon because they give narrower sectors.

Symbols
-------
=================  ========================================
code               SPEC / meaning
=================  ========================================
``max_range``      ``Dmax`` (10 m)
``fov``            field of view (270° = ``3π/2``)
``resolution``     angular step between beams (0.5°)
``omega``          ellipse orientation ``Ω``
``a, b``           ellipse semi-axes ``a_o, b_o``
=================  ========================================

Axis letters: ``P`` sensors, ``R`` beams, ``Me`` ellipses, ``Ms`` segments.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from formnav._typing import BoolArray, FloatArray, IntArray
from formnav.sensing.lidar import (
    _ANGLE_MARGIN,
    _BOUND_ABS,
    _BOUND_REL,
    _PAR_TOL,
    _S_TOL,
    _TWO_PI,
    beam_angles,
)

__all__ = ["add_noise", "beam_angles", "hit_points", "scan"]


def _expand_runs(counts: IntArray, starts: IntArray) -> tuple[IntArray, IntArray]:
    """Flatten ragged runs ``starts[k] + arange(counts[k])`` into (run id, value)."""
    run = np.repeat(np.arange(counts.shape[0], dtype=np.int64), counts)
    first = np.cumsum(counts) - counts
    within = np.arange(run.shape[0], dtype=np.int64) - first[run]
    return run, starts[run] + within


def _candidates(
    ox: FloatArray,
    oy: FloatArray,
    heading: FloatArray,
    cx: FloatArray,
    cy: FloatArray,
    radius: FloatArray,
    keep: BoolArray,
    offsets: FloatArray,
    beam_min: float,
    max_range: float,
    cull: bool,
) -> tuple[IntArray, IntArray, IntArray]:
    """(sensor, primitive, sorted-beam) triples whose beam may hit the primitive.

    ``offsets`` are the sorted beam angles minus ``beam_min``, modulo 2π, in ``[0, 2π)``.
    Returns three ``(K,)`` index arrays.
    """
    n_sensor, n_prim, n_beam = ox.shape[0], cx.shape[0], offsets.shape[0]
    dx = cx[None, :] - ox[:, None]
    dy = cy[None, :] - oy[:, None]
    dist = np.hypot(dx, dy)
    bound = radius[None, :] * (1.0 + _BOUND_REL) + _BOUND_ABS
    if cull:
        keep = keep & (dist - bound <= max_range)
    inside = dist <= bound
    ratio = np.where(inside, 0.0, bound / np.where(inside, 1.0, dist))
    half = np.arcsin(ratio) + _ANGLE_MARGIN
    every = inside | (half >= np.pi) | (not cull)
    bearing = np.arctan2(dy, dx) - heading[:, None]
    start = np.mod(bearing - half - beam_min, _TWO_PI)
    end = start + 2.0 * half
    # beams with offset in [start, end] and, on wrap-around, in [0, end - 2π]
    lo1 = np.where(every, 0, np.searchsorted(offsets, start, side="left"))
    hi1 = np.where(every, n_beam, np.searchsorted(offsets, end, side="right"))
    hi2 = np.where(every, 0, np.searchsorted(offsets, end - _TWO_PI, side="right"))
    count1 = np.where(keep, hi1 - lo1, 0).ravel()
    count2 = np.where(keep, hi2, 0).ravel()
    counts = np.concatenate((count1, count2)).astype(np.int64)
    starts = np.concatenate((lo1.ravel(), np.zeros_like(count2))).astype(np.int64)
    run, beam = _expand_runs(counts, starts)
    pair = run % (n_sensor * n_prim) if n_sensor * n_prim > 0 else run
    return pair // max(n_prim, 1), pair % max(n_prim, 1), beam


def _ray_ellipse(
    ox: FloatArray,
    oy: FloatArray,
    ux: FloatArray,
    uy: FloatArray,
    ellipses: FloatArray,
) -> FloatArray:
    """First crossing ``t >= 0`` of rays ``o + t u`` (``|u| = 1``) with ellipses, else inf.

    All arguments broadcast elementwise; ``ellipses`` has a trailing axis of 5.
    """
    cos_om = np.cos(ellipses[..., 4])
    sin_om = np.sin(ellipses[..., 4])
    inv_a = 1.0 / ellipses[..., 2]
    inv_b = 1.0 / ellipses[..., 3]
    dx = ox - ellipses[..., 0]
    dy = oy - ellipses[..., 1]
    # origin and direction in the ellipse frame scaled to the unit circle
    px = (cos_om * dx + sin_om * dy) * inv_a
    py = (cos_om * dy - sin_om * dx) * inv_b
    vx = (cos_om * ux + sin_om * uy) * inv_a
    vy = (cos_om * uy - sin_om * ux) * inv_b
    # |p + t v|^2 = 1  <=>  qa t^2 + 2 qb t + qc = 0
    qa = vx * vx + vy * vy
    qb = px * vx + py * vy
    qc = px * px + py * py - 1.0
    disc = qb * qb - qa * qc
    real = disc >= 0.0
    root = np.sqrt(np.where(real, disc, 0.0))
    q = -(qb + np.copysign(root, qb))  # stable: no cancellation
    t1 = q / qa
    nonzero = q != 0.0
    with np.errstate(over="ignore"):  # a subnormal q: the other root is beyond any range (inf)
        t2 = np.where(nonzero, qc / np.where(nonzero, q, 1.0), t1)
    t_near = np.minimum(t1, t2)
    t_far = np.maximum(t1, t2)
    t = np.where(t_near >= 0.0, t_near, np.where(t_far >= 0.0, t_far, np.inf))
    return np.asarray(np.where(real, t, np.inf), dtype=np.float64)


def _ray_segment(
    ox: FloatArray,
    oy: FloatArray,
    ux: FloatArray,
    uy: FloatArray,
    segments: FloatArray,
) -> FloatArray:
    """First contact ``t >= 0`` of rays ``o + t u`` (``|u| = 1``) with segments, else inf.

    All arguments broadcast elementwise; ``segments`` has a trailing axis of 4.
    """
    ex = segments[..., 2] - segments[..., 0]
    ey = segments[..., 3] - segments[..., 1]
    length = np.hypot(ex, ey)
    wx = segments[..., 0] - ox
    wy = segments[..., 1] - oy
    # o + t u = p1 + s e:  t = (w x e) / (u x e),  s = (w x u) / (u x e)
    denom = ux * ey - uy * ex
    w_cross_e = wx * ey - wy * ex
    w_cross_u = wx * uy - wy * ux
    parallel = np.abs(denom) <= _PAR_TOL * length
    safe = np.where(parallel, 1.0, denom)
    t = w_cross_e / safe
    s = w_cross_u / safe
    crossing = (~parallel) & (t >= 0.0) & (s >= -_S_TOL) & (s <= 1.0 + _S_TOL)
    # collinear: the nearest point of the segment ahead of the sensor
    reach = np.maximum(np.abs(wx), np.abs(wy))
    collinear = parallel & (np.abs(w_cross_u) <= _PAR_TOL * (1.0 + reach + length))
    ta = wx * ux + wy * uy
    tb = ta + ex * ux + ey * uy
    t_lo = np.minimum(ta, tb)
    t_hi = np.maximum(ta, tb)
    t_col = np.where(t_lo >= 0.0, t_lo, np.where(t_hi >= 0.0, 0.0, np.inf))
    result = np.where(crossing, t, np.where(collinear, t_col, np.inf))
    return np.asarray(result, dtype=np.float64)


def scan(
    x: npt.ArrayLike,
    y: npt.ArrayLike,
    theta: npt.ArrayLike,
    beams: npt.ArrayLike,
    max_range: float,
    ellipses: npt.ArrayLike,
    segments: npt.ArrayLike,
    segment_owner: npt.ArrayLike,
    sensor_owner: npt.ArrayLike,
    *,
    cull: bool = True,
) -> FloatArray:
    r"""Ranges of a 2-D LIDAR against ellipses and segments -- §6.7 in [SPEC].

    .. math:: \rho_{pj} = \min\bigl(D_{max},\ \min_m \{t \ge 0 :
              (x_p, y_p) + t(\cos(\theta_p + \beta_j), \sin(\theta_p + \beta_j))
              \in \partial O_m\}\bigr)

    Parameters
    ----------
    x, y, theta : (...) float arrays
        Sensor poses (rear-axle point [m], heading [rad]); ``P`` = their common size.
    beams : (R,) float array
        Beam angles relative to the heading [rad], any order (see :func:`beam_angles`).
    max_range : float
        ``Dmax`` [m].
    ellipses : (Me, 5) float array
        ``[cx, cy, a, b, omega]`` per ellipse (``a, b > 0``; circles have ``a == b``).
    segments : (Ms, 4) float array
        ``[x1, y1, x2, y2]`` per edge.
    segment_owner : (Ms,) int array
        ``-1`` for static edges, else the index of the vehicle the edge belongs to.
    sensor_owner : (...) int array
        Vehicle carrying each sensor (broadcast against ``x``); its own edges are
        ignored. A negative owner means a free-standing sensor that sees every edge.
    cull : bool, optional
        Range and sector culling (default). ``False`` tests every beam against every
        primitive; the result is bit-identical, only slower.

    Returns
    -------
    (..., R) float array
        Range to the first boundary crossing at ``t >= 0`` along each beam, in
        ``[0, max_range]``; ``max_range`` where nothing is hit within range.

    Notes
    -----
    Tie rules (tangency, vertices, collinear edges, sensor inside an obstacle) and the
    complexity are given in the module docstring.

    Examples
    --------
    >>> circle = np.array([[5.0, 0.0, 1.0, 1.0, 0.0]])
    >>> wall = np.array([[0.0, -3.0, 0.0, 3.0]])  # an edge behind the sensor at x = 0
    >>> scan([2.0], [0.0], [0.0], [0.0, np.pi], 10.0, circle, wall, [-1], [0])
    array([[2., 2.]])
    """
    ox_in = np.asarray(x, dtype=np.float64)
    shape = np.broadcast_shapes(ox_in.shape, np.shape(y), np.shape(theta))
    ox = np.broadcast_to(ox_in, shape).ravel()
    oy = np.broadcast_to(np.asarray(y, dtype=np.float64), shape).ravel()
    heading = np.broadcast_to(np.asarray(theta, dtype=np.float64), shape).ravel()
    owner = np.broadcast_to(np.asarray(sensor_owner, dtype=np.int64), shape).ravel()
    rel = np.asarray(beams, dtype=np.float64).ravel()
    ell = np.asarray(ellipses, dtype=np.float64).reshape(-1, 5)
    seg = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
    seg_owner = np.asarray(segment_owner, dtype=np.int64).ravel()
    if seg_owner.shape[0] != seg.shape[0]:
        raise ValueError("segment_owner must have one entry per segment")
    n_sensor, n_beam = ox.shape[0], rel.shape[0]
    out = np.full(n_sensor * n_beam, float(max_range), dtype=np.float64)
    if n_sensor == 0 or n_beam == 0:
        return out.reshape((*shape, n_beam))

    world = heading[:, None] + rel[None, :]
    cos_w = np.cos(world).ravel()
    sin_w = np.sin(world).ravel()
    order = np.argsort(rel, kind="stable")
    beam_min = float(rel[order[0]])
    offsets = np.mod(rel[order] - beam_min, _TWO_PI)
    rng = float(max_range)

    # ellipses: bounding circle of radius max(a, b)
    sens, prim, beam = _candidates(
        ox,
        oy,
        heading,
        ell[:, 0],
        ell[:, 1],
        np.maximum(ell[:, 2], ell[:, 3]),
        np.ones((n_sensor, ell.shape[0]), dtype=np.bool_),
        offsets,
        beam_min,
        rng,
        cull,
    )
    flat = sens * n_beam + order[beam]
    t = _ray_ellipse(ox[sens], oy[sens], cos_w[flat], sin_w[flat], ell[prim])
    np.minimum.at(out, flat, t)

    # segments: bounding circle on the midpoint, radius half the length
    mid_x = 0.5 * (seg[:, 0] + seg[:, 2])
    mid_y = 0.5 * (seg[:, 1] + seg[:, 3])
    half_len = 0.5 * np.hypot(seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1])
    own = (seg_owner[None, :] == owner[:, None]) & (owner[:, None] >= 0)
    sens, prim, beam = _candidates(
        ox, oy, heading, mid_x, mid_y, half_len, ~own, offsets, beam_min, rng, cull
    )
    flat = sens * n_beam + order[beam]
    t = _ray_segment(ox[sens], oy[sens], cos_w[flat], sin_w[flat], seg[prim])
    np.minimum.at(out, flat, t)

    return np.clip(out, 0.0, rng).reshape((*shape, n_beam))


def add_noise(
    ranges: npt.ArrayLike,
    rng: np.random.Generator,
    sigma: float,
    dropout: float,
    max_range: float,
) -> FloatArray:
    r"""Gaussian range noise and random dropouts -- §6.7 in [SPEC] (sensor model).

    .. math:: \tilde\rho = \begin{cases} D_{max} & \text{dropped (prob. } p\text{)
              or } \rho = D_{max}\\ \operatorname{clip}(\rho + \sigma\varepsilon, 0, D_{max})
              & \text{otherwise,}\quad \varepsilon \sim \mathcal N(0, 1)\end{cases}

    A beam without a return (``ranges == max_range``) stays without a return; a
    dropped beam returns ``max_range``. Exactly one normal and one uniform draw are taken
    per beam whatever ``sigma`` and ``dropout`` are, so the generator's stream depends
    only on the shape. The input is never modified.

    Parameters
    ----------
    ranges : (...) float array
        Noise-free ranges in ``[0, max_range]`` [m].
    rng : numpy.random.Generator
        Source of randomness (no global state).
    sigma : float
        Standard deviation of the range noise [m], ``>= 0``.
    dropout : float
        Probability in ``[0, 1]`` that a beam returns nothing.
    max_range : float
        ``Dmax`` [m].

    Returns
    -------
    (...) float array
        Noisy ranges in ``[0, max_range]``.

    Examples
    --------
    >>> clean = np.array([1.0, 2.0, 10.0])
    >>> add_noise(clean, np.random.default_rng(0), 0.0, 0.0, 10.0)
    array([ 1.,  2., 10.])
    """
    clean = np.asarray(ranges, dtype=np.float64)
    noise = rng.standard_normal(clean.shape)
    drop = rng.random(clean.shape) < dropout
    noisy = np.clip(clean + sigma * noise, 0.0, max_range)
    no_return = drop | (clean >= max_range)
    return np.asarray(np.where(no_return, float(max_range), noisy), dtype=np.float64)


def hit_points(
    x: npt.ArrayLike,
    y: npt.ArrayLike,
    theta: npt.ArrayLike,
    beams: npt.ArrayLike,
    ranges: npt.ArrayLike,
    max_range: float,
) -> FloatArray:
    r"""World coordinates of the LIDAR returns -- §6.7 in [SPEC] (segmentation input).

    .. math:: q_{pj} = (x_p, y_p) + \rho_{pj}(\cos(\theta_p + \beta_j), \sin(\theta_p + \beta_j))

    Parameters
    ----------
    x, y, theta : (...) float arrays
        Sensor poses [m, m, rad].
    beams : (R,) float array
        Relative beam angles [rad].
    ranges : (..., R) float array
        Ranges from :func:`scan` (or :func:`add_noise`) [m].
    max_range : float
        ``Dmax`` [m]; beams with ``ranges >= max_range`` have no return.

    Returns
    -------
    (..., R, 2) float array
        ``[x, y]`` of each return; NaN where there is no return.

    Examples
    --------
    >>> hit_points([1.0], [0.0], [0.0], [0.0, np.pi], [[2.0, 10.0]], 10.0)
    array([[[ 3.,  0.],
            [nan, nan]]])
    """
    rho = np.asarray(ranges, dtype=np.float64)
    world = np.asarray(theta, dtype=np.float64)[..., None] + np.asarray(beams, dtype=np.float64)
    px = np.asarray(x, dtype=np.float64)[..., None] + rho * np.cos(world)
    py = np.asarray(y, dtype=np.float64)[..., None] + rho * np.sin(world)
    points = np.stack(np.broadcast_arrays(px, py), axis=-1)
    return np.asarray(np.where((rho < max_range)[..., None], points, np.nan), dtype=np.float64)
