"""Figures of a :class:`~formnav.results.log.RunLog`.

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

from formnav.results.log import RunLog
from formnav.results.metrics import event_indices

__all__ = [
    "MAX_PLOT_SAMPLES",
    "PlotHandle",
    "plot_commands",
    "plot_distances",
    "plot_errors",
    "plot_formation_coordinates",
    "plot_lidar_scan",
    "plot_trajectory",
    "save_figures",
]

#: Every figure ``save_figures`` may write, without the ``.png`` suffix.
FIGURE_NAMES = ("trajectory", "errors", "commands", "distances", "formation", "lidar")
#: Fleets up to this size get one curve per pair in :func:`plot_distances`.
MAX_PAIR_CURVES = 6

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


def _ellipse_xy(e: np.ndarray, n: int = 200) -> tuple[np.ndarray, np.ndarray]:
    t = np.linspace(0.0, 2.0 * np.pi, n)
    c, s = np.cos(e[4]), np.sin(e[4])
    ex, ey = e[2] * np.cos(t), e[3] * np.sin(t)
    return e[0] + c * ex - s * ey, e[1] + s * ex + c * ey


def _draw_obstacles(ax: Axes, log: RunLog, b: int, handle: PlotHandle) -> None:
    """True obstacles (filled), their enclosing ellipses, and the limit cycles followed."""
    import shapely

    from formnav.sensing.world import build_world

    world = build_world(log.configs[b].obstacles)
    for k, geom in enumerate(world.geometries):
        xs, ys = shapely.get_coordinates(geom.exterior).T
        (patch,) = ax.fill(xs, ys, color="0.55", alpha=0.8, lw=0)
        handle.lines[f"obstacle:{k}"] = patch
        ex, ey = _ellipse_xy(world.enclosing[k])
        (line,) = ax.plot(ex, ey, color="k", lw=0.8, ls="--")
        handle.lines[f"enclosing:{k}"] = line
    if world.geometries:
        handle.lines["enclosing:0"].set_label("enclosing ellipse")
    cycles = log["cycle"][:, b, :]
    seen: list[np.ndarray] = []
    for idx in np.flatnonzero(log["mode"][:, b, 0] == 1):
        cyc = cycles[idx]
        if not seen or not np.allclose(cyc, seen[-1]):
            seen.append(cyc)
    # at most a few distinct cycles (a LIDAR track can grow): draw the first and the last
    for j, cyc in enumerate(seen[:1] + seen[-1:] if len(seen) > 1 else seen):
        ex, ey = _ellipse_xy(cyc)
        (line,) = ax.plot(ex, ey, color="#e377c2", lw=1.2, ls=":")
        handle.lines[f"cycle:{j}"] = line
    if seen:
        handle.lines["cycle:0"].set_label("limit cycle (enlarged ellipse)")


def _draw_footprints(ax: Axes, log: RunLog, b: int, every_s: float = 10.0) -> None:
    from formnav.sensing.world import footprint_corners

    cfg = log.configs[b]
    step = max(1, round(every_s / (log.dt * cfg.time.log_every)))
    for i in range(log.shape[2]):
        corners = footprint_corners(
            log["x"][::step, b, i], log["y"][::step, b, i], log["theta"][::step, b, i], cfg.vehicle
        )
        for quad in corners:
            ax.fill(quad[:, 0], quad[:, 1], facecolor="none", edgecolor=vehicle_colour(i), lw=0.7)


def plot_trajectory(log: RunLog, b: int = 0) -> PlotHandle:
    """Paths of every vehicle and its target, obstacles, cycles and footprints (paper Fig. 9).

    Footprints are drawn every 10 s; obstacles filled grey, their enclosing
    ellipses dashed, and the limit cycles the leader followed dotted.
    """
    fig = Figure(figsize=(9, 5.5), layout="constrained")
    ax = fig.subplots()
    handle = PlotHandle(fig, {"xy": ax})
    _draw_obstacles(ax, log, b, handle)
    _draw_footprints(ax, log, b)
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
        if i == 0 and log["target_v"][0, b, 0] == 0.0 and log["mode"][0, b, 0] == 0:
            (goal,) = ax.plot(
                log["target_x"][0, b, 0], log["target_y"][0, b, 0], "*", color="gold",
                mec="k", ms=14, label="goal",
            )  # fmt: skip
            handle.lines["goal"] = goal
        ax.plot(log.final.x[b, i], log.final.y[b, i], "s", color=col, ms=6)
        handle.lines[vid] = line
        handle.lines[f"{vid}:target"] = tline
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"{log.configs[b].name}: trajectories (o start, ■ end, footprints every 10 s)")
    ax.grid(alpha=0.3)
    if len(log.vehicle_ids(b)) <= 8:
        ax.legend(loc="best", fontsize=8)
    return handle


def _stacked(
    log: RunLog,
    b: int,
    panels: list[tuple[str, str, float]],
    title: str,
    vehicles: list[int],
) -> PlotHandle:
    """Two or more time-series panels sharing the time axis, one curve per vehicle.

    ``panels`` holds ``(field, y label, scale)``: the curve is ``scale·log[field]``.
    Lines are named ``"<id>:<field>"``, axes by field; every panel gets the
    shared event marks.
    """
    fig = Figure(figsize=(8, 2.75 * len(panels)), layout="constrained")
    axes = fig.subplots(len(panels), 1, sharex=True)
    handle = PlotHandle(fig, {name: ax for (name, _, _), ax in zip(panels, axes, strict=True)})
    ids = log.vehicle_ids(b)
    for (name, label, scale), ax in zip(panels, axes, strict=True):
        for i in vehicles:
            (line,) = ax.plot(
                log.t, scale * log[name][:, b, i], color=vehicle_colour(i), label=ids[i]
            )
            handle.lines[f"{ids[i]}:{name}"] = line
        ax.set_ylabel(label)
        _switch_marks(ax, log, b)
        ax.grid(alpha=0.3)
        if len(vehicles) <= 8:
            ax.legend(loc="upper right", fontsize=8)
    axes[0].set_title(f"{title} (dashed: reconfigurations, shaded: avoidance)")
    axes[-1].set_xlabel("t [s]")
    return handle


def plot_errors(log: RunLog, b: int = 0) -> PlotHandle:
    """Distance ``d`` and heading error ``eθ`` w.r.t. the target over time (paper Fig. 7).

    With followers, the followers' errors w.r.t. their virtual targets (the
    leader's distance to its far goal would flatten them); a lone vehicle's own.
    """
    n = log.shape[2]
    who = "followers w.r.t. their virtual targets" if n > 1 else "vehicle w.r.t. its target"
    panels = [("d", "d [m]", 1.0), ("etheta", "eθ [deg]", float(np.degrees(1.0)))]
    return _stacked(log, b, panels, f"errors of the {who}", list(range(1 if n > 1 else 0, n)))


def plot_commands(log: RunLog, b: int = 0) -> PlotHandle:
    """Applied speed ``v`` and steering ``γ`` over time with their limits (paper Fig. 10)."""
    cfg = log.configs[b].vehicle
    panels = [("v", "v [m/s]", 1.0), ("gamma", "γ [deg]", float(np.degrees(1.0)))]
    handle = _stacked(
        log, b, panels, "applied commands (dotted: limits)", list(range(log.shape[2]))
    )
    for lim in (cfg.v_min, cfg.v_max):
        handle.axes["v"].axhline(lim, color="0.5", ls=":", lw=1)
    for lim in (-cfg.gamma_max, cfg.gamma_max):
        handle.axes["gamma"].axhline(np.degrees(lim), color="0.5", ls=":", lw=1)
    return handle


def _switch_marks(ax: Axes, log: RunLog, b: int) -> None:
    """Shared time-axis marks: shaded avoidance intervals, dashed reconfigurations."""
    ev = {name: log.t[idx] for name, idx in event_indices(log, b).items()}
    for k, t_on in enumerate(ev["avoid_on"]):
        t_off = ev["avoid_off"][k] if k < len(ev["avoid_off"]) else log.t[-1]
        ax.axvspan(t_on, t_off, color="#e377c2", alpha=0.12, lw=0)
    for t_sw in ev["reconfigurations"]:
        ax.axvline(t_sw, color="0.4", ls="--", lw=0.8)


def plot_distances(log: RunLog, b: int = 0) -> PlotHandle:
    """Distances between vehicles over time with the R_int lines (paper Fig. 8).

    Small fleets get one curve per pair (``"L-F1"``…); larger ones the distance
    of each vehicle to its nearest neighbour within R_ext.
    """
    cfg = log.configs[b]
    ids = log.vehicle_ids(b)
    fig = Figure(figsize=(8, 4.5), layout="constrained")
    ax = fig.subplots()
    handle = PlotHandle(fig, {"d": ax})
    x, y = log["x"][:, b, :], log["y"][:, b, :]
    radii = cfg.r_int
    if len(ids) <= MAX_PAIR_CURVES:
        k = 0
        for i in range(len(ids)):
            for j in range(i + 1, len(ids)):
                name = f"{ids[i]}-{ids[j]}"
                dist = np.hypot(x[:, i] - x[:, j], y[:, i] - y[:, j])
                (line,) = ax.plot(log.t, dist, color=_PALETTE[(k + 3) % len(_PALETTE)], label=name)
                handle.lines[name] = line
                k += 1
        for i, vid in enumerate(ids):
            line = ax.axhline(radii[i], color=vehicle_colour(i), ls=":", lw=1.2)
            line.set_label(f"R_int {vid} = {radii[i]:g} m")
            handle.lines[f"R_int:{vid}"] = line
    else:
        for i, vid in enumerate(ids):
            (line,) = ax.plot(log.t, log["nearest"][:, b, i], color=vehicle_colour(i), lw=0.8)
            handle.lines[f"{vid}:nearest"] = line
        line = ax.axhline(
            min(radii), color="k", ls=":", lw=1.2, label=f"min R_int {min(radii):g} m"
        )
        handle.lines["R_int:min"] = line
    ax.axhline(
        cfg.penalty.r_ext, color="0.5", ls="-.", lw=1, label=f"R_ext = {cfg.penalty.r_ext:g} m"
    )
    _switch_marks(ax, log, b)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("distance [m]")
    ax.set_title("inter-vehicle distances (dashed: reconfigurations, shaded: avoidance)")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=8, ncol=2)
    return handle


def plot_formation_coordinates(log: RunLog, b: int = 0) -> PlotHandle:
    """Formation coordinates ``h_i`` and ``l_i`` of the followers over time (paper Fig. 11)."""
    panels = [("h", "h [m] (ahead +)", 1.0), ("l", "l [m] (left +)", 1.0)]
    return _stacked(
        log, b, panels, "formation coordinates in the leader frame", list(range(1, log.shape[2]))
    )


def plot_lidar_scan(log: RunLog, b: int = 0, t: float | None = None) -> PlotHandle:
    """One LIDAR scan of every vehicle at time ``t`` with the obstacle ellipses perceived.

    ``t`` defaults to 4 s after the first activation of avoidance, when the
    obstacle is well inside the range (else the middle of the run); the scan shown
    is the last one the log stores at or before ``t`` (:class:`~formnav.results.log.ScanLog`,
    every ``lidar.log_period``).  The ellipses shown are what the perception mode
    hands to the avoidance: the true enclosing ellipses (``oracle``) or the fleet's
    tracks at the end of the run (``lidar``; they never shrink).

    Raises
    ------
    ValueError
        The log stores no scans (``lidar.log_period: 0``, or a run kept without a log).
    """
    from formnav.sensing.lidar import beam_angles
    from formnav.sensing.stage import member_ellipses, returns
    from formnav.sensing.world import build_world, footprint_corners

    cfg = log.configs[b]
    if log.scans is None:
        raise ValueError(
            "plot_lidar_scan: the run log stores no LIDAR scans; run the scenario with "
            "lidar.log_period > 0 (default 0.25 s) and keep='log'"
        )
    mode = log["mode"][:, b, 0]
    if t is None:
        on = np.flatnonzero(mode == 1)
        t = float(log.t[on[0]]) + 4.0 if on.size else float(log.t[len(log.t) // 2])
    q = log.scans.nearest(t)
    world = build_world(cfg.obstacles)
    beams = beam_angles(cfg.lidar.fov, cfg.lidar.resolution)
    pose = log.scans.pose[q, b]
    x, y, th = pose[:, 0], pose[:, 1], pose[:, 2]
    ranges = np.asarray(log.scans.ranges[q, b], dtype=np.float64)
    pts = returns(x, y, th, beams, ranges, cfg.lidar.max_range)
    fig = Figure(figsize=(8, 6), layout="constrained")
    ax = fig.subplots()
    handle = PlotHandle(fig, {"xy": ax})
    _draw_obstacles(ax, log, b, handle)
    for i, vid in enumerate(log.vehicle_ids(b)):
        col = vehicle_colour(i)
        (dots,) = ax.plot(pts[i, :, 0], pts[i, :, 1], ".", ms=2, color=col, label=f"{vid} returns")
        handle.lines[f"{vid}:returns"] = dots
        quad = footprint_corners(x[i], y[i], th[i], cfg.vehicle)
        ax.fill(quad[:, 0], quad[:, 1], facecolor=col, edgecolor=col, alpha=0.35)
    detected = (
        member_ellipses(log.final.store, b) if cfg.perception.mode == "lidar" else world.enclosing
    )
    for j, e in enumerate(detected):
        ex, ey = _ellipse_xy(e)
        (line,) = ax.plot(ex, ey, color="#ff7f0e", lw=1.5)
        handle.lines[f"detected:{j}"] = line
    if detected.shape[0]:
        handle.lines["detected:0"].set_label(f"perceived ellipses ({cfg.perception.mode})")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"LIDAR scan at t = {log.scans.t[q]:.2f} s (range {cfg.lidar.max_range:g} m)")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    return handle


#: Longest time series :func:`save_figures` draws; longer logs are drawn every k-th sample.
MAX_PLOT_SAMPLES = 20_000


def save_figures(log: RunLog, out_dir: Path, b: int = 0, dpi: int = 120) -> list[Path]:
    """Write the figures of member ``b`` as PNG.

    Always ``trajectory``, ``errors`` (Fig. 7) and ``commands`` (Fig. 10); with
    followers also ``distances`` (Fig. 8) and ``formation`` (Fig. 11); with obstacles
    and stored scans ``lidar`` (:func:`plot_lidar_scan`).  A log longer than
    :data:`MAX_PLOT_SAMPLES` is drawn every k-th sample (a 120-dpi figure cannot show
    more), so drawing takes the same memory however long the run.
    """
    log = log.every(-(-len(log.t) // MAX_PLOT_SAMPLES))
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    figures = [
        ("trajectory", plot_trajectory),
        ("errors", plot_errors),
        ("commands", plot_commands),
    ]
    if log.shape[2] > 1:
        figures += [("distances", plot_distances), ("formation", plot_formation_coordinates)]
    if log.configs[b].obstacles and log.scans is not None:
        figures += [("lidar", plot_lidar_scan)]
    for name, fn in figures:
        handle = fn(log, b)
        path = out_dir / f"{name}.png"
        handle.figure.savefig(path, dpi=dpi)
        written.append(path)
    return written
