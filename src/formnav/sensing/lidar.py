r"""The simulated LIDAR in loop form (both engines) -- SPEC §6.7.

Every function here is a numba kernel (``@numba.njit(cache=True)``) on plain float64 /
int64 arrays and floats, so that a compiled time loop can call it with no Python
object in between; nothing compiles at import, each kernel compiles on its first call
and is cached on disk. Results go into preallocated outputs.

The numpy test oracle :mod:`formnav.reference.lidar` keeps it honest: :func:`scan_into` runs the
same per-(sensor, primitive, beam) arithmetic, operation for operation, as
:func:`formnav.reference.lidar.scan` (``_ray_ellipse``, ``_ray_segment``), so the ranges are
equal bit for bit whenever ``cos``/``sin``/``hypot`` agree with numpy's (they do on the
platforms tested; the tests allow ``1e-12``). The tie rules (tangency, vertices,
collinear edges, sensor inside an obstacle) are therefore those of
:mod:`formnav.reference.lidar`.

Culling and cost
----------------
The bounding circles of :mod:`formnav.reference.lidar` (inflated by the same margins) cull each
(sensor, primitive) pair:

1. by range: the pair is dropped when ``d - r > max_range`` (a squared-distance
   pre-test skips the far pairs without a square root);
2. by angular sector: only the beams within ``asin(r / d)`` of the centre's bearing are
   tested (all beams when the sensor is inside the circle); a sector crossing the
   seam of the sorted beam angles (e.g. ±π) is split in two index ranges.

The bounds used are never narrower than the reference's (``tan(asin r)`` for
``asin r`` when ``r <= 1/2``), so at most a beam more is tested, never one less, and
an extra test cannot change a range: the results are those of ``cull=False`` too.

The beams are described by a *beam grid* (:func:`beam_grid`): their ascending order,
their offsets from the smallest angle modulo 2π and, when the offsets are within
``1e-9`` rad of ``j * step`` (as :func:`beam_angles` makes them), the
step. A sector's index range is then computed in ``O(1)`` from the step (widened by
``1e-9`` rad); other beam sets fall back to binary search, and beams spanning 2π or
more test every beam of a pair kept by range. ``cos``/``sin`` of a beam are computed
when a primitive first tests it for a sensor. The cost per scan is
``O(P (Me + Ms) + K + P R)``, ``K`` the ray tests left (returned by :func:`scan_into`),
plus ``O(R)`` for the grid in :func:`scan_into` (``O(R log R)`` if the beams are not
ascending); :func:`scan_grid_into` takes a grid computed once.

Implementation note: the hot loop is one function; the helpers it calls take scalars
only, since a compiled call that passes arrays costs reference counting per call.

Randomness
----------
:func:`apply_noise` takes the draws, not a generator: the engines draw from the
member's :class:`numpy.random.Generator`, per scan all standard normals ``(N, R)``
and then all uniforms ``(N, R)``, so both engines see the same noise.

Axis letters: ``P`` sensors, ``R`` beams, ``Me`` ellipses, ``Ms`` segments, ``N``
vehicles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from formnav._jit import jit
from formnav._typing import FloatArray, IntArray

if TYPE_CHECKING:  # the scenario's sections, read by field name (no import at run time)
    from formnav.config import LidarConfig, PerceptionConfig, VehicleConfig

__all__ = [
    "LidarSetup",
    "ScanParams",
    "apply_noise",
    "beam_angles",
    "beam_grid",
    "beam_grid_into",
    "fleet_scan_into",
    "fleet_segments_into",
    "free_width_into",
    "hit_points_into",
    "leader_free_width",
    "scan_grid_into",
    "scan_into",
]


#: Full turn [rad].
_TWO_PI = 2.0 * np.pi
#: Relative tolerance on the segment parameter ``s`` (end points / shared vertices).
_S_TOL = 1e-10
#: Relative tolerance deciding that a beam is parallel to a segment.
_PAR_TOL = 1e-13
#: Inflation of bounding circles and sectors, so culling never drops a true hit.
_BOUND_REL = 1e-9
_BOUND_ABS = 1e-9
_ANGLE_MARGIN = 1e-9


def beam_angles(fov: float, resolution: float) -> FloatArray:
    r"""Relative beam angles of a scanning LIDAR, centred on the heading -- §6.7 in [SPEC].

    For ``fov < 2π`` the ``R = round(fov / resolution) + 1`` beams span
    ``[-fov/2, fov/2]`` evenly (both ends included; the step equals ``resolution``
    when ``fov / resolution`` is an integer). For ``fov >= 2π`` the
    ``R = round(2π / resolution)`` beams are spaced ``2π / R`` apart, include ``0``
    and do not duplicate ``±π`` (``-π`` is kept when ``R`` is even).

    Parameters
    ----------
    fov : float
        Field of view [rad], ``> 0``.
    resolution : float
        Angular step [rad], ``> 0``.

    Returns
    -------
    (R,) float array
        Beam angles [rad] relative to the heading, ascending.

    Examples
    --------
    >>> np.degrees(beam_angles(np.radians(90.0), np.radians(45.0)))
    array([-45.,   0.,  45.])
    >>> beam_angles(np.radians(270.0), np.radians(0.5)).shape
    (541,)
    >>> np.degrees(beam_angles(2 * np.pi, np.pi / 2))
    array([-180.,  -90.,    0.,   90.])
    """
    if not (fov > 0.0 and resolution > 0.0):
        raise ValueError("fov and resolution must be positive")
    if fov >= _TWO_PI * (1.0 - 1e-12):
        count = max(1, round(_TWO_PI / resolution))
        steps = np.arange(count, dtype=np.float64) - float(count // 2)
        return np.asarray((steps / count) * _TWO_PI, dtype=np.float64)
    count = round(fov / resolution) + 1
    if count == 1:
        return np.zeros(1, dtype=np.float64)
    return np.linspace(-0.5 * fov, 0.5 * fov, count, dtype=np.float64)


@dataclass(frozen=True, slots=True)
class LidarSetup:
    """Constant LIDAR inputs: beam angles and the scenario's sensor settings."""

    beams: FloatArray
    spec: LidarConfig
    perception: PerceptionConfig
    vehicle: VehicleConfig


class ScanParams(NamedTuple):
    """The sensing settings the loop forms read, named as in the scenario.

    ``lidar.*`` (``max_range``, ``scan_every``, ``noise_sigma``, ``dropout``; ``full_circle``
    when ``lidar.fov`` is 2π), ``lidar.perception.*`` (``gap``, ``min_points``,
    ``assoc_dist``, ``b_min``) and the footprint of ``vehicle.*`` (``length``, ``width``,
    ``rear_overhang``) seen in other vehicles' scans.
    """

    max_range: float
    scan_every: int
    noise_sigma: float
    dropout: float
    full_circle: bool
    gap: float
    min_points: int
    assoc_dist: float
    b_min: float
    fleet_margin: float
    max_points: int
    dedup_dist: float
    length: float
    width: float
    rear_overhang: float

    @staticmethod
    def of(spec: LidarConfig, perception: PerceptionConfig, vehicle: VehicleConfig) -> ScanParams:
        """From the scenario's ``lidar``, ``lidar.perception`` and ``vehicle`` sections."""
        return ScanParams(
            max_range=float(spec.max_range),
            scan_every=int(spec.scan_every),
            noise_sigma=float(spec.noise_sigma),
            dropout=float(spec.dropout),
            full_circle=bool(spec.fov >= 2 * np.pi - 1e-9),
            gap=float(perception.gap),
            min_points=int(perception.min_points),
            assoc_dist=float(perception.assoc_dist),
            b_min=float(perception.b_min),
            fleet_margin=float(perception.fleet_margin),
            max_points=int(perception.max_points),
            dedup_dist=float(perception.dedup_dist),
            length=float(vehicle.length),
            width=float(vehicle.width),
            rear_overhang=float(vehicle.rear_overhang),
        )


#: A grid whose offsets are within this angle [rad] of ``j * step`` is *uniform*: a
#: sector's beam index range is then computed in O(1), widened by this angle.
_GRID_TOL = 1e-9
#: Relative slack of the squared-distance range pre-test (the exact test follows).
_RANGE_SLACK = 1e-9


@jit
def _argsort_into(order: IntArray, values: FloatArray) -> None:
    """Indices sorting ``values`` ascending (heap sort: no numpy sort to compile)."""
    n = values.shape[0]
    for j in range(n):
        order[j] = j
    # build a max-heap, then move the maximum to the end
    for start in range((n - 2) // 2, -1, -1):
        _sift_down(order, values, start, n)
    for end in range(n - 1, 0, -1):
        order[0], order[end] = order[end], order[0]
        _sift_down(order, values, 0, end)


@jit
def _sift_down(order: IntArray, values: FloatArray, root: int, size: int) -> None:
    """Restore the max-heap of ``values[order[:size]]`` below ``root``."""
    while True:
        child = 2 * root + 1
        if child >= size:
            return
        if child + 1 < size and values[order[child + 1]] > values[order[child]]:
            child += 1
        if values[order[child]] <= values[order[root]]:
            return
        order[root], order[child] = order[child], order[root]
        root = child


@jit
def beam_grid_into(order: IntArray, offsets: FloatArray, beams: FloatArray) -> float:
    """Beam grid of ``beams`` into ``order`` and ``offsets``; returns the step -- §6.7 in [SPEC].

    Parameters
    ----------
    order : (R,) int64 array
        Output: indices sorting ``beams`` ascending (identity when already ascending).
    offsets : (R,) float64 array
        Output: ``(beams[order] - min(beams)) mod 2π``, ascending when the beams span
        less than 2π.
    beams : (R,) float64 array
        Beam angles relative to the heading [rad], any order.

    Returns
    -------
    float
        The uniform step of the offsets (each within ``1e-9`` rad of ``j * step``),
        ``0.0`` when they are not uniform (binary search), ``-1.0`` when they are not
        ascending (beams spanning 2π or more: every beam of a kept pair is tested).
    """
    n = beams.shape[0]
    ascending = True
    for j in range(1, n):
        if beams[j] < beams[j - 1]:
            ascending = False
            break
    if ascending:
        for j in range(n):
            order[j] = j
    else:
        _argsort_into(order, beams)
    if n == 0:
        return 0.0
    beam_min = beams[order[0]]
    for j in range(n):
        offsets[j] = (beams[order[j]] - beam_min) % _TWO_PI
    for j in range(1, n):
        if offsets[j] < offsets[j - 1]:
            return -1.0
    if n < 2 or offsets[n - 1] <= 0.0:
        return 0.0
    step: float = offsets[n - 1] / (n - 1)
    for j in range(n):
        if not abs(offsets[j] - j * step) <= _GRID_TOL:
            return 0.0
    return step


def beam_grid(beams: FloatArray) -> tuple[IntArray, FloatArray, float]:
    """Beam grid ``(order, offsets, step)`` for :func:`scan_grid_into` -- §6.7 in [SPEC].

    Python helper around :func:`beam_grid_into`, to compute the grid once per scenario.

    Parameters
    ----------
    beams : (R,) float array
        Beam angles relative to the heading [rad] (see
        :func:`beam_angles`).

    Returns
    -------
    order : (R,) int64 array
        Ascending order of the beams.
    offsets : (R,) float64 array
        Sorted offsets from the smallest angle, modulo 2π.
    step : float
        Uniform step, ``0.0`` if not uniform, ``-1.0`` if the offsets are not ascending.

    Examples
    --------
    >>> from formnav.sensing.lidar import beam_angles
    >>> order, offsets, step = beam_grid(beam_angles(np.pi, np.pi / 2))
    >>> order.tolist(), round(step, 12)
    ([0, 1, 2], 1.570796326795)
    """
    rel = np.ascontiguousarray(beams, dtype=np.float64).ravel()
    order = np.empty(rel.shape[0], dtype=np.int64)
    offsets = np.empty(rel.shape[0], dtype=np.float64)
    step = float(beam_grid_into(order, offsets, rel))
    return order, offsets, step


@jit
def _search(offsets: FloatArray, value: float, right: bool) -> int:
    """``searchsorted(offsets, value, side)``: binary search, for non-uniform grids."""
    lo = 0
    hi = offsets.shape[0]
    while lo < hi:
        mid = (lo + hi) // 2
        if offsets[mid] < value or (right and offsets[mid] == value):
            lo = mid + 1
        else:
            hi = mid
    return lo


@jit
def _grid_index(value: float, step: float, n: int, upper: bool) -> int:
    """Beam index bound on a uniform grid (offsets within ``_GRID_TOL`` of ``j * step``).

    ``upper=False``: the first ``j`` whose offset may be ``>= value``; ``upper=True``:
    one past the last ``j`` whose offset may be ``<= value`` (a superset, never less).
    """
    if upper:
        g = math.floor((value + _GRID_TOL) / step) + 1.0
    else:
        g = math.ceil((value - _GRID_TOL) / step)
    if not g > 0.0:
        return 0
    if g >= n:
        return n
    return int(g)


@jit
def _half_angle(ratio: float) -> float:
    """An upper bound of ``asin(ratio)`` (``tan(asin r)`` for ``r <= 1/2``, no ``asin``)."""
    if ratio <= 0.5:
        return ratio / math.sqrt(1.0 - ratio * ratio)
    return math.asin(ratio)


@jit
def _ray_ellipse_t(
    px: float,
    py: float,
    qc: float,
    cos_om: float,
    sin_om: float,
    inv_a: float,
    inv_b: float,
    ux: float,
    uy: float,
) -> float:
    """First crossing ``t >= 0`` of a ray with an ellipse, else inf.

    ``(px, py)`` is the sensor in the ellipse frame scaled to the unit circle and
    ``qc = px² + py² - 1``; the arithmetic is the reference's, operation for operation.
    """
    vx = (cos_om * ux + sin_om * uy) * inv_a
    vy = (cos_om * uy - sin_om * ux) * inv_b
    qa = vx * vx + vy * vy
    qb = px * vx + py * vy
    disc = qb * qb - qa * qc
    if not disc >= 0.0:
        return math.inf
    root = math.sqrt(disc)
    q = -(qb + math.copysign(root, qb))
    t1 = q / qa
    t2 = qc / q if q != 0.0 else t1
    t_near = min(t1, t2)
    t_far = max(t1, t2)
    if t_near >= 0.0:
        return t_near
    if t_far >= 0.0:
        return t_far
    return math.inf


@jit
def _ray_segment_t(
    wx: float,
    wy: float,
    ex: float,
    ey: float,
    w_cross_e: float,
    par_tol: float,
    col_tol: float,
    ux: float,
    uy: float,
) -> float:
    """First contact ``t >= 0`` of a ray with a segment, else inf.

    ``w`` is the first end point relative to the sensor, ``e`` the edge vector; the
    tolerances are the reference's ``_PAR_TOL * length`` and
    ``_PAR_TOL * (1 + reach + length)``; the arithmetic is the reference's.
    """
    denom = ux * ey - uy * ex
    w_cross_u = wx * uy - wy * ux
    if abs(denom) <= par_tol:
        if not abs(w_cross_u) <= col_tol:
            return math.inf
        # collinear: the nearest point of the segment ahead of the sensor
        ta = wx * ux + wy * uy
        tb = ta + ex * ux + ey * uy
        t_lo = min(ta, tb)
        t_hi = max(ta, tb)
        if t_lo >= 0.0:
            return t_lo
        if t_hi >= 0.0:
            return 0.0
        return math.inf
    t = w_cross_e / denom
    s = w_cross_u / denom
    if t >= 0.0 and s >= -_S_TOL and s <= 1.0 + _S_TOL:
        return t
    return math.inf


@jit
def scan_grid_into(
    out: FloatArray,
    x: FloatArray,
    y: FloatArray,
    theta: FloatArray,
    beams: FloatArray,
    order: IntArray,
    offsets: FloatArray,
    step: float,
    max_range: float,
    ellipses: FloatArray,
    segments: FloatArray,
    segment_owner: IntArray,
    sensor_owner: IntArray,
) -> int:
    r"""LIDAR ranges with a precomputed beam grid -- §6.7 in [SPEC].

    .. math:: \rho_{pj} = \min\bigl(D_{max},\ \min_m \{t \ge 0 :
              (x_p, y_p) + t(\cos(\theta_p + \beta_j), \sin(\theta_p + \beta_j))
              \in \partial O_m\}\bigr)

    Same results as :func:`formnav.reference.lidar.scan`; see :func:`scan_into` for the
    arguments.

    Parameters
    ----------
    out : (P, R) float64 array
        Output ranges [m].
    x, y, theta : (P,) float64 arrays
        Sensor poses [m, m, rad].
    beams : (R,) float64 array
        Beam angles relative to the heading [rad].
    order, offsets, step
        The beam grid of ``beams`` (:func:`beam_grid`).
    max_range : float
        ``Dmax`` [m].
    ellipses : (Me, 5) float64 array
        ``[cx, cy, a, b, omega]``.
    segments : (Ms, 4) float64 array
        ``[x1, y1, x2, y2]``.
    segment_owner : (Ms,) int64 array
        ``-1`` static, else the vehicle the edge belongs to.
    sensor_owner : (P,) int64 array
        Vehicle carrying each sensor (its own edges are ignored); ``< 0`` sees all.

    Returns
    -------
    int
        Number of ray tests run (the ``K`` of the cost).
    """
    n_sensor = out.shape[0]
    n_beam = out.shape[1]
    out[:, :] = max_range
    if n_sensor == 0 or n_beam == 0:
        return 0
    beam_min = beams[order[0]]
    n_ell = ellipses.shape[0]
    n_prim = n_ell + segments.shape[0]
    # per primitive: bounding circle [cx, cy, inflated radius, squared reach of the range
    # pre-test], then the constants of its ray test: ellipses [cos Ω, sin Ω, 1/a, 1/b],
    # segments [ex, ey, length, -] (the reference's values)
    prim = np.empty((n_prim, 8), dtype=np.float64)
    for m in range(n_prim):
        if m < n_ell:
            cx = ellipses[m, 0]
            cy = ellipses[m, 1]
            radius = max(ellipses[m, 2], ellipses[m, 3])
            prim[m, 4] = math.cos(ellipses[m, 4])
            prim[m, 5] = math.sin(ellipses[m, 4])
            prim[m, 6] = 1.0 / ellipses[m, 2]
            prim[m, 7] = 1.0 / ellipses[m, 3]
        else:
            k = m - n_ell
            cx = 0.5 * (segments[k, 0] + segments[k, 2])
            cy = 0.5 * (segments[k, 1] + segments[k, 3])
            ex = segments[k, 2] - segments[k, 0]
            ey = segments[k, 3] - segments[k, 1]
            radius = 0.5 * math.hypot(ex, ey)
            prim[m, 4] = ex
            prim[m, 5] = ey
            prim[m, 6] = math.hypot(ex, ey)
            prim[m, 7] = 0.0
        bound = radius * (1.0 + _BOUND_REL) + _BOUND_ABS
        prim[m, 0] = cx
        prim[m, 1] = cy
        prim[m, 2] = bound
        prim[m, 3] = (max_range + bound) ** 2 * (1.0 + _RANGE_SLACK)
    # beam directions, computed when a primitive first tests the beam for a sensor
    cw = np.empty(n_beam, dtype=np.float64)
    sw = np.empty(n_beam, dtype=np.float64)
    stamp = np.full(n_beam, -1, dtype=np.int64)
    tests = 0
    for p in range(n_sensor):
        ox = x[p]
        oy = y[p]
        heading = theta[p]
        owner = sensor_owner[p]
        for m in range(n_prim):
            # range culling
            dx = prim[m, 0] - ox
            dy = prim[m, 1] - oy
            if not dx * dx + dy * dy <= prim[m, 3]:
                continue
            k = m - n_ell
            if k >= 0 and owner >= 0 and segment_owner[k] == owner:
                continue
            bound = prim[m, 2]
            dist = math.sqrt(dx * dx + dy * dy)
            if not dist - bound <= max_range:
                continue
            # sector culling: sorted beams [lo1, hi1) and, past the seam, [0, hi2)
            lo1 = 0
            hi1 = n_beam
            hi2 = 0
            half = math.pi
            if dist > bound and step >= 0.0:
                half = _half_angle(bound / dist) + _ANGLE_MARGIN
            if half < math.pi:
                start = math.atan2(dy, dx) - heading - half - beam_min
                start -= _TWO_PI * math.floor(start / _TWO_PI)  # in [0, 2π], 2π ≡ 0
                end = start + 2.0 * half
                if step > 0.0:
                    lo1 = _grid_index(start, step, n_beam, False)
                    hi1 = _grid_index(end, step, n_beam, True)
                    hi2 = _grid_index(end - _TWO_PI, step, n_beam, True)
                else:
                    lo1 = _search(offsets, start, False)
                    hi1 = _search(offsets, end, True)
                    hi2 = _search(offsets, end - _TWO_PI, True)
                hi1 = max(hi1, lo1)
                hi2 = min(hi2, lo1)
            count = hi1 - lo1 + hi2
            tests += count
            if k < 0:
                cos_om = prim[m, 4]
                sin_om = prim[m, 5]
                inv_a = prim[m, 6]
                inv_b = prim[m, 7]
                ex_o = ox - ellipses[m, 0]
                ey_o = oy - ellipses[m, 1]
                px = (cos_om * ex_o + sin_om * ey_o) * inv_a
                py = (cos_om * ey_o - sin_om * ex_o) * inv_b
                qc = px * px + py * py - 1.0
            else:
                ex = prim[m, 4]
                ey = prim[m, 5]
                length = prim[m, 6]
                wx = segments[k, 0] - ox
                wy = segments[k, 1] - oy
                w_cross_e = wx * ey - wy * ex
                par_tol = _PAR_TOL * length
                col_tol = _PAR_TOL * (1.0 + max(abs(wx), abs(wy)) + length)
            for jj in range(count):
                i = lo1 + jj if lo1 + jj < hi1 else jj - (hi1 - lo1)
                j = order[i]
                if stamp[j] != p:
                    angle = heading + beams[j]
                    cw[j] = math.cos(angle)
                    sw[j] = math.sin(angle)
                    stamp[j] = p
                if k < 0:
                    t = _ray_ellipse_t(px, py, qc, cos_om, sin_om, inv_a, inv_b, cw[j], sw[j])
                else:
                    t = _ray_segment_t(wx, wy, ex, ey, w_cross_e, par_tol, col_tol, cw[j], sw[j])
                if t < out[p, j]:
                    out[p, j] = t
    return tests


@jit
def scan_into(
    out: FloatArray,
    x: FloatArray,
    y: FloatArray,
    theta: FloatArray,
    beams: FloatArray,
    max_range: float,
    ellipses: FloatArray,
    segments: FloatArray,
    segment_owner: IntArray,
    sensor_owner: IntArray,
) -> int:
    r"""Ranges of a 2-D LIDAR against ellipses and segments -- §6.7 in [SPEC].

    .. math:: \rho_{pj} = \min\bigl(D_{max},\ \min_m \{t \ge 0 :
              (x_p, y_p) + t(\cos(\theta_p + \beta_j), \sin(\theta_p + \beta_j))
              \in \partial O_m\}\bigr)

    Same results as the test oracle :func:`formnav.reference.lidar.scan` (``cull=True``):
    range and sector culling, the beam grid built here in ``O(R)`` (use
    :func:`scan_grid_into` to build it once).

    Parameters
    ----------
    out : (P, R) float64 array
        Output: range to the first boundary crossing at ``t >= 0`` along each beam, in
        ``[0, max_range]``; ``max_range`` where nothing is hit within range.
    x, y, theta : (P,) float64 arrays
        Sensor poses (rear-axle point [m], heading [rad]).
    beams : (R,) float64 array
        Beam angles relative to the heading [rad], any order.
    max_range : float
        ``Dmax`` [m].
    ellipses : (Me, 5) float64 array
        ``[cx, cy, a, b, omega]`` per ellipse (``a, b > 0``).
    segments : (Ms, 4) float64 array
        ``[x1, y1, x2, y2]`` per edge.
    segment_owner : (Ms,) int64 array
        ``-1`` for static edges, else the index of the vehicle the edge belongs to.
    sensor_owner : (P,) int64 array
        Vehicle carrying each sensor; its own edges are ignored (``< 0``: sees all).

    Returns
    -------
    int
        Number of ray tests run.
    """
    order = np.empty(beams.shape[0], dtype=np.int64)
    offsets = np.empty(beams.shape[0], dtype=np.float64)
    step = beam_grid_into(order, offsets, beams)
    return scan_grid_into(
        out,
        x,
        y,
        theta,
        beams,
        order,
        offsets,
        step,
        max_range,
        ellipses,
        segments,
        segment_owner,
        sensor_owner,
    )


@jit
def fleet_segments_into(
    seg_out: FloatArray,
    owner_out: IntArray,
    x: FloatArray,
    y: FloatArray,
    theta: FloatArray,
    length: float,
    width: float,
    rear_overhang: float,
    static_segments: FloatArray,
) -> None:
    """Static edges followed by every vehicle's 4 footprint edges -- §6.7 in [SPEC].

    The segment list of :func:`formnav.reference.sensing.fleet_scan`: the corners of
    :func:`formnav.sensing.world.footprint_corners` (front-left, rear-left, rear-right,
    front-right of the rectangle ``length`` × ``width`` with ``rear_overhang`` behind
    the rear axle), edge ``k`` from corner ``k`` to corner ``k + 1`` (mod 4).

    Parameters
    ----------
    seg_out : (Ms + 4N, 4) float64 array
        Output edges ``[x1, y1, x2, y2]``.
    owner_out : (Ms + 4N,) int64 array
        Output owners: ``-1`` for static edges, the vehicle index for footprint edges.
    x, y, theta : (N,) float64 arrays
        Rear-axle poses [m, m, rad].
    length, width, rear_overhang : float
        Footprint of the vehicles [m].
    static_segments : (Ms, 4) float64 array
        The world's static edges.
    """
    n_static = static_segments.shape[0]
    for k in range(n_static):
        for col in range(4):
            seg_out[k, col] = static_segments[k, col]
        owner_out[k] = -1
    front = length - rear_overhang
    back = -rear_overhang
    half = 0.5 * width
    lx = (front, back, back, front)
    ly = (half, half, -half, -half)
    for i in range(x.shape[0]):
        c = math.cos(theta[i])
        s = math.sin(theta[i])
        for e in range(4):
            f = (e + 1) % 4
            k = n_static + 4 * i + e
            seg_out[k, 0] = x[i] + c * lx[e] - s * ly[e]
            seg_out[k, 1] = y[i] + s * lx[e] + c * ly[e]
            seg_out[k, 2] = x[i] + c * lx[f] - s * ly[f]
            seg_out[k, 3] = y[i] + s * lx[f] + c * ly[f]
            owner_out[k] = i


@jit
def fleet_scan_into(
    out: FloatArray,
    x: FloatArray,
    y: FloatArray,
    theta: FloatArray,
    beams: FloatArray,
    max_range: float,
    ellipses: FloatArray,
    static_segments: FloatArray,
    length: float,
    width: float,
    rear_overhang: float,
    work_segments: FloatArray,
    work_owner: IntArray,
) -> int:
    """Noise-free ranges of every vehicle of one fleet -- §6.7 in [SPEC].

    Same results as the test oracle :func:`formnav.reference.sensing.fleet_scan`: each
    vehicle scans the static world and the other vehicles' footprints, never its own.

    Parameters
    ----------
    out : (N, R) float64 array
        Output ranges [m].
    x, y, theta : (N,) float64 arrays
        Rear-axle poses of the fleet [m, m, rad].
    beams : (R,) float64 array
        Beam angles relative to the heading [rad].
    max_range : float
        ``Dmax`` [m].
    ellipses : (Me, 5) float64 array
        The world's ellipses.
    static_segments : (Ms, 4) float64 array
        The world's static edges.
    length, width, rear_overhang : float
        Vehicle footprint [m] (``VehicleConfig``).
    work_segments : (Ms + 4N, 4) float64 array
        Work space: receives the segment list (:func:`fleet_segments_into`).
    work_owner : (Ms + 4N,) int64 array
        Work space: receives the segment owners.

    Returns
    -------
    int
        Number of ray tests run.
    """
    fleet_segments_into(
        work_segments, work_owner, x, y, theta, length, width, rear_overhang, static_segments
    )
    sensor_owner = np.arange(x.shape[0])
    return scan_into(
        out, x, y, theta, beams, max_range, ellipses, work_segments, work_owner, sensor_owner
    )


@jit
def apply_noise(
    ranges: FloatArray,
    normals: FloatArray,
    uniforms: FloatArray,
    sigma: float,
    dropout: float,
    max_range: float,
) -> None:
    r"""Gaussian range noise and random dropouts, in place -- §6.7 in [SPEC] (sensor model).

    .. math:: \tilde\rho = \begin{cases} D_{max} & \text{dropped } (u < p)
              \text{ or } \rho = D_{max}\\ \operatorname{clip}(\rho + \sigma\varepsilon,
              0, D_{max}) & \text{otherwise}\end{cases}

    The one noise rule of both engines.  ``normals`` (ε) and ``uniforms`` (u) have the
    shape of ``ranges`` (2-D, beams last); the engines draw them from the member's
    generator, all normals of a scan and then all its uniforms (C order).
    """
    for i in range(ranges.shape[0]):
        for q in range(ranges.shape[1]):
            clean = ranges[i, q]
            noisy = min(max(clean + sigma * normals[i, q], 0.0), max_range)
            drop = uniforms[i, q] < dropout
            ranges[i, q] = max_range if (drop or clean >= max_range) else noisy


@jit
def hit_points_into(
    out: FloatArray,
    x: FloatArray,
    y: FloatArray,
    theta: FloatArray,
    beams: FloatArray,
    ranges: FloatArray,
    max_range: float,
) -> None:
    r"""World coordinates of the LIDAR returns -- §6.7 in [SPEC] (segmentation input).

    .. math:: q_{pj} = (x_p, y_p) + \rho_{pj}(\cos(\theta_p + \beta_j), \sin(\theta_p + \beta_j))

    The loop form of the test oracle :func:`formnav.reference.lidar.hit_points`.

    Parameters
    ----------
    out : (P, R, 2) float64 array
        Output ``[x, y]`` of each return; NaN where there is no return.
    x, y, theta : (P,) float64 arrays
        Sensor poses [m, m, rad].
    beams : (R,) float64 array
        Relative beam angles [rad].
    ranges : (P, R) float64 array
        Ranges [m]; ``ranges >= max_range`` is no return.
    max_range : float
        ``Dmax`` [m].
    """
    for p in range(out.shape[0]):
        for j in range(out.shape[1]):
            rho = ranges[p, j]
            if rho < max_range:
                world = theta[p] + beams[j]
                out[p, j, 0] = x[p] + rho * math.cos(world)
                out[p, j, 1] = y[p] + rho * math.sin(world)
            else:
                out[p, j, 0] = np.nan
                out[p, j, 1] = np.nan


@jit
def leader_free_width(
    x: float,
    y: float,
    theta: float,
    ranges: FloatArray,
    beams: FloatArray,
    max_range: float,
    lookahead: float,
    probe_width: float,
) -> float:
    """Free width ahead of one sensor from its scan -- §6.7 in [SPEC] (corridor trigger).

    The loop form of the test oracle :func:`formnav.reference.sensing.leader_free_width` (with
    :func:`formnav.behaviour.rules.free_width_ahead`): among the returns with
    ``0 <= x' <= lookahead`` and ``|y'| <= probe_width`` in the vehicle frame, the
    nearest on the left plus the nearest on the right; ``inf`` when a side is open.

    Parameters
    ----------
    x, y, theta : float
        Sensor pose [m, m, rad].
    ranges : (R,) float64 array
        Its scan [m].
    beams : (R,) float64 array
        Relative beam angles [rad].
    max_range : float
        ``Dmax`` [m]; ``ranges >= max_range`` is no return.
    lookahead, probe_width : float
        Extent of the probed band ahead and to each side [m].

    Returns
    -------
    float
        Free width [m].
    """
    c = math.cos(theta)
    s = math.sin(theta)
    left = np.inf
    right = np.inf
    for j in range(ranges.shape[0]):
        rho = ranges[j]
        if not rho < max_range:
            continue
        world = theta + beams[j]
        dx = (x + rho * math.cos(world)) - x
        dy = (y + rho * math.sin(world)) - y
        x_local = c * dx + s * dy
        y_local = -s * dx + c * dy
        if not (x_local >= 0.0 and x_local <= lookahead and abs(y_local) <= probe_width):
            continue
        if y_local > 0.0 and y_local < left:
            left = y_local
        elif y_local < 0.0 and -y_local < right:
            right = -y_local
    return left + right


@jit
def free_width_into(
    out: FloatArray,
    x: FloatArray,
    y: FloatArray,
    theta: FloatArray,
    ranges: FloatArray,
    beams: FloatArray,
    max_range: float,
    lookahead: float,
    probe_width: float,
) -> None:
    """Free width ahead of each of ``P`` sensors -- §6.7 in [SPEC] (corridor trigger).

    :func:`leader_free_width` per sensor.

    Parameters
    ----------
    out : (P,) float64 array
        Output free widths [m].
    x, y, theta : (P,) float64 arrays
        Sensor poses [m, m, rad].
    ranges : (P, R) float64 array
        Their scans [m].
    beams : (R,) float64 array
        Relative beam angles [rad].
    max_range, lookahead, probe_width : float
        As in :func:`leader_free_width` [m].
    """
    for p in range(out.shape[0]):
        out[p] = leader_free_width(
            x[p], y[p], theta[p], ranges[p], beams, max_range, lookahead, probe_width
        )
