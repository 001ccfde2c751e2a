"""Writers of a run directory.  They only read the :class:`~formnav.results.log.RunLog`.

A run directory holds ``trajectory.csv``, ``run.json``, ``metrics.json``,
``scenario.resolved.yaml``, ``log.npz`` (the whole :class:`~formnav.results.log.RunLog`,
read back with :meth:`~formnav.results.log.RunLog.load`), ``figures/`` and, on request,
``animation.gif``.  Writing never destroys what a
user made: an existing directory is reused only if it is a formnav run
directory (it has a ``run.json``), and only formnav's own files are replaced.
"""

from __future__ import annotations

import csv
import json
import os
import platform
import sys
from collections.abc import Sequence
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
    "OutputError",
    "prepare_run_dir",
    "write_run_dir",
    "write_trajectory_csv",
]

#: File name of the saved :class:`~formnav.results.log.RunLog` in a run directory.
LOG_NAME = "log.npz"
#: Default animation of a run directory (``formnav run --animate``, ``formnav animate``).
ANIMATION_NAME = "animation.gif"
#: Files formnav writes (and may replace) at the top of a run directory; ``run.json``
#: is written last and marks a complete run.  ``animation.gif`` is written only by
#: ``formnav run --animate`` (or ``formnav animate``).
OWN_FILES: tuple[str, ...] = (
    "trajectory.csv",
    "scenario.resolved.yaml",
    "metrics.json",
    LOG_NAME,
    ANIMATION_NAME,
    "run.json",
)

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


def prepare_run_dir(out_dir: Path, create: bool = True) -> Path:
    """Create ``out_dir``, refusing a non-empty directory that is not a run directory.

    With ``create=False`` only the check is made (the CLI checks before a run).  The
    path is resolved first (``..``, symbolic links), so ``some/missing/..`` is checked
    as the directory it names.  Returns the resolved path.
    """
    out_dir = Path(out_dir).expanduser().resolve()
    if out_dir.exists() and not out_dir.is_dir():
        raise OutputError(
            f"output path '{out_dir}' exists and is not a directory; choose another -o"
        )
    if out_dir.is_dir() and any(out_dir.iterdir()) and not (out_dir / "run.json").is_file():
        raise OutputError(
            f"output directory '{out_dir}' is not empty and is not a formnav run directory; "
            "choose another -o so that nothing in it is overwritten"
        )
    if create:
        (out_dir / "figures").mkdir(parents=True, exist_ok=True)
    return out_dir


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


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
        "vehicles": vehicles,
    }


def write_run_dir(
    log: RunLog,
    out_dir: Path,
    *,
    b: int = 0,
    figures: bool = True,
    argv: Sequence[str] | None = None,
) -> dict[str, Any]:
    """Write every output of batch member ``b`` into ``out_dir``; return its metrics.

    ``log.npz`` holds the whole log (every batch member); the CSV, metrics,
    figures and ``run.json`` describe member ``b``.  An ``animation.gif`` of an
    earlier run in the directory is removed (write a new one with
    :func:`formnav.viz.animate.animate`).
    """
    out_dir = prepare_run_dir(Path(out_dir))
    metrics = run_metrics(log, b)
    write_trajectory_csv(log, out_dir / "trajectory.csv", b)
    _atomic_write(out_dir / "scenario.resolved.yaml", dump_scenario(log.configs[b]))
    _atomic_write(out_dir / "metrics.json", json.dumps(metrics, indent=2) + "\n")
    log.save(out_dir / LOG_NAME)  # atomic (temporary name, then rename)
    from formnav.viz.plots import FIGURE_NAMES, save_figures

    for name in FIGURE_NAMES:  # formnav's own figures of an earlier run must not linger
        (out_dir / "figures" / f"{name}.png").unlink(missing_ok=True)
    (out_dir / ANIMATION_NAME).unlink(missing_ok=True)  # nor its animation
    if figures:
        save_figures(log, out_dir / "figures", b=b)
    # run.json last: its presence marks a complete run directory.
    _atomic_write(out_dir / "run.json", json.dumps(run_info(log, b, argv), indent=2) + "\n")
    return metrics
