"""Experiments: a sweep file's parameter space run on the batch engine into a Parquet table.

:func:`sweep` is what ``formnav sweep SWEEP.yaml -o DIR`` runs: it resolves every run
(:mod:`formnav.sweep.spec`), opens the executor — this process, a local
``dask.distributed`` cluster of ``workers`` processes, or the cluster at
``scheduler`` — and runs the missing runs in chunks (:mod:`formnav.sweep.runner`).
:mod:`formnav.sweep.report` draws the stored table.  Needs the ``sweep`` extra
(pyarrow and pandas; Dask for a cluster).
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from formnav.sweep.runner import KEEP_LOGS, SweepResult, load_table, run_sweep
from formnav.sweep.spec import SweepError, SweepSpec, load_sweep, resolve_runs

__all__ = [
    "KEEP_LOGS",
    "SweepError",
    "SweepResult",
    "SweepSpec",
    "load_sweep",
    "load_table",
    "open_client",
    "resolve_runs",
    "sweep",
]


@contextlib.contextmanager
def open_client(scheduler: str | None, workers: int | None) -> Iterator[tuple[Any, int | None]]:
    """``(client, threads per chunk)``: ``(None, None)`` for this process alone.

    ``scheduler``: the address of a running Dask scheduler (``tcp://HOST:PORT``);
    ``workers``: start a ``LocalCluster`` of that many single-threaded worker
    processes, the machine's cores shared among them.
    """
    if scheduler is None and workers is None:
        yield None, None
        return
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise SweepError(
            "--scheduler / --workers need Dask: pip install 'formnav[sweep]'"
        ) from None
    if scheduler is not None:
        try:
            client = Client(scheduler, timeout="20s")  # type: ignore[no-untyped-call]
        except OSError as exc:
            raise SweepError(
                f"--scheduler: cannot reach a Dask scheduler at {scheduler} ({exc}); start one "
                "with `dask scheduler` and workers with `dask worker ADDRESS --nthreads 1`"
            ) from None
        with client:
            yield client, None
        return
    assert workers is not None
    cores = os.cpu_count() or 1
    cluster = LocalCluster(  # type: ignore[no-untyped-call]
        n_workers=workers,
        threads_per_worker=1,
        processes=True,
        dashboard_address=None,
        silence_logs=40,  # errors only
    )
    with cluster, Client(cluster) as client:  # type: ignore[no-untyped-call]
        yield client, max(1, cores // workers)


def sweep(
    path: str | Path,
    out_dir: str | Path | None = None,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    keep_logs: str = "none",
    chunk: int | None = None,
    progress: bool = False,
    argv: Sequence[str] = (),
) -> SweepResult:
    """Run (or finish) the sweep file ``path`` into ``out_dir`` (default ``out/sweeps/<name>``).

    Runs already stored in ``out_dir`` are not run again.  Returns what was done;
    the table is ``out_dir/runs.parquet`` (:func:`load_table`).
    """
    from tqdm.auto import tqdm

    spec, base, name = load_sweep(path)
    if chunk is not None:
        spec = spec.model_copy(update={"chunk": chunk})
    out = Path(out_dir) if out_dir is not None else Path("out") / "sweeps" / name
    with tqdm(total=spec.n_runs, disable=not progress, desc="checking runs", unit="run") as bar:
        runs = resolve_runs(spec, base, bar.update)
    with open_client(scheduler, workers) as (client, threads):
        return run_sweep(
            spec, base, name, out, runs=runs, client=client, keep_logs=keep_logs,
            threads=threads, progress=progress, argv=argv,
        )  # fmt: skip
