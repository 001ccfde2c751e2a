"""Named, unit-suffixed figures of a run, from a :class:`~formnav.results.log.RunLog`.

Two readings of the same definitions:

* :func:`run_metrics` — what the time loop accumulated at every step
  (:class:`~formnav.sim.monitor.RunStats` in ``log.final.stats``): available when the
  run kept no samples (``keep="none"``), independent of ``time.log_every``, and cheap.
  ``formnav run`` writes these to ``metrics.json``; :func:`formnav.batch_metrics`
  returns them.
* :func:`compute_metrics` — the same figures from the log's recorded samples (numpy
  and shapely).  With ``time.log_every = 1`` both agree (the tests hold them
  together); with sparser samples this one sees only the samples.

Each key carries its unit (``_m``, ``_s``, ``_deg``, ``_mps``); fractions and counts
have none.
"""

from __future__ import annotations

from itertools import pairwise
from typing import Any

import numpy as np

from formnav.results.log import RunLog
from formnav.results.outcomes import classify
from formnav.sim.monitor import (
    CONVERGED_D_M,
    CONVERGED_ETHETA_DEG,
    D_SAMPLE_TIMES_S,
    EVENT_CAPACITY,
    PAIR_VEHICLES_MAX,
)

__all__ = [
    "CONVERGED_D_M",
    "CONVERGED_ETHETA_DEG",
    "D_SAMPLE_TIMES_S",
    "compute_metrics",
    "obstacle_metrics",
    "run_metrics",
]


def time_to_converge(
    t: np.ndarray, d: np.ndarray, etheta: np.ndarray, d_tol: float, etheta_tol: float
) -> float | None:
    """First time after which ``d < d_tol`` and ``|eθ| < etheta_tol`` hold for good.

    Returns ``None`` if the errors are outside the band at the last sample.

    Examples
    --------
    >>> t = np.arange(5.0)
    >>> time_to_converge(t, np.array([1, 0.05, 1, 0.05, 0.01]), np.zeros(5), 0.1, 0.1)
    3.0
    """
    inside = (d < d_tol) & (np.abs(etheta) < etheta_tol)
    if inside.size == 0 or not inside[-1]:
        return None
    outside = np.flatnonzero(~inside)
    first = 0 if outside.size == 0 else int(outside[-1]) + 1
    return float(t[first])


def _sample_at(t: np.ndarray, values: np.ndarray, when: float) -> float | None:
    if when < t[0] or when > t[-1]:
        return None
    return float(values[int(np.argmin(np.abs(t - when)))])


def vehicle_metrics(log: RunLog, b: int, i: int) -> dict[str, Any]:
    """Metrics of vehicle ``i`` of batch member ``b``."""
    cfg = log.configs[b]
    t = log.t
    d = log["d"][:, b, i]
    etheta = log["etheta"][:, b, i]
    gamma = log["gamma"][:, b, i]
    gamma_raw = log["gamma_raw"][:, b, i]
    v = log["v"][:, b, i]
    v_raw = log["v_raw"][:, b, i]
    gmax = cfg.vehicle.gamma_max
    conv = time_to_converge(t, d, etheta, CONVERGED_D_M, np.radians(CONVERGED_ETHETA_DEG))
    stopped = log["stopped"][:, b, i] & (v == 0.0)
    stop_idx = np.flatnonzero(stopped)
    steps = np.abs(np.diff(gamma)) if gamma.size > 1 else np.zeros(1)
    seg = np.hypot(np.diff(log["x"][:, b, i]), np.diff(log["y"][:, b, i]))
    psi = log["psi"][:, b, i]
    dt_log = log.dt * cfg.time.log_every
    after = _after_first_convergence(d, etheta)
    return {
        "final_d_m": float(d[-1]),
        "final_etheta_deg": float(np.degrees(abs(etheta[-1]))),
        "final_ey_m": float(abs(log["ey"][-1, b, i])),
        "d_at_s": {f"{w:g}": _sample_at(t, d, w) for w in D_SAMPLE_TIMES_S},
        "max_d_m": float(d.max()),
        "time_to_converge_s": conv,
        "stop_time_s": float(t[stop_idx[0]]) if stop_idx.size else None,
        "max_abs_gamma_deg": float(np.degrees(np.abs(gamma).max())),
        "gamma_saturated_fraction": float(np.mean(np.abs(gamma_raw) >= gmax)),
        "max_gamma_step_deg": float(np.degrees(steps.max())),
        "v_saturated_fraction": float(
            np.mean((v_raw <= cfg.vehicle.v_min) | (v_raw >= cfg.effective_v_max(i)))
        ),
        "max_v_mps": float(v.max()),
        "distance_travelled_m": float(seg.sum()),
        "penalty_stop_time_s": float(np.count_nonzero(psi == 0.0) * dt_log),
        "min_psi": float(psi.min()),
        "rms_d_after_converge_m": _rms(d[after]),
        "max_d_after_converge_m": float(d[after].max()) if after.any() else None,
        "rms_etheta_after_converge_deg": _rms(np.degrees(etheta[after])),
        "max_etheta_after_converge_deg": (
            float(np.degrees(np.abs(etheta[after]).max())) if after.any() else None
        ),
        "node_infeasible_steps": int(np.count_nonzero(~log["feasible"][:, b, i])),
    }


def _after_first_convergence(d: np.ndarray, etheta: np.ndarray) -> np.ndarray:
    """Mask of the samples from the first entry into the convergence band onwards."""
    inside = (d < CONVERGED_D_M) & (np.abs(etheta) < np.radians(CONVERGED_ETHETA_DEG))
    mask = np.zeros(d.shape, dtype=bool)
    if inside.any():
        mask[int(np.argmax(inside)) :] = True
    return mask


def _rms(values: np.ndarray) -> float | None:
    return float(np.sqrt(np.mean(values**2))) if values.size else None


def pair_min_distances(log: RunLog, b: int = 0) -> dict[str, float]:
    """Minimum distance over the run of every pair of vehicles, keyed ``"L-F1"`` [m]."""
    ids = log.vehicle_ids(b)
    x, y = log["x"][:, b, :], log["y"][:, b, :]
    out = {}
    for i in range(len(ids)):
        for j in range(i + 1, len(ids)):
            out[f"{ids[i]}-{ids[j]}"] = float(np.hypot(x[:, i] - x[:, j], y[:, i] - y[:, j]).min())
    return out


def settling_times(
    log: RunLog, b: int = 0, tol: float = CONVERGED_D_M
) -> dict[str, list[float | None]]:
    """Per follower, the time after each reconfiguration until ``d < tol`` for good [s].

    "For good" means until the next switch (or the end of the run); ``None``
    where the follower never settles within that window.
    """
    switch_idx = event_indices(log, b)["reconfigurations"]
    bounds = [*switch_idx.tolist(), len(log.t)]
    ids = log.vehicle_ids(b)
    out: dict[str, list[float | None]] = {}
    for i in range(1, len(ids)):
        d = log["d"][:, b, i]
        row: list[float | None] = []
        for start, stop in pairwise(bounds):
            window = d[start:stop]
            if window.size == 0 or window[-1] >= tol:
                row.append(None)
                continue
            bad = np.flatnonzero(window >= tol)
            first = 0 if bad.size == 0 else int(bad[-1]) + 1
            row.append(float(log.t[start + first] - log.t[start]))
        out[ids[i]] = row
    return out


def compute_metrics(log: RunLog, b: int = 0) -> dict[str, Any]:
    """All metrics of batch member ``b``, JSON-ready.

    Returns
    -------
    dict
        ``{"scenario", "duration_s", "steps", "vehicles": {id: {...}}}``.
    """
    cfg = log.configs[b]
    ids = log.vehicle_ids(b)
    # By design ``nearest`` is inf when no vehicle is within R_ext, and ``cycle`` is NaN
    # before the first avoidance: only the other fields must be finite everywhere.
    any_nan = any(
        not np.all(np.isfinite(arr[:, b]))
        for name, arr in log.data.items()
        if arr.dtype.kind == "f" and name not in ("nearest", "cycle")
    ) or bool(np.isnan(log["nearest"][:, b]).any())
    n = len(ids)
    pairs = pair_min_distances(log, b) if n <= PAIR_VEHICLES_MAX else {}
    nearest = log["nearest"][:, b, :]
    return {
        "scenario": cfg.name,
        "duration_s": float(cfg.time.steps * cfg.time.dt),
        "steps": int(cfg.time.steps),
        "vehicles_count": n,
        "non_finite_values": bool(any_nan),
        "min_distance_m": pairs,
        "min_distance_any_pair_m": (
            float(min(pairs.values())) if pairs else _finite_min(nearest) if n > 1 else None
        ),
        "r_int_m": dict(
            zip(
                ids,
                cfg.r_int,
                strict=True,
            )
        ),
        "r_ext_m": cfg.penalty.r_ext,
        "reconfigurations": int(log.final.formation.switches[b]),
        "settling_time_s": settling_times(log, b) if n > 1 else {},
        **obstacle_metrics(log, b),
        "outcome": classify(log, b),
        "vehicles": {vid: vehicle_metrics(log, b, i) for i, vid in enumerate(ids)},
    }


def event_indices(log: RunLog, b: int = 0) -> dict[str, np.ndarray]:
    """Sample indices of the reconfigurations and of the leader's avoidance on/off.

    ``reconfigurations``: samples where the shape in force changes; ``avoid_on``
    and ``avoid_off``: where the leader's mode turns to / from avoidance (a run
    that starts avoiding has ``avoid_on`` at 0).  The one place metrics and
    figures take their events from.
    """
    shape = log["shape"][:, b, 0]
    mode = log["mode"][:, b, 0].astype(np.int64)
    on = np.flatnonzero(np.diff(mode) > 0) + 1
    if mode.size and mode[0] == 1:
        on = np.concatenate(([0], on))
    return {
        "reconfigurations": np.flatnonzero(np.diff(shape) != 0) + 1,
        "avoid_on": on,
        "avoid_off": np.flatnonzero(np.diff(mode) < 0) + 1,
    }


def _contact_episodes(contact: np.ndarray) -> int:
    """Number of separate intervals in which a boolean ``(T,)`` series is true."""
    if contact.size == 0:
        return 0
    return int(contact[0]) + int(np.count_nonzero(contact[1:] & ~contact[:-1]))


def _min_footprint_clearance(
    feet: np.ndarray, x: np.ndarray, y: np.ndarray, union: Any, vehicle: Any
) -> np.ndarray:
    """``min_t`` of the footprint–obstacle distance of each vehicle ``(N,)``, exactly.

    The reference point lies in its footprint, within ``radius`` of every footprint
    point, so ``d_point − radius ≤ d_footprint ≤ d_point``; the exact (polygon) distance
    is only computed at the samples whose lower bound is below the best upper bound.
    """
    import shapely

    from formnav.sensing.world import footprint_radius

    radius = footprint_radius(vehicle)
    d_point = np.asarray(shapely.distance(shapely.points(x, y), union))  # (T, N)
    out = np.empty(x.shape[1])
    for i in range(x.shape[1]):
        candidates = np.flatnonzero(d_point[:, i] - radius <= d_point[:, i].min() + 1e-9)
        out[i] = float(np.asarray(shapely.distance(feet[candidates, i], union)).min())
    return out


def obstacle_metrics(log: RunLog, b: int = 0) -> dict[str, Any]:
    """Collisions, clearances and avoidance events of batch member ``b``.

    Collisions are contact *episodes* (a footprint touching an obstacle or another
    footprint over consecutive samples counts once), from exact shapely tests of
    the vehicle footprints at every recorded sample.
    """
    import shapely

    from formnav.sensing.world import (
        build_world,
        footprint_polygons,
        footprint_radius,
        point_clearance_to_ellipses,
    )

    cfg = log.configs[b]
    world = build_world(cfg.obstacles)
    ids = log.vehicle_ids(b)
    x, y, th = log["x"][:, b, :], log["y"][:, b, :], log["theta"][:, b, :]
    feet = footprint_polygons(x, y, th, cfg.vehicle)  # (T, N)
    per_vehicle: dict[str, dict[str, Any]] = {}
    obstacle_hits = 0
    if world.geometries:
        union = world.union
        touching = np.asarray(shapely.intersects(feet, union))
        min_clearance = _min_footprint_clearance(feet, x, y, union, cfg.vehicle)
        point_cl = point_clearance_to_ellipses(x, y, world.enclosing)
    for i, vid in enumerate(ids):
        entry: dict[str, Any] = {}
        if world.geometries:
            hits = _contact_episodes(touching[:, i])
            obstacle_hits += hits
            entry["obstacle_collisions"] = hits
            entry["min_clearance_m"] = float(min_clearance[i])
            entry["min_point_clearance_m"] = float(point_cl[:, i].min())
        per_vehicle[vid] = entry
    vehicle_hits = 0
    n = len(ids)
    # every footprint lies within this radius of its reference point: farther apart, no contact
    reach = 2.0 * footprint_radius(cfg.vehicle)
    for i in range(n):
        for j in range(i + 1, n):
            near = np.hypot(x[:, i] - x[:, j], y[:, i] - y[:, j]) < reach
            contact = np.zeros(len(log.t), dtype=bool)
            if near.any():
                contact[near] = shapely.intersects(feet[near, i], feet[near, j])
            vehicle_hits += _contact_episodes(contact)
    mode = log["mode"][:, b, 0]
    events = event_indices(log, b)
    on, off = events["avoid_on"], events["avoid_off"]
    dt_log = log.dt * cfg.time.log_every
    return {
        "collisions": obstacle_hits + vehicle_hits,
        "vehicle_obstacle_collisions": obstacle_hits,
        "vehicle_vehicle_collisions": vehicle_hits,
        "min_clearance_m": {k: v.get("min_clearance_m") for k, v in per_vehicle.items()},
        "min_point_clearance_m": {
            k: v.get("min_point_clearance_m") for k, v in per_vehicle.items()
        },
        "time_in_avoidance_s": float(np.count_nonzero(mode == 1) * dt_log),
        "avoidance_on_s": [float(log.t[k]) for k in on],
        "avoidance_off_s": [float(log.t[k]) for k in off],
    }


def _finite_min(values: np.ndarray) -> float | None:
    finite = values[np.isfinite(values)]
    return float(finite.min()) if finite.size else None


def _value(x: float) -> float | None:
    """A finite figure as a float; ``None`` for NaN / inf ("not reached", "never")."""
    return float(x) if np.isfinite(x) else None


def run_metrics(log: RunLog, b: int = 0) -> dict[str, Any]:
    """All metrics of batch member ``b`` from what the time loop accumulated, JSON-ready.

    The keys of :func:`compute_metrics`, plus ``events_truncated`` (more than
    ``EVENT_CAPACITY`` reconfigurations or avoidance switches: the lists keep the
    first ones).  ``min_distance_any_pair_m`` is the smallest distance of any pair,
    for every fleet size.
    """
    st = log.final.stats
    cfg = log.configs[b]
    ids = log.vehicle_ids(b)
    n = len(ids)
    dt = log.dt
    steps = max(int(log.final.k), 1)  # every step of the run is monitored
    upper = np.triu_indices(n, 1)
    pair_min = st.pair_min[b]
    pairs = (
        {f"{ids[i]}-{ids[j]}": float(pair_min[i, j]) for i, j in zip(*upper, strict=True)}
        if n <= PAIR_VEHICLES_MAX
        else {}
    )
    has_obstacles = bool(cfg.obstacles)
    vehicles = {}
    for i, vid in enumerate(ids):
        vr = st.vehicle[b, i]  # the vehicle's record of per-vehicle metrics
        after = bool(vr["after"])
        n_after = int(vr["after_n"])
        vehicles[vid] = {
            "final_d_m": float(vr["last_d"]),
            "final_etheta_deg": float(np.degrees(abs(vr["last_etheta"]))),
            "final_ey_m": float(abs(vr["last_ey"])),
            "d_at_s": {f"{w:g}": _value(st.d_at[b, i, j]) for j, w in enumerate(D_SAMPLE_TIMES_S)},
            "max_d_m": float(vr["max_d"]),
            "time_to_converge_s": float(vr["conv_from"]) if vr["inside"] else None,
            "stop_time_s": _value(vr["stop_t"]),
            "max_abs_gamma_deg": float(np.degrees(vr["max_gamma"])),
            "gamma_saturated_fraction": float(vr["gamma_sat"] / steps),
            "max_gamma_step_deg": float(np.degrees(vr["max_gamma_step"])),
            "v_saturated_fraction": float(vr["v_sat"] / steps),
            "max_v_mps": float(vr["max_v"]),
            "distance_travelled_m": float(vr["path"]),
            "penalty_stop_time_s": float(vr["psi_zero"] * dt),
            "min_psi": float(vr["min_psi"]),
            "rms_d_after_converge_m": (
                float(np.sqrt(vr["after_d2"] / n_after)) if n_after else None
            ),
            "max_d_after_converge_m": float(vr["after_dmax"]) if after else None,
            "rms_etheta_after_converge_deg": (
                float(np.degrees(np.sqrt(vr["after_e2"] / n_after))) if n_after else None
            ),
            "max_etheta_after_converge_deg": (
                float(np.degrees(vr["after_emax"])) if after else None
            ),
            "node_infeasible_steps": int(vr["infeasible"]),
        }
    obstacle_hits = int(st.obstacle_contacts[b].sum())
    vehicle_hits = int(st.pair_contacts[b][upper].sum())
    kept = min(int(st.n_events[b]), EVENT_CAPACITY)
    on = st.event_on[b, :kept]
    times = st.event_t[b, :kept]
    return {
        "scenario": cfg.name,
        "duration_s": float(cfg.time.steps * cfg.time.dt),
        "steps": int(cfg.time.steps),
        "vehicles_count": n,
        "non_finite_values": bool(np.isfinite(st.t_non_finite[b])),
        "min_distance_m": pairs,
        "min_distance_any_pair_m": float(pair_min[upper].min()) if n > 1 else None,
        "r_int_m": dict(zip(ids, cfg.r_int, strict=True)),
        "r_ext_m": cfg.penalty.r_ext,
        "reconfigurations": int(log.final.formation.switches[b]),
        "settling_time_s": _settling_from_stats(log, b) if n > 1 else {},
        "collisions": obstacle_hits + vehicle_hits,
        "vehicle_obstacle_collisions": obstacle_hits,
        "vehicle_vehicle_collisions": vehicle_hits,
        "min_clearance_m": {
            vid: float(st.min_fp[b, i]) if has_obstacles else None for i, vid in enumerate(ids)
        },
        "min_point_clearance_m": {
            vid: float(st.min_clearance[b, i]) if has_obstacles else None
            for i, vid in enumerate(ids)
        },
        "time_in_avoidance_s": float(st.avoid_s[b]),
        "avoidance_on_s": [float(t) for t in times[on]],
        "avoidance_off_s": [float(t) for t in times[~on]],
        "events_truncated": bool(
            st.n_events[b] > EVENT_CAPACITY or st.n_windows[b] > EVENT_CAPACITY
        ),
        "outcome": classify(log, b),
        "vehicles": vehicles,
    }


def _settling_from_stats(log: RunLog, b: int) -> dict[str, list[float | None]]:
    """:func:`settling_times` from the loop's closed windows and the open one."""
    st = log.final.stats
    ids = log.vehicle_ids(b)
    kept = min(int(st.n_windows[b]), EVENT_CAPACITY)
    open_window = bool(np.isfinite(st.window_t[b]))
    out: dict[str, list[float | None]] = {}
    for i in range(1, len(ids)):
        row = [_value(st.settle[b, w, i]) for w in range(kept)]
        vr = st.vehicle[b, i]
        if open_window:
            row.append(
                float(vr["settle_from"] - st.window_t[b]) if vr["last_d"] < CONVERGED_D_M else None
            )
        out[ids[i]] = row
    return out
