"""Baseline runs: any controller, with or without the CBF filter, on formnav's time loop.

:func:`run_baseline` runs a batch of scenarios through the same compiled loop as every
run (:mod:`formnav.sim.loop`), so the vehicles, their limits, the formation block, the
run monitor, the outcomes and the metrics are those of every formnav run; only the
command each vehicle applies differs.  Every control period ``T`` (default 0.1 s):

1. **look ahead** (a controller other than the paper's, or the filter): one step of the
   pipeline is run and undone (the state, the monitor and the random streams are written
   back), which gives each vehicle's target at this instant (the leader's goal or
   reference, a follower's virtual target) and the command the paper's pipeline would
   apply.  For ``paper`` the step is the paper's own; a navground fleet keeps its last
   commands over it, so the virtual targets move with the leader it actually has;
2. **command**: ``paper`` keeps its own law (nothing is sent); a navground controller
   (:mod:`formnav.baselines.navground`) computes ``(v, γ)`` from the targets;
3. **filter** (``cbf``): the commands go through :func:`formnav.baselines.cbf.filter_commands`;
   for ``paper``, only the commands the filter changed are sent;
4. **advance** ``T``: the loop applies the sent commands (held over the period, through
   the acceleration and steering-rate limits) or, where none is sent, the paper's law at
   every step.

``paper`` without the filter sends nothing, and its runs are those of
:func:`formnav.simulate_batch`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from formnav.baselines.cbf import Fleet, disc_geometry, filter_commands
from formnav.baselines.settings import BaselineSettings
from formnav.config import ScenarioConfig
from formnav.model.params import COMMAND_DIRECT
from formnav.model.targets import target_state
from formnav.results.log import RunLog
from formnav.sensing.stage import TrackStoreFull
from formnav.sim import engine as fe
from formnav.sim.state import build_setup, initial_state


class BaselineError(ValueError):
    """A batch the baseline runner cannot run (the message says why)."""


class _Snapshot:
    """The mutable state of a packed batch and its random streams, to undo a step."""

    def __init__(self, packed: dict[str, Any], setup: Any) -> None:
        self.arrays = [a for a, _ in fe.state_arrays(packed)]
        self.saved = [a.copy() for a in self.arrays]
        self.rngs = [g for g in setup.rngs] + [g for pair in setup.fault_rngs for g in pair]

    def take(self) -> list[Any]:
        for a, s in zip(self.arrays, self.saved, strict=True):
            np.copyto(s, a)
        return [g.bit_generator.state for g in self.rngs]

    def restore(self, states: list[Any]) -> None:
        for a, s in zip(self.arrays, self.saved, strict=True):
            np.copyto(a, s)
        for g, state in zip(self.rngs, states, strict=True):
            g.bit_generator.state = state


def run_baseline(
    scenarios: Sequence[ScenarioConfig],
    settings: BaselineSettings,
    *,
    keep: str = "none",
    tick: Callable[[int, int], Any] | None = None,
) -> tuple[RunLog, dict[str, np.ndarray]]:
    """Run structurally equal scenarios as one batch under ``settings``' controller.

    Parameters
    ----------
    scenarios : sequence of ScenarioConfig
    settings : BaselineSettings
    keep : {"none", "log"}
        ``log``: record every ``time.log_every``-th step, as :func:`formnav.simulate_batch`
        does (for plots and animations; no LIDAR scans are stored); ``none``: no samples.
    tick : callable, optional
        Called as ``tick(k, steps)`` after each control period.

    Returns
    -------
    RunLog
        The final state and the monitor's statistics
        (:func:`formnav.results.metrics.run_metrics` reads each member's metrics from it),
        and with ``keep="log"`` the samples.
    dict of arrays
        Per member ``(B,)``: ``filter_periods`` (periods in which the filter changed a
        command), ``filter_fallbacks`` (periods in which it stopped the fleet); per vehicle
        ``(B, N)``: ``time_to_goal`` [s], the end of the period from which the vehicle
        stayed settled on its goal or node (the run monitor's ``settled``) to the end of
        the run (``inf``: not settled at the end).
    """
    configs = tuple(scenarios)
    if not configs:
        raise BaselineError("scenarios: no scenario to run")
    if keep not in ("none", "log"):
        raise BaselineError(f"keep: unknown value {keep!r}; use none or log")
    max_tracks = None
    while True:
        try:
            return _run(configs, settings, max_tracks, keep, tick)
        except TrackStoreFull as full:
            max_tracks = 2 * int(full.args[0])


def _run(
    configs: tuple[ScenarioConfig, ...],
    settings: BaselineSettings,
    max_tracks: int | None,
    keep: str,
    tick: Callable[[int, int], Any] | None,
) -> tuple[RunLog, dict[str, np.ndarray]]:
    dt, steps = configs[0].time.dt, configs[0].time.steps
    period = max(1, round(settings.control_period / dt))
    if abs(period * dt - settings.control_period) > 1e-9 * dt:
        raise BaselineError(
            f"control_period: {settings.control_period} s is not a whole number of the "
            f"scenarios' steps (time.dt = {dt} s); use e.g. {period * dt:g} s"
        )
    setup = build_setup(configs)
    state = initial_state(configs, max_tracks)
    b_size, n = state.shape
    packed = fe.pack(setup, state, command_mode=COMMAND_DIRECT)
    packed["params"] = packed["params"]._replace(flush_each_call=False)
    params, lim = packed["params"], packed["lim"]
    command = params.command
    every, samples, _, _ = fe.log_extent(configs, setup, keep, scans=False)
    rec = fe.record_buffers(samples, b_size, n)
    look = fe.record_buffers(1, b_size, n)
    paper = settings.controller == "paper"
    ahead_needed = settings.cbf or not paper
    snap = _Snapshot(packed, setup) if ahead_needed else None
    fleets = None
    if not paper:
        from formnav.baselines.navground import NavgroundFleets

        fleets = NavgroundFleets(settings.controller, configs, settings.navground)
    wheelbase, gamma_max, v_max = (
        np.broadcast_to(np.asarray(a, dtype=np.float64), (b_size, n))
        for a in (lim.wheelbase, lim.gamma_max, lim.v_max)
    )
    ahead, radius = disc_geometry(configs)
    r_int = np.asarray(params.r_int, dtype=np.float64)
    obstacles = tuple(w.geometries for w in setup.worlds)
    changed_periods = np.zeros(b_size, dtype=np.int64)
    fallbacks = np.zeros(b_size, dtype=np.int64)
    everyone = np.arange(b_size)
    arrived = np.full((b_size, n), np.inf)
    settled = packed["stats"].settled
    for k0 in range(0, steps, period):
        k1 = min(steps, k0 + period)
        if paper or k0 == 0:
            command[:] = np.nan  # the look-ahead is the paper's own step
        # (a navground fleet keeps its commands over the look-ahead: its followers' virtual
        # targets then move with the leader's own speed and steering, eqs. (15)–(19))
        if snap is not None:
            rng_states = snap.take()
            fe.advance(packed, setup, k0, k0 + 1, 1, look, s0=k0)
            snap.restore(rng_states)
            x, y, th, v = (np.asarray(a).copy() for a in packed["st"][:4])
            if paper:
                v_cmd = fe.last_sample(look, "v").copy()
                g_cmd = fe.last_sample(look, "gamma").copy()
            else:
                assert fleets is not None
                names = ("target_x", "target_y", "target_theta", "target_v")
                tx, ty, tth, tv = (fe.last_sample(look, name).copy() for name in names)
                ref = target_state(setup.tracks, k0 * dt, setup.paths)  # the leader's own
                for into, field in zip(
                    (tx, ty, tth, tv), (ref.x, ref.y, ref.theta, ref.v), strict=True
                ):
                    into[:, 0] = np.asarray(field).reshape(b_size)
                v_cmd, g_cmd = fleets.commands(
                    everyone, (x, y, th, v), (tx, ty, tth, tv), period * dt, wheelbase, gamma_max
                )
            command[:] = np.nan
            send = np.ones((b_size, n), dtype=bool) if not paper else np.zeros((b_size, n), bool)
            if settings.cbf:
                fleet = Fleet(
                    x, y, th, v_max, gamma_max, wheelbase, r_int, ahead, radius, obstacles
                )
                res = filter_commands(fleet, v_cmd, g_cmd, settings.filter)
                v_cmd, g_cmd = res.v, res.gamma
                changed_periods += res.changed.any(axis=1)
                fallbacks += res.fallback
                if paper:
                    send = res.changed
            command[..., 0] = np.where(send, v_cmd, np.nan)
            command[..., 1] = np.where(send, g_cmd, np.nan)
        fe.advance(packed, setup, k0, k1, every, rec)
        arrived = np.where(settled, np.minimum(arrived, k1 * dt), np.inf)
        if tick is not None:
            tick(k1, steps)
    fe.flush(packed)
    final = fe.unpack(packed, state, steps, dt)
    t = np.asarray(np.arange(samples) * every * dt if every else np.zeros(0), dtype=np.float64)
    log = RunLog(t=t, data=fe.record_data(rec), final=final, configs=configs, engine="numba")
    extra = {"filter_periods": changed_periods, "filter_fallbacks": fallbacks}
    return log, extra | {"time_to_goal": arrived}
