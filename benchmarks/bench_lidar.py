"""Cost of one LIDAR scan (analytic ray casting with range and sector culling).

Prints the median time per scan of the fleet (all vehicles scanning, other
vehicles' footprints visible) for

* the paper's layout (``avoid-formation``: 3 vehicles, 541 beams over 270°,
  one elliptic obstacle), and
* the matched benchmark world (docs/performance.md, section 'The matched
  benchmark world': 6 circles and 4 pentagons, cars 1.0 m × 0.5 m) with 3 and
  30 cars and 100 or 360 beams
  over 2π, with and without culling.

Run: ``.venv/bin/python benchmarks/bench_lidar.py``.  No test asserts on time.
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from formnav import load_scenario
from formnav.config import CircleObstacle, PolygonObstacle, VehicleConfig
from formnav.reference.lidar import beam_angles, scan
from formnav.sensing.world import build_world, footprint_segments
from formnav.sim.state import initial_state

REPEATS = 9

PENTAGON = np.array([(-1.5, -1.0), (1.5, -1.2), (1.8, 1.0), (0.0, 1.8), (-1.6, 0.9)])


def workload_world() -> list[CircleObstacle | PolygonObstacle]:
    circles = [(12, 10, 1.5), (24, 20, 2.0), (30, 10, 1.2), (40, 20, 1.8), (48, 10, 1.5),
               (55, 20, 1.0)]  # fmt: skip
    obstacles: list[CircleObstacle | PolygonObstacle] = [
        CircleObstacle(center=(x, y), radius=r) for x, y, r in circles
    ]
    for cx, cy in ((18, 20), (36, 10), (44, 20), (52, 10)):
        obstacles.append(PolygonObstacle(vertices=[(cx + px, cy + py) for px, py in PENTAGON]))
    return obstacles


def median_scan_time(x, y, th, beams, max_range, world, vehicle, cull=True) -> float:
    n = x.shape[0]
    feet = footprint_segments(x, y, th, vehicle).reshape(-1, 4)
    segments = np.concatenate((world.segments, feet))
    owner = np.concatenate((np.full(len(world.segments), -1), np.repeat(np.arange(n), 4)))
    args = (x, y, th, beams, max_range, world.ellipses, segments, owner, np.arange(n))
    scan(*args, cull=cull)  # warm-up
    reps = REPEATS if cull or n < 10 else 3
    samples = []
    for _ in range(reps):
        t0 = time.perf_counter()
        scan(*args, cull=cull)
        samples.append(time.perf_counter() - t0)
    return statistics.median(samples)


def main() -> None:
    cfg = load_scenario("avoid-formation", ["time.duration=1"])
    state = initial_state([cfg])
    world = build_world(cfg.obstacles)
    beams = beam_angles(cfg.lidar.fov, cfg.lidar.resolution)
    # put the fleet 6 m before the obstacle so that beams hit it
    x, y, th = state.x[0] + 31.0, state.y[0], state.theta[0]
    t_paper = median_scan_time(x, y, th, beams, cfg.lidar.max_range, world, cfg.vehicle)
    print(f"LIDAR scan, median of {REPEATS}")
    print(f"paper layout, 3 vehicles x {beams.size} beams: {t_paper * 1e6:8.0f} µs per fleet scan "
          f"({t_paper / 3 * 1e6:.0f} µs per vehicle)")  # fmt: skip
    car = VehicleConfig(wheelbase=0.6, length=1.0, width=0.5, rear_overhang=0.2)
    wl = build_world(workload_world())
    print(f"\n{'cars':>5} {'beams':>6} {'culled µs/scan':>15} {'brute µs/scan':>14} {'ratio':>6}")
    for n in (3, 30):
        lanes = np.array([5.0, 15.0, 25.0])
        per_lane = n // 3
        xs = np.concatenate([2.0 + 3.0 * np.arange(per_lane) for _ in lanes])
        ys = np.repeat(lanes, per_lane)
        ths = np.zeros(n)
        for r in (100, 360):
            b = beam_angles(2 * np.pi, 2 * np.pi / r)
            culled = median_scan_time(xs, ys, ths, b, 10.0, wl, car)
            brute = median_scan_time(xs, ys, ths, b, 10.0, wl, car, cull=False)
            print(
                f"{n:>5} {r:>6} {culled * 1e6:>15.0f} {brute * 1e6:>14.0f} {brute / culled:>6.1f}"
            )


if __name__ == "__main__":
    main()
