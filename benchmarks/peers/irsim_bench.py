"""IR-SIM 2.12.0 on the matched world of docs/performance.md (run in benchmarks/peers/.venv).

    benchmarks/peers/.venv/bin/python benchmarks/peers/irsim_bench.py \
        --scan 3,100 --scan 30,360 --time 3,100,2000 --repeats 5

Translation:
- world 60 m × 30 m, ``step_time`` 0.01, ``collision_mode: unobstructed`` (no stops), headless;
- cars: kinematics ``acker`` (state ``[x, y, θ, steer]`` at the rear axle, the same reference
  point as formnav), shape ``rectangle`` 1.0 × 0.5 with ``wheelbase: 0.6`` — IR-SIM then puts
  the rectangle from −(length − wheelbase)/2 = −0.2 m to +0.8 m along the heading, exactly
  formnav's footprint with ``rear_overhang`` 0.2;
- LIDAR: ``lidar2d`` with ``offset [0, 0, 0]`` (at the rear axle, as formnav's sensor),
  ``angle_range`` = 2π − step, ``number`` = beams — IR-SIM's beams are
  ``linspace(−angle_range/2, angle_range/2, number)``, identical to formnav's;
- circles are IR-SIM ``circle`` shapes (shapely buffers: 64-gon, chord sag ≤ 0.0025 m for
  r ≤ 2 m); pentagons are ``polygon`` shapes with the local vertices at ``state`` = centre.
- open loop: ``env.step([[v], [steer_i]] for every car, action_id=0)`` with v = 1 m/s and
  steer_i = 0.15 sin(0.5 t + i).

Prints one JSON object on stdout (everything IR-SIM prints goes to stderr).
"""

from __future__ import annotations

import math
import os
import sys
import tempfile
import time
from typing import Any

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _common as C


def world_yaml(n_cars: int, beams: int) -> str:
    lines = [
        "world:",
        f"  height: {C.HEIGHT_M}",
        f"  width: {C.WIDTH_M}",
        f"  step_time: {C.DT}",
        f"  sample_time: {C.DT}",
        "  offset: [0, 0]",
        "  collision_mode: unobstructed",
        "  control_mode: auto",
        "robot:",
    ]
    for x, y, th in C.car_poses(n_cars):
        lines += [
            "  - kinematics: {name: acker}",
            f"    shape: {{name: rectangle, length: {C.LENGTH}, width: {C.WIDTH}, "
            f"wheelbase: {C.WHEELBASE}}}",
            f"    state: [{x}, {y}, {th}, 0]",
            "    vel_min: [-2, -1]",
            "    vel_max: [2, 1]",
        ]
        if beams:
            step = 2.0 * math.pi / beams
            lines += [
                "    sensors:",
                "      - name: lidar2d",
                "        range_min: 0",
                f"        range_max: {C.MAX_RANGE}",
                f"        angle_range: {2.0 * math.pi - step!r}",
                f"        number: {beams}",
                "        noise: false",
                "        offset: [0, 0, 0]",
            ]
    lines.append("obstacle:")
    for cx, cy, r in C.CIRCLES:
        lines += [f"  - shape: {{name: circle, radius: {r}}}", f"    state: [{cx}, {cy}, 0]",
                  "    kinematics: null", "    static: true"]  # fmt: skip
    verts = "[" + ", ".join(f"[{px}, {py}]" for px, py in C.PENTAGON) + "]"
    for cx, cy in C.PENTAGON_CENTRES:
        lines += [f"  - shape: {{name: polygon, vertices: {verts}}}",
                  f"    state: [{cx}, {cy}, 0]", "    kinematics: null",
                  "    static: true"]  # fmt: skip
    return "\n".join(lines) + "\n"


def make_env(n_cars: int, beams: int, tmpdir: str) -> Any:
    import irsim

    path = os.path.join(tmpdir, f"matched_{n_cars}_{beams}.yaml")
    with open(path, "w") as f:
        f.write(world_yaml(n_cars, beams))
    return irsim.make(path, headless=True, log_level="ERROR")


def drive(env: Any, n_cars: int, steps: int, t0: float = 0.0, speed: float = C.SPEED) -> None:
    import numpy as np

    for k in range(steps):
        t = t0 + k * C.DT
        env.step([np.array([[speed], [C.steering(i, t)]]) for i in range(n_cars)], action_id=0)


def initial_scans(n_cars: int, beams: int, tmpdir: str) -> dict[str, Any]:
    """Ranges of every car's LIDAR at the initial poses (one step with v = 0, steer = 0)."""
    import numpy as np

    env = make_env(n_cars, beams, tmpdir)
    env.step([np.array([[0.0], [0.0]]) for _ in range(n_cars)], action_id=0)
    ranges, origins, poses = [], [], []
    for robot in env.robot_list[:n_cars]:
        scan = robot.get_lidar_scan()
        lidar = robot.lidar
        ranges.append([float(r) for r in scan["ranges"]])
        origins.append([float(v) for v in np.asarray(lidar.lidar_origin).ravel()[:3]])
        poses.append([float(v) for v in np.asarray(robot.state).ravel()[:3]])
    angles = [float(a) for a in env.robot_list[0].lidar.angle_list]
    # IR-SIM's own boundary of every static obstacle (circles are shapely 64-gons), so that
    # run.py can ray-cast the very same geometry with formnav's caster
    polygons = [[[float(px), float(py)] for px, py in obj.geometry.exterior.coords[:-1]]
                for obj in env.obstacle_list]  # fmt: skip
    env.end(0) if hasattr(env, "end") else None
    return {"n_cars": n_cars, "beams": beams, "angles": angles, "poses": poses,
            "sensor_origins": origins, "ranges": ranges, "obstacle_polygons": polygons,
            "reference_point": "rear axle (acker state); lidar offset [0, 0, 0]"}  # fmt: skip


def time_config(n_cars: int, beams: int, steps: int, repeats: int, tmpdir: str) -> dict[str, Any]:
    """Median steps/s; a fresh env per run (built untimed), only the stepping is timed."""
    import statistics

    def one() -> float:
        env = make_env(n_cars, beams, tmpdir)
        t0 = time.perf_counter()
        drive(env, n_cars, steps)
        elapsed = time.perf_counter() - t0
        return steps / elapsed

    one()  # warm-up
    rates = [one() for _ in range(repeats)]
    return {"n_cars": n_cars, "beams": beams, "steps": steps, "median": statistics.median(rates),
            "min": min(rates), "max": max(rates), "rates": rates, "repeats": repeats}  # fmt: skip


def main() -> None:
    args = C.parse_args(__doc__)
    with C.quiet_stdout() as out:
        import irsim

        result: dict[str, Any] = {"simulator": "IR-SIM", "version": irsim.__version__,
                                  "world": C.world_description(), "scans": [],
                                  "timing": []}  # fmt: skip
        with tempfile.TemporaryDirectory() as tmpdir:
            for n_cars, beams in args.scan:
                result["scans"].append(initial_scans(n_cars, beams, tmpdir))
            for n_cars, beams, steps in args.time:
                result["timing"].append(time_config(n_cars, beams, steps, args.repeats, tmpdir))
                print(f"irsim {n_cars} cars {beams} beams: {result['timing'][-1]['median']:.1f}"
                      " steps/s", file=sys.stderr)  # fmt: skip
        C.emit(out, result)


if __name__ == "__main__":
    main()
