"""The time loop: the one place where the per-step pipeline is composed.

:func:`_member_steps` advances one batch member by a range of steps, in the order
of SPEC §9 (leader at index 0, followers after it):

1. sense — the obstacles the fleet perceives (oracle ellipses, or LIDAR scans
   segmented into tracked ellipses, :func:`~formnav.sensing.stage.sense_member`);
2. behaviour — the corridor trigger and the scheduled switches, then the leader's
   hierarchical action selection (target reaching or limit-cycle avoidance, SPEC
   §6.3); every switch goes through the SFR mechanism (SPEC §6.6);
3. leader set-point — its goal or reference at ``t``, or the limit cycle's
   orientation-only target (Eqs. (6)-(11), SPEC §6.4);
4. leader law — Eqs. (2)-(5), (12)-(14);
5. penalty — ψ of every vehicle from the positions at ``t`` (Eqs. (22)-(23)); the
   leader's final command: ψ, then acceleration limit, then stop rule;
6. formation set-points — SFR coordinates ``h_i(t), l_i(t)`` (Eqs. (20)-(21)) and
   the virtual targets (Eqs. (15)-(19)) from the leader's pose and *final* command;
7. follower laws on their virtual targets; ψ; acceleration limit; stop rule;
8. integrate Eq. (1) over ``dt`` (followers first: their targets used the leader
   at ``t``) and record.

Both engines run this function: ``numba`` its machine code (one compiled call per
member and chunk of steps, members in threads, one per core, the GIL released),
``numpy`` its Python source (``py_func``, calling the same compiled stages), driven
by :mod:`formnav.sim.engine`.  :func:`formnav.sim.step.step` is its single-step view.

The set-up and the state cross as named records (:class:`LoopParams`,
:class:`~formnav.sensing.lidar.ScanParams`, the model's ``VehicleLimits`` /
``ControlParams`` / ``StopRule`` and ``TargetTrack`` with ``(B, N)`` or ``(B,)``
arrays, ``AvoidParams``, ``AvoidState``, ``FormationState``), packed by
:mod:`formnav.sim.engine`.
"""

# The kernels are annotated for their numpy use (arrays in, arrays out); this module
# calls them on scalars inside compiled code, which mypy cannot see.
# mypy: disable-error-code="arg-type,assignment,index"

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from formnav._jit import jit
from formnav._typing import FloatArray, IntArray
from formnav.behaviour.ellipse import far_from_obstacles
from formnav.behaviour.selection import (
    corridor_member,
    follower_growth,
    follower_member,
    select_member,
)
from formnav.behaviour.switching import (
    SWITCH_TIME_TOL,
    apply_switch,
    assigned_nodes,
    next_switch_time,
    scheduled_member,
    swap_member,
    swap_pair,
)
from formnav.model.control import (
    external_command,
    forward_steering,
    lyapunov,
    stop_latch,
    target_reaching_law,
    tracking_errors,
)
from formnav.model.formation import (
    node_speed_sfr,
    sfr_lateral,
    sfr_longitudinal,
    virtual_targets,
)
from formnav.model.geometry import norm, wrap_to_pi
from formnav.model.limitcycle import cycle_target
from formnav.model.params import (
    COMMAND_DIRECT,
    COMMAND_NONE,
    DEADLOCK_BACK_OFF,
    DEADLOCK_NONE,
    DEADLOCK_SIDE_STEP,
    ControlParams,
    FaultParams,
    SafetyParams,
    VehicleLimits,
)
from formnav.model.penalty import (
    braking_cap,
    fleet_ahead_into,
    fleet_back_offs_into,
    fleet_gaps_into,
    fleet_penalty_into,
    fleet_side_steps_into,
    rear_clear,
    side_step_steering,
)
from formnav.model.targets import TargetState, TargetTrack, motion_state
from formnav.model.vehicle import (
    actuator_response,
    brake_to_stop,
    integrate_arc,
    postprocess_speed,
    rate_limit_steering,
)
from formnav.sensing.contact import backs_away
from formnav.sensing.stage import fleet_scan_member, sense_member
from formnav.sim.monitor import (
    RunStats,
    monitor_block,
    monitor_poses,
    monitor_progress,
    sample_index,
    tally_member,
    tally_vehicle,
)

#: The engine's tuples of state, parameter and work arrays.
Arrays = tuple[Any, ...]


class LoopParams(NamedTuple):
    """The set-up's constants the compiled loop reads, named as in ``sim.state.Setup``.

    Scalars are the batch's (``dt``, the penalty's ``combine``/``scope``/``r_ext``, …);
    ``k_r``, ``v_max_vehicle`` ``(B,)``, ``r_int`` ``(B, N)`` and ``n_obstacles`` ``(B,)``
    (oracle ellipses of each world) are per member.  ``path_target``: the leaders'
    references are tabled per chunk (rounded routes stay in Python).
    ``scan_log_every``: steps between the fleet scans stored in the log (0: none).
    ``monitor``: run the run monitor and the metrics (:mod:`formnav.sim.monitor`);
    off only to time the simulation without them (the stats then stay as packed).
    ``faults``: the fault models (scenario section ``faults``);
    ``safety``: the options beyond the paper (scenario section ``safety``);
    ``r_turn`` ``(B, N)``: each vehicle's turning radius where limit cycles are made
    drivable (``safety.drivable_cycles``), 0 elsewhere; ``braking_reach``: the distance
    within which neighbours count for the braking cap.
    ``command_mode`` / ``command`` ``(B, N, 2)``: external commands ``(v, γ)``
    (:func:`~formnav.model.control.external_command`; NaN where a vehicle's own law
    drives, and everywhere in a plain run); ``k_origin`` ``(B,)``: the global step at
    which each member's run started (0 in a plain run; a learning environment restarts
    members at different steps), so member ``b`` is at its own step ``k − k_origin[b]``.
    ``flush_each_call``: look at the run monitor's waiting poses (smallest clearances) at the end of
    every call (off where calls are a few steps each and the clearances are read
    later: :func:`formnav.sim.engine.flush`).
    """

    dt: float
    penalty_enabled: bool
    combine: int
    scope: int
    limit_first: bool
    r_ext: float
    h_dot_in_speed: bool
    smooth_l: bool
    beta_rate: bool
    perception_lidar: bool
    path_target: bool
    optimal_assignment: bool
    scan_log_every: int
    monitor: bool
    safety: SafetyParams
    faults: FaultParams
    k_r: FloatArray
    v_max_vehicle: FloatArray
    r_int: FloatArray
    r_turn: FloatArray
    braking_reach: float
    n_obstacles: IntArray
    command_mode: int
    command: FloatArray
    k_origin: IntArray
    flush_each_call: bool


# Float record fields, in this order, in ``rf`` (NRF, T, B, N).
FLOAT_FIELDS = ("x", "y", "theta", "v", "gamma", "v_raw", "gamma_raw", "target_x", "target_y",
                "target_theta", "target_v", "target_c", "ex", "ey", "etheta", "d", "lyapunov",
                "psi", "nearest", "h", "l")  # fmt: skip
INT_FIELDS = ("mode", "shape")
#: Order of the packed arrays (:func:`formnav.sim.engine.pack`) in the compiled loop's ``batch``.
BATCH_FIELDS = ("st", "fs", "avoid", "aparams", "params", "scan", "lim", "ctrl", "stop",
                "track", "shape_nodes", "switch_times", "switch_to", "obstacles", "work", "lid",
                "sto", "noise", "refs", "stats", "mworld", "mparams", "mwork", "fdraw")  # fmt: skip
BOOL_FIELDS = ("stopped", "feasible")
NRF = len(FLOAT_FIELDS)


@jit(inline=True)
def _vehicle(
    ctrl: ControlParams, lim: VehicleLimits, b: int, i: int
) -> tuple[ControlParams, VehicleLimits]:
    """Vehicle ``i`` of member ``b``: its scalar gains and limits from the ``(B, N)`` records."""
    gains = ControlParams(
        ctrl.kd[b, i], ctrl.kl[b, i], ctrl.ko[b, i], ctrl.kx[b, i], ctrl.krt[b, i],
        ctrl.ktheta[b, i], ctrl.eps_s[b, i], ctrl.c_min[b, i], ctrl.xi[b, i],
        ctrl.curvature_in_v,
    )  # fmt: skip
    limits = VehicleLimits(
        lim.wheelbase[b, i], lim.v_min[b, i], lim.v_max[b, i], lim.gamma_max[b, i],
        lim.a_max[b, i], lim.gamma_rate[b, i],
    )  # fmt: skip
    return gains, limits


@jit(nrt=False)
def _member_steps(
    b: int, k0: int, k1: int, every: int, s0: int, batch: Arrays, rec: Arrays
) -> None:
    """Steps ``k0 … k1 − 1`` of batch member ``b``: the one composition of a step (SPEC §9).

    Step ``k`` is recorded at sample ``k // every − s0`` of ``rec`` when
    ``k % every == 0`` (``every = 0``: nothing is recorded); the fleet's scans go to
    ``rec``'s scan arrays at ``k // params.scan_log_every`` when they have room
    (noise-free scans taken for the log without lidar perception).
    ``k`` counts the batch's steps; the member is at its own step ``k − k_origin[b]``
    (:class:`LoopParams`), from which its time is taken.
    ``refs[b, k − k0]`` is the leader's reference ``(x, y, θ, v, c)`` when it is tabled
    (path targets, ``params.path_target``); otherwise it comes from :func:`motion_state`.
    ``batch`` holds the packed arrays in the order of :data:`BATCH_FIELDS`.
    """
    (st, fs, avoid, aparams, params, scan, lim_all, ctrl_all, stop_rule, tracks, shape_nodes,
     switch_times, switch_to, obstacles, work, lid, sto, noise, refs, stats, mworld, mparams,
     mwork, fdraw) = batch  # fmt: skip
    x, y, th, v, gam, stopped = st
    cycle = avoid.cycle
    rf, ri, rb, rcyc, rm, rscan, rpose = rec
    scan_log = params.scan_log_every
    if rscan.shape[0] == 0:
        scan_log = 0
    (psi_all, near_all, keys, order, dist_all, ids_all, spare_all, gap_all, ex_, ey_, eth_,
     step_all, r_space_all, free_all, want_all) = work  # fmt: skip
    n = x.shape[1]
    dt = params.dt
    n_obs = params.n_obstacles[b]
    obs = obstacles[b]
    obs_ids = ids_all[b]
    perceiving = params.perception_lidar
    scanning = perceiving or aparams.corridor
    scan_every = scan.scan_every
    j_scan = np.int64(0)  # not the literal 0: a callee would compile once more for it
    if perceiving:
        obs = sto.ellipses[b]
        obs_ids = sto.ids[b]
        n_obs = sto.meta[b, 0]
    dist = dist_all[:, b]
    track = TargetTrack(
        tracks.kind[b], tracks.x0[b], tracks.y0[b], tracks.theta0[b], tracks.speed[b],
        tracks.cx[b], tracks.cy[b], tracks.radius[b], tracks.phase[b], tracks.turn[b],
    )  # fmt: skip
    psi = psi_all[b]
    nearest = near_all[b]
    gap = gap_all[b]
    side = step_all[b]
    r_int = params.r_int[b]
    # the spacing rules act on estimated positions: radii grown by the pose error's margin
    # (safety.pose_margin); the run monitor keeps the true R_int
    r_space = r_space_all[b]
    for i in range(n):
        r_space[i] = r_int[i] + params.safety.spacing_margin
    r_ext_space = params.r_ext + params.safety.spacing_margin
    k_r = params.k_r[b]
    xb, yb, thb = x[b], y[b], th[b]
    keys_b, order_b = keys[b], order[b]
    next_t = next_switch_time(b, switch_times, fs)
    # the monitor's rows of member b, bound once (a compiled function pays for every
    # record field access; numba 0.68 also loses ``record.field[b, i] = …`` stores here)
    fp, fp_step = mwork[0][b], mwork[1][b]
    goal_d = stats.goal_d[b]
    pair_min, pair_touching, pair_contacts = (
        stats.pair_min[b],
        stats.pair_touching[b],
        stats.pair_contacts[b],
    )
    touching, obstacle_contacts = stats.touching[b], stats.obstacle_contacts[b]
    min_clearance, travelled = stats.min_clearance[b], stats.travelled[b]
    next_check, near_t, near_k = stats.next_check[b], stats.near_t[b], stats.near_k[b]
    pc_dir, fp_dir = stats.pc_dir[b], stats.fp_dir[b]
    spare = spare_all[b]
    progress_x, progress_y, progress_t = (
        stats.progress_x[b],
        stats.progress_y[b],
        stats.progress_t[b],
    )
    stalled_s, settled, settled_t = stats.stalled_s[b], stats.settled[b], stats.settled_t[b]
    t_collision, below_r_int_s = stats.t_collision[b], stats.below_r_int_s[b]
    below_margin_s, min_pair_margin = stats.below_margin_s[b], stats.min_pair_margin[b]
    t_non_finite, t_deadlock, deadlock_s = (
        stats.t_non_finite[b],
        stats.t_deadlock[b],
        stats.deadlock_s[b],
    )
    min_fp, vt, d_at = stats.min_fp[b], stats.vehicle[b], stats.d_at[b]
    pairs = (
        stats.min_pair[b : b + 1],
        stats.pair_next[b],
        stats.pair_list[b],
        stats.pair_listed[b],
        stats.pair_from[b],
        stats.pair_cells[b],
    )
    block = (
        stats.next_min[b],
        stats.blk_pose[b],
        stats.blk_trav[b],
        stats.blk_n[b],
        stats.blk_work[b],
        stats.sweep[b],
        stats.pair_due[b],
    )
    bounds = (min_fp, near_t, near_k, pc_dir, fp_dir, spare, pairs, block)
    settle, event_t, event_on = stats.settle[b], stats.event_t[b], stats.event_on[b]
    shape_prev, mode_prev = stats.shape_prev[b], stats.mode_prev[b]
    window_t, n_windows = stats.window_t[b], stats.n_windows[b]
    n_events, avoid_s = stats.n_events[b], stats.avoid_s[b]
    enclosing, rot, prim = mworld.enclosing[b], mworld.rot[b], mworld.prim[b]
    ellipses_w, edges_w, n_world = mworld.ellipses[b], mworld.edges[b], mworld.n_obstacles[b]
    monitoring = params.monitor
    safety = params.safety
    following = safety.follower_avoidance and aparams.enabled
    side_band = safety.side_band if safety.stable_side else -1.0  # < 0: the side stays
    r_turn = params.r_turn[b]
    near_reach = aparams.margin + safety.follower_lookahead  # obstacles near a follower
    near_pass = stop_rule.enabled  # targets within d_pass are left to the stop rule
    faults = params.faults
    # the poses the controllers see: the true ones, or each vehicle's own estimate
    px, py, pth = x, y, th
    if faults.localization:
        px, py, pth = ex_, ey_, eth_
    pxb, pyb, pthb = px[b], py[b], pth[b]
    loc_draw, lost_draw = fdraw[0], fdraw[1]
    loc_b = np.sqrt(1.0 - faults.loc_a * faults.loc_a)
    ring, last = avoid.link_ring[b], avoid.link_last[b]
    cmd = avoid.cmd
    lag_v, lag_g = faults.lag_v < 1.0, faults.lag_gamma < 1.0
    commanding = params.command_mode != COMMAND_NONE
    direct_mode = params.command_mode == COMMAND_DIRECT
    command = params.command[b]
    origin = params.k_origin[b]
    for k_global in range(k0, k1):
        # the member's own step (its run may have started later than the batch's),
        # and the chunk's and the record's indices (global)
        k = k_global - origin
        kc = k_global - k0
        t = k * dt
        # 0 monitor: pairs, contacts and clearances at the poses of t
        if monitoring:
            t_collision, below_r_int_s, below_margin_s, min_pair_margin = monitor_poses(
                k, t, dt, xb, yb, thb, r_int, pair_min, pair_touching, pair_contacts, touching,
                obstacle_contacts, min_clearance, travelled, next_check, t_collision,
                below_r_int_s, below_margin_s, min_pair_margin, enclosing, rot, n_world, prim,
                ellipses_w, edges_w, mparams, fp, fp_step, bounds,
            )  # fmt: skip
        if faults.localization:  # each vehicle's own pose estimate at t
            for i in range(n):
                nz = avoid.loc_noise[b, i]
                for c in range(3):  # first-order Gauss-Markov, stationary from the start
                    w = loc_draw[b, kc, i, c]
                    nz[c] = w if np.isnan(nz[c]) else faults.loc_a * nz[c] + loc_b * w
                px[b, i] = x[b, i] + faults.bias_x + faults.sigma_xy * nz[0]
                py[b, i] = y[b, i] + faults.bias_y + faults.sigma_xy * nz[1]
                pth[b, i] = wrap_to_pi(th[b, i] + faults.bias_theta + faults.sigma_theta * nz[2])
        # 1 sense: oracle ellipses (ids = indices), or the tracks of the fleet's scans
        width = avoid.free_width[b]
        if scanning and k % scan_every == 0:
            width = sense_member(
                b, k, x, y, th, scan, perceiving, aparams.corridor, aparams.corridor_lookahead,
                aparams.corridor_probe, lid, sto, noise[b], j_scan, width,
            )  # fmt: skip
            if lid.status[b] != 0:
                return  # the status array reports it (the run starts again with more room)
            j_scan += 1
            if perceiving:
                n_obs = sto.meta[b, 0]
        if scan_log > 0 and k_global % scan_log == 0:
            if not perceiving:
                fleet_scan_member(b, x, y, th, scan, lid)
            q = k_global // scan_log
            for i in range(n):
                rpose[q, b, i, 0], rpose[q, b, i, 1], rpose[q, b, i, 2] = x[b, i], y[b, i], th[b, i]
                for r in range(rscan.shape[3]):
                    rscan[q, b, i, r] = lid.ranges[b, i, r]
        # 2 behaviour: corridor trigger and scheduled switches, then the leader's selection
        ref = motion_state(track, t)
        if params.path_target:
            r = refs[b, kc]
            ref = TargetState(r[0], r[1], r[2], r[3], r[4])
        narrow = -1
        if aparams.corridor:
            narrow = corridor_member(b, width, x, y, th, fs.shape[b], avoid, aparams)
        nodes = shape_nodes
        due = t + SWITCH_TIME_TOL >= next_t
        assigned = params.optimal_assignment and (due or narrow >= 0)
        if assigned:  # once per step: the poses do not change before the selection's switch
            nodes = assigned_nodes(b, px, py, pth, shape_nodes)
        if due:
            scheduled_member(b, t, switch_times, switch_to, nodes, k_r, params.smooth_l, fs)
            next_t = next_switch_time(b, switch_times, fs)
        if narrow >= 0:
            apply_switch(b, narrow, t, nodes, k_r, params.smooth_l, fs)
        if aparams.enabled:
            req = select_member(
                b, ref.x, ref.y, px, py, obs, obs_ids, n_obs, fs.l, fs.shape[b], avoid.active,
                avoid.m, cycle, avoid.obstacle, avoid.alpha, avoid.return_pending,
                avoid.obstacle_id, aparams.during, aparams.after, aparams.margin,
                aparams.formation_margin, aparams.detect_range, dist[0], dist[1],
                r_turn[0], avoid.activation_point,
                side_band,
            )  # fmt: skip
            if req >= 0:
                if params.optimal_assignment and not assigned:
                    nodes = assigned_nodes(b, px, py, pth, shape_nodes)
                apply_switch(b, req, t, nodes, k_r, params.smooth_l, fs)
        # 3 leader set-point
        on = avoid.active[b]
        sample = -1
        if monitoring:
            sample = sample_index(k, mparams.d_at_k)
            shape_prev, mode_prev, window_t, n_windows, n_events, avoid_s = tally_member(
                k, t, dt, fs.shape[b], 1 if on else 0, goal_d, settle, vt, event_t,
                event_on, shape_prev, mode_prev, window_t, n_windows, n_events, avoid_s,
                mparams,
            )  # fmt: skip
        tx, ty, tth, tv, tc = ref.x, ref.y, ref.theta, ref.v, ref.c
        if on:
            tx, ty = px[b, 0], py[b, 0]
            tth, tc = cycle_target(
                tx, ty, cycle[b, 0], cycle[b, 1], cycle[b, 2], cycle[b, 3], cycle[b, 4],
                avoid.m[b], aparams.mu0, aparams.literal, aparams.curvature_feedforward,
            )  # fmt: skip
            tv = aparams.speed_factor * params.v_max_vehicle[b]
        # 4 leader law
        ctrl, lim = _vehicle(ctrl_all, lim_all, b, 0)
        err = tracking_errors(px[b, 0], py[b, 0], pth[b, 0], tx, ty, tth, ctrl.xi)
        goal_d[0] = norm(ref.x - x[b, 0], ref.y - y[b, 0])  # to its own goal
        law = target_reaching_law(err, tv, tc, ctrl, lim)
        # (each guard below only skips a call that would change nothing: the interpreted
        # engine pays for every call into a compiled stage)
        own = True  # the vehicle's own law drives it (no direct external command)
        if commanding and not (np.isnan(command[0, 0]) or np.isnan(command[0, 1])):
            law = external_command(law, command[0, 0], command[0, 1], params.command_mode, lim)
            own = not direct_mode
        lead_gamma = law.gamma
        if own and safety.reverse_turn and (avoid.turning[b, 0] or law.v_raw < lim.v_min):
            lead_gamma, avoid.turning[b, 0] = forward_steering(
                lead_gamma,
                law.v_raw,
                err,
                tv,
                lim,
                avoid.turning[b, 0],
                stop_rule.d_pass[b, 0] if near_pass else 0.0,
            )
        g_prev = gam[b, 0]
        if lag_g and not np.isnan(cmd[b, 0, 1]):  # the limits shape the commands
            g_prev = cmd[b, 0, 1]
        if lim.gamma_rate < np.inf:
            lead_gamma = rate_limit_steering(lead_gamma, g_prev, lim, dt)
        cmd[b, 0, 1] = lead_gamma
        lead_gamma = actuator_response(gam[b, 0], lead_gamma, faults.lag_gamma, lag_g)
        # 5 penalty from the positions at t; leader's final command
        yielding = safety.deadlock != DEADLOCK_NONE
        backing_off = params.penalty_enabled and safety.deadlock == DEADLOCK_BACK_OFF
        side_stepping = params.penalty_enabled and (
            safety.deadlock == DEADLOCK_SIDE_STEP or backing_off
        )
        if params.penalty_enabled and yielding:
            fleet_ahead_into(pxb, pyb, pthb, r_space, r_ext_space, psi, nearest)
            if side_stepping:
                fleet_side_steps_into(pxb, pyb, pthb, r_space, r_ext_space, side)
        elif params.penalty_enabled:
            fleet_penalty_into(
                pxb, pyb, pthb, r_space, r_ext_space, params.combine, params.scope, psi, nearest,
                keys_b, order_b,
            )  # fmt: skip
        else:
            psi[:] = 1.0
            nearest[:] = np.inf
        if safety.braking:
            fleet_gaps_into(
                pxb, pyb, pthb, r_space, params.braking_reach + params.safety.spacing_margin,
                yielding, gap,
            )  # fmt: skip
        stop = stop_latch(
            stop_rule.enabled and own, ref.v == 0.0 and not on, stopped[b, 0], err,
            stop_rule.d_stop[b, 0], stop_rule.d_pass[b, 0],
        )  # fmt: skip
        u_prev = v[b, 0]
        if lag_v and not np.isnan(cmd[b, 0, 0]):
            u_prev = cmd[b, 0, 0]
        psi_l = psi[0] if own else 1.0
        v_l = postprocess_speed(law.v, u_prev, psi_l, stop, lim, dt, params.limit_first)
        if safety.braking:
            v_l = braking_cap(v_l, u_prev, gap[0], lim.a_max, dt)
        cmd[b, 0, 0] = v_l
        v_l = actuator_response(v[b, 0], v_l, faults.lag_v, lag_v)
        c_l = np.tan(lead_gamma) / lim.wheelbase
        c_l_rate = 0.0
        if k > 0 and params.beta_rate:
            c_l_rate = (c_l - np.tan(gam[b, 0]) / lim.wheelbase) / dt
        if monitoring:  # float()/bool(): the interpreted engine's kernels return 0-d arrays
            t_non_finite = tally_vehicle(
                0, k, t, dt, x[b, 0], y[b, 0], float(err.d), float(err.etheta), float(err.ey),
                float(lead_gamma), float(law.gamma_raw), float(v_l), float(law.v_raw), psi_l,
                bool(stop), True, lim.gamma_max, lim.v_min, lim.v_max, vt, d_at, mparams,
                t_non_finite, sample,
            )  # fmt: skip
        rec_now = every > 0 and k_global % every == 0
        s = k_global // every - s0 if every > 0 else 0
        if rec_now:
            _record(rf, s, b, 0, (x[b, 0], y[b, 0], th[b, 0], v_l, lead_gamma, law.v_raw,
                    law.gamma_raw, tx, ty, tth, tv, tc, err.ex, err.ey, err.etheta, err.d,
                    lyapunov(err, ctrl), psi_l, nearest[0], 0.0, fs.l[b, 0]))  # fmt: skip
            ri[0, s, b, 0] = 1 if on else 0
            rb[0, s, b, 0] = stop
            rb[1, s, b, 0] = True
            for j in range(5):
                rcyc[s, b, j] = cycle[b, j]
            rm[s, b] = avoid.m[b]
            for i in range(n):
                ri[1, s, b, i] = fs.shape[b]
        # 6-7 followers: SFR coordinates, virtual targets, laws, limits
        xl, yl, thl = px[b, 0], py[b, 0], pth[b, 0]
        vl, cl, cl_rate = v_l, c_l, c_l_rate
        stale = False
        if faults.link:  # the followers' newest leader state, extrapolated to t
            slot = k % ring.shape[0]
            ring[slot, 0], ring[slot, 1], ring[slot, 2], ring[slot, 3] = t, xl, yl, thl
            ring[slot, 4], ring[slot, 5], ring[slot, 6] = v_l, c_l, c_l_rate
            if k >= faults.delay_steps and (
                lost_draw.shape[1] == 0 or lost_draw[b, kc] >= faults.loss
            ):
                src = (k - faults.delay_steps) % ring.shape[0]
                for q in range(7):
                    last[q] = ring[src, q]
            age = t - last[0]
            stale = not age <= faults.max_age
            if not stale:
                xl, yl, thl = integrate_arc(
                    last[1], last[2], last[3], last[4], np.arctan(last[5]), 1.0, age
                )
                vl, cl, cl_rate = last[4], last[5], 0.0
        if safety.swap_nodes and not stale and not commanding:  # out of order: trade nodes
            swap_i, swap_j = swap_pair(
                b, fs, pxb, pyb, pthb, v[b], stopped[b], avoid.f_active[b],
                r_ext_space, xl, yl, thl,
            )  # fmt: skip
            if swap_i > 0:
                swap_member(b, swap_i, swap_j, fs)
                stopped[b, swap_i] = False  # both drive to their new nodes
                stopped[b, swap_j] = False
        if backing_off or safety.reverse_back:  # who may reverse at all
            free = free_all[b]
            free[0] = False  # the leader never does
            for i in range(1, n):
                free[i] = (
                    not stale
                    and not (
                        direct_mode and not (np.isnan(command[i, 0]) or np.isnan(command[i, 1]))
                    )
                    and (
                        (
                            not avoid.f_active[b, i]
                            and far_from_obstacles(px[b, i], py[b, i], obs, n_obs, near_reach)
                        )
                        # near one or on its own cycle: straight back only (safety.deadlock:
                        # back_off), where that moves the footprint away from every one near
                        or (
                            backing_off
                            and backs_away(
                                spare, px[b, i], py[b, i], pth[b, i], mparams.length,
                                mparams.width, mparams.rear_overhang, obs, n_obs, near_reach,
                            )
                        )
                    )
                )  # fmt: skip
        if backing_off:  # who backs off (poses and speeds at t)
            fleet_back_offs_into(
                pxb, pyb, pthb, v[b], stopped[b], free_all[b], r_ext_space,
                params.braking_reach + params.safety.spacing_margin, avoid.backing[b], want_all[b],
            )  # fmt: skip
        for i in range(1, n):
            elapsed = t - fs.t_switch[b, 0]
            h, h_dot, li = fs.h_new[b, i], 0.0, fs.l[b, i]  # at its node: no transient
            if fs.e_h[b, i] < 0.0:  # (Eqs. 20-21 give exactly these then: no exp needed)
                h, h_dot = sfr_longitudinal(fs.h_new[b, i], fs.e_h[b, i], k_r, elapsed)
            if fs.e_l[b, i] != 0.0:
                li, _ = sfr_lateral(fs.l[b, i], fs.e_l[b, i], k_r, elapsed)
            node = virtual_targets(xl, yl, thl, vl, cl, cl_rate, h, li)
            node_v = node.v
            if params.h_dot_in_speed:
                node_v = node_speed_sfr(vl, h, li, cl, h_dot)
            ctrl, lim = _vehicle(ctrl_all, lim_all, b, i)
            ftx, fty, ftth, ftv, ftc = node.x, node.y, node.theta, node_v, node.c
            f_on = False
            was_cycling = avoid.f_active[b, i]  # on its own cycle at the start of the step
            if following:  # its own limit cycle while its way to the node is blocked
                look = safety.follower_lookahead
                reach = look + v[b, i] * v[b, i] / (2.0 * lim.a_max)  # braking, then look
                f_on = follower_member(
                    b, i, px[b, i], py[b, i], node.x + look * np.cos(node.theta),
                    node.y + look * np.sin(node.theta), px[b, i] + reach * np.cos(pth[b, i]),
                    py[b, i] + reach * np.sin(pth[b, i]), obs, obs_ids, n_obs, avoid,
                    aparams.margin, 0.0, aparams.detect_range, dist[0], dist[1],
                    side_band,
                )  # fmt: skip
                if f_on:
                    fc = avoid.f_cycle[b, i]
                    grow = 0.0
                    if r_turn[i] > 0.0:
                        grow = follower_growth(
                            b, i, avoid, obs, obs_ids, n_obs, r_turn[i], aparams.margin
                        )
                    ftx, fty = px[b, i], py[b, i]
                    ftth, ftc = cycle_target(
                        ftx, fty, fc[0], fc[1], fc[2] + grow, fc[3] + grow, fc[4],
                        avoid.f_m[b, i], aparams.mu0, aparams.literal,
                        aparams.curvature_feedforward,
                    )  # fmt: skip
                    ftv = aparams.speed_factor * params.v_max_vehicle[b]
            err = tracking_errors(px[b, i], py[b, i], pth[b, i], ftx, fty, ftth, ctrl.xi)
            gx_i, gy_i = node.x, node.y  # the monitor's node: from the true leader state
            if faults.localization or faults.link:
                true_node = virtual_targets(x[b, 0], y[b, 0], th[b, 0], v_l, c_l, c_l_rate, h, li)
                gx_i, gy_i = true_node.x, true_node.y
            goal_d[i] = norm(gx_i - x[b, i], gy_i - y[b, i])  # to its node
            law = target_reaching_law(err, ftv, ftc, ctrl, lim)
            own = True
            if commanding and not (np.isnan(command[i, 0]) or np.isnan(command[i, 1])):
                law = external_command(law, command[i, 0], command[i, 1], params.command_mode, lim)
                own = not direct_mode
            gamma_i = law.gamma
            # safety.reverse: back: onto a node just behind it, on the law's own steering
            # for that motion, when nothing is behind it (R_ext for vehicles at rest)
            reverses = (
                safety.reverse_back
                and free_all[b, i]
                and not f_on
                and not was_cycling
                and law.v_raw < 0.0
                and err.ex < 0.0
                and far_from_obstacles(px[b, i], py[b, i], obs, n_obs, near_reach)
                and err.d < 2.0 * lim.wheelbase / np.tan(lim.gamma_max)
                and rear_clear(pxb, pyb, pthb, v[b], stopped[b],
                               params.braking_reach + params.safety.spacing_margin,
                               r_ext_space, i)
            )  # fmt: skip
            if reverses:
                avoid.turning[b, i] = False
            elif own and safety.reverse_turn and (avoid.turning[b, i] or law.v_raw < lim.v_min):
                gamma_i, avoid.turning[b, i] = forward_steering(
                    gamma_i,
                    law.v_raw,
                    err,
                    ftv,
                    lim,
                    avoid.turning[b, i],
                    stop_rule.d_pass[b, i] if near_pass else 0.0,
                )
            # out of a mutual wait: a side-step while both move, a back-off once they
            # stand (straight back); an obstacle either could reach comes first (for the
            # back-off, `free` above checked it, the vehicle's own law and the link)
            backs = backing_off and avoid.backing[b, i]
            steps_aside = (
                side_stepping
                and own
                and not f_on
                and side[i] != 0.0
                and not backs
                and not reverses
                and far_from_obstacles(px[b, i], py[b, i], obs, n_obs, near_reach)
            )
            if backs:
                gamma_i = 0.0
            if steps_aside:
                gamma_i = side_step_steering(gamma_i, side[i], lim.gamma_max)
            g_prev = gam[b, i]
            if lag_g and not np.isnan(cmd[b, i, 1]):
                g_prev = cmd[b, i, 1]
            if lim.gamma_rate < np.inf:
                gamma_i = rate_limit_steering(gamma_i, g_prev, lim, dt)
            if stale:  # no recent leader state: hold the steering
                gamma_i = g_prev
            cmd[b, i, 1] = gamma_i
            gamma_i = actuator_response(gam[b, i], gamma_i, faults.lag_gamma, lag_g)
            stop_i = stop_latch(
                stop_rule.enabled and own, node_v == 0.0 and not f_on, stopped[b, i], err,
                stop_rule.d_stop[b, i],
                stop_rule.d_pass[b, i],
            ) and not backs  # fmt: skip
            u_prev = v[b, i]
            if lag_v and not np.isnan(cmd[b, i, 0]):
                u_prev = cmd[b, i, 0]
            psi_i = psi[i] if own else 1.0
            v_i = postprocess_speed(law.v, u_prev, psi_i, stop_i, lim, dt, params.limit_first)
            if safety.braking:
                v_i = braking_cap(v_i, u_prev, gap[i], lim.a_max, dt)
            if stale:  # and stop, braking at a_max
                v_i = brake_to_stop(u_prev, lim.a_max * dt)
            if backs:
                v_i = max(u_prev - lim.a_max * dt, -safety.back_off_speed)
            elif reverses and not stop_i:
                v_i = max(law.v_raw, -safety.back_off_speed, u_prev - lim.a_max * dt)
            cmd[b, i, 0] = v_i
            v_i = actuator_response(v[b, i], v_i, faults.lag_v, lag_v)
            if monitoring:
                t_non_finite = tally_vehicle(
                    i, k, t, dt, x[b, i], y[b, i], float(err.d), float(err.etheta),
                    float(err.ey), float(gamma_i), float(law.gamma_raw), float(v_i),
                    float(law.v_raw), psi_i, bool(stop_i), bool(node.feasible), lim.gamma_max,
                    lim.v_min, lim.v_max, vt, d_at, mparams, t_non_finite, sample,
                )  # fmt: skip
            if rec_now:
                _record(rf, s, b, i, (x[b, i], y[b, i], th[b, i], v_i, gamma_i, law.v_raw,
                        law.gamma_raw, ftx, fty, ftth, ftv, ftc, err.ex,
                        err.ey, err.etheta, err.d, lyapunov(err, ctrl), psi_i, nearest[i], h,
                        li))  # fmt: skip
                ri[0, s, b, i] = 1 if f_on else 0
                rb[0, s, b, i] = stop_i
                rb[1, s, b, i] = node.feasible
            # 8 integrate (followers first: their virtual targets used the leader at t)
            x[b, i], y[b, i], th[b, i] = integrate_arc(
                x[b, i], y[b, i], th[b, i], v_i, gamma_i, lim.wheelbase, dt
            )
            v[b, i], gam[b, i], stopped[b, i] = v_i, gamma_i, stop_i
        x[b, 0], y[b, 0], th[b, 0] = integrate_arc(
            x[b, 0], y[b, 0], th[b, 0], v_l, lead_gamma, lim_all.wheelbase[b, 0], dt
        )
        v[b, 0], gam[b, 0], stopped[b, 0] = v_l, lead_gamma, stop
        # 9 monitor: progress, settling, deadlock, non-finite values
        if monitoring:
            t_non_finite, t_deadlock, deadlock_s = monitor_progress(
                t, dt, xb, yb, thb, v[b], gam[b], goal_d, travelled, progress_x, progress_y,
                progress_t, stalled_s, settled, settled_t, t_non_finite, t_deadlock, deadlock_s,
                mparams,
            )  # fmt: skip
    if monitoring and params.flush_each_call:  # the smallest clearances of the waiting poses
        monitor_block(
            n, enclosing, rot, n_world, prim, ellipses_w, edges_w, min_clearance, min_fp, near_t,
            near_k, pc_dir, fp_dir, spare, block, mparams,
        )  # fmt: skip
    _store_sums(b, stats, t_collision, below_r_int_s, below_margin_s, min_pair_margin,
                t_non_finite, t_deadlock, deadlock_s)  # fmt: skip
    _store_tally(b, stats, shape_prev, mode_prev, window_t, n_windows, n_events, avoid_s)


@jit(inline=True)
def _store_tally(
    b: int, stats: RunStats, shape_prev: int, mode_prev: int, window_t: float, n_windows: int,
    n_events: int, avoid_s: float,
) -> None:  # fmt: skip
    """Member ``b``'s scalar metric fields back into the record after its steps."""
    stats.shape_prev[b], stats.mode_prev[b] = shape_prev, mode_prev
    stats.window_t[b], stats.n_windows[b] = window_t, n_windows
    stats.n_events[b], stats.avoid_s[b] = n_events, avoid_s


@jit(inline=True)
def _store_sums(
    b: int, stats: RunStats, t_collision: float, below_r_int_s: float, below_margin_s: float,
    min_pair_margin: float, t_non_finite: float, t_deadlock: float, deadlock_s: float,
) -> None:  # fmt: skip
    """Member ``b``'s scalar monitor fields back into the record after its steps."""
    stats.t_collision[b], stats.below_r_int_s[b] = t_collision, below_r_int_s
    stats.below_margin_s[b], stats.min_pair_margin[b] = below_margin_s, min_pair_margin
    stats.t_non_finite[b], stats.t_deadlock[b], stats.deadlock_s[b] = (
        t_non_finite,
        t_deadlock,
        deadlock_s,
    )


@jit(inline=True)
def _record(rf: np.ndarray, s: int, b: int, i: int, vals: tuple[float, ...]) -> None:
    """One vehicle's float fields of a ``StepRecord`` (``FLOAT_FIELDS``)."""
    (rf[0, s, b, i], rf[1, s, b, i], rf[2, s, b, i], rf[3, s, b, i], rf[4, s, b, i],
     rf[5, s, b, i], rf[6, s, b, i], rf[7, s, b, i], rf[8, s, b, i], rf[9, s, b, i],
     rf[10, s, b, i], rf[11, s, b, i], rf[12, s, b, i], rf[13, s, b, i], rf[14, s, b, i],
     rf[15, s, b, i], rf[16, s, b, i], rf[17, s, b, i], rf[18, s, b, i], rf[19, s, b, i],
     rf[20, s, b, i]) = vals  # fmt: skip


@jit(nrt=False)
def run_members(
    first: int, stride: int, k0: int, k1: int, every: int, s0: int, batch: Arrays, rec: Arrays
) -> None:
    """Steps ``k0 … k1 − 1`` of members ``first, first + stride, …`` (compiled; one after another).

    ``batch``: the packed arrays and records in the order of :data:`BATCH_FIELDS`.
    ``every = 0`` records nothing; otherwise step ``k`` is recorded at sample
    ``k // every − s0`` when ``k % every == 0``.  Compiled without the GIL: the driver
    (:func:`formnav.sim.engine.run_steps`) runs one call per core in threads.
    """
    for b in range(first, batch[0][0].shape[0], stride):
        _member_steps(b, k0, k1, every, s0, batch, rec)
