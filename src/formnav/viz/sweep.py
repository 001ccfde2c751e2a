"""Figures of a sweep table (:mod:`formnav.sweep.report` computes what they show).

Plain :class:`matplotlib.figure.Figure` objects, as for the run figures: no pyplot,
no global backend.  Each function takes the already reduced data (pandas objects) and
writes one PNG file.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

__all__ = ["plot_metric_bands", "plot_outcome_rates", "plot_success_map"]

DPI = 110


def _labels(index: Any) -> list[str]:
    return [f"{v:.4g}" if isinstance(v, float) else str(v) for v in index]


def plot_outcome_rates(rates: Any, outcomes: Sequence[str], column: str, path: Path) -> None:
    """Outcome rates [%] (``rates``: one row per level, one column per outcome)."""
    fig = Figure(figsize=(6, 3.6), layout="constrained")
    ax = fig.subplots()
    xs = _labels(rates.index)
    for name in outcomes:
        if rates[name].any():
            ax.plot(xs, rates[name].to_numpy(), marker="o", label=name)
    ax.set_xlabel(column)
    ax.set_ylabel("runs [%]")
    ax.set_ylim(-2, 102)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.savefig(path, dpi=DPI)


def plot_metric_bands(groups: Any, metrics: Sequence[str], column: str, path: Path) -> None:
    """Median and interquartile band of each metric per level (``groups``: a GroupBy)."""
    fig = Figure(figsize=(3.2 * len(metrics), 3.2), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(metrics)))
    for ax, name in zip(axes, metrics, strict=True):
        values = groups[name]
        q1, q2, q3 = values.quantile(0.25), values.median(), values.quantile(0.75)
        xs = _labels(q2.index)
        ax.plot(xs, q2.to_numpy(), marker="o")
        ax.fill_between(xs, q1.to_numpy(), q3.to_numpy(), alpha=0.25)
        ax.set_title(name, fontsize=9)
        ax.set_xlabel(column, fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    fig.savefig(path, dpi=DPI)


def plot_success_map(grid: Any, rows: str, cols: str, path: Path) -> None:
    """Success rate [%] over two swept keys (``grid``: levels of ``rows`` × ``cols``)."""
    fig = Figure(figsize=(5.5, 4.2), layout="constrained")
    ax = fig.subplots()
    image = ax.imshow(
        grid.to_numpy(dtype=float), origin="lower", vmin=0, vmax=100, cmap="viridis",
        aspect="auto",
    )  # fmt: skip
    ax.set_xticks(range(grid.shape[1]), _labels(grid.columns), rotation=30, fontsize=7)
    ax.set_yticks(range(grid.shape[0]), _labels(grid.index), fontsize=7)
    ax.set_xlabel(cols)
    ax.set_ylabel(rows)
    fig.colorbar(image, ax=ax, label="success [%]")
    fig.savefig(path, dpi=DPI)
