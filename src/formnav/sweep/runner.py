"""Running a sweep: chunks of equal structure on an executor, one Parquet part per chunk.

One code path serves this machine and a Dask cluster: the driver submits
:func:`run_chunk` tasks to an executor with the ``concurrent.futures`` interface — an
in-process one by default (the batch engine then uses every core), or a
``distributed.Client``'s executor — and writes each chunk's rows as soon as it
returns.  What is on disk is the only state: a rerun of the same sweep into the same
folder reads the run ids already stored and does only the rest.

The folder::

    DIR/sweep.json          the manifest: sweep file, versions, command line, status
    DIR/runs.parquet        the table (one row per run and vehicle), once complete
    DIR/parts/*.parquet     the chunks stored so far (merged into runs.parquet at the end)
    DIR/logs/<run_id>/      full run folders (``--keep-logs failed|all``)
"""

from __future__ import annotations

import concurrent.futures as cf
import hashlib
import json
import platform
import socket
import sys
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from formnav._version import __version__
from formnav.config import ScenarioConfig
from formnav.results.io import atomic_write
from formnav.results.log import RunLog
from formnav.results.outcomes import OUTCOMES
from formnav.sim.state import structure_key
from formnav.sweep.spec import Run, SweepError, SweepSpec
from formnav.sweep.table import metric_rows

__all__ = [
    "KEEP_LOGS",
    "ChunkResult",
    "SweepResult",
    "inline_executor",
    "load_table",
    "run_chunk",
    "run_sweep",
]

#: What ``--keep-logs`` keeps: no run folder, the runs that did not succeed, every run.
KEEP_LOGS = ("none", "failed", "all")
MANIFEST = "sweep.json"
TABLE = "runs.parquet"
PARTS = "parts"
LOGS = "logs"
#: Layout of the sweep folder (``sweep.json``'s ``format``).
SWEEP_FORMAT = 1

# One batch at a time per process: a Dask worker with several threads would otherwise
# run chunks side by side, each with a thread per core.
_ENGINE = threading.Lock()


@dataclass(frozen=True)
class ChunkResult:
    """What a worker sends back for one chunk."""

    metrics: list[dict[str, Any]]
    wall_s: float
    logs: dict[int, RunLog] = field(default_factory=dict)
    host: str = ""
    version: str = __version__


def _pyarrow() -> tuple[Any, Any]:
    """``(pyarrow, pyarrow.parquet)``, or a :class:`SweepError` saying how to install them."""
    try:
        import pyarrow
        import pyarrow.parquet
    except ImportError:
        raise SweepError(
            "formnav sweep needs pyarrow: pip install 'formnav[sweep]' (dask, pyarrow, pandas)"
        ) from None
    return pyarrow, pyarrow.parquet


def run_chunk(
    configs: Sequence[ScenarioConfig],
    engine: str = "auto",
    keep_logs: str = "none",
    threads: int | None = None,
) -> ChunkResult:
    """Simulate one chunk (structurally equal scenarios) as one batch; its metrics and logs.

    ``keep_logs``: ``all`` records the chunk's log and returns every member's;
    ``failed`` runs without a log, then runs the members whose outcome is not
    ``success`` again with one (the same scenarios and seeds: the same runs).
    ``threads``: cores the batch may use (default: numba's thread count).
    """
    import numba

    from formnav.results.metrics import run_metrics
    from formnav.sim.run import _simulate

    with _ENGINE:
        before = numba.get_num_threads()
        if threads is not None:
            most = int(numba.config.NUMBA_NUM_THREADS)  # type: ignore[attr-defined]
            numba.set_num_threads(max(1, min(threads, most)))
        try:
            start = time.perf_counter()
            keep = "log" if keep_logs == "all" else "none"
            log = _simulate(tuple(configs), False, None, engine, keep, scans=keep == "log")
            metrics = [run_metrics(log, b) for b in range(len(configs))]
            wall = time.perf_counter() - start
            logs: dict[int, RunLog] = {}
            if keep_logs == "all":
                logs = {b: log.member(b) for b in range(len(configs))}
            elif keep_logs == "failed":
                failed = [b for b, m in enumerate(metrics) if m["outcome"]["outcome"] != "success"]
                if failed:
                    again = _simulate(tuple(configs[b] for b in failed), False, None, engine, "log")
                    logs = {b: again.member(j) for j, b in enumerate(failed)}
        finally:
            numba.set_num_threads(before)
    return ChunkResult(metrics, wall, logs, socket.gethostname())


class _InlineExecutor(cf.Executor):
    """Runs each task when it is submitted, in this process (the default: one machine)."""

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> cf.Future[Any]:
        future: cf.Future[Any] = cf.Future()
        try:
            future.set_result(fn(*args, **kwargs))
        except Exception as exc:  # a failed task is reported by the driver, as on Dask
            future.set_exception(exc)
        return future


def inline_executor() -> cf.Executor:
    """The in-process executor: tasks run one after another, each on every core."""
    return _InlineExecutor()


@dataclass
class SweepResult:
    """What :func:`run_sweep` did."""

    out_dir: Path
    runs: int
    done_before: int
    done_now: int
    outcomes: Counter[str]
    wall_s: float
    sim_s: float
    complete: bool


def write_json(path: Path, data: Mapping[str, Any]) -> None:
    """``data`` as indented JSON at ``path``, written whole or not at all."""
    atomic_write(path, lambda p: p.write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8"))


def identity(spec: SweepSpec, base: Mapping[str, Any]) -> str:
    """Hash of the sweep file and base scenario: what a folder's runs were made from."""
    sweep = spec.model_dump(mode="json", exclude={"chunk", "engine"})  # they change no result
    text = json.dumps([sweep, base], sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _versions() -> dict[str, str]:
    out = {"formnav": __version__, "python": platform.python_version()}
    for name in ("numpy", "numba", "pyarrow", "dask", "distributed", "pandas"):
        module = sys.modules.get(name)
        if module is not None:
            out[name] = str(getattr(module, "__version__", "?"))
    return out


def prepare_folder(
    out_dir: Path, spec: SweepSpec, base: Mapping[str, Any], name: str, argv: Sequence[str]
) -> dict[str, Any]:
    """Create or reopen a sweep folder; return its manifest (refusing a stranger's folder)."""
    out_dir = out_dir.expanduser().resolve()
    if out_dir.exists() and not out_dir.is_dir():
        raise SweepError(f"-o: '{out_dir}' exists and is not a folder; choose another -o")
    key = identity(spec, base)
    manifest_path = out_dir / MANIFEST
    if out_dir.is_dir() and any(out_dir.iterdir()):
        if not manifest_path.is_file():
            raise SweepError(
                f"-o: '{out_dir}' is not empty and is not a formnav sweep folder; "
                "choose another -o so that nothing in it is overwritten"
            )
        try:
            old = json.loads(manifest_path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise SweepError(
                f"{manifest_path}: unreadable manifest ({exc}); use another -o"
            ) from None
        if old.get("identity") != key:
            raise SweepError(
                f"-o: '{out_dir}' holds the runs of another sweep (its sweep file or base "
                "scenario differ from these); choose another -o, or remove the folder"
            )
        if old.get("versions", {}).get("formnav") != __version__:
            raise SweepError(
                f"-o: the runs in '{out_dir}' were made by formnav "
                f"{old.get('versions', {}).get('formnav')}, this is {__version__}; "
                "results of two versions are not mixed: choose another -o"
            )
        manifest = dict(old)
    else:
        manifest = {
            "format": SWEEP_FORMAT,
            "name": name,
            "identity": key,
            "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "sweep": spec.model_dump(mode="json"),
            "base_scenario": base,
            "columns": spec.columns,
            "runs": spec.n_runs,
        }
    try:
        (out_dir / PARTS).mkdir(parents=True, exist_ok=True)
        for stale in (out_dir / PARTS).glob(".*.tmp"):  # a chunk a killed sweep was writing
            stale.unlink()
    except OSError as exc:
        raise SweepError(f"-o: cannot create '{out_dir}' ({exc.strerror or exc})") from None
    manifest.update(
        status="running", command=list(argv), versions=_versions(), host=socket.gethostname()
    )
    write_json(manifest_path, manifest)
    return manifest


def _part_files(out_dir: Path) -> list[Path]:
    return sorted((out_dir / PARTS).glob("*.parquet")) if (out_dir / PARTS).is_dir() else []


def stored_ids(out_dir: Path) -> set[str]:
    """Run ids already in the folder's table and parts."""
    _, pq = _pyarrow()
    ids: set[str] = set()
    files = _part_files(out_dir)
    if (out_dir / TABLE).is_file():
        files.append(out_dir / TABLE)
    for path in files:
        ids.update(pq.read_table(path, columns=["run_id"]).column("run_id").to_pylist())
    return ids


def load_table(out_dir: str | Path) -> Any:
    """The folder's table (what is stored so far) as a pyarrow Table, rows in run order."""
    pa, pq = _pyarrow()
    out_dir = Path(out_dir)
    files = _part_files(out_dir)
    if (out_dir / TABLE).is_file():
        files.insert(0, out_dir / TABLE)
    if not files:
        raise SweepError(f"'{out_dir}' holds no runs yet (no {TABLE}, no {PARTS}/)")
    table = pa.concat_tables([pq.read_table(p) for p in files], promote_options="permissive")
    return table.sort_by([("run", "ascending"), ("vehicle_index", "ascending")])


def chunks(runs: Sequence[Run], size: int) -> list[list[Run]]:
    """Runs grouped by structure (one batch each), ``size`` at most, in run order."""
    groups: dict[str, list[Run]] = {}
    for run in runs:
        groups.setdefault(structure_key(run.config), []).append(run)
    out = []
    for members in groups.values():
        out += [members[i : i + size] for i in range(0, len(members), size)]
    return out


def _rows(
    name: str, chunk: Sequence[Run], result: ChunkResult, columns: Sequence[str]
) -> list[dict[str, Any]]:
    rows = []
    share = result.wall_s / len(chunk)
    for run, metrics in zip(chunk, result.metrics, strict=True):
        head = {
            "sweep": name,
            "run": run.index,
            "run_id": run.run_id,
            "seed": run.seed,
            "sample": run.sample,
        }
        values = {key: cell(run.values.get(key)) for key in columns}
        tail = {
            "wall_time_s": share,
            "chunk_runs": len(chunk),
            "host": result.host,
            "formnav_version": result.version,
        }
        rows += [head | values | row | tail for row in metric_rows(metrics, run.config.vehicle_ids)]
    return rows


def cell(value: Any) -> Any:
    """A swept value as a table cell: scalars as they are, anything else as JSON text."""
    if value is None or isinstance(value, bool | int | float | str):
        return value
    return json.dumps(value, sort_keys=True)


def _store_chunk(out_dir: Path, chunk: Sequence[Run], rows: list[dict[str, Any]]) -> None:
    pa, pq = _pyarrow()
    table = pa.Table.from_pylist(rows)
    path = out_dir / PARTS / f"runs-{chunk[0].index:07d}-{chunk[0].run_id}.parquet"
    atomic_write(path, lambda p: pq.write_table(table, p))


def _store_logs(out_dir: Path, chunk: Sequence[Run], logs: Mapping[int, RunLog]) -> None:
    from formnav.results.io import write_run_dir

    for b, log in logs.items():
        write_run_dir(log, out_dir / LOGS / chunk[b].run_id, figures=False)


def consolidate(out_dir: Path) -> int:
    """Merge the parts into ``runs.parquet`` (written before any part is removed)."""
    _, pq = _pyarrow()
    parts = _part_files(out_dir)
    if not parts:
        return 0
    table = load_table(out_dir)
    atomic_write(out_dir / TABLE, lambda p: pq.write_table(table, p))
    for path in parts:
        path.unlink()
    return int(table.num_rows)


def warm_up(chunks: Sequence[Sequence[ScenarioConfig]], engine: str) -> None:
    """Compile (or load from the cache) the engine for each chunk given: run it once.

    The chunk itself: exactly the work the worker will do next, so that nothing it
    needs is compiled later, in parallel with another worker.
    """
    from formnav.sim.run import batch_metrics

    for configs in chunks:
        batch_metrics(list(configs), engine=engine, group=len(configs))


def each_worker_in_turn(client: Any, fn: Callable[..., Any], *args: Any) -> dict[str, Any]:
    """``fn(*args)`` on each worker of a Dask cluster, one after the other; results by worker.

    Not in parallel: first compilations of the engine into one cache, at the same time
    in several processes, can crash.
    """
    out: dict[str, Any] = {}
    for worker in sorted(client.scheduler_info()["workers"]):
        out.update(client.run(fn, *args, workers=[worker]))
    return out


def _warm_workers(client: Any, chunks: Sequence[Sequence[ScenarioConfig]], engine: str) -> None:
    """:func:`warm_up` on each worker in turn (:func:`each_worker_in_turn`)."""
    each_worker_in_turn(client, warm_up, [list(c) for c in chunks], engine)


def run_sweep(
    spec: SweepSpec,
    base: Mapping[str, Any],
    name: str,
    out_dir: str | Path,
    *,
    runs: Sequence[Run],
    client: Any = None,
    keep_logs: str = "none",
    threads: int | None = None,
    progress: bool = False,
    argv: Sequence[str] = (),
    on_chunk: Callable[[int, int], Any] | None = None,
) -> SweepResult:
    """Run the sweep's missing runs into ``out_dir``; merge the table when all are stored.

    ``runs``: :func:`formnav.sweep.spec.resolve_runs` of ``spec``.  ``client``: a
    ``distributed.Client`` (``None``: this process, every core).  ``threads``: cores
    per chunk on each worker.  ``on_chunk(done, total)`` after each stored chunk.
    """
    from tqdm.auto import tqdm

    if keep_logs not in KEEP_LOGS:
        raise SweepError(
            f"--keep-logs: unknown value {keep_logs!r}; use one of {', '.join(KEEP_LOGS)}"
        )
    _pyarrow()
    start = time.perf_counter()
    out = Path(out_dir).expanduser().resolve()
    manifest = prepare_folder(out, spec, base, name, argv)
    ids = [r.run_id for r in runs]
    if len(set(ids)) != len(ids):
        seen: dict[str, int] = {}
        for r in runs:
            if r.run_id in seen:
                raise SweepError(
                    f"runs {seen[r.run_id]} and {r.index} are the same scenario and seed "
                    f"({r.values}); remove the repeated value from the space"
                )
            seen[r.run_id] = r.index
    done = stored_ids(out)
    todo = [r for r in runs if r.run_id not in done]
    groups = chunks(todo, spec.chunk)
    columns = list(manifest["columns"])
    outcomes: Counter[str] = Counter()
    sim_s = 0.0
    finished = len(runs) - len(todo)
    if client is None:  # one process: the first chunk loads (or compiles) the engine
        if progress and groups:
            print(
                "formnav: the first chunk also loads the compiled engine (about a minute the "
                "first time, then from the cache)",
                file=sys.stderr,
            )
        executor: cf.Executor = inline_executor()
        window = 1
    else:
        if progress and groups:
            print(
                "formnav: loading the compiled engine on each worker in turn (about a minute "
                "per worker the first time, then from the cache)",
                file=sys.stderr,
            )
        _warm_workers(client, [[r.config for r in g] for g in _first_of_each(groups)], spec.engine)
        executor = client.get_executor(pure=False)
        window = 2 * max(1, len(client.scheduler_info()["workers"]))
    bar = tqdm(
        total=len(runs), initial=finished, disable=not progress, desc="runs", unit="run",
        dynamic_ncols=True,
    )  # fmt: skip
    pending: dict[cf.Future[ChunkResult], list[Run]] = {}
    queue: Iterator[list[Run]] = iter(groups)
    try:
        with bar:
            while True:
                while len(pending) < window:
                    chunk = next(queue, None)
                    if chunk is None:
                        break
                    configs = [r.config for r in chunk]
                    future = executor.submit(run_chunk, configs, spec.engine, keep_logs, threads)
                    pending[future] = chunk
                if not pending:
                    break
                ready, _ = cf.wait(list(pending), return_when=cf.FIRST_COMPLETED)
                for future in ready:
                    chunk = pending.pop(future)
                    result = future.result()
                    if result.version != __version__:
                        raise SweepError(
                            f"worker {result.host} runs formnav {result.version}, this "
                            f"machine {__version__}; install one version everywhere"
                        )
                    _store_logs(out, chunk, result.logs)
                    _store_chunk(out, chunk, _rows(name, chunk, result, columns))
                    sim_s += result.wall_s
                    outcomes.update(m["outcome"]["outcome"] for m in result.metrics)
                    finished += len(chunk)
                    bar.update(len(chunk))
                    bar.set_postfix_str(_counts(outcomes), refresh=False)
                    if on_chunk is not None:
                        on_chunk(finished, len(runs))
    finally:
        for future in pending:
            future.cancel()
    rows = consolidate(out)  # the loop ended: every missing run is stored
    manifest.update(
        status="complete",
        table=TABLE,
        rows=rows or manifest.get("rows"),
    )
    write_json(out / MANIFEST, manifest)
    return SweepResult(
        out, len(runs), len(runs) - len(todo), len(todo), outcomes,
        time.perf_counter() - start, sim_s, True,
    )  # fmt: skip


def _first_of_each(groups: Sequence[list[Run]]) -> list[list[Run]]:
    seen: dict[str, list[Run]] = {}
    for g in groups:
        seen.setdefault(structure_key(g[0].config), g)
    return list(seen.values())


def _counts(outcomes: Counter[str]) -> str:
    return " ".join(f"{name} {outcomes[name]}" for name in OUTCOMES if outcomes[name])
