"""Driving the compiled engine: pack a batch into arrays, run the loop in chunks, unpack.

:func:`unsupported` says which features of a set-up the compiled engine does
not run (the readable engine runs everything); :func:`simulate_compiled` runs
a batch and returns the same :class:`~formnav.log.RunLog` as the numpy loop.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np

from formnav.config import ScenarioConfig
from formnav.fast import engine as fe
from formnav.log import RECORD_FIELDS, RunLog
from formnav.penalty import SCOPE_FRONT
from formnav.state import FleetState, FormationState, Setup
from formnav.targets import PATH

#: Smallest batch run with members in parallel (below, thread start-up costs more).
PARALLEL_MIN_BATCH = 8
#: Steps per compiled call: progress and callbacks are reported between chunks.
CHUNK_STEPS = 2000


def unsupported(setup: Setup) -> list[str]:
    """Features of ``setup`` the compiled engine does not run, as ``key: reason`` lines."""
    out = []
    if np.any(np.asarray(setup.tracks.kind) == PATH):
        out.append("fleet.leader.target.kind: path targets run on the numpy engine only")
    if setup.optimal_assignment:
        out.append("formation.assignment: optimal assignment runs on the numpy engine only")
    if setup.avoid.corridor:
        out.append("avoidance.corridor: the corridor trigger runs on the numpy engine only")
    if setup.perception_lidar:
        out.append("perception.mode: lidar perception runs on the numpy engine only")
    return out


def _full(value: Any, shape: tuple[int, int]) -> np.ndarray:
    return np.broadcast_to(np.asarray(value, dtype=np.float64), shape).astype(np.float64)


def pack(setup: Setup, state: FleetState) -> dict[str, Any]:
    """Plain arrays of a set-up and a state (copies: the engine mutates the state arrays)."""
    b_size, n = state.shape
    shape = (b_size, n)
    lim, ctrl, stop = setup.limits, setup.control, setup.stop
    cols = [None] * fe.NVP
    cols[fe.WB], cols[fe.VMIN], cols[fe.VMAX] = lim.wheelbase, lim.v_min, lim.v_max
    cols[fe.GMAX], cols[fe.AMAX] = lim.gamma_max, lim.a_max
    cols[fe.KD], cols[fe.KL], cols[fe.KO], cols[fe.KX] = ctrl.kd, ctrl.kl, ctrl.ko, ctrl.kx
    cols[fe.KRT], cols[fe.KTH], cols[fe.EPS] = ctrl.krt, ctrl.ktheta, ctrl.eps_s
    cols[fe.CMIN], cols[fe.XI] = ctrl.c_min, ctrl.xi
    cols[fe.DSTOP], cols[fe.DPASS], cols[fe.RINT] = stop.d_stop, stop.d_pass, setup.r_int
    vp = np.ascontiguousarray(np.stack([_full(c, shape) for c in cols], axis=-1))
    k_max = max([w.enclosing.shape[0] for w in setup.worlds] + [1])
    obstacles = np.zeros((b_size, k_max, 5))
    mp = np.zeros((b_size, fe.NMP))
    mp[:, fe.KR] = np.asarray(setup.k_r).reshape(b_size)
    mp[:, fe.VMAXV] = np.asarray(setup.v_max_vehicle).reshape(b_size)
    mp[:, fe.DURING] = setup.avoid.during
    mp[:, fe.AFTER] = setup.avoid.after
    for b, world in enumerate(setup.worlds):
        obstacles[b, : world.enclosing.shape[0]] = world.enclosing
        mp[b, fe.NOBS] = world.enclosing.shape[0]
    av = setup.avoid
    gp = np.zeros(fe.NGP)
    gp[fe.DT], gp[fe.CURV], gp[fe.STOP_ON] = setup.dt, ctrl.curvature_in_v, stop.enabled
    gp[fe.PEN_ON], gp[fe.COMBINE] = setup.penalty_enabled, setup.combine
    gp[fe.SCOPE], gp[fe.REXT] = setup.scope == SCOPE_FRONT, setup.r_ext
    gp[fe.HDOT], gp[fe.BRATE] = setup.h_dot_in_speed, setup.beta_rate
    gp[fe.AV_ON], gp[fe.MARGIN], gp[fe.FMARGIN] = av.enabled, av.margin, av.formation_margin
    gp[fe.LITERAL], gp[fe.MU0], gp[fe.SPEED_F] = av.literal, av.mu0, av.speed_factor
    gp[fe.CURV_FF], gp[fe.DETECT] = av.curvature_feedforward, av.detect_range
    tr = setup.tracks
    tg = np.stack(
        [np.asarray(f, dtype=np.float64).reshape(b_size) for f in tr], axis=-1
    )  # TargetTrack field order
    fst, avs = state.formation, state.avoid
    return {
        "st": (state.x.copy(), state.y.copy(), state.theta.copy(), state.v.copy(),
               state.gamma.copy(), state.stopped.copy()),
        "fs": (fst.h_new.copy(), fst.l.copy(), fst.e_h.copy(), fst.t_switch.reshape(b_size).copy(),
               fst.shape.copy(), fst.next_switch.copy(), fst.switches.copy()),
        "av": (avs.active.copy(), avs.m.copy(), avs.cycle.copy(), avs.obstacle.copy(),
               avs.alpha.copy(), avs.return_pending.copy(), avs.obstacle_id.copy()),
        "vp": vp, "mp": mp, "gp": gp, "tg": tg,
        "shape_nodes": np.ascontiguousarray(setup.shape_nodes, dtype=np.float64),
        "switch_times": np.ascontiguousarray(setup.switch_times, dtype=np.float64),
        "switch_to": np.ascontiguousarray(setup.switch_to, dtype=np.int64),
        "obstacles": obstacles,
        "work": (np.ones(shape), np.full(shape, np.inf), np.zeros(shape, dtype=np.int64),
                 np.zeros(shape, dtype=np.int64), np.zeros((2, b_size, k_max))),
    }  # fmt: skip


def record_buffers(samples: int, b_size: int, n: int) -> tuple[np.ndarray, ...]:
    """``(rf, ri, rb, rcyc, rm)``: the engine's record arrays for ``samples`` samples."""
    return (
        np.zeros((fe.NRF, samples, b_size, n)),
        np.zeros((len(fe.INT_FIELDS), samples, b_size, n), dtype=np.int64),
        np.zeros((len(fe.BOOL_FIELDS), samples, b_size, n), dtype=bool),
        np.zeros((samples, b_size, 5)),
        np.zeros((samples, b_size)),
    )


def _unpack(packed: dict[str, Any], state: FleetState, k: int, dt: float) -> FleetState:
    x, y, th, v, gam, stopped = packed["st"]
    h_new, l_cur, e_h, t_sw, shape, next_sw, count = packed["fs"]
    active, m, cycle, obstacle, alpha, pending, ident = packed["av"]
    b_size = x.shape[0]
    return replace(
        state, t=k * dt, k=k, x=x, y=y, theta=th, v=v, gamma=gam, stopped=stopped,
        formation=FormationState(h_new, l_cur, e_h, t_sw.reshape(b_size, 1), shape, next_sw,
                                 count),
        avoid=replace(state.avoid, active=active, m=m, cycle=cycle, obstacle=obstacle,
                      alpha=alpha, return_pending=pending, obstacle_id=ident),
    )  # fmt: skip


def run_steps(
    packed: dict[str, Any],
    k0: int,
    k1: int,
    every: int,
    rec: tuple[np.ndarray, ...],
) -> None:
    """Advance the packed batch from step ``k0`` to ``k1`` (the compiled loop)."""
    p = packed
    b_size = p["st"][0].shape[0]
    run = fe.run_chunk if b_size >= PARALLEL_MIN_BATCH else fe.run_chunk_serial
    run(k0, k1, every, p["st"], p["fs"], p["av"], p["vp"], p["mp"], p["gp"], p["tg"],
                 p["shape_nodes"], p["switch_times"], p["switch_to"], p["obstacles"], rec,
                 p["work"])  # fmt: skip


def compile_seconds(setup: Setup, state: FleetState) -> float:
    """Wall time of the first call of the compiled loop (compilation or cache load)."""
    packed = pack(setup, state)
    t0 = time.perf_counter()
    run_steps(packed, 0, 1, 0, record_buffers(0, *state.shape))
    return time.perf_counter() - t0


def simulate_compiled(
    configs: tuple[ScenarioConfig, ...],
    setup: Setup,
    state: FleetState,
    *,
    keep: str = "log",
    tick: Callable[[int], Any] | None = None,
) -> RunLog:
    """Run a batch on the compiled engine.

    Parameters
    ----------
    configs, setup, state
        The batch, as :func:`formnav.run.simulate_batch` builds it.
    keep : {"log", "none"}
        ``log``: record every ``time.log_every``-th step (the numpy engine's log);
        ``none``: record nothing (the log then holds no samples; final state only).
    tick : callable, optional
        Called with the number of steps done after every chunk.
    """
    steps = configs[0].time.steps
    every = configs[0].time.log_every if keep == "log" else 0
    samples = (steps + every - 1) // every if every else 0
    b_size, n = state.shape
    packed = pack(setup, state)
    rec = record_buffers(samples, b_size, n)
    for k0 in range(0, steps, CHUNK_STEPS):
        k1 = min(steps, k0 + CHUNK_STEPS)
        run_steps(packed, k0, k1, every, rec)
        if tick is not None:
            tick(k1)
    rf, ri, rb, rcyc, rm = rec
    data: dict[str, np.ndarray] = {}
    for j, name in enumerate(fe.FLOAT_FIELDS):
        data[name] = rf[j]
    for j, name in enumerate(fe.INT_FIELDS):
        data[name] = ri[j]
    for j, name in enumerate(fe.BOOL_FIELDS):
        data[name] = rb[j]
    data["cycle"], data["m"] = rcyc, rm
    data = {name: data[name] for name in RECORD_FIELDS}
    t = np.arange(samples) * every * setup.dt if every else np.zeros(0)
    final = _unpack(packed, state, steps, setup.dt)
    return RunLog(t=t, data=data, final=final, configs=configs)
