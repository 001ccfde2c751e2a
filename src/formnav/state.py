"""Evolving simulation state and the constant per-run set-up.

:class:`FleetState` is a frozen struct of ``(B, N)`` arrays: B independent runs
of N vehicles.  :class:`Setup` holds what does not change during a run (limits,
gains, target motions, dt), built once from the validated scenarios.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from formnav._typing import BoolArray, FloatArray
from formnav.config import ScenarioConfig, control_params, stop_rule, vehicle_limits
from formnav.geometry import wrap_to_pi
from formnav.params import ControlParams, StopRule, VehicleLimits
from formnav.targets import STATIC, TargetTrack, track_from_configs


@dataclass(frozen=True, slots=True)
class FleetState:
    """State of B runs × N vehicles at time ``t``.

    Attributes
    ----------
    t : float
        Time [s], shared by the batch.
    k : int
        Step index.
    x, y, theta : (B, N) float arrays
        Rear-axle pose [m, m, rad], theta in ``(-π, π]``.
    v, gamma : (B, N) float arrays
        Commands applied over the previous step [m/s, rad] (the acceleration
        limit acts on ``v``).
    stopped : (B, N) bool array
        Stop rule latched (static targets).
    """

    t: float
    k: int
    x: FloatArray
    y: FloatArray
    theta: FloatArray
    v: FloatArray
    gamma: FloatArray
    stopped: BoolArray

    @property
    def shape(self) -> tuple[int, int]:
        """``(B, N)``."""
        return (int(self.x.shape[0]), int(self.x.shape[1]))


@dataclass(frozen=True, slots=True)
class Setup:
    """Constant inputs of :func:`formnav.step.step` for a batch.

    Attributes
    ----------
    dt : float
        Step [s].
    limits : VehicleLimits
        Fields are floats or ``(B, N)`` arrays.
    control : ControlParams
        Fields are floats or ``(B, N)`` arrays (``curvature_in_v`` is one int).
    stop : StopRule
    tracks : TargetTrack
        ``(B, N)`` target motions.
    static_mask : (B, N) bool array
        Vehicles whose target is static (the stop rule applies to them).
    """

    dt: float
    limits: VehicleLimits
    control: ControlParams
    stop: StopRule
    tracks: TargetTrack
    static_mask: BoolArray


def _stack_field(values: list[float], shape: tuple[int, int]) -> float | FloatArray:
    """One float if every member agrees, else a ``(B, 1)`` array broadcast to ``(B, N)``."""
    if all(v == values[0] for v in values):
        return float(values[0])
    return np.broadcast_to(np.asarray(values, dtype=np.float64)[:, None], shape).copy()


def batch_shape(configs: Sequence[ScenarioConfig]) -> tuple[int, int]:
    """``(B, N)`` of a list of scenarios; raises ``ValueError`` if they differ in structure."""
    if not configs:
        raise ValueError("simulate_batch needs at least one scenario")
    n = len(configs[0].vehicles)
    first = configs[0]
    for i, cfg in enumerate(configs[1:], start=1):
        if len(cfg.vehicles) != n:
            raise ValueError(f"batch member {i} has {len(cfg.vehicles)} vehicles, member 0 has {n}")
        if cfg.time.dt != first.time.dt or cfg.time.steps != first.time.steps:
            raise ValueError(f"batch member {i} has another time base than member 0")
        if cfg.control.curvature_in_v != first.control.curvature_in_v:
            raise ValueError(f"batch member {i} has another control.curvature_in_v")
        if cfg.stop_rule.enabled != first.stop_rule.enabled:
            raise ValueError(f"batch member {i} has another stop_rule.enabled")
    return len(configs), n


def build_setup(configs: Sequence[ScenarioConfig]) -> Setup:
    """Constant per-run inputs of a batch of structurally equal scenarios."""
    shape = batch_shape(configs)

    lims = [vehicle_limits(c.vehicle) for c in configs]
    limits = VehicleLimits(
        *(_stack_field([float(lim[j]) for lim in lims], shape) for j in range(5))
    )
    ctrl = [control_params(c.control) for c in configs]

    def column(name: str) -> float | FloatArray:
        return _stack_field([float(getattr(p, name)) for p in ctrl], shape)

    control = ControlParams(
        kd=column("kd"),
        kl=column("kl"),
        ko=column("ko"),
        kx=column("kx"),
        krt=column("krt"),
        ktheta=column("ktheta"),
        eps_s=column("eps_s"),
        c_min=column("c_min"),
        xi=column("xi"),
        curvature_in_v=ctrl[0].curvature_in_v,
    )
    rules = [stop_rule(c.stop_rule) for c in configs]
    stop = StopRule(
        rules[0].enabled,
        _stack_field([float(r.d_stop) for r in rules], shape),
        _stack_field([float(r.d_pass) for r in rules], shape),
    )
    tracks = track_from_configs([[v.target for v in c.vehicles] for c in configs])
    return Setup(configs[0].time.dt, limits, control, stop, tracks, tracks.kind == STATIC)


def initial_state(configs: Sequence[ScenarioConfig]) -> FleetState:
    """Initial :class:`FleetState` of a batch (vehicles at their start states, t = 0)."""
    batch_shape(configs)
    starts = np.asarray(
        [[(v.start.x, v.start.y, v.start.theta, v.start.v) for v in c.vehicles] for c in configs],
        dtype=np.float64,
    )
    return FleetState(
        t=0.0,
        k=0,
        x=starts[..., 0].copy(),
        y=starts[..., 1].copy(),
        theta=wrap_to_pi(starts[..., 2]),
        v=starts[..., 3].copy(),
        gamma=np.zeros(starts.shape[:2]),
        stopped=np.zeros(starts.shape[:2], dtype=bool),
    )
