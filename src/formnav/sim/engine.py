"""Driving the time loop of :mod:`formnav.sim.loop`: pack a batch into records, run, unpack.

Both engines run here, on the same packed records and the same composition
(:func:`formnav.sim.loop._member_steps`): ``numba`` calls its machine code (members
in threads, one per core), ``numpy`` calls its Python source (``py_func``) member by
member, so a debugger can step through the stages, which stay compiled.
:func:`simulate_packed` runs a batch in chunks and returns its
:class:`~formnav.results.log.RunLog`; :func:`advance` runs steps of a packed batch.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from pathlib import Path
from typing import Any

import numba
import numpy as np

from formnav._jit import ready
from formnav._typing import FloatArray
from formnav.config import ScenarioConfig
from formnav.model.params import COMMAND_NONE, ControlParams, StopRule, VehicleLimits
from formnav.model.penalty import braking_reach
from formnav.model.targets import PATH, TargetTrack, target_state
from formnav.results.log import RECORD_FIELDS, RunLog, ScanLog
from formnav.sensing.lidar import ScanParams
from formnav.sensing.stage import (
    TrackStoreFull,
    capacity,
    copy_stores,
    scan_buffers,
    scan_noise,
)
from formnav.sim import loop as fe
from formnav.sim.monitor import monitor_world
from formnav.sim.records import FleetState
from formnav.sim.state import Setup

#: Smallest batch run with members in parallel (below, thread start-up costs more).
PARALLEL_MIN_BATCH = 8
#: Steps per compiled call: progress and callbacks are reported between chunks.
CHUNK_STEPS = 2000
#: Steps per chunk when the composition runs in Python (``engine="numpy"``).
INTERPRETED_CHUNK_STEPS = 200
#: Largest pre-drawn LIDAR noise buffer of one chunk [bytes].
NOISE_BYTES = 64 * 2**20


def pack(
    setup: Setup, state: FleetState, monitor: bool = True, command_mode: int = COMMAND_NONE
) -> dict[str, Any]:
    """The set-up and the state as the compiled loop's records (copies of the state).

    ``monitor=False`` switches the run monitor and metrics off (to time the bare
    simulation; the stats stay at their initial values).  ``command_mode``: how the
    external commands in ``packed["params"].command`` (all NaN: none) enter the laws
    (a ``COMMAND_*`` code of :mod:`formnav.model.params`; :mod:`formnav.envs`).
    Switches the on-disk compile cache on (:func:`formnav._jit.ready`): the engine is in
    use from here, also for callers that drive :func:`advance` themselves (benchmarks,
    baselines).
    """
    ready()
    b_size, n = state.shape
    shape = (b_size, n)
    lim, ctrl, stop = setup.limits, setup.control, setup.stop

    def full(value: Any) -> np.ndarray:
        # a (B, N) float array of its own, always writable: a float broadcast and an array
        # (a read-only view of it) must give the compiled loop one type, not two (each
        # read-only / writable pattern of the records was a compilation of its own)
        return np.array(np.broadcast_to(np.asarray(value, dtype=np.float64), shape), order="C")

    gains = {name: full(getattr(ctrl, name)) for name in ControlParams._fields[:-1]}
    k_max = max([w.enclosing.shape[0] for w in setup.worlds] + [1])
    obstacles = np.zeros((b_size, k_max, 5))
    for b, world in enumerate(setup.worlds):
        obstacles[b, : world.enclosing.shape[0]] = world.enclosing
    av = setup.avoid
    tr = setup.tracks
    params = fe.LoopParams(
        dt=float(setup.dt),
        penalty_enabled=bool(setup.penalty_enabled),
        combine=int(setup.combine),
        scope=int(setup.scope),
        limit_first=bool(setup.limit_first),
        r_ext=float(setup.r_ext),
        h_dot_in_speed=bool(setup.h_dot_in_speed),
        smooth_l=bool(setup.smooth_l),
        beta_rate=bool(setup.beta_rate),
        perception_lidar=bool(setup.perception_lidar),
        path_target=bool(np.any(np.asarray(tr.kind) == PATH)),
        optimal_assignment=bool(setup.optimal_assignment),
        scan_log_every=int(setup.scan_log_every),
        monitor=bool(monitor),
        safety=setup.safety,
        faults=setup.faults,
        k_r=np.asarray(setup.k_r, dtype=np.float64).reshape(b_size).copy(),
        v_max_vehicle=np.asarray(setup.v_max_vehicle, dtype=np.float64).reshape(b_size).copy(),
        r_int=full(setup.r_int),
        r_turn=full(
            np.asarray(lim.wheelbase) / np.tan(np.asarray(lim.gamma_max))
            if setup.safety.drivable_cycles
            else 0.0
        ),
        braking_reach=braking_reach(
            float(np.max(setup.r_int)),
            float(np.max(lim.v_max)),
            float(np.min(lim.a_max)),
            float(setup.dt),
        ),
        n_obstacles=np.asarray([w.enclosing.shape[0] for w in setup.worlds], dtype=np.int64),
        command_mode=int(command_mode),
        command=np.full((b_size, n, 2), np.nan),
        k_origin=np.zeros(b_size, dtype=np.int64),
        flush_each_call=True,
    )
    track = TargetTrack(
        np.asarray(tr.kind, dtype=np.int64).reshape(b_size).copy(),
        *(np.asarray(f, dtype=np.float64).reshape(b_size).copy() for f in tr[1:]),
    )
    fst, avs = state.formation, state.avoid
    stores = copy_stores(state.store)
    lid = scan_buffers(
        setup.worlds, setup.lidar.beams, n, setup.perception_lidar, av.corridor,
        fleet_scans=setup.scan_log_every > 0,
    )  # fmt: skip
    rows, n_beams = lid.ranges.shape[1], lid.beams.shape[0]
    return {
        "st": (state.x.copy(), state.y.copy(), state.theta.copy(), state.v.copy(),
               state.gamma.copy(), state.stopped.copy()),
        "fs": fst.copy(), "avoid": avs.copy(), "aparams": setup.avoid,
        "params": params, "track": track,
        "scan": ScanParams.of(setup.lidar.spec, setup.lidar.perception, setup.lidar.vehicle),
        "lim": VehicleLimits(*(full(f) for f in lim)),
        "ctrl": ControlParams(**gains, curvature_in_v=int(ctrl.curvature_in_v)),
        "stop": StopRule(bool(stop.enabled), full(stop.d_stop), full(stop.d_pass)),
        "shape_nodes": np.ascontiguousarray(setup.shape_nodes, dtype=np.float64),
        "switch_times": np.ascontiguousarray(setup.switch_times, dtype=np.float64),
        "switch_to": np.ascontiguousarray(setup.switch_to, dtype=np.int64),
        "obstacles": obstacles,
        "work": (np.ones(shape), np.full(shape, np.inf), np.zeros(shape, dtype=np.int64),
                 np.zeros(shape, dtype=np.int64),
                 np.zeros((2, b_size, max(k_max, capacity(stores)))),
                 np.tile(np.arange(k_max), (b_size, 1)), np.zeros((b_size, 4, 2)),
                 np.full(shape, np.inf), state.x.copy(), state.y.copy(), state.theta.copy(),
                 np.zeros(shape), np.zeros(shape), np.zeros(shape, dtype=bool),
                 np.zeros(shape, dtype=bool)),
        "lid": lid,
        "sto": stores,
        "noise": np.zeros((b_size, 0, 2, rows, n_beams)),
        "fdraw": (np.zeros((b_size, 0, n, 3)), np.zeros((b_size, 0))),
        "refs": np.zeros((b_size, 0, 5)),
        "stats": state.stats.copy(), "mworld": monitor_world(setup.worlds),
        "mparams": setup.monitor,
        "mwork": (np.zeros((b_size, n, 4, 2)), np.full((b_size, n), -1, dtype=np.int64)),
    }  # fmt: skip


def table_references(packed: dict[str, Any], setup: Setup, k0: int, k1: int) -> None:
    """The leaders' references ``(B, k1 − k0, 5)`` of steps ``[k0, k1)`` for path targets.

    Rounded routes (:mod:`formnav.model.paths`) stay in Python: their poses are tabled per
    chunk with :func:`formnav.model.targets.target_state`.
    """
    if not packed["params"].path_target:
        return
    b_size = packed["st"][0].shape[0]
    origin = packed["params"].k_origin.reshape(b_size, 1)
    refs = np.empty((b_size, k1 - k0, 5))
    for j, k in enumerate(range(k0, k1)):
        t: Any = k * setup.dt if not origin.any() else (k - origin) * setup.dt  # each member's
        ref = target_state(setup.tracks, t, setup.paths)
        for c, field in enumerate(ref):
            refs[:, j, c] = np.asarray(field).reshape(b_size)
    packed["refs"] = refs


def draw_noise(packed: dict[str, Any], setup: Setup, k0: int, k1: int) -> None:
    """Pre-draw the LIDAR noise of the scans in steps ``[k0, k1)`` (as numpy draws it).

    For every scan of every member, in order: standard normals ``(N, R)``, then
    uniforms ``(N, R)`` from the member's generator (:func:`~formnav.sensing.stage.scan_noise`),
    so the draws do not depend on the chunk size.
    """
    spec = setup.lidar.spec
    b_size, n = packed["st"][0].shape
    r = packed["lid"].beams.shape[0]
    if not setup.perception_lidar or (spec.noise_sigma <= 0.0 and spec.dropout <= 0.0):
        packed["noise"] = np.zeros((b_size, 0, 2, n if setup.perception_lidar else 0, r))
        return
    origin = packed["params"].k_origin
    # each member's scans, at its own steps (k − k_origin[b]); as many draws as it takes
    counts = [sum((k - o) % spec.scan_every == 0 for k in range(k0, k1)) for o in origin]
    noise = np.zeros((b_size, max(counts), 2, n, r))
    for b, rng in enumerate(setup.rngs[:b_size]):
        for j in range(counts[b]):
            noise[b, j] = scan_noise(rng, n, r)
    packed["noise"] = noise


def draw_faults(packed: dict[str, Any], setup: Setup, k0: int, k1: int) -> None:
    """Pre-draw the fault models' noise of steps ``[k0, k1)``: ``packed["fdraw"]``.

    Standard normals ``(steps, N, 3)`` of the pose estimates and uniforms ``(steps,)`` of
    the link's losses, each from its own stream of the member (``setup.fault_rngs``),
    step after step, so the draws do not depend on the chunk size.
    """
    b_size, n = packed["st"][0].shape
    f = setup.faults
    steps = k1 - k0
    loc = np.zeros((b_size, steps if f.localization else 0, n, 3))
    lost = np.zeros((b_size, steps if f.link and f.loss > 0.0 else 0))
    packed["fdraw"] = (loc, lost)
    if not (loc.shape[1] or lost.shape[1]):
        return
    for b, (rng_loc, rng_link) in enumerate(setup.fault_rngs[:b_size]):
        if loc.shape[1]:
            loc[b] = rng_loc.standard_normal((steps, n, 3))
        if lost.shape[1]:
            lost[b] = rng_link.random(steps)


def state_arrays(packed: dict[str, Any]) -> list[tuple[np.ndarray, int]]:
    """Every array of ``packed`` that a run changes, with its member axis.

    What a member's restart (:mod:`formnav.envs`) or a look-ahead step that is undone
    (:mod:`formnav.baselines`) copies and writes back.

    The state (poses, formation, avoidance, track stores, run monitor) and the loop's
    work arrays that carry over from step to step; the set-up's constants are left.
    """
    out: list[tuple[np.ndarray, int]] = []
    for name in ("st", "fs", "avoid", "sto", "stats", "mwork"):
        out += [(a, 0) for a in packed[name]]
    work = packed["work"]
    out += [(a, 1 if j == 4 else 0) for j, a in enumerate(work)]  # dist_all is (2, B, K)
    lid = packed["lid"]
    out += [(lid.ranges, 0), (lid.status, 0), (lid.lead_range, 0)]
    return out


def record_layout(
    samples: int, b_size: int, n: int, scans: int = 0, beams: int = 0
) -> tuple[tuple[tuple[int, ...], Any], ...]:
    """``(shape, dtype)`` of each of :func:`record_buffers`' arrays, in their order.

    The first five hold the step samples, the last two the stored scans.
    """
    return (
        ((fe.NRF, samples, b_size, n), np.float64),
        ((len(fe.INT_FIELDS), samples, b_size, n), np.int64),
        ((len(fe.BOOL_FIELDS), samples, b_size, n), np.bool_),
        ((samples, b_size, 5), np.float64),
        ((samples, b_size), np.float64),
        ((scans, b_size, n, beams), np.float32),
        ((scans, b_size, n, 3), np.float64),
    )


def record_buffers(
    samples: int, b_size: int, n: int, scans: int = 0, beams: int = 0, spill: Path | None = None
) -> tuple[np.ndarray, ...]:
    """``(rf, ri, rb, rcyc, rm, rscan, rpose)``: the loop's record arrays.

    ``samples`` step records; ``scans`` stored fleet scans of ``beams`` beams (ranges
    as float32, ``(S, B, N, R)``) with the poses they were taken from ``(S, B, N, 3)``.
    ``spill``: a folder where the arrays are memory-mapped ``.npy`` files instead (the
    operating system keeps in memory only what is in use, so memory does not grow
    with the run's length).
    """
    layout = record_layout(samples, b_size, n, scans, beams)
    if spill is None:
        return tuple(np.zeros(shape, dtype=dtype) for shape, dtype in layout)
    return tuple(
        np.asarray(
            np.lib.format.open_memmap(spill / f"rec{j}.npy", mode="w+", dtype=dtype, shape=shape)
        )
        for j, (shape, dtype) in enumerate(layout)
    )


def log_extent(
    configs: tuple[ScenarioConfig, ...], setup: Setup, keep: str, scans: bool
) -> tuple[int, int, int, int]:
    """``(every, samples, scan_every, n_scans)`` of a batch's run log (0: nothing recorded)."""
    steps = configs[0].time.steps
    every = configs[0].time.log_every if keep == "log" else 0
    samples = (steps + every - 1) // every if every else 0
    scan_every = setup.scan_log_every if (every and scans) else 0
    n_scans = (steps + scan_every - 1) // scan_every if scan_every else 0
    return every, samples, scan_every, n_scans


def log_bytes(
    configs: tuple[ScenarioConfig, ...], setup: Setup, keep: str, scans: bool
) -> tuple[int, int]:
    """Bytes of the record arrays :func:`simulate_packed` allocates: ``(samples, scans)``."""
    _, samples, _, n_scans = log_extent(configs, setup, keep, scans)
    layout = record_layout(
        samples, len(configs), configs[0].n_vehicles, n_scans, setup.lidar.beams.shape[0]
    )
    sizes = [int(np.prod(shape)) * np.dtype(dtype).itemsize for shape, dtype in layout]
    return sum(sizes[:5]), sum(sizes[5:])


def run_steps(
    packed: dict[str, Any],
    k0: int,
    k1: int,
    every: int,
    rec: tuple[np.ndarray, ...],
    *,
    s0: int = 0,
    interpret: bool = False,
) -> None:
    """Advance the packed batch from step ``k0`` to ``k1`` (records at ``k // every − s0``).

    Compiled: from :data:`PARALLEL_MIN_BATCH` members on, one call per core runs
    every ``cores``-th member in a thread (the compiled loop releases the GIL).
    ``interpret``: the loop's Python source, member after member.
    """
    b_size = packed["st"][0].shape[0]
    batch = tuple(packed[name] for name in fe.BATCH_FIELDS)
    if interpret:
        for b in range(b_size):
            fe._member_steps.py_func(b, k0, k1, every, s0, batch, rec)  # type: ignore[attr-defined]
        return
    threads = min(numba.get_num_threads(), b_size) if b_size >= PARALLEL_MIN_BATCH else 1
    if threads == 1:
        fe.run_members(0, 1, k0, k1, every, s0, batch, rec)
        return
    with ThreadPoolExecutor(threads) as pool:
        done = [
            pool.submit(fe.run_members, j, threads, k0, k1, every, s0, batch, rec)
            for j in range(threads)
        ]
        for future in done:
            future.result()


def advance(
    packed: dict[str, Any],
    setup: Setup,
    k0: int,
    k1: int,
    every: int,
    rec: tuple[np.ndarray, ...],
    *,
    s0: int = 0,
    interpret: bool = False,
) -> None:
    """Steps ``[k0, k1)`` of a packed batch: the chunk's noise and references, then the loop.

    Raises
    ------
    TrackStoreFull
        A fleet saw more tracks than its store holds (the loop flags it; the caller
        runs again with more room).
    """
    draw_noise(packed, setup, k0, k1)
    draw_faults(packed, setup, k0, k1)
    table_references(packed, setup, k0, k1)
    run_steps(packed, k0, k1, every, rec, s0=s0, interpret=interpret)
    if packed["lid"].status.any():
        raise TrackStoreFull(capacity(packed["sto"]))


def flush(packed: dict[str, Any], *, interpret: bool = False) -> None:
    """Look at the run monitor's waiting poses (smallest clearances) of every member (no step).

    For a batch packed with ``flush_each_call=False`` (short calls, clearances read
    later), before its smallest clearances are read.
    """
    params = packed["params"]
    packed["params"] = params._replace(flush_each_call=True)
    try:  # a call of no steps: only its end-of-call flush runs
        rec = record_buffers(0, *packed["st"][0].shape)
        run_steps(packed, 0, 0, 0, rec, interpret=interpret)
    finally:
        packed["params"] = params


def last_sample(rec: tuple[np.ndarray, ...], name: str) -> FloatArray:
    """Float field ``name`` ``(B, N)`` of the last step sample of record buffers ``rec``."""
    field: FloatArray = rec[0][fe.FLOAT_FIELDS.index(name), -1]
    return field


def record_data(rec: tuple[np.ndarray, ...]) -> dict[str, np.ndarray]:
    """The record arrays as ``RECORD_FIELDS`` → ``(T, B, N)`` (``cycle`` ``(T, B, 5)``, ``m``)."""
    rf, ri, rb, rcyc, rm = rec[:5]
    data: dict[str, np.ndarray] = {}
    for j, name in enumerate(fe.FLOAT_FIELDS):
        data[name] = rf[j]
    for j, name in enumerate(fe.INT_FIELDS):
        data[name] = ri[j]
    for j, name in enumerate(fe.BOOL_FIELDS):
        data[name] = rb[j]
    data["cycle"], data["m"] = rcyc, rm
    return {name: data[name] for name in RECORD_FIELDS}


def unpack(packed: dict[str, Any], state: FleetState, k: int, dt: float) -> FleetState:
    """The packed batch's state after ``k`` steps (fields not stepped are kept from ``state``)."""
    x, y, th, v, gam, stopped = packed["st"]
    return replace(
        state, t=k * dt, k=k, x=x, y=y, theta=th, v=v, gamma=gam, stopped=stopped,
        formation=packed["fs"], avoid=packed["avoid"], store=packed["sto"],
        stats=packed["stats"],
    )  # fmt: skip


def compile_seconds(setup: Setup, state: FleetState) -> float:
    """Wall time of the first call of the compiled loop (compilation or cache load)."""
    packed = pack(setup, state)
    t0 = time.perf_counter()
    run_steps(packed, 0, 1, 0, record_buffers(0, *state.shape))
    return time.perf_counter() - t0


def simulate_packed(
    configs: tuple[ScenarioConfig, ...],
    setup: Setup,
    state: FleetState,
    *,
    keep: str = "log",
    tick: Callable[[int], Any] | None = None,
    interpret: bool = False,
    scans: bool = True,
    spill: Path | None = None,
) -> RunLog:
    """Run a batch on the compiled loop (``interpret``: its Python source, ``engine="numpy"``).

    Parameters
    ----------
    configs, setup, state
        The batch, as :func:`formnav.sim.run.simulate_batch` builds it.
    keep : {"log", "none"}
        ``log``: record every ``time.log_every``-th step; ``none``: record nothing
        (the log then holds no samples; final state only).
    tick : callable, optional
        Called with the number of steps done after every chunk.
    interpret : bool
        Run the composition in Python (the stages it calls stay compiled).
    scans : bool
        With ``keep="log"``, store the fleet's scans every ``lidar.log_period``.
    spill : Path, optional
        Keep the log in memory-mapped files in this folder (:func:`record_buffers`).

    Raises
    ------
    TrackStoreFull
        A fleet saw more tracks than its store holds (the loop flags it at the end of
        a chunk; :func:`formnav.sim.run.simulate_batch` runs again with more room).
    """
    steps = configs[0].time.steps
    every, samples, scan_every, n_scans = log_extent(configs, setup, keep, scans)
    b_size, n = state.shape
    packed = pack(setup, state)
    rec = record_buffers(samples, b_size, n, n_scans, setup.lidar.beams.shape[0], spill)
    chunk = INTERPRETED_CHUNK_STEPS if interpret else CHUNK_STEPS
    spec = setup.lidar.spec
    if setup.perception_lidar and (spec.noise_sigma > 0.0 or spec.dropout > 0.0):
        per_scan = 16 * b_size * n * setup.lidar.beams.shape[0]  # bytes of one scan's draws
        chunk = max(spec.scan_every, min(chunk, NOISE_BYTES // per_scan * spec.scan_every))
    if setup.faults.localization:
        chunk = max(1, min(chunk, NOISE_BYTES // (24 * b_size * n)))
    for k0 in range(0, steps, chunk):
        k1 = min(steps, k0 + chunk)
        advance(packed, setup, k0, k1, every, rec, interpret=interpret)
        if tick is not None:
            tick(k1)
    t = np.asarray(np.arange(samples) * every * setup.dt if every else np.zeros(0), dtype=float)
    final = unpack(packed, state, steps, setup.dt)
    scan_log = None
    if n_scans:
        scan_t = np.arange(n_scans, dtype=np.float64) * (scan_every * setup.dt)
        scan_log = ScanLog(t=scan_t, pose=rec[6], ranges=rec[5])
    return RunLog(
        t=t, data=record_data(rec), final=final, configs=configs,
        engine="numpy" if interpret else "numba", scans=scan_log,
    )  # fmt: skip
