"""Figures of a :class:`~formnav.log.RunLog`.

Each ``plot_*`` function draws into a new figure (or given axes) and returns a
:class:`PlotHandle` whose ``lines`` map names to the artists drawn, so tests can
check that the plotted data is the logged data.  Figures are plain
:class:`matplotlib.figure.Figure` objects (no pyplot, no global backend state):
save them with ``handle.figure.savefig`` or show them in a notebook.  Colours are fixed per vehicle
index across every figure.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from formnav.log import RunLog

__all__ = ["PlotHandle", "plot_commands", "plot_errors", "plot_trajectory", "save_figures"]

_PALETTE = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2")


def vehicle_colour(i: int) -> str:
    """Colour of vehicle ``i`` in every figure."""
    return _PALETTE[i % len(_PALETTE)]


@dataclass
class PlotHandle:
    """A figure, its axes by role and its lines by name."""

    figure: Figure
    axes: dict[str, Axes]
    lines: dict[str, Any] = field(default_factory=dict)


def plot_trajectory(log: RunLog, b: int = 0) -> PlotHandle:
    """Paths of every vehicle and of its target in the plane (equal axes)."""
    fig = Figure(figsize=(7, 5.5), layout="constrained")
    ax = fig.subplots()
    handle = PlotHandle(fig, {"xy": ax})
    for i, vid in enumerate(log.vehicle_ids(b)):
        col = vehicle_colour(i)
        x, y = log["x"][:, b, i], log["y"][:, b, i]
        (line,) = ax.plot(x, y, color=col, lw=1.8, label=f"{vid} path")
        (tline,) = ax.plot(
            log["target_x"][:, b, i],
            log["target_y"][:, b, i],
            color=col,
            lw=1.0,
            ls="--",
            alpha=0.7,
            label=f"{vid} target",
        )
        ax.plot(x[0], y[0], "o", color=col, ms=6)
        ax.plot(log.final.x[b, i], log.final.y[b, i], "s", color=col, ms=6)
        handle.lines[vid] = line
        handle.lines[f"{vid}:target"] = tline
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"{log.configs[b].name}: trajectories (o start, ■ end)")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    return handle


def plot_errors(log: RunLog, b: int = 0) -> PlotHandle:
    """Distance ``d`` and heading error ``eθ`` w.r.t. the target over time (paper Fig. 7)."""
    fig = Figure(figsize=(8, 5.5), layout="constrained")
    (ax_d, ax_e) = fig.subplots(2, 1, sharex=True)
    handle = PlotHandle(fig, {"d": ax_d, "etheta": ax_e})
    for i, vid in enumerate(log.vehicle_ids(b)):
        col = vehicle_colour(i)
        (ld,) = ax_d.plot(log.t, log["d"][:, b, i], color=col, label=vid)
        (le,) = ax_e.plot(log.t, np.degrees(log["etheta"][:, b, i]), color=col, label=vid)
        handle.lines[f"{vid}:d"] = ld
        handle.lines[f"{vid}:etheta"] = le
    ax_d.set_ylabel("d [m]")
    ax_d.set_title("errors w.r.t. the target")
    ax_e.set_ylabel("eθ [deg]")
    ax_e.set_xlabel("t [s]")
    for ax in (ax_d, ax_e):
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    return handle


def plot_commands(log: RunLog, b: int = 0) -> PlotHandle:
    """Applied speed ``v`` and steering ``γ`` over time with their limits (paper Fig. 10)."""
    cfg = log.configs[b].vehicle
    fig = Figure(figsize=(8, 5.5), layout="constrained")
    (ax_v, ax_g) = fig.subplots(2, 1, sharex=True)
    handle = PlotHandle(fig, {"v": ax_v, "gamma": ax_g})
    for i, vid in enumerate(log.vehicle_ids(b)):
        col = vehicle_colour(i)
        (lv,) = ax_v.plot(log.t, log["v"][:, b, i], color=col, label=vid)
        (lg,) = ax_g.plot(log.t, np.degrees(log["gamma"][:, b, i]), color=col, label=vid)
        handle.lines[f"{vid}:v"] = lv
        handle.lines[f"{vid}:gamma"] = lg
    for lim in (cfg.v_min, cfg.v_max):
        ax_v.axhline(lim, color="0.5", ls=":", lw=1)
    for lim in (-cfg.gamma_max, cfg.gamma_max):
        ax_g.axhline(np.degrees(lim), color="0.5", ls=":", lw=1)
    ax_v.set_ylabel("v [m/s]")
    ax_v.set_title("applied commands (dotted: limits)")
    ax_g.set_ylabel("γ [deg]")
    ax_g.set_xlabel("t [s]")
    for ax in (ax_v, ax_g):
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    return handle


def save_figures(log: RunLog, out_dir: Path, b: int = 0, dpi: int = 120) -> list[Path]:
    """Write the trajectory, error and command figures of member ``b`` as PNG."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for name, fn in (
        ("trajectory", plot_trajectory),
        ("errors", plot_errors),
        ("commands", plot_commands),
    ):
        handle = fn(log, b)
        path = out_dir / f"{name}.png"
        handle.figure.savefig(path, dpi=dpi)
        written.append(path)
    return written
