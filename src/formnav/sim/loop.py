"""The compiled time loop: :func:`formnav.sim.step.step` for B runs × N vehicles in machine code.

Every batch member runs its whole time loop in one compiled call, members in
parallel over the cores (``numba.prange``).  The stages are those of
:mod:`formnav.sim.step`, in the same order (SPEC §9), each calling the same kernels
(compiled on scalars); :mod:`formnav.sim.step` stays the readable reference and the
tests hold the two engines to the same results.

The set-up and the state are packed into plain arrays by :mod:`formnav.sim.engine`;
this module only sees arrays and numbers.
"""

# The kernels are annotated for their numpy use (arrays in, arrays out); this module
# calls them on scalars inside compiled code, which mypy cannot see.
# mypy: disable-error-code="arg-type,assignment"

from __future__ import annotations

from typing import Any

import numpy as np

from formnav._jit import jit
from formnav.behaviour.selection import corridor_member, select_member
from formnav.behaviour.switching import apply_switch, scheduled_member
from formnav.model.control import lyapunov, stop_triggered, target_reaching_law, tracking_errors
from formnav.model.formation import sfr_longitudinal, virtual_targets
from formnav.model.limitcycle import (
    ellipse_coefficients,
    field_curvature,
    field_heading,
    field_scales,
    limit_cycle_field,
)
from formnav.model.params import ControlParams, VehicleLimits
from formnav.model.penalty import fleet_penalty_into
from formnav.model.targets import TargetState, TargetTrack, motion_state
from formnav.model.vehicle import integrate_arc, postprocess_speed
from formnav.sensing.lidar import fleet_scan_into, leader_free_width, scan_into
from formnav.sensing.perception import perceive_into

#: The engine's tuples of state, parameter and work arrays.
Arrays = tuple[Any, ...]

# Columns of the per-vehicle parameter array ``vp`` (B, N, NVP).
WB, VMIN, VMAX, GMAX, AMAX, KD, KL, KO, KX, KRT, KTH, EPS, CMIN, XI, DSTOP, DPASS, RINT = range(17)
NVP = 17
# Columns of the per-member array ``mp`` (B, NMP).
KR, VMAXV, DURING, AFTER, NOBS = range(5)
NMP = 5
# Entries of the global array ``gp`` (NGP,).
(DT, CURV, STOP_ON, PEN_ON, COMBINE, SCOPE, REXT, HDOT, BRATE, AV_ON, MARGIN, FMARGIN,
 LITERAL, MU0, SPEED_F, CURV_FF, DETECT, OPTIMAL, LIDAR_ON, CORRIDOR_ON, SCAN_EVERY, MAX_RANGE,
 FOOT_L, FOOT_W, FOOT_R, SIGMA, DROPOUT, GAP, MIN_PTS, WRAP, ASSOC, B_MIN, LOOKAHEAD,
 PROBE, TABLED) = range(35)  # fmt: skip
NGP = 35
# Columns of the per-member target array ``tg`` (B, 10): a TargetTrack row.
# Float record fields, in this order, in ``rf`` (NRF, T, B, N).
FLOAT_FIELDS = ("x", "y", "theta", "v", "gamma", "v_raw", "gamma_raw", "target_x", "target_y",
                "target_theta", "target_v", "target_c", "ex", "ey", "etheta", "d", "lyapunov",
                "psi", "nearest", "h", "l")  # fmt: skip
INT_FIELDS = ("mode", "shape")
#: Order of the packed arrays (:func:`formnav.sim.engine.pack`) in the compiled loop's ``batch``.
BATCH_FIELDS = ("st", "fs", "avoid", "aparams", "vp", "mp", "gp", "tg", "shape_nodes",
                "switch_times", "switch_to", "obstacles", "work", "lid", "sto", "noise",
                "refs")  # fmt: skip
BOOL_FIELDS = ("stopped", "feasible")
NRF = len(FLOAT_FIELDS)


@jit(inline=True)
def _params(vp: np.ndarray, b: int, i: int, curv: int) -> tuple[ControlParams, VehicleLimits]:
    p = vp[b, i]
    ctrl = ControlParams(p[KD], p[KL], p[KO], p[KX], p[KRT], p[KTH], p[EPS], p[CMIN], p[XI], curv)
    return ctrl, VehicleLimits(p[WB], p[VMIN], p[VMAX], p[GMAX], p[AMAX])


@jit
def _sense(
    b: int, k: int, j_scan: int, x: np.ndarray, y: np.ndarray, th: np.ndarray, gp: np.ndarray,
    lid: Arrays, sto: Arrays, noise: np.ndarray, width: float,
) -> float:  # fmt: skip
    """Stage 1 at a scan step: the fleet's LIDAR scans, perception, the leader's free width.

    ``lidar`` perception: every vehicle scans (others' footprints seen), noise from the
    pre-drawn ``noise[b, j_scan]`` (normals, uniforms), the returns update the fleet's
    tracks (:func:`formnav.sensing.perception.perceive_into`).  The corridor trigger takes
    the leader's scan (its noisy fleet scan, or a static-world scan in ``oracle`` mode).
    Returns the free width ahead of the leader (``width`` unchanged without corridor).
    """
    (beams, ells, n_ell, segs, n_seg, ranges, work_seg, work_own, one_range, lead_owner,
     static_own, status) = lid  # fmt: skip
    max_range = gp[MAX_RANGE]
    e_b = ells[b, : n_ell[b]]
    s_b = segs[b, : n_seg[b]]
    r_b = ranges[b]
    if gp[LIDAR_ON] != 0.0:
        n_w = n_seg[b] + 4 * x.shape[1]
        fleet_scan_into(
            r_b, x[b], y[b], th[b], beams, max_range, e_b, s_b, gp[FOOT_L], gp[FOOT_W],
            gp[FOOT_R], work_seg[b, :n_w], work_own[b, :n_w],
        )  # fmt: skip
        if gp[SIGMA] > 0.0 or gp[DROPOUT] > 0.0:
            sigma, dropout = gp[SIGMA], gp[DROPOUT]
            for i in range(r_b.shape[0]):
                for q in range(r_b.shape[1]):
                    clean = r_b[i, q]
                    noisy = min(max(clean + sigma * noise[b, j_scan, 0, i, q], 0.0), max_range)
                    drop = noise[b, j_scan, 1, i, q] < dropout
                    r_b[i, q] = max_range if (drop or clean >= max_range) else noisy
        ids, ell, last_seen, n_points, slot, points, meta = sto
        try:
            perceive_into(
                ids[b], ell[b], last_seen[b], n_points[b], slot[b], points[b], meta[b], r_b,
                x[b], y[b], th[b], beams, max_range, gp[FOOT_L], gp[FOOT_W], gp[FOOT_R],
                gp[GAP], int(gp[MIN_PTS]), gp[WRAP] != 0.0, gp[ASSOC], gp[B_MIN], k,
            )  # fmt: skip
        except Exception:  # the track store is full: flag it, the caller enlarges and reruns
            status[b] = 1
            return width
    if gp[CORRIDOR_ON] == 0.0:
        return width
    if gp[LIDAR_ON] != 0.0:
        lead = r_b[0]
    else:
        lead = one_range[b, 0]
        scan_into(
            one_range[b], x[b, 0:1], y[b, 0:1], th[b, 0:1], beams, max_range, e_b, s_b,
            static_own[b, : n_seg[b]], lead_owner,
        )  # fmt: skip
    return leader_free_width(
        x[b, 0], y[b, 0], th[b, 0], lead, beams, max_range, gp[LOOKAHEAD], gp[PROBE]
    )


@jit
def _member_steps(b: int, k0: int, k1: int, every: int, batch: Arrays, rec: Arrays) -> None:
    """Steps ``k0 … k1 − 1`` of batch member ``b`` (the stages of :func:`formnav.sim.step.step`).

    ``refs[b, k − k0]`` is the leader's reference ``(x, y, θ, v, c)`` when it is tabled
    (path targets, ``gp[TABLED]``); otherwise it comes from :func:`motion_state`.
    ``batch`` holds the packed arrays in the order of :data:`BATCH_FIELDS`.
    """
    (st, fs, avoid, aparams, vp, mp, gp, tg, shape_nodes, switch_times, switch_to, obstacles,
     work, lid, sto, noise, refs) = batch  # fmt: skip
    x, y, th, v, gam, stopped = st
    cycle = avoid.cycle
    rf, ri, rb, rcyc, rm = rec
    psi_all, near_all, keys, order, dist_all = work
    n = x.shape[1]
    dt = gp[DT]
    curv = int(gp[CURV])
    n_obs = int(mp[b, NOBS])
    obs = obstacles[b]
    obs_ids = np.arange(obs.shape[0])
    perceiving = gp[LIDAR_ON] != 0.0
    scanning = perceiving or gp[CORRIDOR_ON] != 0.0
    scan_every = int(gp[SCAN_EVERY])
    j_scan = 0
    if perceiving:
        obs = sto[1][b]
        obs_ids = sto[0][b]
        n_obs = sto[6][b, 0]
    dist = dist_all[:, b]
    track = TargetTrack(
        int(tg[b, 0]), tg[b, 1], tg[b, 2], tg[b, 3], tg[b, 4], tg[b, 5], tg[b, 6], tg[b, 7],
        tg[b, 8], tg[b, 9],
    )  # fmt: skip
    psi = psi_all[b]
    nearest = near_all[b]
    r_int = np.ascontiguousarray(vp[b, :, RINT])
    params = [_params(vp, b, i, curv) for i in range(n)]
    ctrls = [cl[0] for cl in params]
    lims = [cl[1] for cl in params]
    xb, yb, thb = x[b], y[b], th[b]
    keys_b, order_b = keys[b], order[b]
    for k in range(k0, k1):
        t = k * dt
        # 1 sense: oracle ellipses (ids = indices), or the tracks of the fleet's scans
        width = avoid.free_width[b]
        if scanning and k % scan_every == 0:
            width = _sense(b, k, j_scan, x, y, th, gp, lid, sto, noise, width)
            if lid[-1][b] != 0:
                return  # exceptions do not cross prange threads: the status array reports it
            j_scan += 1
            if perceiving:
                n_obs = sto[6][b, 0]
        # 2 behaviour: corridor trigger and scheduled switches, then the leader's selection
        ref = motion_state(track, t)
        if gp[TABLED] != 0.0:
            r = refs[b, k - k0]
            ref = TargetState(r[0], r[1], r[2], r[3], r[4])
        k_r = mp[b, KR]
        narrow = -1
        if aparams.corridor:
            narrow = corridor_member(b, width, x, y, th, fs.shape[b], avoid, aparams)
        scheduled_member(b, t, switch_times, switch_to, shape_nodes, k_r, fs)
        if narrow >= 0:
            apply_switch(b, narrow, t, shape_nodes, k_r, fs)
        if aparams.enabled:
            req = select_member(
                b, ref.x, ref.y, x, y, obs, obs_ids, n_obs, fs.l, fs.shape[b], avoid, aparams,
                dist[0], dist[1],
            )  # fmt: skip
            if req >= 0:
                apply_switch(b, req, t, shape_nodes, k_r, fs)
        # 3 leader set-point
        on = avoid.active[b]
        tx, ty, tth, tv, tc = ref.x, ref.y, ref.theta, ref.v, ref.c
        if on:
            cx, cy, ca, cb, com = cycle[b, 0], cycle[b, 1], cycle[b, 2], cycle[b, 3], cycle[b, 4]
            coef = ellipse_coefficients(ca, cb, com)
            k_tan, mu = field_scales(ca, cb, gp[MU0], gp[LITERAL] != 0.0)
            xs, ys = x[b, 0] - cx, y[b, 0] - cy
            fx, fy = limit_cycle_field(xs, ys, coef, avoid.m[b], k_tan, mu)
            tx, ty = x[b, 0], y[b, 0]
            tth = field_heading(fx, fy)
            tv = gp[SPEED_F] * mp[b, VMAXV]
            tc = field_curvature(xs, ys, coef, avoid.m[b], k_tan, mu) if gp[CURV_FF] != 0.0 else 0.0
        # 4 leader law
        ctrl, lim = ctrls[0], lims[0]
        err = tracking_errors(x[b, 0], y[b, 0], th[b, 0], tx, ty, tth, ctrl.xi)
        law = target_reaching_law(err, tv, tc, ctrl, lim)
        # 5 penalty from the positions at t; leader's final command
        if gp[PEN_ON] != 0.0:
            fleet_penalty_into(
                xb, yb, thb, r_int, gp[REXT], int(gp[COMBINE]), int(gp[SCOPE]), psi, nearest,
                keys_b, order_b,
            )  # fmt: skip
        else:
            psi[:] = 1.0
            nearest[:] = np.inf
        stop = False
        if gp[STOP_ON] != 0.0 and ref.v == 0.0 and not on:
            stop = stopped[b, 0] or stop_triggered(err, vp[b, 0, DSTOP], vp[b, 0, DPASS])
        v_l = postprocess_speed(law.v, v[b, 0], psi[0], stop, lim, dt)
        c_l = np.tan(law.gamma) / lim.wheelbase
        c_l_rate = 0.0
        if k > 0 and gp[BRATE] != 0.0:
            c_l_rate = (c_l - np.tan(gam[b, 0]) / lim.wheelbase) / dt
        lead_gamma = law.gamma
        rec_now = every > 0 and k % every == 0
        s = k // every if every > 0 else 0
        if rec_now:
            _record(rf, s, b, 0, (x[b, 0], y[b, 0], th[b, 0], v_l, law.gamma, law.v_raw,
                    law.gamma_raw, tx, ty, tth, tv, tc, err.ex, err.ey, err.etheta, err.d,
                    lyapunov(err, ctrl), psi[0], nearest[0], 0.0, fs.l[b, 0]))  # fmt: skip
            ri[0, s, b, 0] = 1 if on else 0
            rb[0, s, b, 0] = stop
            rb[1, s, b, 0] = True
            for j in range(5):
                rcyc[s, b, j] = cycle[b, j]
            rm[s, b] = avoid.m[b]
            for i in range(n):
                ri[1, s, b, i] = fs.shape[b]
        # 6-7 followers: SFR coordinates, virtual targets, laws, limits
        xl, yl, thl = x[b, 0], y[b, 0], th[b, 0]
        for i in range(1, n):
            h, h_dot = sfr_longitudinal(fs.h_new[b, i], fs.e_h[b, i], k_r, t - fs.t_switch[b, 0])
            li = fs.l[b, i]
            node = virtual_targets(xl, yl, thl, v_l, c_l, c_l_rate, h, li)
            node_v = node.v
            if gp[HDOT] != 0.0:
                node_v = np.hypot(v_l * (1.0 - li * c_l) + h_dot, v_l * h * c_l)
            ctrl, lim = ctrls[i], lims[i]
            err = tracking_errors(x[b, i], y[b, i], th[b, i], node.x, node.y, node.theta, ctrl.xi)
            law = target_reaching_law(err, node_v, node.c, ctrl, lim)
            stop_i = False
            if gp[STOP_ON] != 0.0 and node_v == 0.0:
                stop_i = stopped[b, i] or stop_triggered(err, vp[b, i, DSTOP], vp[b, i, DPASS])
            v_i = postprocess_speed(law.v, v[b, i], psi[i], stop_i, lim, dt)
            if rec_now:
                _record(rf, s, b, i, (x[b, i], y[b, i], th[b, i], v_i, law.gamma, law.v_raw,
                        law.gamma_raw, node.x, node.y, node.theta, node_v, node.c, err.ex,
                        err.ey, err.etheta, err.d, lyapunov(err, ctrl), psi[i], nearest[i], h,
                        li))  # fmt: skip
                ri[0, s, b, i] = 0
                rb[0, s, b, i] = stop_i
                rb[1, s, b, i] = node.feasible
            # 8 integrate (followers first: their virtual targets used the leader at t)
            x[b, i], y[b, i], th[b, i] = integrate_arc(
                x[b, i], y[b, i], th[b, i], v_i, law.gamma, lim.wheelbase, dt
            )
            v[b, i], gam[b, i], stopped[b, i] = v_i, law.gamma, stop_i
        x[b, 0], y[b, 0], th[b, 0] = integrate_arc(
            xl, yl, thl, v_l, lead_gamma, lims[0].wheelbase, dt
        )
        v[b, 0], gam[b, 0], stopped[b, 0] = v_l, lead_gamma, stop


@jit(inline=True)
def _record(rf: np.ndarray, s: int, b: int, i: int, vals: tuple[float, ...]) -> None:
    """One vehicle's float fields of a :class:`~formnav.sim.step.StepRecord` (``FLOAT_FIELDS``)."""
    (rf[0, s, b, i], rf[1, s, b, i], rf[2, s, b, i], rf[3, s, b, i], rf[4, s, b, i],
     rf[5, s, b, i], rf[6, s, b, i], rf[7, s, b, i], rf[8, s, b, i], rf[9, s, b, i],
     rf[10, s, b, i], rf[11, s, b, i], rf[12, s, b, i], rf[13, s, b, i], rf[14, s, b, i],
     rf[15, s, b, i], rf[16, s, b, i], rf[17, s, b, i], rf[18, s, b, i], rf[19, s, b, i],
     rf[20, s, b, i]) = vals  # fmt: skip


@jit
def run_members(
    first: int, stride: int, k0: int, k1: int, every: int, batch: Arrays, rec: Arrays
) -> None:
    """Steps ``k0 … k1 − 1`` of members ``first, first + stride, …`` (one after the other).

    ``batch``: the packed arrays and records in the order of :data:`BATCH_FIELDS`.
    ``every = 0`` records nothing; otherwise step ``k`` is recorded at sample
    ``k // every`` when ``k % every == 0``.  Compiled without the GIL: the driver
    (:func:`formnav.sim.engine.run_steps`) runs one call per core in threads.
    """
    for b in range(first, batch[0][0].shape[0], stride):
        _member_steps(b, k0, k1, every, batch, rec)
