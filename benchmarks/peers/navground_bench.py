"""navground 0.7.0 on the matched world of docs/performance.md (run in benchmarks/peers/.venv).

    benchmarks/peers/.venv/bin/python benchmarks/peers/navground_bench.py \
        --scan 3,100 --scan 30,360 --time 3,100,2000 --repeats 5

Translation (navground's agents are discs, see README.md "known deviations"):
- cars: ``Bicycle`` kinematics (``axis`` = wheelbase 0.6), ``Dummy`` behaviour with
  ``environment: Sensing`` (so that the LIDAR runs every step) and a ``Direction`` task along
  +x at ``optimal_speed`` 1 m/s — the open loop of the matched world (no steering);
- the car body is a disc: centre at the footprint centre (0.3 m ahead of the rear axle),
  radius 0.5 m (half the length, so a beam along the lane meets it at the bumper as formnav's
  rectangle does). The agent's pose is that centre; the LIDAR is mounted at ``position``
  (−0.3, 0) in the agent frame, i.e. at the rear axle, where formnav's sensor is;
- LIDAR: ``Lidar`` state estimation, ``range`` 10, ``resolution`` = beams,
  ``field_of_view`` = 2π − step, ``start_angle`` = −(π − step/2): navground's rays are
  ``start_angle + k·fov/(resolution − 1)``, identical to formnav's beams (ascending);
- circles are navground obstacles (exact discs); pentagons are five ``walls`` each.
- ``world.run(steps, 0.01)``; navground computes in float32 (ranges to ~1e-6 m).

Prints one JSON object on stdout (whatever navground prints goes to stderr).
"""

from __future__ import annotations

import math
import os
import statistics
import sys
import time
from typing import Any

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _common as C

#: disc radius standing for the 1.0 m × 0.5 m footprint (half the length)
CAR_RADIUS = 0.5
#: disc centre ahead of the rear axle (the footprint centre)
CENTRE_AHEAD = 0.5 * C.LENGTH - C.REAR_OVERHANG


def world_yaml(n_cars: int, beams: int, speed: float) -> str:
    lines = ["obstacles:"]
    for cx, cy, r in C.CIRCLES:
        lines += [f"  - position: [{cx}, {cy}]", f"    radius: {r}"]
    lines.append("walls:")
    for cx, cy in C.PENTAGON_CENTRES:
        verts = [(cx + px, cy + py) for px, py in C.PENTAGON]
        for k in range(len(verts)):
            (x1, y1), (x2, y2) = verts[k], verts[(k + 1) % len(verts)]
            lines.append(f"  - line: [[{x1!r}, {y1!r}], [{x2!r}, {y2!r}]]")
    lines.append("agents:")
    for x, y, th in C.car_poses(n_cars):
        cx, cy = x + CENTRE_AHEAD * math.cos(th), y + CENTRE_AHEAD * math.sin(th)
        lines += [
            "  - type: Agent",
            f"    radius: {CAR_RADIUS}",
            f"    position: [{cx!r}, {cy!r}]",
            f"    orientation: {th!r}",
            "    control_period: 0.0",
            "    kinematics:",
            "      type: Bicycle",
            "      max_speed: 2.0",
            f"      axis: {C.WHEELBASE}",
            "    behavior:",
            "      type: Dummy",
            "      environment: Sensing",
            f"      optimal_speed: {max(speed, 1.0)}",
        ]
        if speed > 0.0:  # no task: the Dummy behaviour has no target and the car stays
            lines += ["    task:", "      type: Direction", "      direction: [1.0, 0.0]"]
        if beams:
            step = 2.0 * math.pi / beams
            lines += [
                "    state_estimation:",
                "      type: Lidar",
                f"      range: {C.MAX_RANGE}",
                f"      start_angle: {-(math.pi - 0.5 * step)!r}",
                f"      field_of_view: {2.0 * math.pi - step!r}",
                f"      resolution: {beams}",
                f"      position: [{-CENTRE_AHEAD!r}, 0.0]",
            ]
    return "\n".join(lines) + "\n"


def make_world(n_cars: int, beams: int, speed: float = C.SPEED) -> Any:
    from navground import sim

    return sim.load_world(world_yaml(n_cars, beams, speed))


def initial_scans(n_cars: int, beams: int) -> dict[str, Any]:
    """Ranges of every car's LIDAR at the initial poses (a world whose cars do not move)."""
    world = make_world(n_cars, beams, speed=0.0)
    world.run(1, C.DT)
    ranges, poses, origins = [], [], []
    angles: list[float] = []
    for agent in world.agents:
        se = agent.state_estimation
        ranges.append([float(r) for r in se.read_ranges(agent.behavior.environment_state)])
        angles = [float(a) for a in se.angles]
        px, py = (float(v) for v in agent.pose.position)
        th = float(agent.pose.orientation)
        ox, oy = (float(v) for v in se.position)
        poses.append([px - CENTRE_AHEAD * math.cos(th), py - CENTRE_AHEAD * math.sin(th), th])
        origins.append([px + ox * math.cos(th) - oy * math.sin(th),
                        py + ox * math.sin(th) + oy * math.cos(th), th])  # fmt: skip
    return {"n_cars": n_cars, "beams": beams, "angles": angles, "poses": poses,
            "sensor_origins": origins, "ranges": ranges,
            "car_disc": {"radius": CAR_RADIUS, "centre_ahead_of_rear_axle": CENTRE_AHEAD},
            "reference_point": "agent pose at the footprint centre; lidar position "
                               f"({-CENTRE_AHEAD}, 0) = rear axle"}  # fmt: skip


def time_config(n_cars: int, beams: int, steps: int, repeats: int) -> dict[str, Any]:
    """Median steps/s of ``world.run(steps, dt)``; a fresh world per run, built untimed."""

    def one() -> float:
        world = make_world(n_cars, beams)
        t0 = time.perf_counter()
        world.run(steps, C.DT)
        return steps / (time.perf_counter() - t0)

    one()  # warm-up
    rates = [one() for _ in range(repeats)]
    return {"n_cars": n_cars, "beams": beams, "steps": steps, "median": statistics.median(rates),
            "min": min(rates), "max": max(rates), "rates": rates, "repeats": repeats}  # fmt: skip


def main() -> None:
    args = C.parse_args(__doc__)
    with C.quiet_stdout() as out:
        from importlib.metadata import version

        result: dict[str, Any] = {"simulator": "navground", "version": version("navground"),
                                  "world": C.world_description(), "scans": [],
                                  "timing": []}  # fmt: skip
        for n_cars, beams in args.scan:
            result["scans"].append(initial_scans(n_cars, beams))
        for n_cars, beams, steps in args.time:
            result["timing"].append(time_config(n_cars, beams, steps, args.repeats))
            print(f"navground {n_cars} cars {beams} beams: {result['timing'][-1]['median']:.1f}"
                  " steps/s", file=sys.stderr)  # fmt: skip
        C.emit(out, result)


if __name__ == "__main__":
    main()
