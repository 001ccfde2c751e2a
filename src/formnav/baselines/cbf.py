r"""A control-barrier-function safety filter on the fleet's commands, solved as one QP.

Not in the paper: a comparison, usable on top of any controller
(:mod:`formnav.baselines.run`).  Each control period, the filter takes every vehicle's
nominal command ``(v, γ)`` and returns the closest command that keeps every barrier
decreasing no faster than :math:`\alpha h`:

.. math::

    \min_u \sum_i (v_i - v_i^{nom})^2 + w\,(\omega_i - \omega_i^{nom})^2
    \quad\text{s.t.}\quad \dot h_k(u) \ge -\alpha\,\max(h_k, 0),\;
    0 \le v_i \le v_{max},\; |\omega_i| \le v_i \tan\gamma_{max} / L .

The decision per vehicle is its speed and yaw rate :math:`u = (v, \omega)`, with
:math:`\omega = v \tan\gamma / L` (eq. (1)).  The barrier point is the footprint's centre
:math:`c = p + l_c e`, whose velocity :math:`\dot c = v e + l_c \omega e^\perp` is linear
in ``u``, so every barrier condition is a linear inequality, and the steering limit
``|γ| ≤ γ_max`` is the pair of linear inequalities :math:`\pm\omega \le \kappa v`
(:math:`\kappa = \tan\gamma_{max}/L`).  Barriers (:class:`~formnav.baselines.settings.CbfSettings`):

* obstacle ``m`` for vehicle ``i``: :math:`h = |c_i - q| - r - \text{margin}`, ``q`` the
  obstacle's point nearest to :math:`c_i` and ``r`` the radius around ``c`` that holds the
  footprint; :math:`\dot h = n \cdot \dot c_i`, ``n`` the unit vector from ``q`` to ``c_i``;
* pair ``(i, j)``: :math:`h = |c_i - c_j| - D_{ij}`, :math:`D_{ij} = \min(R_i, R_j) + l_c
  |e_i - e_j| + \text{margin}` (so that the rear axles, where ``R_int`` is measured, stay
  ``R_int`` apart); :math:`\dot h = n \cdot (\dot c_i - \dot c_j) - l_c\,g\,(\omega_i -
  \omega_j)`, :math:`g = \operatorname{sgn}(\sin\frac{\Delta\theta}{2})\cos\frac{\Delta\theta}{2}`
  the rate of :math:`|e_i - e_j| = 2|\sin\frac{\Delta\theta}{2}|`.

Where a barrier is already negative the condition asks only that it does not decrease,
so stopping (``u = 0``) satisfies every constraint and the QP is always feasible.  The
fleets of a batch are independent blocks of one sparse QP, solved by OSQP through
`qpsolvers <https://qpsolvers.github.io/qpsolvers/>`_; only the fleets whose nominal
command breaks a condition enter it.  A fleet whose solution still misses a condition by
more than ``tolerance`` stops (counted in :attr:`FilterResult.fallback`).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from formnav._typing import BoolArray, FloatArray, IntArray
from formnav.baselines.settings import CbfSettings

#: OSQP's iterations for the batch's joint QP, and for a fleet solved again alone (a QP whose
#: feasible set is a thin cone at u = 0, as near an obstacle at the steering limit, can need
#: tens of thousands).
MAX_ITER, MAX_ITER_ALONE = 10_000, 100_000


@dataclass(frozen=True)
class Fleet:
    """What the filter needs of a batch at one instant; arrays ``(B, N)`` unless said.

    ``ahead`` ``(B,)``: the footprint centre's distance ahead of the rear axle;
    ``radius`` ``(B,)``: the radius around it that holds the footprint;
    ``obstacles``: per member, its obstacles as shapely geometries.
    """

    x: FloatArray
    y: FloatArray
    theta: FloatArray
    v_max: FloatArray
    gamma_max: FloatArray
    wheelbase: FloatArray
    r_int: FloatArray
    ahead: FloatArray
    radius: FloatArray
    obstacles: tuple[tuple[Any, ...], ...]


class Constraints(NamedTuple):
    """Linear conditions ``a · (v_i, ω_i, v_j, ω_j) ≤ rhs`` of each member, ``(B, C, …)``.

    ``i`` and ``j`` ``(B, C)`` are vehicle indices (``j = −1``: a condition on one
    vehicle), ``valid`` ``(B, C)`` masks the padding.
    """

    a: FloatArray  # (B, C, 4)
    rhs: FloatArray  # (B, C)
    i: IntArray
    j: IntArray
    valid: BoolArray


class FilterResult(NamedTuple):
    """The filtered commands ``(B, N)``, where they differ from the nominal, and fallbacks."""

    v: FloatArray
    gamma: FloatArray
    changed: BoolArray  # (B, N)
    fallback: BoolArray  # (B,) the member's fleet was stopped (no accurate QP solution)
    solved: BoolArray  # (B,) the member's fleet went through the QP


def disc_geometry(configs: Any) -> tuple[FloatArray, FloatArray]:
    """The footprint centre's distance ahead of the rear axle and the radius that holds it.

    Per scenario ``(B,)``: the disc the filter and navground see each vehicle as.
    """
    vehicles = [c.vehicle for c in configs]
    ahead = np.array([0.5 * v.length - v.rear_overhang for v in vehicles])
    radius = np.array([np.hypot(0.5 * v.length, 0.5 * v.width) for v in vehicles])
    return ahead, radius


def barrier_point(
    x: FloatArray, y: FloatArray, theta: FloatArray, ahead: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """The footprint centre ``c = p + l_c e`` of vehicles at rear-axle poses (any shape).

    >>> barrier_point(np.array([1.0]), np.array([2.0]), np.array([np.pi / 2]), np.array([0.5]))[1]
    array([2.5])
    """
    return x + ahead * np.cos(theta), y + ahead * np.sin(theta)


def _nearest_points(
    cx: FloatArray, cy: FloatArray, obstacles: tuple[tuple[Any, ...], ...]
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Nearest obstacle point ``(B, N, M)`` to each centre and its distance (NaN: none)."""
    import shapely

    b_size = cx.shape[0]
    m = max((len(o) for o in obstacles), default=0)
    geoms = np.full((b_size, 1, m), None, dtype=object)
    for b, member in enumerate(obstacles):
        geoms[b, 0, : len(member)] = member
    points = shapely.points(cx, cy)[..., None]
    lines = shapely.shortest_line(points, geoms)
    far = shapely.get_point(lines, 1)
    qx, qy = shapely.get_x(far), shapely.get_y(far)
    dist = np.hypot(cx[..., None] - qx, cy[..., None] - qy)
    return qx, qy, dist


def constraints(fleet: Fleet, settings: CbfSettings) -> Constraints:
    """Every barrier condition of every member, as linear rows in ``(v_i, ω_i, v_j, ω_j)``."""
    b_size, n = fleet.x.shape
    alpha = settings.alpha
    ahead, radius = fleet.ahead[:, None], fleet.radius[:, None]
    c, s = np.cos(fleet.theta), np.sin(fleet.theta)
    cx, cy = barrier_point(fleet.x, fleet.y, fleet.theta, ahead)
    rows_a, rows_rhs, rows_i, rows_j, rows_ok = [], [], [], [], []
    # obstacles: −n·(v e + l_c ω e⊥) ≤ α max(h, 0)
    qx, qy, dist = _nearest_points(cx, cy, fleet.obstacles)
    m = qx.shape[-1]
    if m:
        with np.errstate(invalid="ignore", divide="ignore"):
            nx, ny = (cx[..., None] - qx) / dist, (cy[..., None] - qy) / dist
        ok = np.isfinite(nx) & np.isfinite(ny) & (dist > 0.0)
        nx, ny = np.where(ok, nx, 0.0), np.where(ok, ny, 0.0)
        h = np.where(ok, dist - radius[..., None] - settings.obstacle_margin, 0.0)
        ne = nx * c[..., None] + ny * s[..., None]
        nep = -nx * s[..., None] + ny * c[..., None]
        a = np.stack((-ne, -ahead[..., None] * nep, 0 * ne, 0 * ne), axis=-1)
        rows_a.append(a.reshape(b_size, n * m, 4))
        rows_rhs.append((alpha * np.maximum(h, 0.0)).reshape(b_size, n * m))
        rows_i.append(np.broadcast_to(np.arange(n)[:, None], (b_size, n, m)).reshape(b_size, -1))
        rows_j.append(np.full((b_size, n * m), -1))
        rows_ok.append(ok.reshape(b_size, n * m))
    # pairs: −n·(ċ_i − ċ_j) ≤ α max(h, 0)
    iu, ju = np.triu_indices(n, 1)
    if iu.size:
        dx, dy = cx[:, iu] - cx[:, ju], cy[:, iu] - cy[:, ju]
        d = np.hypot(dx, dy)
        ok = d > 0.0
        safe = np.where(ok, d, 1.0)
        nx, ny = np.where(ok, dx / safe, 0.0), np.where(ok, dy / safe, 0.0)
        spread = np.hypot(c[:, iu] - c[:, ju], s[:, iu] - s[:, ju])
        reach = np.minimum(fleet.r_int[:, iu], fleet.r_int[:, ju]) + ahead * spread
        h = d - reach - settings.pair_margin
        ne_i = nx * c[:, iu] + ny * s[:, iu]
        nep_i = -nx * s[:, iu] + ny * c[:, iu]
        ne_j = nx * c[:, ju] + ny * s[:, ju]
        nep_j = -nx * s[:, ju] + ny * c[:, ju]
        # D_ij changes with the headings: d|e_i − e_j|/dt = g (ω_i − ω_j), |e_i − e_j| =
        # 2 |sin(Δθ/2)|, g = sgn(sin(Δθ/2)) cos(Δθ/2)
        half = 0.5 * (fleet.theta[:, iu] - fleet.theta[:, ju])
        g = np.sign(np.sin(half)) * np.cos(half)
        a = np.stack((-ne_i, ahead * (g - nep_i), ne_j, ahead * (nep_j - g)), axis=-1)
        rows_a.append(a)
        rows_rhs.append(alpha * np.maximum(h, 0.0))
        rows_i.append(np.broadcast_to(iu, (b_size, iu.size)))
        rows_j.append(np.broadcast_to(ju, (b_size, iu.size)))
        rows_ok.append(ok)
    # steering: ±ω − κ v ≤ 0
    kappa = np.tan(fleet.gamma_max) / fleet.wheelbase
    zero = np.zeros_like(kappa)
    for sign in (1.0, -1.0):
        rows_a.append(np.stack((-kappa, sign + zero, zero, zero), axis=-1))
        rows_rhs.append(zero)
        rows_i.append(np.broadcast_to(np.arange(n), (b_size, n)))
        rows_j.append(np.full((b_size, n), -1))
        rows_ok.append(np.ones((b_size, n), dtype=bool))
    return Constraints(
        np.concatenate(rows_a, axis=1), np.concatenate(rows_rhs, axis=1),
        np.concatenate(rows_i, axis=1).astype(np.int64),
        np.concatenate(rows_j, axis=1).astype(np.int64), np.concatenate(rows_ok, axis=1),
    )  # fmt: skip


def excess(con: Constraints, v: FloatArray, omega: FloatArray) -> FloatArray:
    """How far commands ``(B, N)`` break each condition ``(B, C)`` (≤ 0: kept; 0 where padded)."""
    take = np.take_along_axis
    vi, wi = take(v, con.i, 1), take(omega, con.i, 1)
    jj = np.maximum(con.j, 0)
    has_j = con.j >= 0
    vj = np.where(has_j, take(v, jj, 1), 0.0)
    wj = np.where(has_j, take(omega, jj, 1), 0.0)
    lhs = con.a[..., 0] * vi + con.a[..., 1] * wi + con.a[..., 2] * vj + con.a[..., 3] * wj
    return np.where(con.valid, lhs - con.rhs, 0.0)


def solve_fleets(
    con: Constraints,
    members: IntArray,
    v_nom: FloatArray,
    w_nom: FloatArray,
    v_max: FloatArray,
    w_max: FloatArray,
    settings: CbfSettings,
    max_iter: int = MAX_ITER,
) -> FloatArray:
    """The QP of the fleets ``members`` as one sparse problem: ``u`` ``(len(members), N, 2)``.

    The solution clipped to its bounds (OSQP's tolerance), or NaN where it found none.
    """
    import qpsolvers
    import scipy.sparse as sp

    n = v_nom.shape[1]
    k = members.size
    w = settings.steer_weight
    # variable of (slot s, vehicle i, component c): 2 (s N + i) + c
    diag = np.tile([2.0, 2.0 * w], k * n)
    q = np.stack((-2.0 * v_nom[members], -2.0 * w * w_nom[members]), axis=-1).reshape(-1)
    a, rhs = con.a[members], con.rhs[members]
    valid, ci, cj = con.valid[members], con.i[members], con.j[members]
    slot = np.broadcast_to(np.arange(k)[:, None], ci.shape)
    row = np.cumsum(valid.reshape(-1)).reshape(valid.shape) - 1
    base_i = 2 * (slot * n + ci)
    base_j = 2 * (slot * n + np.maximum(cj, 0))
    has_j = valid & (cj >= 0)
    rows = np.concatenate([row[valid], row[valid], row[has_j], row[has_j]])
    cols = np.concatenate([base_i[valid], base_i[valid] + 1, base_j[has_j], base_j[has_j] + 1])
    vals = np.concatenate([a[..., 0][valid], a[..., 1][valid], a[..., 2][has_j], a[..., 3][has_j]])
    g = sp.csc_matrix((vals, (rows, cols)), shape=(int(valid.sum()), 2 * k * n))
    lb = np.stack((np.zeros((k, n)), -w_max[members]), axis=-1).reshape(-1)
    ub = np.stack((v_max[members], w_max[members]), axis=-1).reshape(-1)
    with warnings.catch_warnings():  # an inaccurate solution is checked by the caller
        warnings.simplefilter("ignore", UserWarning)
        x = qpsolvers.solve_qp(
            sp.diags(diag, format="csc"), q, g, rhs[valid], lb=lb, ub=ub, solver="osqp",
            eps_abs=1e-6, eps_rel=1e-6, max_iter=max_iter, polishing=True, raise_error=False,
            verbose=False,
        )  # fmt: skip
    if x is None or not np.all(np.isfinite(x)):
        return np.full((k, n, 2), np.nan)
    out: FloatArray = np.asarray(x).reshape(k, n, 2)
    out[..., 0] = np.clip(out[..., 0], 0.0, v_max[members])
    out[..., 1] = np.clip(out[..., 1], -w_max[members], w_max[members])
    return out


def filter_commands(
    fleet: Fleet, v_nom: FloatArray, gamma_nom: FloatArray, settings: CbfSettings
) -> FilterResult:
    """The commands ``(B, N)`` closest to the nominal ones that keep every barrier condition."""
    v_nom = np.clip(v_nom, 0.0, fleet.v_max)
    gamma_nom = np.clip(gamma_nom, -fleet.gamma_max, fleet.gamma_max)
    w_nom = v_nom * np.tan(gamma_nom) / fleet.wheelbase
    con = constraints(fleet, settings)
    b_size, n = v_nom.shape
    v, gamma = v_nom.copy(), gamma_nom.copy()
    changed = np.zeros((b_size, n), dtype=bool)
    fallback = np.zeros(b_size, dtype=bool)
    broken = excess(con, v_nom, w_nom).max(axis=1, initial=0.0) > settings.tolerance
    members = np.flatnonzero(broken)
    if members.size == 0:
        return FilterResult(v, gamma, changed, fallback, broken)
    w_max = fleet.v_max * np.tan(fleet.gamma_max) / fleet.wheelbase
    u = solve_fleets(con, members, v_nom, w_nom, fleet.v_max, w_max, settings)
    sub = Constraints(
        con.a[members], con.rhs[members], con.i[members], con.j[members], con.valid[members]
    )
    missed = ~(excess(sub, u[..., 0], u[..., 1]).max(axis=1, initial=0.0) <= settings.tolerance)
    if missed.any():  # the fleets the joint solve missed, one by one, with more iterations
        for j in np.flatnonzero(missed):
            alone = members[j : j + 1]
            u[j] = solve_fleets(
                con, alone, v_nom, w_nom, fleet.v_max, w_max, settings, MAX_ITER_ALONE
            )[0]
        missed = ~(excess(sub, u[..., 0], u[..., 1]).max(axis=1, initial=0.0) <= settings.tolerance)
    u[missed] = 0.0
    fallback[members[missed]] = True
    v_new = u[..., 0]
    moving = v_new > 1e-6
    ratio = np.where(
        moving, u[..., 1] * fleet.wheelbase[members] / np.where(moving, v_new, 1.0), 0.0
    )
    g_new = np.where(moving, np.arctan(ratio), gamma_nom[members])
    g_new = np.clip(g_new, -fleet.gamma_max[members], fleet.gamma_max[members])
    diff = (np.abs(v_new - v_nom[members]) > settings.change) | (
        np.abs(g_new - gamma_nom[members]) > settings.change
    )
    v[members], gamma[members] = v_new, g_new
    changed[members] = diff
    return FilterResult(v, gamma, changed, fallback, broken)
