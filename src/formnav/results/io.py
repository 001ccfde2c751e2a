"""Writers of a run directory.  They only read the :class:`~formnav.results.log.RunLog`.

A run directory holds ``trajectory.csv`` (and/or ``trajectory.parquet``), ``run.json``,
``metrics.json``, ``scenario.resolved.yaml``, ``log.npz`` (the whole
:class:`~formnav.results.log.RunLog`, read back with
:meth:`~formnav.results.log.RunLog.load`), ``figures/`` and, on request, ``animation.gif``
and ``replay.html``.

Writing never destroys what a user made and a folder never mixes two runs:

* an existing directory is replaced only if it is empty or a formnav run directory (it
  has a ``run.json``); files a user added to a run directory are carried over;
* every output is first written to a hidden sibling, ``.<name>.formnav-partial/``,
  marked ``UNFINISHED``; only when all of them are written does it take the place of
  the directory (the previous run moves aside and is then deleted).  An interrupt, a
  full disk or any error removes the partial folder and leaves the directory as it was;
  a folder left by a killed process is marked ``UNFINISHED`` and the next run to the
  same directory replaces it;
* :func:`check_writable` tries the location before a simulation starts;
* ``formnav run`` records the log into memory-mapped files in ``.<name>.formnav-spill/``
  (:func:`open_spill`), removed when the run ends, so memory does not grow with the
  run's length.
"""

from __future__ import annotations

import csv
import errno
import json
import os
import platform
import shutil
import sys
import tempfile
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from formnav.results.log import RunLog
from formnav.results.metrics import run_metrics
from formnav.scenario import dump_scenario
from formnav.sim.layout import initial_poses
from formnav.sim.records import Mode

__all__ = [
    "ANIMATION_NAME",
    "LOG_NAME",
    "OWN_FILES",
    "REPLAY_NAME",
    "RUN_DIR",
    "TRAJECTORY_FORMATS",
    "UNFINISHED_NAME",
    "OutputError",
    "OutputKind",
    "check_writable",
    "open_spill",
    "prepare_output_dir",
    "prepare_run_dir",
    "spill_dir",
    "staged_output",
    "staging_dir",
    "write_run_dir",
    "write_trajectory_csv",
    "write_trajectory_parquet",
]

#: File name of the saved :class:`~formnav.results.log.RunLog` in a run directory.
LOG_NAME = "log.npz"
#: Default animation of a run directory (``formnav run --animate``, ``formnav animate``).
ANIMATION_NAME = "animation.gif"
#: Default browser replay of a run directory (``formnav run --replay``, ``formnav replay``).
REPLAY_NAME = "replay.html"
#: Files formnav writes (and may replace) at the top of a run directory; ``run.json``
#: is written last and marks a complete run.  ``animation.gif`` is written only by
#: ``formnav run --animate`` (or ``formnav animate``), ``replay.html`` by ``formnav run
#: --replay`` (or ``formnav replay``).
OWN_FILES: tuple[str, ...] = (
    "trajectory.csv",
    "trajectory.parquet",
    "scenario.resolved.yaml",
    "metrics.json",
    LOG_NAME,
    ANIMATION_NAME,
    REPLAY_NAME,
    "run.json",
)
#: Marker file of a run directory whose outputs are still being written.
UNFINISHED_NAME = "UNFINISHED"
#: What ``formnav run --trajectory`` writes: ``trajectory.csv``, ``.parquet`` or both.
TRAJECTORY_FORMATS = ("csv", "parquet", "both")

#: Columns of ``trajectory.csv``, after ``t`` and ``vehicle``.
CSV_COLUMNS: tuple[str, ...] = (
    "x",
    "y",
    "theta",
    "v",
    "gamma",
    "mode",
    "target_x",
    "target_y",
    "target_theta",
    "target_v",
    "target_c",
    "ex",
    "ey",
    "etheta",
    "d",
    "v_raw",
    "gamma_raw",
    "lyapunov",
    "psi",
    "stopped",
    "h",
    "l",
    "formation",
)
_MODE_NAMES = {int(m): m.name.lower() for m in Mode}


class OutputError(RuntimeError):
    """An output directory cannot be written without losing a user's files."""


def staging_dir(out_dir: Path) -> Path:
    """The hidden sibling where the outputs of ``out_dir`` are written before they replace it."""
    return out_dir.parent / f".{out_dir.name}.formnav-partial"


def spill_dir(out_dir: Path) -> Path:
    """The hidden sibling where a CLI run keeps its log as memory-mapped files while it runs."""
    return out_dir.parent / f".{out_dir.name}.formnav-spill"


def open_spill(out_dir: Path) -> Path:
    """A fresh :func:`spill_dir` (one left by a killed run is replaced); returns it."""
    spill = spill_dir(out_dir)
    _clear_staging(spill)
    spill.mkdir(parents=True)
    (spill / UNFINISHED_NAME).write_text(
        "formnav keeps a running simulation's log here; it is removed when the run ends\n",
        encoding="utf-8",
    )
    return spill


def _aside_dir(out_dir: Path) -> Path:
    return out_dir.parent / f".{out_dir.name}.formnav-old"


@dataclass(frozen=True)
class OutputKind:
    """A kind of folder formnav writes whole (:func:`staged_output`): a run or a ROS bag.

    Attributes
    ----------
    noun : str
        What the folder holds, in messages (``run``, ``bag``).
    description : str
        How the folder is recognised, in messages (``formnav run directory``).
    command : str
        The command that writes it (``formnav run``).
    contents : str
        What is written, in messages (``the outputs``, ``the bag``).
    is_ours : callable
        ``is_ours(path)``: whether an existing folder is one formnav wrote (and may replace).
    carry_over : callable
        ``carry_over(old, new)``: moves the files a user added to ``old`` into ``new``.
    nested : bool
        The content is made by its own writer as the folder ``<stage>/<name>`` (which must
        not exist yet) rather than in the staging folder itself.
    """

    noun: str
    description: str
    command: str
    contents: str
    is_ours: Callable[[Path], bool]
    carry_over: Callable[[Path, Path], None]
    nested: bool = False


def prepare_output_dir(out_dir: Path, kind: OutputKind) -> Path:
    """Check that ``out_dir`` may be (re)written as a ``kind`` folder; return its resolved path.

    Refuses a path that is a file, the root directory and a non-empty directory that is
    not one formnav wrote (``kind.is_ours``).  The path is resolved first (``..``,
    symbolic links), so ``some/missing/..`` is checked as the directory it names.
    """
    out_dir = Path(out_dir).expanduser().resolve()
    if out_dir.exists() and not out_dir.is_dir():
        raise OutputError(
            f"output path '{out_dir}' exists and is not a directory; choose another -o"
        )
    if out_dir.is_dir() and any(out_dir.iterdir()) and not kind.is_ours(out_dir):
        raise OutputError(
            f"output directory '{out_dir}' is not empty and is not a {kind.description}; "
            "choose another -o so that nothing in it is overwritten"
        )
    if out_dir.parent == out_dir:
        raise OutputError(f"cannot write a {kind.noun} into the root directory '{out_dir}'; use -o")
    return out_dir


def prepare_run_dir(out_dir: Path) -> Path:
    """:func:`prepare_output_dir` for a run directory (:data:`RUN_DIR`)."""
    return prepare_output_dir(out_dir, RUN_DIR)


def check_writable(out_dir: Path) -> Path:
    """:func:`prepare_run_dir`, then try writing beside ``out_dir``; return its resolved path.

    Called before a simulation, so a read-only or missing location is reported before
    the work, not after it.  Creates the missing parent directories.
    """
    out_dir = prepare_run_dir(out_dir)
    try:
        out_dir.parent.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".formnav-probe-", dir=out_dir.parent)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise OutputError(
            f"cannot write to '{out_dir.parent}' ({exc.strerror or exc}); choose another -o"
        ) from None
    return out_dir


def _clear_staging(stage: Path, noun: str = "run") -> None:
    """Remove a partial or spill folder of an unfinished output (or refuse a stranger's)."""
    if not stage.exists():
        return
    if not (stage / UNFINISHED_NAME).is_file():
        raise OutputError(
            f"'{stage}' exists and is not an unfinished formnav {noun}; move it away and rerun"
        )
    shutil.rmtree(stage)


def _carry_over_run(old: Path, new: Path) -> None:
    """Move the files a user added to the run directory ``old`` into ``new``."""
    from formnav.viz.plots import FIGURE_NAMES

    own = {*OWN_FILES, "figures", UNFINISHED_NAME}
    own_figures = {f"{name}.png" for name in FIGURE_NAMES}
    for entry in old.iterdir():
        if entry.name not in own:
            os.replace(entry, new / entry.name)
    figures = old / "figures"
    if figures.is_dir():
        for entry in figures.iterdir():
            if entry.name not in own_figures and not (new / "figures" / entry.name).exists():
                os.replace(entry, new / "figures" / entry.name)


#: A run directory: recognised by its ``run.json``; figures a user added are kept too.
RUN_DIR = OutputKind(
    noun="run",
    description="formnav run directory",
    command="formnav run",
    contents="the outputs",
    is_ours=lambda path: (path / "run.json").is_file(),
    carry_over=_carry_over_run,
)


def _swap_in(content: Path, out_dir: Path, kind: OutputKind) -> None:
    """Put the finished folder ``content`` in the place of ``out_dir``.

    An earlier output moves aside, the new one takes its name, the files a user added to
    the earlier one are carried over, and the earlier one is deleted.
    """
    if out_dir.is_dir() and not any(out_dir.iterdir()):
        out_dir.rmdir()
    if not out_dir.exists():
        os.replace(content, out_dir)
        return
    aside = _aside_dir(out_dir)
    os.replace(out_dir, aside)
    try:
        os.replace(content, out_dir)
    except BaseException:
        os.replace(aside, out_dir)
        raise
    kind.carry_over(aside, out_dir)
    shutil.rmtree(aside)


def _recover(out_dir: Path, kind: OutputKind) -> None:
    """Finish a replacement that a killed process left half done (``.<name>.formnav-old``)."""
    aside = _aside_dir(out_dir)
    if not aside.exists():
        return
    if not kind.is_ours(aside):
        raise OutputError(
            f"'{aside}' exists and is not a {kind.description}; move it away and rerun"
        )
    if not out_dir.exists():  # stopped between the two renames: the earlier one comes back
        os.replace(aside, out_dir)
        return
    kind.carry_over(aside, out_dir)
    shutil.rmtree(aside)


@contextmanager
def staged_output(out_dir: Path, kind: OutputKind) -> Iterator[Path]:
    """Yield where to write the outputs of ``out_dir``; put them in its place at the end.

    ``out_dir`` comes from :func:`prepare_output_dir`.  The outputs are written to
    :func:`staging_dir` (marked ``UNFINISHED``; with ``kind.nested``, to the folder
    ``<stage>/<name of out_dir>``, which the writer creates) and replace ``out_dir``
    only when the block ends without an error (moved in, the earlier one aside).  An error, an
    interrupt or a full disk removes the staging folder and leaves ``out_dir`` as it was.

    Raises
    ------
    OutputError
        Writing failed (the message names the file and says how to go on), or a
        stranger's folder sits where the staging or aside folder goes.
    """
    stage = staging_dir(out_dir)
    ours = False  # remove the staging folder on failure only once it is ours
    try:
        out_dir.parent.mkdir(parents=True, exist_ok=True)
        _recover(out_dir, kind)
        _clear_staging(stage, kind.noun)
        stage.mkdir()
        ours = True
        (stage / UNFINISHED_NAME).write_text(
            f"formnav is writing a {kind.noun} here, or was stopped while writing it; the "
            f"next `{kind.command}` to '{out_dir}' replaces this folder.\n",
            encoding="utf-8",
        )
        if kind.nested:
            yield stage / out_dir.name
            _swap_in(stage / out_dir.name, out_dir, kind)
            shutil.rmtree(stage)
        else:
            yield stage
            (stage / UNFINISHED_NAME).unlink()
            _swap_in(stage, out_dir, kind)
    except OSError as exc:
        if ours:
            shutil.rmtree(stage, ignore_errors=True)
        where = f" ({exc.filename})" if getattr(exc, "filename", None) else ""
        hint = "free some space" if exc.errno == errno.ENOSPC else "check the location"
        raise OutputError(
            f"cannot write {kind.contents} to '{out_dir}': {exc.strerror or exc}{where}; "
            f"'{out_dir}' is as it was; {hint} or choose another -o"
        ) from None
    except BaseException:
        if ours:
            shutil.rmtree(stage, ignore_errors=True)
        raise


def atomic_write(path: Path, write: Callable[[Path], Any]) -> None:
    """``write(tmp)`` to a hidden sibling, then rename it to ``path`` (removed on failure)."""
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def _atomic_write(path: Path, text: str) -> None:
    atomic_write(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))


def write_trajectory_csv(log: RunLog, path: Path, b: int = 0) -> None:
    """One row per vehicle per recorded step: pose at ``t``, commands over ``[t, t+dt]``."""
    ids = log.vehicle_ids(b)
    t_len, _, n = log.shape
    tmp = path.with_name(f".{path.name}.tmp")
    names = list(log.configs[b].formation.shapes)
    columns = {name: log[name][:, b, :] for name in CSV_COLUMNS if name != "formation"}
    columns["formation"] = log["shape"][:, b, :]
    with tmp.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh)
        writer.writerow(["t", "vehicle", *CSV_COLUMNS])
        for k in range(t_len):
            tk = f"{log.t[k]:.6g}"
            for i in range(n):
                row: list[Any] = [tk, ids[i]]
                for name in CSV_COLUMNS:
                    value = columns[name][k, i]
                    if name == "mode":
                        row.append(_MODE_NAMES.get(int(value), str(int(value))))
                    elif name == "formation":
                        row.append(names[int(value)] if n > 1 else "")
                    elif name == "stopped":
                        row.append(int(value))
                    else:
                        row.append(repr(float(value)))
                writer.writerow(row)
    os.replace(tmp, path)


def run_info(log: RunLog, b: int = 0, argv: Sequence[str] | None = None) -> dict[str, Any]:
    """Provenance of a run: versions, scenario, seed, dt and every vehicle's parameters."""
    cfg = log.configs[b]
    veh = cfg.vehicle
    r_int = cfg.r_int
    starts = initial_poses(cfg)
    vehicles = []
    for i, (vid, role) in enumerate(zip(log.vehicle_ids(b), log.roles(b), strict=True)):
        v_max = cfg.effective_v_max(i)
        entry: dict[str, Any] = {
            "id": vid,
            "role": role,
            "wheelbase_m": veh.wheelbase,
            "v_min_mps": veh.v_min,
            "v_max_mps": v_max,
            "gamma_max_deg": float(np.degrees(veh.gamma_max)),
            "a_max_mps2": veh.a_max,
            "r_int_m": r_int[i],
            "start": dict(zip(("x", "y", "theta", "v"), map(float, starts[i]), strict=True)),
        }
        if i == 0:
            entry["target"] = cfg.fleet.leader.target.model_dump(mode="json")
        vehicles.append(entry)
    return {
        "formnav_version": log.version,
        "engine": log.engine,
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "platform": platform.platform(),
        "scenario": cfg.name,
        "description": cfg.description,
        "seed": cfg.seed,
        "dt_s": cfg.time.dt,
        "duration_s": cfg.time.steps * cfg.time.dt,
        "steps": cfg.time.steps,
        "log_every": cfg.time.log_every,
        "command": list(argv) if argv is not None else None,
        "r_ext_m": cfg.penalty.r_ext,
        "formation_shapes": list(cfg.formation.shapes),
        "preset": cfg.preset,
        "safety": cfg.safety.model_dump(mode="json"),
        "faults": cfg.faults.model_dump(mode="json"),
        "vehicles": vehicles,
    }


def write_trajectory_parquet(log: RunLog, path: Path, b: int = 0, rows: int = 200_000) -> None:
    """The columns of ``trajectory.csv`` as a typed Parquet table (pyarrow), ``rows`` per group.

    ``mode``, ``vehicle`` and ``formation`` are dictionary-encoded strings, ``stopped`` a
    boolean; written a row group at a time, so memory does not grow with the run.
    """
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise OutputError(
            "trajectory.parquet needs pyarrow: pip install 'formnav[tables]' (or use "
            "--trajectory csv)"
        ) from None
    ids = log.vehicle_ids(b)
    t_len, _, n = log.shape
    names = list(log.configs[b].formation.shapes)
    modes = np.array([_MODE_NAMES.get(k, str(k)) for k in range(max(_MODE_NAMES) + 1)])
    tmp = path.with_name(f".{path.name}.tmp")
    per = max(1, rows // max(n, 1))
    writer = None
    try:
        for k0 in range(0, max(t_len, 1), per):
            k1 = min(t_len, k0 + per)
            cols: dict[str, Any] = {
                "t": np.repeat(log.t[k0:k1], n),
                "vehicle": pa.DictionaryArray.from_arrays(
                    np.tile(np.arange(n, dtype=np.int32), k1 - k0), ids
                ),
            }
            for name in CSV_COLUMNS:
                if name == "formation":
                    shape = log["shape"][k0:k1, b, :].reshape(-1).astype(np.int32)
                    cols[name] = pa.DictionaryArray.from_arrays(
                        shape if n > 1 else np.zeros_like(shape), names if n > 1 else [""]
                    )
                elif name == "mode":
                    code = log["mode"][k0:k1, b, :].reshape(-1).astype(np.int32)
                    cols[name] = pa.DictionaryArray.from_arrays(code, modes)
                elif name == "stopped":
                    cols[name] = log["stopped"][k0:k1, b, :].reshape(-1).astype(bool)
                else:
                    cols[name] = log[name][k0:k1, b, :].reshape(-1).astype(np.float64)
            table = pa.table(cols)
            if writer is None:
                writer = pq.ParquetWriter(tmp, table.schema)
            writer.write_table(table)
            if t_len == 0:
                break
        if writer is not None:
            writer.close()
            writer = None
        os.replace(tmp, path)
    finally:
        if writer is not None:
            writer.close()
        tmp.unlink(missing_ok=True)


def write_run_dir(
    log: RunLog,
    out_dir: Path,
    *,
    b: int = 0,
    figures: bool = True,
    argv: Sequence[str] | None = None,
    trajectory: str = "csv",
    extra: Callable[[Path], Any] | None = None,
    info: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Write every output of batch member ``b`` into ``out_dir``; return its metrics.

    ``log.npz`` holds the whole log (every batch member); the trajectory, metrics,
    figures and ``run.json`` describe member ``b``.  ``trajectory``: ``csv``,
    ``parquet`` or ``both``.  ``extra(folder)`` writes more outputs (the CLI's
    animation) into the folder before it is finished.  ``info``: more provenance for
    ``run.json`` (the controller of a baseline run).  Everything is written to
    :func:`staging_dir` first and then replaces ``out_dir`` (an earlier run's outputs,
    animation included, never linger beside the new ones).

    Raises
    ------
    OutputError
        ``out_dir`` may not be written, or writing failed (a full disk, a read-only
        file system); ``out_dir`` is then as it was.
    """
    if trajectory not in TRAJECTORY_FORMATS:
        raise OutputError(
            f"trajectory: unknown format {trajectory!r}; use one of {', '.join(TRAJECTORY_FORMATS)}"
        )
    out_dir = prepare_run_dir(Path(out_dir))
    metrics = run_metrics(log, b)
    with staged_output(out_dir, RUN_DIR) as stage:
        (stage / "figures").mkdir()
        if trajectory in ("csv", "both"):
            write_trajectory_csv(log, stage / "trajectory.csv", b)
        if trajectory in ("parquet", "both"):
            write_trajectory_parquet(log, stage / "trajectory.parquet", b)
        _atomic_write(stage / "scenario.resolved.yaml", dump_scenario(log.configs[b]))
        _atomic_write(stage / "metrics.json", json.dumps(metrics, indent=2) + "\n")
        log.save(stage / LOG_NAME)
        if figures:
            from formnav.viz.plots import save_figures

            save_figures(log, stage / "figures", b=b)
        if extra is not None:
            extra(stage)
        provenance = run_info(log, b, argv) | dict(info or {})
        _atomic_write(stage / "run.json", json.dumps(provenance, indent=2) + "\n")
    return metrics
