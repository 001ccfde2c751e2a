"""Human-readable summaries of a run's metrics (printed by the CLI; the library never prints)."""

from __future__ import annotations

from typing import Any


def _f(value: Any, unit: str = "", digits: int = 2) -> str:
    if value is None:
        return "—"
    return f"{value:.{digits}f}{unit}"


def summary_table(metrics: dict[str, Any]) -> str:
    """A short table: goal, pair distances against R_int, clearances, collisions, switches, time.

    Examples
    --------
    >>> m = {"scenario": "x", "duration_s": 1.0, "vehicles": {"L": {"final_d_m": 0.1,
    ...      "final_etheta_deg": 0.0, "time_to_converge_s": None, "stop_time_s": 0.5}}}
    >>> print(summary_table(m).splitlines()[0])
    x: 1.00 s simulated
    """
    lines = [f"{metrics['scenario']}: {metrics['duration_s']:.2f} s simulated"]
    outcome = metrics.get("outcome")
    if outcome is not None:
        from formnav.results.outcomes import warnings

        lines.append(f"  outcome: {outcome['outcome'].upper()}")
        lines += [f"  WARNING: {text}" for text in warnings(outcome)]
    vehicles = metrics["vehicles"]
    leader = next(iter(vehicles))
    stop = vehicles[leader].get("stop_time_s")
    lines.append(
        f"  goal reached: {'yes, stopped at ' + _f(stop, ' s', 1) if stop is not None else 'no'}"
    )
    pairs = metrics.get("min_distance_m") or {}
    radii = metrics.get("r_int_m") or {}
    if pairs:
        lines.append("  minimum distance per pair (≥ min R_int of the pair?):")
        for pair, dist in pairs.items():
            a, b = pair.split("-", 1)
            r = min(radii.get(a, 0.0), radii.get(b, 0.0))
            ok = "ok" if dist >= r else "BELOW"
            lines.append(f"    {pair:<10} {dist:6.2f} m   R_int {r:4.2f} m  {ok}")
    elif metrics.get("min_distance_any_pair_m") is not None:
        lines.append(f"  minimum pair distance: {metrics['min_distance_any_pair_m']:.2f} m")
    clearance = metrics.get("min_clearance_m") or {}
    if any(v is not None for v in clearance.values()):
        worst = min(v for v in clearance.values() if v is not None)
        point = metrics.get("min_point_clearance_m") or {}
        worst_point = min(v for v in point.values() if v is not None)
        lines.append(
            f"  minimum clearance to obstacles: footprint {worst:.2f} m, "
            f"reference point to ellipse {worst_point:.2f} m"
        )
    if "collisions" in metrics:
        lines.append(
            f"  collisions: {metrics['collisions']} "
            f"(vehicle-obstacle {metrics['vehicle_obstacle_collisions']}, "
            f"vehicle-vehicle {metrics['vehicle_vehicle_collisions']})"
        )
    if metrics.get("avoidance_on_s"):
        spans = ", ".join(
            f"{on:.2f}-{off:.2f} s"
            for on, off in zip(
                metrics["avoidance_on_s"],
                [*metrics["avoidance_off_s"], metrics["duration_s"]],
                strict=False,
            )
        )
        lines.append(f"  avoidance: {spans}")
    if metrics.get("reconfigurations"):
        lines.append(f"  reconfigurations: {metrics['reconfigurations']}")
    lines.append(f"  {'vehicle':<8} {'final d':>9} {'final |eθ|':>11} {'stopped by ψ':>13}")
    for vid, m in vehicles.items():
        lines.append(
            f"  {vid:<8} {_f(m['final_d_m'], ' m', 3):>9} {_f(m['final_etheta_deg'], '°'):>11} "
            f"{_f(m.get('penalty_stop_time_s'), ' s'):>13}"
        )
    return "\n".join(lines)
