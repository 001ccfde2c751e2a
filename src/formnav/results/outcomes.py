"""Run outcomes and safety margins, from what the run monitor accumulated in the time loop.

:func:`classify` reads a member's :class:`~formnav.sim.monitor.RunStats` (in
``RunLog.final.stats``, also when the run kept no log) and names the outcome, the
first that applies of

1. ``non_finite`` — a pose or command became NaN or infinite;
2. ``collision`` — a footprint touched an obstacle or another footprint;
3. ``deadlock`` — at the end the fleet is frozen: every vehicle is settled or stalled
   (not settled, no progress for ``outcome.deadlock_window``), at least one stalled;
4. ``success`` — at the end the leader is within ``outcome.goal_tolerance`` of its goal
   and every follower within ``outcome.node_tolerance`` of its node;
5. ``timeout`` — the run ended before any of these.

``time_to_goal_s`` is the time from which the whole fleet stayed settled to the end
(``None`` unless every vehicle is settled at the end); ``settled_since_s`` the same per
vehicle.

The margins come with it: the smallest pair distance against the pair's smaller
``R_int``, the smallest reference-point clearance to an obstacle's enclosing ellipse
against ``M_v``, and the time spent below each.  :func:`warnings` lists what a summary
must not hide.  docs/outcomes.md explains each definition and its limits.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from formnav.results.log import RunLog

#: The outcomes, in the order they are tested.
OUTCOMES = ("non_finite", "collision", "deadlock", "success", "timeout")


def _seen(value: float) -> float | None:
    """A monitor figure, or ``None`` where it holds ``inf`` ("never" / "nothing seen")."""
    return None if math.isinf(value) else float(value)


def classify(log: RunLog, b: int = 0) -> dict[str, Any]:
    """The outcome and safety margins of member ``b``, JSON-ready (keys unit-suffixed)."""
    st = log.final.stats
    cfg = log.configs[b]
    ids = log.vehicle_ids(b)
    n = len(ids)
    settled = st.settled[b]
    if not math.isinf(st.t_non_finite[b]):
        outcome = "non_finite"
    elif not math.isinf(st.t_collision[b]):
        outcome = "collision"
    elif not math.isinf(st.t_deadlock[b]):
        outcome = "deadlock"
    elif bool(settled.all()):
        outcome = "success"
    else:
        outcome = "timeout"
    upper = np.triu_indices(n, 1)
    pair_min = st.pair_min[b][upper]
    radii = np.asarray(cfg.r_int)
    r_pair = np.minimum(radii[upper[0]], radii[upper[1]])
    worst = int(np.argmin(pair_min - r_pair)) if pair_min.size else -1
    clearance = st.min_clearance[b]
    stalled = {vid: float(st.stalled_s[b, i]) for i, vid in enumerate(ids) if st.stalled_s[b, i]}
    since = {vid: float(st.settled_t[b, i]) if settled[i] else None for i, vid in enumerate(ids)}
    return {
        "outcome": outcome,
        "non_finite_at_s": _seen(st.t_non_finite[b]),
        "first_collision_s": _seen(st.t_collision[b]),
        "deadlocked_since_s": _seen(st.t_deadlock[b] - cfg.outcome.deadlock_window),
        "deadlock_time_s": float(st.deadlock_s[b]),
        "settled": {vid: bool(settled[i]) for i, vid in enumerate(ids)},
        "settled_since_s": since,
        "time_to_goal_s": float(st.settled_t[b].max()) if bool(settled.all()) else None,
        "final_goal_distance_m": {vid: _seen(st.goal_d[b, i]) for i, vid in enumerate(ids)},
        "stalled_time_s": stalled,
        "vehicle_vehicle_contacts": int(st.pair_contacts[b].sum()),
        "vehicle_obstacle_contacts": int(st.obstacle_contacts[b].sum()),
        "min_pair_distance_m": float(pair_min.min()) if pair_min.size else None,
        "min_pair_margin_to_r_int_m": _seen(st.min_pair_margin[b]) if n > 1 else None,
        "closest_pair": (f"{ids[upper[0][worst]]}-{ids[upper[1][worst]]}" if worst >= 0 else None),
        "time_below_r_int_s": float(st.below_r_int_s[b]),
        "min_clearance_to_ellipse_m": _seen(float(clearance.min())) if cfg.obstacles else None,
        "margin_m": float(cfg.avoidance.margin),
        "time_below_margin_s": float(st.below_margin_s[b]),
    }


def warnings(outcome: dict[str, Any]) -> list[str]:
    """What a summary must say out loud: a failed outcome, an R_int breach, a stalled vehicle."""
    out = []
    kind = outcome["outcome"]
    if kind == "non_finite":
        out.append(f"non-finite values from t = {outcome['non_finite_at_s']:.2f} s")
    if kind == "collision":
        out.append(
            f"collision at t = {outcome['first_collision_s']:.2f} s "
            f"({outcome['vehicle_obstacle_contacts']} with obstacles, "
            f"{outcome['vehicle_vehicle_contacts']} between vehicles)"
        )
    if kind == "deadlock":
        frozen = [vid for vid, s in outcome["settled"].items() if not s]
        out.append(
            f"deadlock: the fleet has made no progress since t = "
            f"{outcome['deadlocked_since_s']:.2f} s; not settled: {', '.join(frozen)}"
        )
    if kind == "timeout":
        away = [vid for vid, s in outcome["settled"].items() if not s]
        out.append(f"timeout: the run ended with {', '.join(away)} not settled")
    margin = outcome["min_pair_margin_to_r_int_m"]
    if margin is not None and margin < 0.0:
        out.append(
            f"R_int breached: pair {outcome['closest_pair']} came {-margin:.3f} m inside the "
            f"pair's smaller R_int ({outcome['time_below_r_int_s']:.2f} s below)"
        )
    for vid, secs in outcome["stalled_time_s"].items():
        if kind != "deadlock":
            out.append(f"{vid} was stalled for {secs:.1f} s (no progress, not settled)")
    return out
