"""Shared by the peer scripts (run with the peer venv's python): the matched world and helpers.

The world's numbers come from ``benchmarks/matched_world.py``, the one copy that
formnav's side (``benchmarks/matched.py``) reads too; it imports neither formnav nor
numpy, so the peer venv can read it.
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

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from matched_world import (  # noqa: E402, F401  (the world, re-exported to the peer scripts)
    CIRCLES,
    DT,
    HEIGHT_M,
    LANES,
    LENGTH,
    MAX_RANGE,
    PENTAGON,
    PENTAGON_CENTRES,
    REAR_OVERHANG,
    SPEED,
    WHEELBASE,
    WIDTH,
    WIDTH_M,
    car_poses,
)


def world_description() -> dict[str, Any]:
    """The world's numbers, recorded in each peer's JSON output."""
    return {
        "lanes": list(LANES), "circles": [list(c) for c in CIRCLES],
        "pentagon": [list(p) for p in PENTAGON],
        "pentagon_centres": [list(c) for c in PENTAGON_CENTRES],
        "length": LENGTH, "width": WIDTH, "wheelbase": WHEELBASE,
        "rear_overhang": REAR_OVERHANG, "max_range": MAX_RANGE, "dt": DT,
    }  # fmt: skip


def beam_angles(beams: int) -> list[float]:
    """formnav's beam angles for fov = 2π − step, resolution = step (ascending).

    ``linspace(-fov/2, fov/2, beams)``: from −π + step/2 to π − step/2, step 2π/beams.
    """
    step = 2.0 * math.pi / beams
    fov = 2.0 * math.pi - step
    return [-0.5 * fov + k * step for k in range(beams)]


def steering(i: int, t: float) -> float:
    """Open-loop steering of car ``i`` at time ``t`` (the matched world, docs/performance.md)."""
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
