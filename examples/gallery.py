"""The gallery of the documentation site: every packaged scenario, run and drawn.

``make gallery`` (``.venv/bin/python examples/gallery.py``) runs each packaged scenario
(``formnav.scenario.packaged_scenarios()``) to its end on the compiled engine, and writes
into ``docs/gallery/`` its trajectory figure (``NAME.png``) and its browser replay
(``NAME.html``, :func:`formnav.viz.replay.write_replay` at 10 samples per simulated second
and a LIDAR scan per second, thinner where the page would exceed 700 kB),
then the page ``docs/gallery.md`` with, per scenario, its description, the figure, the link
to the replay and a few outcome figures from :func:`formnav.run_metrics`.  One line per
scenario is printed as it goes.  The first run compiles the engine (about a minute on two
cores, cached on disk afterwards).

``python examples/gallery.py NAME ...`` runs only those scenarios, for a quick look: the
page then lists only them, so run it without names before committing.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

import formnav
from formnav.results.log import RunLog, ScanLog
from formnav.scenario import packaged_scenarios
from formnav.viz.plots import plot_trajectory
from formnav.viz.replay import write_replay

ROOT = Path(__file__).resolve().parents[1]
OUT_DIR = ROOT / "docs" / "gallery"
PAGE = ROOT / "docs" / "gallery.md"
COMMAND = "make gallery"  # = .venv/bin/python examples/gallery.py
DPI = 72  # 648 x 396 px figures: enough for the page, small in the repository
REPLAY_RATE_HZ = 10.0  # samples per simulated second in each replay page
REPLAY_BUDGET_BYTES = 700_000  # a replay larger than this is written again, thinner
#: (samples per simulated second, seconds between the LIDAR scans kept, None: no scans),
#: tried in turn until a replay fits the budget; the log stores a scan every 0.25 s.
REPLAY_LEVELS: tuple[tuple[float, float | None], ...] = (
    (REPLAY_RATE_HZ, 1.0),
    (5.0, 2.0),
    (5.0, None),
    (2.0, None),
)


def _fmt(value: float | None, unit: str = "", digits: int = 2) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "—"
    return f"{value:.{digits}f}{unit}"


def _min(values: dict[str, float] | None) -> float | None:
    finite = [v for v in (values or {}).values() if v is not None and math.isfinite(v)]
    return min(finite) if finite else None


def thin_scans(log: RunLog, period_s: float | None) -> RunLog:
    """The log with its stored LIDAR scans at most one per ``period_s`` (``None``: none)."""
    scans = log.scans
    if scans is None or len(scans.t) < 2:
        return log
    if period_s is None:
        return dataclasses.replace(log, scans=None)
    keep = np.flatnonzero(np.diff(np.floor(scans.t / period_s), prepend=-1.0) > 0)
    thinned = ScanLog(scans.t[keep], scans.pose[keep], scans.ranges[keep])
    return dataclasses.replace(log, scans=thinned)


def write_small_replay(log: RunLog, path: Path) -> tuple[Path, str]:
    """The replay of ``log`` at the first level of :data:`REPLAY_LEVELS` within the budget.

    Returns the page and a note of what it holds (rate, LIDAR scans).
    """
    for rate, scan_period in REPLAY_LEVELS:
        page = write_replay(thin_scans(log, scan_period), path, rate_hz=rate)
        if page.stat().st_size <= REPLAY_BUDGET_BYTES:
            break
    if log.scans is None:
        scans = "no LIDAR scans stored"
    elif scan_period is None:
        scans = "no LIDAR scans (too large for the gallery)"
    else:
        scans = f"a LIDAR scan every {scan_period:g} s"
    return page, f"{rate:g} samples per simulated second, {scans}"


def outcome_rows(metrics: dict[str, Any]) -> list[tuple[str, str]]:
    """The few figures shown per scenario: ``(label, value)``."""
    out = metrics["outcome"]
    leader = next(iter(metrics["vehicles"]))
    rows = [
        ("outcome", f"`{out['outcome']}`"),
        ("simulated", _fmt(metrics["duration_s"], " s", 1)),
        ("vehicles", str(metrics["vehicles_count"])),
        ("leader's final distance to its goal", _fmt(out["final_goal_distance_m"][leader], " m")),
    ]
    if metrics["vehicles_count"] > 1:
        rows += [
            ("closest pair", _fmt(out["min_pair_distance_m"], " m")),
            ("time below `R_int`", _fmt(out["time_below_r_int_s"], " s")),
            ("reconfigurations", str(metrics["reconfigurations"])),
        ]
    if out["min_clearance_to_ellipse_m"] is not None:
        clearance = _min(metrics["min_clearance_m"])
        rows += [
            ("smallest footprint clearance to an obstacle", _fmt(clearance, " m")),
            ("time below the margin `M_v`", _fmt(out["time_below_margin_s"], " s")),
        ]
    rows.append(("collisions", str(metrics["collisions"])))
    return rows


def entry(name: str, description: str, metrics: dict[str, Any], note: str) -> str:
    """The Markdown section of one scenario."""
    table = "\n".join(f"| {label} | {value} |" for label, value in outcome_rows(metrics))
    return (
        f"## `{name}`\n\n{description.strip()}\n\n"
        f"![Trajectories of {name}](gallery/{name}.png)\n\n"
        f"[Browser replay of {name}](gallery/{name}.html) (one self-contained page: play, "
        f"zoom, step, inspect a vehicle; {note})\n\n"
        "```{raw} html\n"
        f'<iframe src="gallery/{name}.html" loading="lazy" title="Replay of {name}" '
        'style="width: 100%; height: 480px; border: 1px solid #d7dde1;"></iframe>\n'
        "```\n\n"
        f"| | |\n|---|---|\n{table}\n"
    )


def page(overview: list[str], entries: list[str]) -> str:
    """The whole ``docs/gallery.md``: the overview table, then each scenario's entry."""
    return (
        "# Gallery: the packaged scenarios\n\n"
        f"Generated by `{COMMAND}` (`.venv/bin/python examples/gallery.py`, formnav "
        f"{formnav.__version__}); do not edit by hand. Each packaged scenario is run to its "
        "end with its own settings on the compiled engine. The figure shows every vehicle's "
        "path (solid) and target (dashed), the footprints every 10 s, the obstacles and the "
        "limit cycles followed; the replay is a self-contained HTML page of the run "
        f"(at most {REPLAY_RATE_HZ:g} samples per simulated second, fewer where the page "
        f"would exceed {REPLAY_BUDGET_BYTES / 1e3:.0f} kB) that opens in a browser from "
        "the built site (`make docs`, then `docs/_build/html/gallery.html`) or from "
        "`docs/gallery/`. The numbers under each are from the run's metrics (`metrics.json`, "
        "see [outcomes](outcomes.md) and [metrics](metrics.md)).\n\n"
        + "\n".join(overview)
        + "\n\n"
        + "\n".join(entries)
    )


def main(
    names: list[str] | None = None,
    out_dir: Path = OUT_DIR,
    page_path: Path = PAGE,
) -> float:
    """Run the scenarios, write the figures, replays and page; return the total seconds."""
    scenarios = packaged_scenarios()
    chosen = names or list(scenarios)
    unknown = [n for n in chosen if n not in scenarios]
    if unknown:
        raise SystemExit(f"unknown scenarios: {', '.join(unknown)}")
    out_dir.mkdir(parents=True, exist_ok=True)
    if not names:  # a full run: drop the files of scenarios no longer packaged
        for old in [*out_dir.glob("*.png"), *out_dir.glob("*.html")]:
            if old.stem not in scenarios:
                old.unlink()
    start = time.perf_counter()
    entries: list[str] = []
    overview = ["| scenario | outcome | vehicles | simulated |", "|---|---|---|---|"]
    for k, name in enumerate(chosen, 1):
        t0 = time.perf_counter()
        log = formnav.simulate(formnav.load_scenario(name))
        run_s = time.perf_counter() - t0
        metrics = formnav.run_metrics(log)
        figure = plot_trajectory(log).figure
        figure.savefig(out_dir / f"{name}.png", dpi=DPI)
        replay, note = write_small_replay(log, out_dir / f"{name}.html")
        entries.append(entry(name, scenarios[name], metrics, note))
        overview.append(
            f"| [`{name}`](#{name}) | `{metrics['outcome']['outcome']}` | "
            f"{metrics['vehicles_count']} | {metrics['duration_s']:.0f} s |"
        )
        print(
            f"[{k:2d}/{len(chosen)}] {name:<20} {metrics['outcome']['outcome']:<9} "
            f"{metrics['duration_s']:6.1f} s simulated, run {run_s:6.1f} s, "
            f"replay {replay.stat().st_size / 1e3:5.0f} kB, "
            f"total {time.perf_counter() - start:6.1f} s",
            flush=True,
        )
    tmp = page_path.with_name(f".{page_path.name}.tmp")
    tmp.write_text(page(overview, entries), encoding="utf-8")
    os.replace(tmp, page_path)
    total = time.perf_counter() - start
    size = sum(p.stat().st_size for p in out_dir.iterdir() if p.is_file())
    print(f"wrote {page_path} and {out_dir} ({size / 1e6:.1f} MB) in {total:.0f} s")
    return total


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", help="scenarios to run (default: all)")
    args = parser.parse_args()
    print(
        "running every packaged scenario (the first run compiles the engine, about a minute)",
        file=sys.stderr,
    )
    main(args.names or None)
