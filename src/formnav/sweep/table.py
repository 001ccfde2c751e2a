"""A run's metrics as tidy rows: one per vehicle, run-level values repeated on each.

The column names are those of ``metrics.json`` (unit-suffixed).  A metrics entry that
is a mapping by vehicle id (``r_int_m``, ``min_clearance_m``, the outcome's
``settled``, ``final_goal_distance_m``, ``stalled_time_s``, …) becomes that vehicle's
column; the per-vehicle block (``vehicles``) is merged into the vehicle's row, its
``d_at_s`` samples as ``d_at_<t>s_m``.  What does not fit one value per row is
summarised:

- the pair distances ``min_distance_m`` → the vehicle's ``min_distance_to_other_m``
  (its closest approach to any other vehicle; empty above 12 vehicles, where the run
  keeps the fleet's smallest distance only, ``min_distance_any_pair_m``);
- a follower's settling times per reconfiguration window ``settling_time_s`` →
  ``settling_windows``, ``unsettled_windows`` and ``max_settling_time_s``;
- the avoidance switch times → ``avoidance_activations`` and ``first_avoidance_s``.

The full lists stay in the runs' ``metrics.json`` when their logs are kept.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

__all__ = ["metric_rows"]

#: Run-level lists, summarised by their length and first value.
_SWITCH_LISTS = {"avoidance_on_s": ("avoidance_activations", "first_avoidance_s")}
#: Dropped: summarised elsewhere (the ``vehicles`` block, pair and settling summaries).
_SUMMARISED = ("vehicles", "min_distance_m", "settling_time_s", "avoidance_off_s")


def _scalar(value: Any) -> bool:
    return value is None or isinstance(value, bool | int | float | str)


def _split(
    block: Mapping[str, Any], ids: list[str], run: dict[str, Any], per: list[dict[str, Any]]
) -> None:
    """Scalars of ``block`` into ``run``, mappings by vehicle id into each vehicle's row."""
    for key, value in block.items():
        if key in _SUMMARISED or (key == "outcome" and isinstance(value, Mapping)):
            continue
        if key in _SWITCH_LISTS:
            count, first = _SWITCH_LISTS[key]
            run[count] = len(value)
            run[first] = float(value[0]) if value else None
        elif _scalar(value):
            run[key] = value
        elif isinstance(value, Mapping) and set(value) <= set(ids):
            for i, vid in enumerate(ids):
                per[i][key] = value.get(vid, 0.0 if key == "stalled_time_s" else None)


def metric_rows(metrics: Mapping[str, Any], ids: list[str]) -> list[dict[str, Any]]:
    """One row per vehicle (leader first) of one run's :func:`run_metrics` dictionary."""
    run: dict[str, Any] = {}
    per: list[dict[str, Any]] = [
        {"vehicle": vid, "vehicle_index": i, "role": "leader" if i == 0 else "follower"}
        for i, vid in enumerate(ids)
    ]
    _split(metrics, ids, run, per)
    _split(metrics["outcome"], ids, run, per)
    pairs: Mapping[str, float] = metrics.get("min_distance_m") or {}
    near: list[list[float]] = [[] for _ in ids]
    order = [(i, j) for i in range(len(ids)) for j in range(i + 1, len(ids))]
    for (i, j), d in zip(order, pairs.values(), strict=False):  # in the order of run_metrics
        near[i].append(d)
        near[j].append(d)
    settling: Mapping[str, list[float | None]] = metrics.get("settling_time_s") or {}
    for i, vid in enumerate(ids):
        row = per[i]
        for key, value in metrics["vehicles"][vid].items():
            if key == "d_at_s":
                row.update({f"d_at_{w}s_m": d for w, d in value.items()})
            else:
                row[key] = value
        row["min_distance_to_other_m"] = min(near[i]) if near[i] else None
        times = settling.get(vid, [])
        done = [t for t in times if t is not None and math.isfinite(t)]
        row["settling_windows"] = len(times)
        row["unsettled_windows"] = len(times) - len(done)
        row["max_settling_time_s"] = max(done) if done else None
    return [run | row for row in per]
