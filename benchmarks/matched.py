"""The matched benchmark world as formnav scenarios.

The world is described in docs/performance.md, section 'The matched benchmark world'.

One world, translated into every simulator that is compared: 60 m × 30 m, six
circles and four pentagons between three lanes (y = 5, 15, 25), cars of
1.0 m × 0.5 m with a 0.6 m wheelbase at x = 2 + 3j heading +x, dt = 0.01 s, a
LIDAR of range 10 m over 2π − one beam step.

formnav runs its *closed loop* on it (the peers ran open-loop commands): the
front car of the middle lane is the leader, tracking a line target along its
lane at 1 m/s; every other car is a follower whose formation node is its start
position relative to the leader (an ``explicit`` shape), so the whole
architecture runs every step — target-reaching law, virtual targets, penalty,
action selection on the obstacles (oracle ellipses, or tracks detected from the
scans with ``perception: lidar``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from matched_world import (  # noqa: F401  (re-exported: the world's numbers)
    CIRCLES,
    DT,
    LANES,
    LENGTH,
    MAX_RANGE,
    PENTAGON,
    PENTAGON_CENTRES,
    REAR_OVERHANG,
    SPEED,
    WHEELBASE,
    WIDTH,
)
from matched_world import car_poses as _car_poses

from formnav import load_scenario
from formnav.config import ScenarioConfig


def car_poses(n_cars: int) -> np.ndarray:
    """Start poses ``(n, 3)`` of the workload's cars (:func:`matched_world.car_poses`)."""
    return np.array(_car_poses(n_cars))


def obstacle_configs() -> list[dict[str, Any]]:
    """The ten obstacles as formnav obstacle entries."""
    obs: list[dict[str, Any]] = [
        {"kind": "circle", "center": [cx, cy], "radius": r} for cx, cy, r in CIRCLES
    ]
    for cx, cy in PENTAGON_CENTRES:
        obs.append({"kind": "polygon", "vertices": [[cx + px, cy + py] for px, py in PENTAGON]})
    return obs


def matched_data(n_cars: int = 3, beams: int = 0, steps: int = 2000) -> dict[str, Any]:
    """Scenario data of the matched world (``beams = 0``: oracle perception, no LIDAR)."""
    poses = car_poses(n_cars)
    per_lane = n_cars // 3
    lead_idx = per_lane + per_lane - 1  # front car of the middle lane
    lx, ly, _ = poses[lead_idx]
    others = [p for i, p in enumerate(poses) if i != lead_idx]
    nodes = [[float(px - lx), float(py - ly)] for px, py, _ in others]
    data: dict[str, Any] = {
        "name": f"matched-{n_cars}cars-{beams}beams",
        "description": "The matched benchmark world in formnav's closed loop.",
        "seed": 0,
        "time": {"dt": DT, "duration": steps * DT},
        "vehicle": {"wheelbase": WHEELBASE, "length": LENGTH, "width": WIDTH,
                    "rear_overhang": REAR_OVERHANG, "v_min": 0.1, "v_max": 1.5},
        "fleet": {
            "leader": {"id": "L", "start": {"x": float(lx), "y": float(ly), "theta": 0.0},
                       "target": {"kind": "line", "x": float(lx), "y": float(ly), "theta": 0.0,
                                  "speed": SPEED},
                       "r_int": 1.0},
            "followers": {"vehicles": [{"id": f"F{k + 1}"} for k in range(len(others))],
                          "r_int": 1.0, "offset": [0.0, 0.0]},
        },
        "formation": {"initial": "lanes",
                      "shapes": {"lanes": {"kind": "explicit", "nodes": nodes}}},
        "penalty": {"enabled": True, "r_ext": 1.5},
        "obstacles": obstacle_configs(),
        "avoidance": {"formation_margin": 0.0, "margin": 0.5,
                      "reconfigure": {"enabled": False}},
    }  # fmt: skip
    if beams:
        step = 2.0 * np.pi / beams
        data["lidar"] = {"fov": 2.0 * np.pi - step, "resolution": step, "max_range": MAX_RANGE,
                         "scan_every": 1}  # fmt: skip
        data["perception"] = {"mode": "lidar"}
    else:
        data["lidar"] = {"max_range": MAX_RANGE}
    return data


def matched_scenario(n_cars: int = 3, beams: int = 0, steps: int = 2000) -> ScenarioConfig:
    """The matched world as a validated :class:`~formnav.config.ScenarioConfig`."""
    return load_scenario(matched_data(n_cars, beams, steps))


def time_formnav(
    n_cars: int,
    beams: int,
    steps: int,
    repeats: int = 5,
    engine: str = "numba",
    monitor: bool = True,
) -> dict[str, float]:
    """Median steps/s of formnav's closed loop on the matched world (nothing recorded).

    As for the peers, each repeat builds its world untimed and times the stepping
    only: the compiled loop (``engine="numba"``) or :func:`formnav.sim.step.step`
    (``"numpy"``).  One warm-up run first (it also loads or compiles the engine).
    ``monitor=False``: the run monitor and the online metrics off (the simulation alone).
    """
    import statistics

    from bench_engine import _loop_seconds

    cfg = matched_scenario(n_cars, beams, steps)
    _loop_seconds([cfg], engine, min(steps, 50), monitor)
    rates = [steps / _loop_seconds([cfg], engine, steps, monitor) for _ in range(repeats)]
    return {"median": statistics.median(rates), "min": min(rates), "max": max(rates)}
