"""The side-by-side comparison: the paper's method, navground's ORCA and HL, each with the filter.

``formnav baselines -o DIR`` runs every compared controller on the same draws of a suite
level (the packaged sweep ``suite-1`` by default: the same scenarios, seeds and common
random numbers for every controller), stores one Parquet table per controller in
``DIR`` (one row per vehicle and run, the columns of ``formnav sweep``), and writes the
table of :func:`summary` as Markdown.  A stopped comparison resumes: a controller whose
table is in ``DIR`` is not run again.
"""

from __future__ import annotations

import concurrent.futures as cf
import json
import multiprocessing
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from formnav.baselines.settings import BaselineSettings, baseline_settings

#: The compared controllers: label → (controller, CBF filter, suite variant).
COMPARED: dict[str, tuple[str, bool, str]] = {
    "paper": ("paper", False, "paper"),
    "paper+cbf": ("paper", True, "paper"),
    "robust": ("paper", False, "robust"),
    "robust+cbf": ("paper", True, "robust"),
    "orca": ("orca", False, "paper"),
    "orca+cbf": ("orca", True, "paper"),
    "hl": ("hl", False, "paper"),
    "hl+cbf": ("hl", True, "paper"),
}
#: Runs of one task (one batch in one worker process).
CHUNK = 125


class StudyError(ValueError):
    """A comparison that cannot run as asked (the message says why)."""


@dataclass(frozen=True)
class Task:
    """One batch of one controller: the scenarios and each run's identity columns."""

    label: str
    settings: dict[str, Any]
    configs: tuple[Any, ...]
    heads: tuple[dict[str, Any], ...]


def suite_runs(sweep: str, samples: int) -> dict[str, list[Any]]:
    """The first ``samples`` draws of a sweep, per variant (:class:`formnav.sweep.spec.Run`)."""
    from formnav.sweep.spec import load_sweep, resolve_runs

    spec, base, _ = load_sweep(sweep)
    if not spec.space.random:
        raise StudyError(f"sweep: {sweep} has no random draws to compare controllers on")
    if samples > spec.space.samples:
        raise StudyError(
            f"--samples: {sweep} has {spec.space.samples} draws; ask for at most that many"
        )
    spec = spec.model_copy(update={"space": spec.space.model_copy(update={"samples": samples})})
    out: dict[str, list[Any]] = {}
    for run in resolve_runs(spec, base):
        out.setdefault(str(run.values.get("variant") or ""), []).append(run)
    return out


def run_task(task: Task) -> list[dict[str, Any]]:
    """The table rows of one batch (called in a worker process)."""
    import numba

    from formnav.baselines.run import run_baseline
    from formnav.results.metrics import run_metrics
    from formnav.sweep.table import metric_rows

    numba.set_num_threads(1)  # one core per worker
    settings = BaselineSettings.model_validate(task.settings)
    start = time.perf_counter()
    log, extra = run_baseline(task.configs, settings)
    wall = (time.perf_counter() - start) / len(task.configs)
    steps = task.configs[0].time.steps
    period_steps = max(1, round(settings.control_period / task.configs[0].time.dt))
    periods = -(-steps // period_steps)
    rows: list[dict[str, Any]] = []
    for b, (cfg, head) in enumerate(zip(task.configs, task.heads, strict=True)):
        tail = {
            "filter_share": float(extra["filter_periods"][b]) / periods,
            "filter_fallbacks": int(extra["filter_fallbacks"][b]),
            "wall_time_s": wall,
        }
        arrived = extra["time_to_goal"][b]
        for i, row in enumerate(metric_rows(run_metrics(log, b), cfg.vehicle_ids)):
            reach = {"time_to_goal_s": float(arrived[i]) if np.isfinite(arrived[i]) else None}
            rows.append(head | {"controller": task.label} | row | reach | tail)
    return rows


def tasks(label: str, runs: Sequence[Any], base: BaselineSettings, chunk: int) -> list[Task]:
    """The batches of one controller (runs grouped by structure, ``chunk`` at most)."""
    from formnav.sweep.runner import cell, chunks

    controller, cbf, _ = COMPARED[label]
    settings = base.model_copy(update={"controller": controller, "cbf": cbf}).model_dump()
    out = []
    for group in chunks(list(runs), chunk):
        heads = tuple(
            {"run": r.index, "run_id": r.run_id, "seed": r.seed, "sample": r.sample}
            | {key: cell(value) for key, value in r.values.items() if key != "variant"}
            for r in group
        )  # the draw's sampled values, as the sweep's table has them
        out.append(Task(label, settings, tuple(r.config for r in group), heads))
    return out


def run_comparison(
    out_dir: str | Path,
    *,
    sweep: str = "suite-1",
    samples: int = 1000,
    labels: Sequence[str] = tuple(COMPARED),
    settings: BaselineSettings | None = None,
    workers: int = 2,
    chunk: int = CHUNK,
    progress: Callable[[str, int, int], Any] | None = None,
) -> dict[str, float]:
    """Run every controller of ``labels`` not yet stored in ``out_dir``; wall time per label [s].

    ``progress(label, done, total)`` is called as the runs of each controller finish.
    """
    unknown = [name for name in labels if name not in COMPARED]
    if unknown:
        raise StudyError(
            f"--only: unknown controller {', '.join(map(repr, unknown))}; use among "
            f"{', '.join(COMPARED)}"
        )
    if workers < 1 or chunk < 1:
        raise StudyError("--workers and the chunk size must be at least 1")
    import pyarrow as pa
    import pyarrow.parquet as pq

    from formnav._version import __version__
    from formnav.results.io import atomic_write
    from formnav.sweep.runner import write_json

    base = settings or baseline_settings()
    out = Path(out_dir)
    identity = {
        "sweep": sweep,
        "samples": samples,
        "settings": base.model_dump(),
        "formnav_version": __version__,
    }
    meta_path = out / "meta.json"
    meta = json.loads(meta_path.read_text()) if meta_path.exists() else {}
    if meta and meta.get("identity") != identity:
        theirs = meta.get("identity", {})
        differ = [k for k in identity if theirs.get(k) != identity[k]] or ["its identity"]
        raise StudyError(
            f"{out}: holds a comparison made with another {', '.join(differ)} "
            f"({', '.join(f'{k}={theirs.get(k)!r}' for k in differ if k != 'settings')}); "
            "use another folder, or remove this one to start again"
        )
    if out.exists() and not meta and any(out.iterdir()):
        raise StudyError(f"{out}: not empty and not a comparison folder; use another folder")
    out.mkdir(parents=True, exist_ok=True)
    todo = [name for name in labels if not (out / f"{name}.parquet").exists()]
    walls: dict[str, float] = {}
    if not todo:
        return walls
    variants = suite_runs(sweep, samples)
    first = next(iter(variants.values()))[0].config
    meta.update({"identity": identity, "dt": first.time.dt,
                 "goal_tolerance": first.outcome.goal_tolerance})  # fmt: skip
    context = multiprocessing.get_context("spawn")  # numba's threads do not survive a fork
    with cf.ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
        for name in todo:
            variant = COMPARED[name][2]
            if variant not in variants:
                raise StudyError(f"sweep: {sweep} has no variant {variant!r} for {name}")
            runs = variants[variant]
            start = time.perf_counter()
            rows: list[dict[str, Any]] = []
            done = 0
            if progress is not None:
                progress(name, 0, len(runs))
            futures = [pool.submit(run_task, t) for t in tasks(name, runs, base, chunk)]
            for future in cf.as_completed(futures):
                part = future.result()
                rows += part
                done += len({r["run"] for r in part})
                if progress is not None:
                    progress(name, done, len(runs))
            rows.sort(key=lambda r: (r["run"], r["vehicle_index"]))
            table = pa.Table.from_pylist(rows)  # whole or absent: a stop never leaves half
            atomic_write(out / f"{name}.parquet", partial(pq.write_table, table))
            walls[name] = time.perf_counter() - start
            meta.setdefault("wall_time_s", {})[name] = walls[name]
            write_json(meta_path, meta)
    return walls


def load_runs(out_dir: str | Path) -> Any:
    """Every stored controller's rows, as one pandas DataFrame (column ``controller``)."""
    import pandas as pd

    files = sorted(Path(out_dir).glob("*.parquet"))
    if not files:
        raise StudyError(f"{out_dir}: no controller table here; run `formnav baselines -o DIR`")
    return pd.concat([pd.read_parquet(f) for f in files], ignore_index=True)


def summary(table: Any) -> Any:
    """One row per controller: the rates [%], the margins, formation error and time to goal.

    * ``safety``: no collision and no time closer than a pair's ``R_int``;
    * ``goal``: the leader ends within ``outcome.goal_tolerance`` of its goal;
    * ``success``: the outcome ``success`` (leader at its goal, every follower on its node);
    * ``collision``: runs with a contact; ``deadlock``: that outcome; ``breach``: runs below
      ``R_int``;
    * ``converged``: share of the followers that reached their node at all [%]; ``mean_d``
      / ``max_d``: those followers' RMS and largest distance to their nodes from their first
      arrival on, averaged over the runs [m];
    * ``time_to_goal``: the median time from which the leader stayed at its goal (within
      ``outcome.goal_tolerance``, to the control period), over the runs where it did [s];
    * ``filter``: share of control periods in which the filter changed a command [%].
    """
    import pandas as pd

    order = [name for name in COMPARED if name in set(table.controller)]
    rows = []
    for name in order:
        runs = table[table.controller == name]
        leader = runs[runs.vehicle_index == 0].set_index("run")
        followers = runs[runs.vehicle_index > 0]
        breach = leader.time_below_r_int_s > 0
        collision = leader.collisions > 0  # whatever the outcome (non_finite comes first)
        goal = leader.settled.astype(bool)  # within outcome.goal_tolerance at the end
        rms = pd.to_numeric(followers.rms_d_after_converge_m, errors="coerce")
        dmax = pd.to_numeric(followers.max_d_after_converge_m, errors="coerce")
        reach = pd.to_numeric(leader.time_to_goal_s, errors="coerce").dropna()
        rows.append({
            "controller": name,
            "runs": len(leader),
            "safety": 100.0 * float((~breach & ~collision).mean()),
            "goal": 100.0 * float(goal.mean()),
            "success": 100.0 * float((leader.outcome == "success").mean()),
            "collision": 100.0 * float(collision.mean()),
            "deadlock": 100.0 * float((leader.outcome == "deadlock").mean()),
            "breach": int(breach.sum()),
            "min_pair_margin": float(pd.to_numeric(leader.min_pair_margin_to_r_int_m).min()),
            "converged": 100.0 * float(rms.notna().mean()),
            "mean_d": float(rms.groupby(followers.run).mean().mean()),
            "max_d": float(dmax.groupby(followers.run).max().mean()),
            "time_to_goal": float(reach.median()) if len(reach) else float("nan"),
            "filter": 100.0 * float(leader.filter_share.mean()),
        })  # fmt: skip
    return pd.DataFrame(rows).set_index("controller")


#: Column headers of the Markdown table.
HEADERS = {
    "runs": "runs",
    "safety": "safety %",
    "goal": "goal %",
    "success": "success %",
    "collision": "collision %",
    "deadlock": "deadlock %",
    "breach": "runs below R_int",
    "min_pair_margin": "min margin to R_int [m]",
    "converged": "followers converged %",
    "mean_d": "mean d [m]",
    "max_d": "max d [m]",
    "time_to_goal": "time to goal [s]",
    "filter": "filter active %",
}


def markdown_table(df: Any) -> str:
    """:func:`summary` as a Markdown table."""
    lines = ["| controller | " + " | ".join(HEADERS[c] for c in df.columns) + " |"]
    lines.append("|---|" + "---:|" * len(df.columns))
    for name, row in df.iterrows():
        cells = []
        for col in df.columns:
            value = row[col]
            if col in ("runs", "breach"):
                cells.append(f"{int(value):,}")
            elif col in ("min_pair_margin", "mean_d", "max_d"):
                cells.append(f"{value:.2f}")
            else:
                cells.append(f"{value:.1f}")
        lines.append(f"| `{name}` | " + " | ".join(cells) + " |")
    return "\n".join(lines)


INTRO = """\
# Baselines: the paper's method against ORCA and HL, each with a CBF safety filter

Generated by `{command}`; do not edit by hand (rerun the command).

Every controller runs the same {runs:,} draws of the suite level `{sweep}` (the same
scenarios, seeds and perturbations), through formnav's time loop: the same vehicles and
limits, the same formation block computing the followers' virtual targets, the same run
monitor and outcomes. Only the command each vehicle applies differs:

- `paper`, `robust`: the paper's law (eqs. (2)–(23)) on the scenario's `paper` or `robust`
  preset;
- `orca`, `hl`: navground {navground}'s ORCA and HL behaviours with bicycle kinematics on
  every vehicle, the leader driving to its goal and each follower to its virtual target. The
  virtual targets are formnav's formation block (eqs. (15)–(19)) on the navground leader's
  pose and commands, and the formation changes shape (SFR) when the leader's action selection,
  which still watches the obstacles, says so; each vehicle is a disc at its footprint's centre
  for navground, which sees the true obstacles;
- `+cbf`: the same controller with the control-barrier-function QP filter (OSQP through
  qpsolvers) on the fleet's commands, against obstacles and between pairs (described in
  [`safety.md`](safety.md), "The CBF-QP safety filter").

Commands are computed every {period:g} s and held over the period (the paper's law alone
acts at every {dt:g} s step); the acceleration and steering limits act on every command.
One run under any of them, with its figures and animation: `formnav run SCENARIO
--controller orca --cbf`.

Columns: *safety*, no collision and no time closer than a pair's `R_int`; *goal*, the leader
ends within {tol:g} m of its goal; *success*, the outcome `success` (the leader at its goal and
every follower within {tol:g} m of its node); *collision*, runs with a contact; *deadlock*, that
outcome; *followers converged*, the share of followers that reached their node at all; *mean d*
/ *max d*: those followers' RMS and largest distance to their nodes from their first arrival
on, averaged over the runs; *time to goal*: the median time from which the leader stayed within
{tol:g} m of its goal (to {period:g} s), over the runs where it did;
*filter active*: share of control periods in which the filter changed a command.

"""


def write_markdown(
    out_dir: str | Path, path: str | Path | None = None, command: Sequence[str] = ()
) -> Path:
    """Write the comparison's Markdown (default ``out_dir/baselines.md``); its path."""
    from importlib.metadata import PackageNotFoundError, version

    out = Path(out_dir)
    table = load_runs(out)
    meta_path = out / "meta.json"
    meta = json.loads(meta_path.read_text()) if meta_path.exists() else {}
    settings = BaselineSettings.model_validate(meta.get("identity", {}).get("settings", {}))
    df = summary(table)
    try:
        navground = version("navground")
    except PackageNotFoundError:
        navground = "(not installed)"
    text = INTRO.format(
        command=" ".join(command) or "formnav baselines -o DIR",
        runs=int(df.runs.max()) if len(df) else 0,
        sweep=meta.get("identity", {}).get("sweep", "?"),
        navground=navground,
        period=settings.control_period,
        dt=meta.get("dt", float("nan")),
        tol=meta.get("goal_tolerance", float("nan")),
    )
    walls = meta.get("wall_time_s", {})
    lines = [text + markdown_table(df), ""]
    if walls:
        lines.append(
            "Wall time per controller on this machine: "
            + ", ".join(f"`{k}` {v:.0f} s" for k, v in walls.items() if k in df.index)
            + "."
        )
        lines.append("")
    fallbacks = table[table.vehicle_index == 0].groupby("controller").filter_fallbacks.sum()
    if fallbacks.any():
        lines.append(
            "Periods in which the filter found no accurate QP solution and stopped the fleet: "
            + ", ".join(f"`{k}` {int(v)}" for k, v in fallbacks.items() if v)
            + "."
        )
        lines.append("")
    dest = Path(path) if path is not None else out / "baselines.md"
    dest.parent.mkdir(parents=True, exist_ok=True)
    dest.write_text("\n".join(lines), encoding="utf-8")
    return dest
