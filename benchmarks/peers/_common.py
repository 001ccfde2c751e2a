"""Shared by the peer scripts (run with the peer venv's python): the matched world and helpers.

The numbers are the same as ``benchmarks/matched.py`` (WORKLOAD.md); they are repeated
here because the peer venv does not have formnav installed. ``run.py`` checks that the
two copies agree before it trusts any result.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import statistics
import sys
import time
from collections.abc import Callable, Iterator
from typing import Any

# one thread per simulator (set before numpy is imported by a caller)
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
os.environ.setdefault("MPLBACKEND", "Agg")

WIDTH_M, HEIGHT_M = 60.0, 30.0
LANES = (5.0, 15.0, 25.0)
CIRCLES = ((12.0, 10.0, 1.5), (24.0, 20.0, 2.0), (30.0, 10.0, 1.2), (40.0, 20.0, 1.8),
           (48.0, 10.0, 1.5), (55.0, 20.0, 1.0))  # fmt: skip
PENTAGON = ((-1.5, -1.0), (1.5, -1.2), (1.8, 1.0), (0.0, 1.8), (-1.6, 0.9))
PENTAGON_CENTRES = ((18.0, 20.0), (36.0, 10.0), (44.0, 20.0), (52.0, 10.0))
LENGTH, WIDTH, WHEELBASE = 1.0, 0.5, 0.6
REAR_OVERHANG = 0.2  # footprint from 0.2 m behind to 0.8 m ahead of the rear axle
MAX_RANGE = 10.0
DT = 0.01
SPEED = 1.0


def world_description() -> dict[str, Any]:
    """The constants above, so that run.py can compare them with benchmarks/matched.py."""
    return {
        "lanes": list(LANES), "circles": [list(c) for c in CIRCLES],
        "pentagon": [list(p) for p in PENTAGON],
        "pentagon_centres": [list(c) for c in PENTAGON_CENTRES],
        "length": LENGTH, "width": WIDTH, "wheelbase": WHEELBASE,
        "rear_overhang": REAR_OVERHANG, "max_range": MAX_RANGE, "dt": DT,
    }  # fmt: skip


def car_poses(n_cars: int) -> list[tuple[float, float, float]]:
    """Rear-axle poses, lane-major, x = 2 + 3j, heading 0 (as benchmarks/matched.py)."""
    if n_cars % 3:
        raise ValueError("n_cars must be a multiple of 3")
    per_lane = n_cars // 3
    return [(2.0 + 3.0 * j, y, 0.0) for y in LANES for j in range(per_lane)]


def beam_angles(beams: int) -> list[float]:
    """formnav's beam angles for fov = 2π − step, resolution = step (ascending).

    ``linspace(-fov/2, fov/2, beams)``: from −π + step/2 to π − step/2, step 2π/beams.
    """
    step = 2.0 * math.pi / beams
    fov = 2.0 * math.pi - step
    return [-0.5 * fov + k * step for k in range(beams)]


def steering(i: int, t: float) -> float:
    """Open-loop steering of car ``i`` at time ``t`` (WORKLOAD.md)."""
    return 0.15 * math.sin(0.5 * t + i)


def time_runs(run: Callable[[], None], steps: int, repeats: int) -> dict[str, Any]:
    """One warm-up call of ``run`` then ``repeats`` timed calls; steps/s statistics."""
    run()
    rates = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        run()
        rates.append(steps / (time.perf_counter() - t0))
    return {"median": statistics.median(rates), "min": min(rates), "max": max(rates),
            "rates": rates, "repeats": repeats}  # fmt: skip


def parse_args(doc: str | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=doc)
    p.add_argument(
        "--scan",
        action="append",
        default=[],
        metavar="N_CARS,BEAMS",
        help="report the initial-pose scans of this configuration (repeatable)",
    )
    p.add_argument(
        "--time",
        action="append",
        default=[],
        metavar="N_CARS,BEAMS,STEPS",
        help="time this configuration (repeatable)",
    )
    p.add_argument("--repeats", type=int, default=5, help="timed repeats after a warm-up")
    args = p.parse_args()
    args.scan = [tuple(int(v) for v in s.split(",")) for s in args.scan]
    args.time = [tuple(int(v) for v in s.split(",")) for s in args.time]
    return args


@contextlib.contextmanager
def quiet_stdout() -> Iterator[Any]:
    """Send whatever the simulators print (Python or C level) to stderr.

    Yields a file on the original stdout, where only the JSON result is written.
    """
    sys.stdout.flush()
    saved = os.dup(1)
    os.dup2(2, 1)
    real = os.fdopen(saved, "w")
    sys.stdout = sys.stderr
    try:
        yield real
    finally:
        sys.stdout = sys.__stdout__
        real.flush()


def emit(out: Any, data: dict[str, Any]) -> None:
    out.write(json.dumps(data) + "\n")
    out.flush()
