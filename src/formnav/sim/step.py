"""The one place where the per-step pipeline is composed.

``step`` advances every vehicle of every batch member by one control period,
in the order of SPEC §9 (leader at index 0, followers after it):

1. sense — the obstacles each fleet perceives (oracle ellipses, or LIDAR scans
   segmented into tracked ellipses);
2. behaviour — the leader's hierarchical action selection (target reaching or
   limit-cycle avoidance, SPEC §6.3); scheduled and obstacle-driven formation
   switches start a reconfiguration (SFR, SPEC §6.6);
3. leader set-point — its goal or reference at ``t``, or the limit cycle's
   orientation-only target (Eqs. (6)-(11), SPEC §6.4);
4. leader law — Eqs. (2)-(5), (12)-(14);
5. penalty — ψ of every vehicle from the positions at ``t`` (Eqs. (22)-(23));
   the leader's final command: ψ, then acceleration limit, then stop rule;
6. formation set-points — SFR coordinates ``h_i(t), l_i(t)`` (Eqs. (20)-(21))
   and the virtual targets (Eqs. (15)-(19)) from the leader's pose and *final*
   command;
7. follower laws on their virtual targets; ψ; acceleration limit; stop rule;
8. integrate Eq. (1) over ``dt`` and record a :class:`StepRecord`.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from formnav._typing import BoolArray, FloatArray, IntArray
from formnav.behaviour.selection import corridor_update, cycle_setpoint, select
from formnav.behaviour.switching import (
    FormationState,
    apply_switch,
    scheduled_member,
    switch_due,
)
from formnav.model.control import (
    LawOutput,
    TrackingErrors,
    lyapunov,
    stop_latch,
    target_reaching_law,
    tracking_errors,
)
from formnav.model.formation import node_speed_sfr, sfr_longitudinal, virtual_targets
from formnav.model.penalty import inter_vehicle_penalty
from formnav.model.shapes import optimal_assignment
from formnav.model.targets import target_state
from formnav.model.vehicle import integrate_arc, postprocess_speed
from formnav.sensing.lidar import ScanParams
from formnav.sensing.perception import TrackStore
from formnav.sensing.stage import (
    TrackStoreFull,
    capacity,
    copy_stores,
    scan_buffers,
    scan_noise,
    sense_member,
)
from formnav.sim.records import FleetState, Mode, StepRecord
from formnav.sim.state import Part, Setup


def reconfigure(
    fstate: FormationState,
    state: FleetState,
    setup: Setup,
    requests: IntArray | None = None,
    scheduled: bool = True,
) -> FormationState:
    """Apply the switches due at ``state.t`` (SFR, Eqs. (20)-(21)).

    Scheduled switches (``formation.switches``, :func:`scheduled_member`) come
    first, then the requests of the behaviour stage (``requests[b]``: shape index,
    or −1); ``scheduled=False`` applies the requests only.  Node labels are kept
    unless ``formation.assignment`` is ``optimal``: then every shape's followers
    are relabelled for minimum total squared distance between the followers, in
    the leader frame, and the new nodes (numpy engine only).
    """
    t = state.t
    b_size = fstate.shape.shape[0]
    wanted = requests if requests is not None else np.full(b_size, -1)
    due = [
        (scheduled and switch_due(b, t, setup.switch_times, fstate)) or wanted[b] >= 0
        for b in range(b_size)
    ]
    if not any(due):
        return fstate
    fs = fstate.copy()
    for b in map(int, np.flatnonzero(due)):
        nodes = _assigned_nodes(b, state, setup) if setup.optimal_assignment else setup.shape_nodes
        k_r = float(setup.k_r[b, 0])
        if scheduled:
            scheduled_member(b, t, setup.switch_times, setup.switch_to, nodes, k_r, fs)
        if wanted[b] >= 0:
            apply_switch(b, int(wanted[b]), t, nodes, k_r, fs)
    return fs


def _assigned_nodes(b: int, state: FleetState, setup: Setup) -> FloatArray:
    """``setup.shape_nodes`` with member ``b``'s followers optimally assigned in every shape."""
    nodes = setup.shape_nodes.copy()
    if nodes.shape[2] <= 2:
        return nodes
    c, s = np.cos(state.theta[b, 0]), np.sin(state.theta[b, 0])
    dx, dy = state.x[b, 1:] - state.x[b, 0], state.y[b, 1:] - state.y[b, 0]
    local = np.column_stack((c * dx + s * dy, -s * dx + c * dy))
    for to in range(nodes.shape[1]):
        followers = nodes[b, to, 1:]
        nodes[b, to, 1:] = followers[optimal_assignment(local, followers)]
    return nodes


def _law(
    state: FleetState,
    cols: slice,
    target: tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray],
    part: Part,
) -> tuple[TrackingErrors, LawOutput]:
    """Errors and the target-reaching law of the vehicles in columns ``cols``."""
    tx, ty, ttheta, tv, tc = target
    err = tracking_errors(
        state.x[:, cols], state.y[:, cols], state.theta[:, cols], tx, ty, ttheta, part.control.xi
    )
    return err, target_reaching_law(err, tv, tc, part.control, part.limits)


def _final_speed(
    law: LawOutput,
    err: TrackingErrors,
    target_static: BoolArray,
    state: FleetState,
    cols: slice,
    psi: FloatArray,
    part: Part,
    dt: float,
) -> tuple[FloatArray, BoolArray]:
    """ψ, acceleration limit and stop rule (latched while the target stays static)."""
    stop = part.stop
    stopped = stop_latch(
        stop.enabled, target_static, state.stopped[:, cols], err, stop.d_stop, stop.d_pass
    )
    v = postprocess_speed(law.v, state.v[:, cols], psi[:, cols], stopped, part.limits, dt)
    return v, stopped


def step(state: FleetState, setup: Setup) -> tuple[FleetState, StepRecord]:
    """Advance B runs × N vehicles by one control period ``setup.dt``.

    Parameters
    ----------
    state : FleetState
        State at ``t``.
    setup : Setup
        Constant inputs of the batch.

    Returns
    -------
    tuple
        ``(state at t + dt, StepRecord of the step)``.
    """
    lead, foll = slice(0, 1), slice(1, None)
    wheelbase = setup.wheelbase
    # 1 sense: the obstacles each fleet perceives
    store, obstacles, obstacle_ids, width = sense(state, setup)
    # 2 behaviour: corridor trigger, then the leader's action selection on its goal (with
    #   the shape the corridor asked for), each switch through the SFR mechanism
    ref = target_state(setup.tracks, state.t, setup.paths)
    avoid, narrow = corridor_update(
        state.avoid,
        state.x,
        state.y,
        state.theta,
        width,
        state.formation.shape,
        setup.avoid,
    )
    fstate = reconfigure(state.formation, state, setup, narrow)
    avoid, requests = select(
        avoid,
        state.x,
        state.y,
        ref.x[:, 0],
        ref.y[:, 0],
        obstacles,
        obstacle_ids,
        fstate.l,
        fstate.shape,
        setup.avoid,
    )
    fstate = reconfigure(fstate, state, setup, requests, scheduled=False)
    active = avoid.active[:, None]
    mode = np.zeros(state.shape, dtype=np.int64)
    mode[:, 0] = np.where(avoid.active, Mode.AVOID, Mode.TARGET)
    # 3 leader set-point: its reference, or the limit cycle's orientation-only target
    lead_target = (ref.x, ref.y, ref.theta, ref.v, ref.c)
    if setup.avoid.enabled and avoid.active.any():
        theta_d, v_avoid, c_avoid = cycle_setpoint(
            state.x[:, lead], state.y[:, lead], setup.v_max_vehicle, avoid, setup.avoid
        )
        lead_target = (
            np.where(active, state.x[:, lead], ref.x),
            np.where(active, state.y[:, lead], ref.y),
            np.where(active, theta_d, ref.theta),
            np.where(active, v_avoid, ref.v),
            np.where(active, c_avoid, ref.c),
        )
    # 4 leader law
    err_l, law_l = _law(state, lead, lead_target, setup.lead)
    # 5 penalty from the positions at t; leader's final command
    if setup.penalty_enabled:
        psi, nearest = inter_vehicle_penalty(
            state.x, state.y, state.theta, setup.r_int, setup.r_ext, setup.combine, setup.scope
        )
    else:
        psi, nearest = np.ones(state.shape), np.full(state.shape, np.inf)
    v_l, stop_l = _final_speed(
        law_l, err_l, (ref.v == 0.0) & ~active, state, lead, psi, setup.lead, setup.dt
    )
    c_l = np.tan(law_l.gamma) / wheelbase[:, lead]
    c_l_prev = np.tan(state.gamma[:, lead]) / wheelbase[:, lead]
    c_l_rate = (c_l - c_l_prev) / setup.dt if (state.k > 0 and setup.beta_rate) else 0.0 * c_l
    # 6 formation set-points: SFR coordinates and virtual targets from the final leader command
    h, h_dot = sfr_longitudinal(fstate.h_new, fstate.e_h, setup.k_r, state.t - fstate.t_switch)
    nodes = virtual_targets(
        state.x[:, lead],
        state.y[:, lead],
        state.theta[:, lead],
        v_l,
        c_l,
        c_l_rate,
        h[:, foll],
        fstate.l[:, foll],
    )
    node_v = nodes.v
    if setup.h_dot_in_speed:
        l_f = fstate.l[:, foll]
        node_v = node_speed_sfr(v_l, h[:, foll], l_f, c_l, h_dot[:, foll])
    # 7 follower laws, ψ, limits
    err_f, law_f = _law(state, foll, (nodes.x, nodes.y, nodes.theta, node_v, nodes.c), setup.foll)
    v_f, stop_f = _final_speed(law_f, err_f, node_v == 0.0, state, foll, psi, setup.foll, setup.dt)
    # 8 integrate and record
    v = np.concatenate((v_l, v_f), axis=1)
    gamma = np.concatenate((law_l.gamma, law_f.gamma), axis=1)
    x, y, theta = integrate_arc(state.x, state.y, state.theta, v, gamma, wheelbase, setup.dt)
    stopped = np.concatenate((stop_l, stop_f), axis=1)
    new = replace(
        state,
        t=(state.k + 1) * setup.dt,
        k=state.k + 1,
        x=x,
        y=y,
        theta=theta,
        v=v,
        gamma=gamma,
        stopped=stopped,
        formation=fstate,
        avoid=avoid,
        store=store,
    )

    def both(a: FloatArray, b: FloatArray) -> FloatArray:
        return np.concatenate((a, b), axis=1)

    err = TrackingErrors(*(both(a, b) for a, b in zip(err_l, err_f, strict=True)))
    ctrl = setup.control
    rec = StepRecord(
        x=state.x,
        y=state.y,
        theta=state.theta,
        v=v,
        gamma=gamma,
        v_raw=both(law_l.v_raw, law_f.v_raw),
        gamma_raw=both(law_l.gamma_raw, law_f.gamma_raw),
        mode=mode,
        target_x=both(lead_target[0], nodes.x),
        target_y=both(lead_target[1], nodes.y),
        target_theta=both(lead_target[2], nodes.theta),
        target_v=both(lead_target[3], node_v),
        target_c=both(lead_target[4], nodes.c),
        ex=err.ex,
        ey=err.ey,
        etheta=err.etheta,
        d=err.d,
        lyapunov=lyapunov(err, ctrl),
        psi=psi,
        nearest=nearest,
        stopped=stopped,
        h=h,
        l=fstate.l,
        feasible=np.concatenate((np.ones(v_l.shape, dtype=bool), nodes.feasible), axis=1),
        shape=np.broadcast_to(fstate.shape[:, None], state.shape),
        cycle=avoid.cycle,
        m=avoid.m,
    )
    return new, rec


def sense(
    state: FleetState, setup: Setup
) -> tuple[TrackStore, list[FloatArray], list[IntArray], FloatArray]:
    """Pipeline stage 1: :func:`formnav.sensing.stage.sense_member` for every member.

    Returns the fleets' track stores, the obstacle ellipses and their ids for each
    member, and the free width ahead of each leader (corridor trigger; the last
    measurement between scans).  ``oracle``: the true enclosing ellipses and a leader
    scan of the static world.  ``lidar``: a scan by every vehicle every
    ``lidar.scan_every`` steps feeds the fleet's tracks; between scans the tracks hold.
    The noise is drawn from each member's generator as the compiled engine draws it.

    Raises
    ------
    TrackStoreFull
        A fleet saw more tracks than its store holds (:func:`formnav.sim.run.simulate_batch`
        runs again with twice the capacity).
    """
    av, lidar = setup.avoid, setup.lidar
    width = state.avoid.free_width.copy()
    store = state.store
    if (setup.perception_lidar or av.corridor) and state.k % lidar.spec.scan_every == 0:
        store = copy_stores(store)
        b_size, n = state.shape
        buf = scan_buffers(setup.worlds, lidar.beams, n, setup.perception_lidar, av.corridor)
        scan = ScanParams.of(lidar.spec, lidar.perception, lidar.vehicle)
        noisy = setup.perception_lidar and (scan.noise_sigma > 0.0 or scan.dropout > 0.0)
        draws = np.zeros((1, 2, 0, lidar.beams.shape[0]))
        for b in range(b_size):
            if noisy:
                draws = scan_noise(setup.rngs[b], n, lidar.beams.shape[0])[None]
            width[b] = sense_member(
                b, state.k, state.x, state.y, state.theta, scan, setup.perception_lidar,
                av.corridor, av.corridor_lookahead, av.corridor_probe, buf, store, draws, 0,
                float(width[b]),
            )  # fmt: skip
            if buf.status[b]:
                raise TrackStoreFull(capacity(store))
    if not setup.perception_lidar:
        ids = [np.arange(w.enclosing.shape[0]) for w in setup.worlds]
        return store, [w.enclosing for w in setup.worlds], ids, width
    count = store.meta[:, 0]
    ellipses = [store.ellipses[b, : count[b]] for b in range(count.shape[0])]
    return store, ellipses, [store.ids[b, : count[b]] for b in range(count.shape[0])], width
