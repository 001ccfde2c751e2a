"""The scenario library: every packaged scenario runs clean, ``paper`` keeps its metrics.

* **Smoke test** (``slow``, one test per packaged scenario): the scenario runs for its
  full duration with zero collisions (footprint–obstacle and footprint–footprint contact
  episodes of :func:`formnav.compute_metrics`) and finite outputs; a leader whose target
  is static or a path reaches it (``stop_time_s`` not ``None``), and followers end within
  0.1 m of their nodes.  All scenarios together take a few minutes: run them with
  ``pytest -m slow tests/test_scenario_library.py``, skip them with ``-m 'not slow'``.
* **Golden metrics** of ``paper``: ``compute_metrics(simulate("paper"))`` against
  ``tests/golden/paper.metrics.json`` (floats to rtol 1e-6, ints, strings, ``None`` and
  list lengths exactly).  ``FORMNAV_UPDATE_GOLDEN=1`` rewrites the file instead.
* **SPEC C15 on** ``paper`` in ``oracle`` perception (every bound of C15) and in
  ``lidar`` perception (activation within D_max, clearance ≥ Mv, pair distances ≥ the
  radii, zero collisions, final follower d < 0.05 m), as in ``test_avoidance_runs``.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from formnav import compute_metrics, load_scenario, packaged_scenarios
from formnav.config import PathTarget, ScenarioConfig, StaticTarget
from formnav.model.geometry import ellipse_signed_distance
from formnav.results.log import RunLog
from formnav.sensing.world import build_world, point_clearance_to_ellipses
from runcache import SharedRun

GOLDEN = Path(__file__).parent / "golden" / "paper.metrics.json"
UPDATE_GOLDEN = os.environ.get("FORMNAV_UPDATE_GOLDEN") == "1"
RTOL = 1e-6
#: Followers' final distance to their nodes in the smoke test [m].
FOLLOWER_D = 0.1
MV = 1.0  # vehicle margin Mv of ``paper`` [m]
D_MAX = 10.0
GAMMA_MAX = math.radians(30.0)
LIDAR = ["perception.mode=lidar"]  # ``paper`` already scans at 10 Hz (lidar.scan_every=10)


# --------------------------------------------------------------------------- helpers


def _series(log: RunLog, field: str) -> np.ndarray:
    """``(T, N)`` (or ``(T,)``) series of the only batch member."""
    return np.asarray(log[field][:, 0])


def _avoid_intervals(log: RunLog) -> list[tuple[int, int]]:
    """``(first, last)`` samples of every interval the leader spends in avoidance mode."""
    on = (_series(log, "mode")[:, 0] == 1).astype(np.int8)
    edges = np.diff(np.concatenate(([0], on, [0])))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    return list(zip(starts.tolist(), stops.tolist(), strict=True))


def _check_finite(log: RunLog) -> None:
    """Every float series finite; ``nearest`` may be +inf (nobody within R_ext) and
    ``cycle`` is NaN before the first activation only."""
    intervals = _avoid_intervals(log)
    first_on = intervals[0][0] if intervals else len(log.t)
    for name, arr in log.data.items():
        arr = np.asarray(arr)
        if not np.issubdtype(arr.dtype, np.floating):
            continue
        if name == "nearest":
            assert not np.isnan(arr).any(), name
            assert not np.isneginf(arr).any(), name
        elif name == "cycle":
            cyc = arr[:, 0]
            assert np.isnan(cyc[:first_on]).all(), name
            assert np.isfinite(cyc[first_on:]).all(), name
        else:
            assert np.isfinite(arr).all(), name
    for name in ("x", "y", "theta", "v", "gamma"):
        assert np.isfinite(getattr(log.final, name)).all(), name


def _clearance(log: RunLog, cfg: ScenarioConfig) -> np.ndarray:
    """``(T, N)`` signed distance of every reference point to the enclosing ellipses."""
    world = build_world(cfg.obstacles)
    return point_clearance_to_ellipses(_series(log, "x"), _series(log, "y"), world.enclosing)


def _leader_boundary(log: RunLog, cfg: ScenarioConfig, k: int) -> float:
    """Distance from the leader to the nearest true enclosing ellipse at sample ``k``."""
    world = build_world(cfg.obstacles)
    x, y = _series(log, "x")[k, 0], _series(log, "y")[k, 0]
    return float(ellipse_signed_distance(x, y, world.enclosing).min())


def _pair_min(log: RunLog, i: int, j: int) -> float:
    x, y = _series(log, "x"), _series(log, "y")
    return float(np.hypot(x[:, i] - x[:, j], y[:, i] - y[:, j]).min())


# --------------------------------------------------------------------------- smoke test


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(packaged_scenarios()))
def test_packaged_scenario_runs_clean(name: str, engine: str, shared_run: SharedRun) -> None:
    """Full duration, zero collisions, finite outputs, goal reached, followers on nodes."""
    cfg = load_scenario(name)
    log = shared_run(cfg, engine)
    metrics = compute_metrics(log)
    assert metrics["collisions"] == 0, (
        f"{metrics['vehicle_obstacle_collisions']} vehicle-obstacle and "
        f"{metrics['vehicle_vehicle_collisions']} vehicle-vehicle contact episodes"
    )
    assert not metrics["non_finite_values"]
    _check_finite(log)
    assert len(log.t) == cfg.time.steps // cfg.time.log_every
    vehicles = metrics["vehicles"]
    leader = vehicles[cfg.fleet.leader.id]
    if isinstance(cfg.fleet.leader.target, StaticTarget | PathTarget):
        assert leader["stop_time_s"] is not None, "the leader never reached its goal"
    for fid, _, _ in cfg.fleet.followers.resolved():
        assert vehicles[fid]["final_d_m"] < FOLLOWER_D, f"{fid} ends off its node"


# --------------------------------------------------------------------------- paper runs


@pytest.fixture(scope="module")
def paper_oracle(engine: str, shared_run: SharedRun) -> tuple[ScenarioConfig, RunLog]:
    cfg = load_scenario("paper")
    return cfg, shared_run(cfg, engine)


@pytest.fixture(scope="module")
def paper_lidar(engine: str, shared_run: SharedRun) -> tuple[ScenarioConfig, RunLog]:
    cfg = load_scenario("paper", LIDAR)
    return cfg, shared_run(cfg, engine)


# --------------------------------------------------------------------------- golden


def _compare(actual: Any, expected: Any, path: str = "metrics") -> None:
    """Recursive comparison: floats to ``RTOL``, everything else exactly."""
    if isinstance(expected, dict):
        assert isinstance(actual, dict), path
        assert sorted(actual) == sorted(expected), f"{path}: keys differ"
        for key in expected:
            _compare(actual[key], expected[key], f"{path}.{key}")
    elif isinstance(expected, list):
        assert isinstance(actual, list | tuple), path
        assert len(actual) == len(expected), f"{path}: length {len(actual)} != {len(expected)}"
        for k, (a, e) in enumerate(zip(actual, expected, strict=True)):
            _compare(a, e, f"{path}[{k}]")
    elif expected is None or isinstance(expected, bool | str | int):
        # ints (counts, steps) exactly; bool is an int subclass
        assert type(actual) is type(expected), f"{path}: {actual!r} != {expected!r}"
        assert actual == expected, f"{path}: {actual!r} != {expected!r}"
    else:
        assert isinstance(actual, int | float), path
        if math.isinf(expected) or math.isnan(expected):
            assert actual == expected or (math.isnan(actual) and math.isnan(expected)), path
        else:
            assert actual == pytest.approx(expected, rel=RTOL, abs=1e-12), path


def test_paper_golden_metrics(paper_oracle: tuple[ScenarioConfig, RunLog]) -> None:
    """``compute_metrics`` of ``paper`` is pinned (``FORMNAV_UPDATE_GOLDEN=1`` rewrites it)."""
    metrics = json.loads(json.dumps(compute_metrics(paper_oracle[1])))  # tuples -> lists
    if UPDATE_GOLDEN:
        GOLDEN.parent.mkdir(parents=True, exist_ok=True)
        GOLDEN.write_text(json.dumps(metrics, indent=2, sort_keys=True) + "\n", encoding="utf-8")
        return
    if not GOLDEN.exists():
        pytest.fail(f"{GOLDEN} is missing; create it with FORMNAV_UPDATE_GOLDEN=1")
    _compare(metrics, json.loads(GOLDEN.read_text(encoding="utf-8")))


# --------------------------------------------------------------------------- C15


def test_c15_paper_oracle(paper_oracle: tuple[ScenarioConfig, RunLog]) -> None:
    """Every bound of SPEC C15 on ``paper`` with perfect perception."""
    cfg, log = paper_oracle
    t = log.t
    intervals = _avoid_intervals(log)
    assert len(intervals) == 1, f"avoidance switched on {len(intervals)} times"
    k_on, k_off = intervals[0]
    assert k_off < len(t) - 1  # deactivated before the end
    # activation within D_max, F -> Fn at the same instant
    assert 0.0 < _leader_boundary(log, cfg, k_on) <= D_MAX
    shape = _series(log, "shape")[:, 0]
    assert shape[k_on - 1] == 0
    assert shape[k_on] == 1
    # Fn -> F after deactivation
    back = np.flatnonzero((np.arange(len(t)) > k_on) & (shape == 0))
    assert back.size
    k_back = int(back[0])
    assert k_back > k_off
    # inter-vehicle distances
    assert _pair_min(log, 0, 1) >= 1.8
    assert _pair_min(log, 0, 2) >= 1.8
    assert _pair_min(log, 1, 2) >= 2.0
    # reference points to the enclosing ellipse
    assert _clearance(log, cfg).min() >= MV
    # follower 1 waits (psi_1 = 0) during F -> Fn
    during = (np.arange(len(t)) >= k_on) & (np.arange(len(t)) < k_back)
    psi1_zero = _series(log, "psi")[:, 1] == 0.0
    assert np.count_nonzero(psi1_zero & during) * log.dt > 0.0
    # leader steering unsaturated on the cycle
    on_cycle = _series(log, "mode")[:, 0] == 1
    assert np.abs(_series(log, "gamma")[on_cycle, 0]).max() < GAMMA_MAX - 1e-9
    # final follower errors, finite outputs, no contact
    assert _series(log, "d")[-1, 1:].max() < 0.05
    assert np.degrees(np.abs(_series(log, "etheta")[-1, 1:]).max()) < 0.5
    _check_finite(log)
    assert compute_metrics(log)["collisions"] == 0


def test_c15_paper_lidar(paper_lidar: tuple[ScenarioConfig, RunLog]) -> None:
    """C15's safety bounds on ``paper`` with LIDAR perception (10 Hz scans)."""
    cfg, log = paper_lidar
    intervals = _avoid_intervals(log)
    assert intervals, "avoidance never activated"
    k_on, _ = intervals[0]
    assert 0.0 < _leader_boundary(log, cfg, k_on) <= D_MAX
    assert _clearance(log, cfg).min() >= MV
    assert _pair_min(log, 0, 1) >= 1.8
    assert _pair_min(log, 0, 2) >= 1.8
    assert _pair_min(log, 1, 2) >= 2.0
    assert compute_metrics(log)["collisions"] == 0
    assert _series(log, "d")[-1, 1:].max() < 0.05
    _check_finite(log)
