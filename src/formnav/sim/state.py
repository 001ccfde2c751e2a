"""Evolving simulation state and the constant per-run set-up.

:class:`FleetState` is a frozen struct of ``(B, N)`` arrays: B independent runs
of N vehicles, the leader at index 0.  :class:`Setup` holds what does not
change during a run (limits, gains, target motions, formation shapes and the
switch schedule, penalty radii, dt), built once from the validated scenarios.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from formnav._typing import FloatArray, IntArray
from formnav.behaviour.selection import AvoidParams, AvoidState
from formnav.behaviour.switching import FormationState
from formnav.config import (
    CircleTarget,
    LineTarget,
    PathTarget,
    ScenarioConfig,
    SineTarget,
    StaticTarget,
    control_params,
    fault_params,
    safety_params,
    stop_rule,
    vehicle_limits,
)
from formnav.model.geometry import wrap_to_pi
from formnav.model.params import (
    ControlParams,
    FaultParams,
    SafetyParams,
    StopRule,
    VehicleLimits,
)
from formnav.model.paths import Path, fillet_path
from formnav.model.penalty import COMBINE_MIN, COMBINE_PRODUCT, SCOPE_ALL, SCOPE_FRONT
from formnav.model.targets import CIRCLE, LINE, PATH, SINE, STATIC, TargetTrack
from formnav.sensing.lidar import LidarSetup, beam_angles
from formnav.sensing.stage import empty_stores, store_capacity
from formnav.sensing.world import World, build_world, footprint_radius
from formnav.sim.layout import initial_poses, shape_nodes
from formnav.sim.monitor import (
    CONVERGED_D_M,
    CONVERGED_ETHETA_DEG,
    D_SAMPLE_TIMES_S,
    MonitorParams,
    RunStats,
)
from formnav.sim.records import FleetState


class Part(NamedTuple):
    """Parameter records sliced to one group of vehicles (the leader or the followers)."""

    limits: VehicleLimits
    control: ControlParams
    stop: StopRule


def _take(params: tuple[Any, ...], cols: slice) -> list[Any]:
    """Slice the ``(B, N)`` array fields of a parameter record to columns ``cols``."""
    return [p[:, cols] if isinstance(p, np.ndarray) and p.ndim == 2 else p for p in params]


def part(limits: VehicleLimits, control: ControlParams, stop: StopRule, cols: slice) -> Part:
    """The records of :class:`Setup` restricted to vehicle columns ``cols``."""
    return Part(
        VehicleLimits(*_take(tuple(limits), cols)),
        ControlParams(*_take(tuple(control), cols)),
        StopRule(*_take(tuple(stop), cols)),
    )


@dataclass(frozen=True, slots=True)
class Setup:
    """Constant inputs of a batch's time loop (packed by :func:`formnav.sim.engine.pack`).

    Attributes
    ----------
    dt : float
        Step [s].
    limits : VehicleLimits
        Fields are floats or ``(B, N)`` arrays (the leader's ``v_max`` includes its cap).
    control : ControlParams
        Fields are floats or ``(B, N)`` arrays (``curvature_in_v`` is one int).
    stop : StopRule
    tracks : TargetTrack
        ``(B, 1)`` reference motions of the leaders.
    paths : tuple of tuples of Path or None
        Rounded routes of the leaders' path targets (``None`` for other kinds).
    shape_nodes : (B, S, N, 2) float array
        Node ``(h, l)`` of every vehicle in each of the S shapes (leader row 0).
    switch_times : (B, W) float array
        Scheduled switch times, padded with ``inf``.
    switch_to : (B, W) int array
        Shape index of each switch.
    k_r : (B, 1) float array
        SFR rate.
    h_dot_in_speed, smooth_l, beta_rate, optimal_assignment : bool
        Options of the formation block.
    r_int : (B, N) float array
        Penalty radii; ``r_ext`` is a float.
    penalty_enabled : bool
        Eq. (23) applied.
    limit_first : bool
        ``penalty.order: limit_first``: the acceleration limit before ψ.
    safety : SafetyParams
        The options of the scenario's ``safety`` section.
    faults : FaultParams
        The fault models of the scenario's ``faults`` section.
    fault_rngs : tuple of tuple of numpy.random.Generator
        Per member, the localisation noise's and the link losses' streams (from
        ``SeedSequence(seed, spawn_key=(1,))`` and ``(2,)``).
    combine, scope : int
        Penalty options (``formnav.model.penalty`` codes).
    lead, foll : Part
        ``limits``, ``control`` and ``stop`` sliced to the leader / the followers.
    wheelbase : (B, N) float array
    worlds : tuple of World
        Obstacles of each batch member.
    lidar : LidarSetup
        Beams and sensor settings (shared by the batch).
    perception_lidar : bool
        ``True`` for ``lidar`` perception, ``False`` for ``oracle``.
    scan_log_every : int
        Steps between the fleet scans stored in the run log (``lidar.log_period``;
        a multiple of ``lidar.scan_every`` with lidar perception, so a stored scan is
        the one perceived at that step); 0: none.
    monitor : MonitorParams
        The run monitor's settings (``outcome.*``, ``avoidance.margin``, the footprint).
    avoid : AvoidParams
    v_max_vehicle : (B, 1) float array
        The vehicle's ``v_max`` (without the leader's cap): avoidance runs at a fraction of it.
    rngs : tuple of numpy.random.Generator
        One stream per batch member from ``SeedSequence(seed)`` (LIDAR noise); the only
        mutable part of the set-up.
    """

    dt: float
    limits: VehicleLimits
    control: ControlParams
    stop: StopRule
    tracks: TargetTrack
    paths: tuple[tuple[Path | None, ...], ...]
    shape_nodes: FloatArray
    switch_times: FloatArray
    switch_to: IntArray
    k_r: FloatArray
    h_dot_in_speed: bool
    smooth_l: bool
    beta_rate: bool
    optimal_assignment: bool
    r_int: FloatArray
    r_ext: float
    penalty_enabled: bool
    limit_first: bool
    safety: SafetyParams
    faults: FaultParams
    combine: int
    scope: int
    lead: Part
    foll: Part
    wheelbase: FloatArray
    worlds: tuple[World, ...]
    lidar: LidarSetup
    perception_lidar: bool
    scan_log_every: int
    monitor: MonitorParams
    avoid: AvoidParams
    v_max_vehicle: FloatArray
    rngs: tuple[np.random.Generator, ...]
    fault_rngs: tuple[tuple[np.random.Generator, np.random.Generator], ...]


def _stack_field(values: list[float], shape: tuple[int, int]) -> float | FloatArray:
    """One float if every member agrees, else a ``(B, 1)`` array broadcast to ``(B, N)``."""
    if all(v == values[0] for v in values):
        return float(values[0])
    return np.broadcast_to(np.asarray(values, dtype=np.float64)[:, None], shape).copy()


#: What batch members must share, besides N and the time base (dotted config keys).
STRUCTURE_KEYS = (
    "control.curvature_in_v",
    "stop_rule.enabled",
    "penalty.enabled",
    "penalty.combine",
    "penalty.scope",
    "penalty.order",
    "penalty.r_ext",
    "formation.sfr.h_dot_in_speed",
    "formation.sfr.smooth_l",
    "formation.beta_rate",
    "formation.assignment",
    "time.log_every",
    "vehicle.length",
    "vehicle.width",
    "vehicle.rear_overhang",
    "lidar",
    "perception",
    "avoidance",
    "outcome",
    "safety",
    "faults",
)


def _get(cfg: ScenarioConfig, key: str) -> Any:
    value: Any = cfg
    for part in key.split("."):
        value = getattr(value, part)
    return value


def structure_key(cfg: ScenarioConfig) -> str:
    """A text equal for two scenarios exactly when they can run in one batch."""
    parts = [cfg.n_vehicles, cfg.time.dt, cfg.time.steps]
    for key in STRUCTURE_KEYS:
        value = _get(cfg, key)
        parts.append(value.model_dump(mode="json") if hasattr(value, "model_dump") else value)
    return json.dumps(parts, sort_keys=True)


def batch_shape(configs: Sequence[ScenarioConfig]) -> tuple[int, int]:
    """``(B, N)`` of a list of scenarios; raises ``ValueError`` if they differ in structure."""
    if not configs:
        raise ValueError("simulate_batch needs at least one scenario")
    first = configs[0]
    n = first.n_vehicles
    for i, cfg in enumerate(configs[1:], start=1):
        if cfg.n_vehicles != n:
            raise ValueError(f"batch member {i} has {cfg.n_vehicles} vehicles, member 0 has {n}")
        if cfg.time.dt != first.time.dt or cfg.time.steps != first.time.steps:
            raise ValueError(f"batch member {i} has another time base than member 0")
        for key in STRUCTURE_KEYS:
            if _get(first, key) != _get(cfg, key):
                raise ValueError(f"batch member {i} has another {key} than member 0")
    return len(configs), n


def _formation_arrays(
    configs: Sequence[ScenarioConfig],
) -> tuple[FloatArray, FloatArray, IntArray, IntArray]:
    """Shape nodes (B, S, N, 2), switch times/targets (B, W) and initial shape index (B,)."""
    n = configs[0].n_vehicles
    s_max = max(len(c.formation.shapes) for c in configs)
    w_max = max(len(c.formation.switches) for c in configs)
    nodes = np.zeros((len(configs), s_max, n, 2))
    times = np.full((len(configs), w_max), np.inf)
    to = np.zeros((len(configs), w_max), dtype=np.int64)
    initial = np.zeros(len(configs), dtype=np.int64)
    for b, cfg in enumerate(configs):
        names = list(cfg.formation.shapes)
        for s, name in enumerate(names):
            nodes[b, s, 1:] = shape_nodes(cfg.formation.shapes[name], n - 1)
        for w, sw in enumerate(cfg.formation.switches):
            times[b, w] = sw.at_s
            to[b, w] = names.index(sw.to)
        initial[b] = names.index(cfg.formation.initial)
    return nodes, times, to, initial


def track_from_configs(
    targets: Sequence[Sequence[StaticTarget | LineTarget | CircleTarget | SineTarget | PathTarget]],
) -> TargetTrack:
    """Stack target configurations, indexed ``[b][i]``, into a ``(B, N)`` track.

    Path targets get kind ``PATH`` and their speed here; their geometry is built
    by :func:`paths_from_configs` and evaluated by :func:`target_state`.
    """
    rows = []
    for member in targets:
        row: list[tuple[float, ...]] = []
        for tgt in member:
            values: tuple[float, ...]
            if isinstance(tgt, CircleTarget):
                turn = 1.0 if tgt.direction == "left" else -1.0
                values = (CIRCLE, 0, 0, 0, tgt.speed, *tgt.center, tgt.radius, tgt.phase, turn)
            elif isinstance(tgt, SineTarget):
                values = (SINE, tgt.x, tgt.y, tgt.theta, tgt.speed, 0, 0)
                values += (tgt.amplitude, tgt.wavelength, 1.0)
            elif isinstance(tgt, PathTarget):
                values = (PATH, *tgt.waypoints[0], 0.0, tgt.speed, 0, 0, 1.0, 0, 1.0)
            elif isinstance(tgt, LineTarget):
                values = (LINE, tgt.x, tgt.y, tgt.theta, tgt.speed, 0, 0, 1.0, 0, 1.0)
            else:
                values = (STATIC, tgt.x, tgt.y, tgt.theta, 0.0, 0, 0, 1.0, 0, 1.0)
            row.append(values)
        rows.append(row)
    arr = np.asarray(rows, dtype=np.float64)  # (B, N, 10)
    fields = [arr[..., j] for j in range(arr.shape[-1])]
    return TargetTrack(fields[0].astype(np.int64), *fields[1:])


def paths_from_configs(
    targets: Sequence[Sequence[StaticTarget | LineTarget | CircleTarget | SineTarget | PathTarget]],
) -> tuple[tuple[Path | None, ...], ...]:
    """Rounded paths of the path targets, indexed ``[b][i]`` (``None`` elsewhere)."""
    return tuple(
        tuple(
            fillet_path(t.waypoints, t.turn_radius) if isinstance(t, PathTarget) else None
            for t in member
        )
        for member in targets
    )


def scan_log_every(cfg: ScenarioConfig) -> int:
    """Steps between the scans stored in the run log (``lidar.log_period``; 0: none)."""
    if cfg.lidar.log_period <= 0.0:
        return 0
    base = cfg.lidar.scan_every if cfg.perception.mode == "lidar" else 1
    return base * max(1, round(cfg.lidar.log_period / (cfg.time.dt * base)))


def build_setup(configs: Sequence[ScenarioConfig]) -> Setup:
    """Constant per-run inputs of a batch of structurally equal scenarios."""
    shape = batch_shape(configs)
    b_size, n = shape
    lims = [vehicle_limits(c.vehicle) for c in configs]
    limits = VehicleLimits(
        *(_stack_field([float(lim[j]) for lim in lims], shape) for j in range(len(lims[0])))
    )
    caps = [c.fleet.leader.v_cap for c in configs]
    if any(cap is not None for cap in caps):
        v_max = np.broadcast_to(np.asarray(limits.v_max, dtype=np.float64), shape).copy()
        for b, cap in enumerate(caps):
            if cap is not None:
                v_max[b, 0] = min(cap, v_max[b, 0])
        limits = limits._replace(v_max=v_max)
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
    tracks = track_from_configs([[c.fleet.leader.target] for c in configs])
    nodes, times, to, _ = _formation_arrays(configs)
    r_int = np.asarray(
        [c.r_int for c in configs],
        dtype=np.float64,
    ).reshape(b_size, n)
    first = configs[0]
    shapes_of = [list(c.formation.shapes) for c in configs]

    def shape_index(b: int, name: str | None, fallback: str) -> int:
        return shapes_of[b].index(name if name is not None else fallback)

    rec = [c.avoidance.reconfigure for c in configs]
    switching = [
        r.enabled and c.fleet.followers.n > 0 and bool(c.obstacles) and c.avoidance.enabled
        for r, c in zip(rec, configs, strict=True)
    ]
    av = first.avoidance
    shape_l = nodes[..., 1]  # the free width each shape needs (corridor trigger)
    span = shape_l.max(axis=-1) - shape_l.min(axis=-1)
    corridor_need = span + first.vehicle.width + 2.0 * av.corridor.margin
    avoid = AvoidParams(
        # one numba type for every scenario: bools, floats and int64 arrays, never ints
        enabled=bool(av.enabled and any(c.obstacles for c in configs)),
        margin=float(av.margin),
        formation_margin=float(np.nan if av.formation_margin is None else av.formation_margin),
        literal=av.field == "literal",
        mu0=float(av.mu0),
        speed_factor=float(av.speed_factor),
        curvature_feedforward=bool(av.curvature_feedforward),
        detect_range=float(
            av.detect_range if av.detect_range is not None else first.lidar.max_range
        ),
        corridor=bool(av.corridor.enabled and first.fleet.followers.n > 0),
        corridor_lookahead=float(av.corridor.lookahead),
        corridor_probe=float(av.corridor.probe_width),
        corridor_during=np.asarray(
            [shape_index(b, c.avoidance.corridor.during, c.avoidance.corridor.during)
             if c.avoidance.corridor.enabled and c.fleet.followers.n else -1
             for b, c in enumerate(configs)], dtype=np.int64),
        corridor_after=np.asarray(
            [shape_index(b, c.avoidance.corridor.after, c.formation.initial)
             if c.avoidance.corridor.enabled and c.fleet.followers.n else -1
             for b, c in enumerate(configs)], dtype=np.int64),
        corridor_need=corridor_need,
        during=np.asarray(
            [shape_index(b, r.during, r.during) if sw else -1 for b, (r, sw) in
             enumerate(zip(rec, switching, strict=True))], dtype=np.int64),
        after=np.asarray(
            [shape_index(b, r.after, configs[b].formation.initial) if sw else -1 for b, (r, sw)
             in enumerate(zip(rec, switching, strict=True))], dtype=np.int64),
    )  # fmt: skip
    streams = [member_streams(c.seed) for c in configs]
    return Setup(
        dt=first.time.dt,
        limits=limits,
        control=control,
        stop=stop,
        tracks=tracks,
        paths=paths_from_configs([[c.fleet.leader.target] for c in configs]),
        shape_nodes=nodes,
        switch_times=times,
        switch_to=to,
        k_r=np.asarray([[c.formation.sfr.k_r] for c in configs]),
        h_dot_in_speed=first.formation.sfr.h_dot_in_speed,
        smooth_l=first.formation.sfr.smooth_l,
        beta_rate=first.formation.beta_rate,
        optimal_assignment=first.formation.assignment == "optimal",
        r_int=r_int,
        r_ext=first.penalty.r_ext,
        penalty_enabled=first.penalty.enabled and n > 1,
        limit_first=first.penalty.order == "limit_first",
        safety=safety_params(first.safety, first.faults),
        faults=fault_params(first.faults, first.time.dt),
        combine=COMBINE_PRODUCT if first.penalty.combine == "product" else COMBINE_MIN,
        scope=SCOPE_FRONT if first.penalty.scope == "front" else SCOPE_ALL,
        lead=part(limits, control, stop, slice(0, 1)),
        foll=part(limits, control, stop, slice(1, None)),
        wheelbase=np.broadcast_to(np.asarray(limits.wheelbase, dtype=np.float64), shape).copy(),
        worlds=tuple(build_world(c.obstacles) for c in configs),
        lidar=LidarSetup(
            beams=beam_angles(first.lidar.fov, first.lidar.resolution),
            spec=first.lidar,
            perception=first.perception,
            vehicle=first.vehicle,
        ),
        perception_lidar=first.perception.mode == "lidar",
        scan_log_every=scan_log_every(first),
        monitor=MonitorParams(
            goal_tolerance=first.outcome.goal_tolerance,
            node_tolerance=first.outcome.node_tolerance,
            deadlock_window=first.outcome.deadlock_window,
            progress=first.outcome.progress,
            margin=first.avoidance.margin,
            length=first.vehicle.length,
            width=first.vehicle.width,
            rear_overhang=first.vehicle.rear_overhang,
            fp_radius=footprint_radius(first.vehicle),
            conv_d=CONVERGED_D_M,
            conv_etheta=float(np.radians(CONVERGED_ETHETA_DEG)),
            d_at_k=sample_steps(D_SAMPLE_TIMES_S, first.time.steps, first.time.dt),
        ),
        avoid=avoid,
        v_max_vehicle=np.asarray([[c.vehicle.v_max] for c in configs]),
        rngs=tuple(lidar for lidar, _ in streams),
        fault_rngs=tuple(faults for _, faults in streams),
    )


def member_streams(
    seed: int | None,
) -> tuple[np.random.Generator, tuple[np.random.Generator, np.random.Generator]]:
    """A run's random streams from its seed: LIDAR noise, then (localisation, link losses).

    ``SeedSequence(seed)`` and its spawn keys ``(1,)`` and ``(2,)`` (:class:`Setup`).
    """
    return np.random.default_rng(np.random.SeedSequence(seed)), (
        np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(1,))),
        np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(2,))),
    )


def initial_state(configs: Sequence[ScenarioConfig], max_tracks: int | None = None) -> FleetState:
    """Initial :class:`FleetState` of a batch (vehicles at their start states, t = 0).

    ``max_tracks``: track capacity of each fleet's store under ``lidar`` perception
    (default: four tracks per obstacle and 8 more).
    """
    b_size, n = batch_shape(configs)
    starts = np.stack([initial_poses(c) for c in configs])  # (B, N, 4)
    nodes, _, _, initial = _formation_arrays(configs)
    coords = nodes[np.arange(b_size), initial]  # (B, N, 2)
    formation = FormationState(
        h_new=coords[..., 0].copy(),
        l=coords[..., 1].copy(),
        e_h=np.zeros((b_size, n)),
        e_l=np.zeros((b_size, n)),
        t_switch=np.zeros((b_size, 1)),
        shape=initial,
        next_switch=np.zeros(b_size, dtype=np.int64),
        switches=np.zeros(b_size, dtype=np.int64),
    )
    return FleetState(
        t=0.0,
        k=0,
        x=starts[..., 0].copy(),
        y=starts[..., 1].copy(),
        theta=wrap_to_pi(starts[..., 2]),
        v=starts[..., 3].copy(),
        gamma=np.zeros((b_size, n)),
        stopped=np.zeros((b_size, n), dtype=bool),
        formation=formation,
        avoid=AvoidState.initial(
            b_size, n, round(configs[0].faults.leader_link.delay / configs[0].time.dt) + 1
        ),
        store=empty_stores(
            b_size, _store_capacity(configs, max_tracks), configs[0].perception.max_points
        ),
        stats=RunStats.initial(
            starts[..., 0], starts[..., 1], max(len(c.obstacles) for c in configs)
        ),
    )


def sample_steps(times: Sequence[float], steps: int, dt: float) -> IntArray:
    """The step nearest each of ``times`` (the first of a tie), −1 outside the run's steps."""
    t = np.arange(steps) * dt
    return np.asarray(
        [int(np.argmin(np.abs(t - w))) if t[0] <= w <= t[-1] else -1 for w in times],
        dtype=np.int64,
    )


def _store_capacity(configs: Sequence[ScenarioConfig], max_tracks: int | None) -> int:
    if configs[0].perception.mode != "lidar":
        return 0
    if max_tracks is not None:
        return max_tracks
    return store_capacity(max(len(c.obstacles) for c in configs))
