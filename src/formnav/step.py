"""The one place where the per-step pipeline is composed.

``step`` advances every vehicle of every batch member by one control period,
in the order of SPEC §9:

1. formation set-points — each vehicle's target at ``t`` (here the leader's
   reference motion; the formation nodes of Eqs. (15)-(19) join this stage);
2. behaviour selection — the ``mode`` of each vehicle (target reaching);
3. control law — Eqs. (2)-(5), (12)-(14);
4. penalty — the velocity factor ψ of Eqs. (22)-(23) (1 for a lone vehicle);
5. limits — penalty factor, then acceleration limit, then stop rule (SPEC §4.6);
6. integrate — Eq. (1) over ``dt``;
7. record — a :class:`StepRecord` of what was sensed, decided and applied.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from formnav._typing import BoolArray, FloatArray, IntArray
from formnav.control import lyapunov, stop_triggered, target_reaching_law, tracking_errors
from formnav.state import FleetState, Setup
from formnav.targets import TargetState, target_state
from formnav.vehicle import integrate_arc, postprocess_speed


class Mode(IntEnum):
    """Behaviour of a vehicle, stored as codes in ``(B, N)`` arrays."""

    TARGET = 0
    AVOID = 1


@dataclass(frozen=True, slots=True)
class StepRecord:
    """What happened during one step; every field is a ``(B, N)`` array.

    The pose is the state at the start of the step ``t``; ``v`` and ``gamma`` are
    the commands applied over ``[t, t + dt]``, after every limit.
    """

    x: FloatArray
    y: FloatArray
    theta: FloatArray
    v: FloatArray
    gamma: FloatArray
    v_raw: FloatArray
    gamma_raw: FloatArray
    mode: IntArray
    target_x: FloatArray
    target_y: FloatArray
    target_theta: FloatArray
    target_v: FloatArray
    target_c: FloatArray
    ex: FloatArray
    ey: FloatArray
    etheta: FloatArray
    d: FloatArray
    lyapunov: FloatArray
    psi: FloatArray
    stopped: BoolArray


def setpoints(state: FleetState, setup: Setup) -> TargetState:
    """Targets of every vehicle at ``state.t`` (pipeline stage 1)."""
    return target_state(setup.tracks, state.t)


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
    lim, ctrl = setup.limits, setup.control
    # 1 formation set-points
    tgt = setpoints(state, setup)
    # 2 behaviour selection: obstacle avoidance is not part of this pipeline yet
    mode = np.full(state.shape, Mode.TARGET, dtype=np.int64)
    # 3 control law
    err = tracking_errors(state.x, state.y, state.theta, tgt.x, tgt.y, tgt.theta, ctrl.xi)
    law = target_reaching_law(err, tgt.v, tgt.c, ctrl, lim)
    # 4 penalty factor: ψ = 1 while no other vehicle is near
    psi = np.ones(state.shape)
    # 5 limits: ψ, then acceleration, then stop rule (latched) for static targets
    stopped = state.stopped
    if setup.stop.enabled:
        trigger = stop_triggered(err, setup.stop.d_stop, setup.stop.d_pass)
        stopped = stopped | (setup.static_mask & trigger)
    v = postprocess_speed(law.v, state.v, psi, stopped, lim, setup.dt)
    gamma = law.gamma
    # 6 integrate Eq. (1)
    x, y, theta = integrate_arc(state.x, state.y, state.theta, v, gamma, lim.wheelbase, setup.dt)
    new = FleetState(
        t=(state.k + 1) * setup.dt,
        k=state.k + 1,
        x=x,
        y=y,
        theta=theta,
        v=v,
        gamma=gamma,
        stopped=stopped,
    )
    # 7 record
    rec = StepRecord(
        x=state.x,
        y=state.y,
        theta=state.theta,
        v=v,
        gamma=gamma,
        v_raw=law.v_raw,
        gamma_raw=law.gamma_raw,
        mode=mode,
        target_x=tgt.x,
        target_y=tgt.y,
        target_theta=tgt.theta,
        target_v=tgt.v,
        target_c=tgt.c,
        ex=err.ex,
        ey=err.ey,
        etheta=err.etheta,
        d=err.d,
        lyapunov=lyapunov(err, ctrl),
        psi=psi,
        stopped=stopped,
    )
    return new, rec
