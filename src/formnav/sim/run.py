"""Time loop: scenarios in, :class:`~formnav.results.log.RunLog` out.  No plotting, no files."""

from __future__ import annotations

import shutil
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from formnav.config import ScenarioConfig
from formnav.results.log import RunLog
from formnav.scenario import load_scenario
from formnav.sensing.stage import TrackStoreFull
from formnav.sim.records import FleetState
from formnav.sim.state import Setup, build_setup, initial_state

__all__ = [
    "ENGINES",
    "KEEP",
    "EngineError",
    "Warmup",
    "batch_metrics",
    "simulate",
    "simulate_batch",
    "warmup",
]


def _as_config(source: ScenarioConfig | str | Path) -> ScenarioConfig:
    return source if isinstance(source, ScenarioConfig) else load_scenario(source)


#: Engines of :func:`simulate_batch`.
ENGINES = ("auto", "numba", "numpy")
#: What a run keeps: the run log at ``time.log_every``, or nothing but the final state.
KEEP = ("log", "none")


class EngineError(ValueError):
    """The requested engine cannot run these scenarios (the message says why and what to do)."""


def choose_engine(engine: str) -> str:
    """``numba`` or ``numpy`` for ``engine`` (``auto``: the compiled loop)."""
    if engine not in ENGINES:
        raise EngineError(f"engine: unknown engine {engine!r}; use one of {', '.join(ENGINES)}")
    return "numpy" if engine == "numpy" else "numba"


def simulate_batch(
    scenarios: Sequence[ScenarioConfig | str | Path],
    *,
    progress: bool = False,
    callback: Callable[[int, int], Any] | None = None,
    engine: str = "auto",
    keep: str = "log",
    spill: str | Path | None = None,
) -> RunLog:
    """Run B structurally equal scenarios side by side as one batch.

    Parameters
    ----------
    scenarios : sequence of ScenarioConfig, path or packaged name
        Batch members; they must share N, ``dt`` and the number of steps.
    progress : bool
        Show a progress bar on stderr.
    callback : callable, optional
        Called as ``callback(k, steps)`` after each chunk of steps (``k`` = last
        step done).
    engine : {"auto", "numba", "numpy"}
        Two ways of running the one composition of :mod:`formnav.sim.loop`:
        ``numba`` (and ``auto``, the default) its machine code, members in
        parallel; ``numpy`` its Python source member by member, the stages it
        calls compiled (for stepping through it in a debugger; slower).
    keep : {"log", "none"}
        ``log`` (default): record every ``time.log_every``-th step and the fleet's
        scans every ``lidar.log_period``; ``none``: record nothing — the returned
        log has no samples, only the final state.
    spill : path, optional
        An existing folder: the log is recorded into memory-mapped ``.npy`` files
        there (memory then does not grow with the run's length; the files hold the
        log's arrays while it is in use, remove them after).  Without it a log that
        cannot fit in the memory available is refused before the run.

    Returns
    -------
    RunLog
        ``(T, B, N)`` arrays.
    """
    if keep not in KEEP:
        raise EngineError(f"keep: unknown value {keep!r}; use one of {', '.join(KEEP)}")
    configs = tuple(_as_config(s) for s in scenarios)
    where = None if spill is None else Path(spill)
    if where is not None and not where.is_dir():
        raise EngineError(f"spill: '{where}' is not a folder; create it first")
    return _simulate(configs, progress, callback, engine, keep, spill=where)


def _simulate(
    configs: tuple[ScenarioConfig, ...],
    progress: bool,
    callback: Callable[[int, int], Any] | None,
    engine: str,
    keep: str,
    max_tracks: int | None = None,
    scans: bool = True,
    spill: Path | None = None,
) -> RunLog:
    """:func:`simulate_batch` with the initial track capacity ``max_tracks`` (lidar).

    When a fleet sees more tracks than its store holds, the run starts again from a
    fresh set-up (the same random streams) with twice the capacity, so the result
    does not depend on the capacity.
    """
    while True:
        setup = build_setup(configs)
        state = initial_state(configs, max_tracks)
        try:
            return _run(configs, setup, state, progress, callback, engine, keep, scans, spill)
        except TrackStoreFull as full:
            max_tracks = 2 * int(full.args[0])


def _run(
    configs: tuple[ScenarioConfig, ...],
    setup: Setup,
    state: FleetState,
    progress: bool,
    callback: Callable[[int, int], Any] | None,
    engine: str,
    keep: str,
    scans: bool,
    spill: Path | None = None,
) -> RunLog:
    """One attempt of :func:`_simulate` on the chosen engine."""
    steps = configs[0].time.steps
    label = configs[0].name if len(configs) == 1 else f"batch of {len(configs)}"
    interpret = choose_engine(engine) == "numpy"
    from formnav._jit import ready
    from formnav.sim.engine import log_bytes, simulate_packed

    if spill is None:
        check_memory(log_bytes(configs, setup, keep, scans), configs)
    else:
        check_disk(sum(log_bytes(configs, setup, keep, scans)), spill)
    ready()  # the compile cache (both engines call compiled stages)
    if not interpret:
        _first_contact(setup, state, progress)
    with tqdm(
        total=steps, disable=not progress, desc=label, unit="step", unit_scale=True, leave=False
    ) as bar:

        def tick(k: int) -> None:
            bar.n = k
            bar.refresh()
            if callback is not None:
                callback(k - 1, steps)

        return simulate_packed(
            configs, setup, state, keep=keep, tick=tick, interpret=interpret, scans=scans,
            spill=spill,
        )  # fmt: skip


def _loop_loaded() -> bool:
    """Whether this process has the compiled time loop in memory already."""
    from formnav.sim import loop

    return bool(getattr(loop.run_members, "overloads", None))


def _first_contact(setup: Setup, state: FleetState, progress: bool) -> float:
    """Compile (or load) the loop before the progress bar starts; return the seconds it took.

    The progress bar's rate then counts simulation only.  The first run of a source
    version compiles the loop, which takes a minute or two; it says so on stderr.
    """
    if _loop_loaded():
        return 0.0
    from formnav._jit import cache_dir, engine_cached
    from formnav.sim.engine import compile_seconds

    cached = engine_cached()
    if progress and not cached:
        print(
            "formnav: compiling the engine once (a minute or two); later runs start at once "
            "(`formnav warmup` does it ahead)",
            file=sys.stderr,
            flush=True,
        )
    seconds = compile_seconds(setup, state)
    if progress and not cached:
        print(
            f"formnav: engine compiled in {seconds:.0f} s, cached in {cache_dir()}",
            file=sys.stderr,
            flush=True,
        )
    return seconds


@dataclass(frozen=True)
class Warmup:
    """What :func:`warmup` did.

    Attributes
    ----------
    seconds : float
        Wall time of the whole warm-up [s].
    compiled : bool
        ``True`` if the engine was compiled, ``False`` if it was loaded from the cache
        (or was already in memory).
    cache : Path
        The on-disk cache folder of this source version.
    engines : tuple of str
        The engines warmed up.
    """

    seconds: float
    compiled: bool
    cache: Path
    engines: tuple[str, ...]


#: What :func:`warmup` runs: the packaged ``paper`` scenario for a few steps, with oracle
#: and with LIDAR perception, so every compiled stage a run calls is in the cache.
WARMUP_OVERRIDES: tuple[tuple[str, ...], ...] = (
    ("time.duration=0.3",),
    ("time.duration=0.3", "perception.mode=lidar"),
)


def warmup(engines: Sequence[str] = ("numba",)) -> Warmup:
    """Compile formnav's engines into the on-disk cache now, so later runs start at once.

    Runs the packaged ``paper`` scenario for 0.3 s with oracle and with LIDAR
    perception on each engine of ``engines`` (``numba``: the compiled loop;
    ``numpy``: the stages the interpreted loop calls).  On a cluster, call it on each
    worker in turn (for example ``client.run(warmup, workers=[w])`` for each ``w``), or
    once on a machine sharing the workers' ``NUMBA_CACHE_DIR``.

    Raises
    ------
    EngineError
        For an unknown engine name.
    """
    from formnav._jit import engine_cached, ready

    names = tuple(choose_engine(e) for e in engines)
    folder = ready()
    compiled = not engine_cached() and "numba" in names
    t0 = time.perf_counter()
    for engine in names:
        for overrides in WARMUP_OVERRIDES:
            simulate(load_scenario("paper", list(overrides)), engine=engine)
    return Warmup(time.perf_counter() - t0, compiled, folder, names)


#: A run log may take at most this share of the memory available when the run starts.
MEMORY_SHARE = 0.8


def available_memory() -> int | None:
    """Bytes of memory available to this process now (``None``: unknown).

    ``MemAvailable`` of ``/proc/meminfo``, lowered by a cgroup (container) limit.
    """
    avail: int | None = None
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                avail = int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        avail = None
    try:
        limit = Path("/sys/fs/cgroup/memory.max").read_text().strip()
        used = int(Path("/sys/fs/cgroup/memory.current").read_text().strip())
        if limit != "max":
            room = int(limit) - used
            avail = room if avail is None else min(avail, room)
    except (OSError, ValueError):
        pass
    return avail


def _size(nbytes: float) -> str:
    if nbytes >= 2**30:
        return f"{nbytes / 2**30:.1f} GiB"
    return f"{nbytes / 2**20:.0f} MiB" if nbytes >= 2**20 else f"{nbytes / 2**10:.0f} KiB"


def check_memory(nbytes: tuple[int, int], configs: Sequence[ScenarioConfig]) -> None:
    """Refuse a run whose log cannot fit, before it starts, saying how to make it fit.

    ``nbytes``: the log's step samples and stored scans (:func:`formnav.sim.engine.log_bytes`).
    """
    samples, scans = nbytes
    avail = available_memory()
    if avail is None or samples + scans <= MEMORY_SHARE * avail:
        return
    budget = MEMORY_SHARE * avail
    cfg = configs[0]
    every = cfg.time.log_every
    batch = f" × {len(configs)} members" if len(configs) > 1 else ""
    which = "every step" if every == 1 else f"every {every} steps"
    ways = []
    if samples and scans < budget:
        fit = max(every + 1, int(np.ceil(samples * every / (budget - scans))))
        ways.append(f"record fewer samples (--set time.log_every={fit} or more)")
    if scans:
        ways.append("store fewer LIDAR scans (a longer lidar.log_period, or 0 for none)")
    ways.append("shorten time.duration")
    raise EngineError(
        f"time.log_every: the run log would take about {_size(samples + scans)} "
        f"({cfg.time.steps:,} steps{batch}, {cfg.n_vehicles} vehicles, recording {which}"
        f"{f', {_size(scans)} of it LIDAR scans' if scans else ''}), more than the "
        f"{_size(avail)} of memory available; {', '.join(ways)}; from Python, "
        'keep="none" records nothing (the metrics and the outcome are kept in the loop)'
    )


def check_disk(nbytes: int, where: Path) -> None:
    """Refuse a run whose log cannot fit on the disk of ``where``, before it starts."""
    free = shutil.disk_usage(where).free
    if nbytes > free:
        raise EngineError(
            f"time.log_every: the run log would take about {_size(nbytes)} on disk in "
            f"'{where}', which has {_size(free)} free; record fewer samples (a larger "
            "time.log_every), shorten time.duration, or free some space"
        )


def simulate(
    scenario: ScenarioConfig | str | Path,
    *,
    progress: bool = False,
    engine: str = "auto",
    keep: str = "log",
    spill: str | Path | None = None,
) -> RunLog:
    """Run one scenario (a batch of one).

    Parameters
    ----------
    scenario : ScenarioConfig, path or packaged name
    progress : bool
        Show a progress bar on stderr.
    engine, keep, spill
        See :func:`simulate_batch`.

    Returns
    -------
    RunLog
        ``(T, 1, N)`` arrays.

    Examples
    --------
    >>> log = simulate("target-line")
    >>> log.shape
    (6000, 1, 1)
    """
    return simulate_batch([scenario], progress=progress, engine=engine, keep=keep, spill=spill)


def batch_metrics(
    scenarios: Sequence[ScenarioConfig | str | Path],
    *,
    engine: str = "auto",
    group: int = 64,
    progress: bool = False,
) -> list[dict[str, Any]]:
    """Metrics of every batch member, keeping no run log.

    The members run ``group`` at a time (one batch each, in parallel on the
    compiled engine), recording no samples: the metrics and outcomes accumulate
    inside the time loop (:func:`formnav.results.metrics.run_metrics`), so memory
    follows the group size, not the run length or the number of runs.

    Parameters
    ----------
    scenarios : sequence of ScenarioConfig, path or packaged name
        Structurally equal scenarios (as for :func:`simulate_batch`).
    engine : {"auto", "numba", "numpy"}
    group : int
        Members simulated together.
    progress : bool
        Show a progress bar over the members.

    Returns
    -------
    list of dict
        One metrics dictionary per member, in order.
    """
    from formnav.results.metrics import run_metrics

    if group < 1:
        raise EngineError(f"group: must be at least 1, got {group}")
    configs = [_as_config(s) for s in scenarios]
    out: list[dict[str, Any]] = []
    with tqdm(total=len(configs), disable=not progress, desc="runs", unit="run") as bar:
        for start in range(0, len(configs), group):
            members = configs[start : start + group]
            log = _simulate(tuple(members), False, None, engine, "none", scans=False)
            out += [run_metrics(log, b) for b in range(len(members))]
            del log
            bar.update(len(members))
    return out
