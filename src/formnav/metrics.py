"""Named, unit-suffixed figures computed from a :class:`~formnav.log.RunLog`.

Metrics only read the log.  Each key carries its unit (``_m``, ``_s``,
``_deg``, ``_mps``); fractions and counts have none.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from formnav.log import RunLog

#: Convergence band used by ``time_to_converge_s`` (SPEC §8.1): d < 0.1 m and |eθ| < 1°.
CONVERGED_D_M = 0.1
CONVERGED_ETHETA_DEG = 1.0
#: Times at which ``d_at_s`` samples the distance error [s].
D_SAMPLE_TIMES_S = (5.0, 10.0, 20.0, 40.0)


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
            np.mean((v_raw <= cfg.vehicle.v_min) | (v_raw >= cfg.vehicle.v_max))
        ),
        "max_v_mps": float(v.max()),
        "distance_travelled_m": float(seg.sum()),
    }


def compute_metrics(log: RunLog, b: int = 0) -> dict[str, Any]:
    """All metrics of batch member ``b``, JSON-ready.

    Returns
    -------
    dict
        ``{"scenario", "duration_s", "steps", "vehicles": {id: {...}}}``.
    """
    cfg = log.configs[b]
    ids = log.vehicle_ids(b)
    any_nan = any(
        not np.all(np.isfinite(arr[:, b])) for arr in log.data.values() if arr.dtype.kind == "f"
    )
    return {
        "scenario": cfg.name,
        "duration_s": float(log.t[-1] + log.dt),
        "steps": int(cfg.time.steps),
        "non_finite_values": bool(any_nan),
        "vehicles": {vid: vehicle_metrics(log, b, i) for i, vid in enumerate(ids)},
    }
