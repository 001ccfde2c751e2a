"""Per-step cost of ``formnav.step.step`` for fleets of N independent vehicles.

Prints a table of median wall time per step (and per vehicle-step) for
N = 1, 10, 100, 1000 and 10000 vehicles tracking circle targets, plus the
whole-run real-time factor of the packaged ``target-line`` scenario.
Benchmarks only print; no test asserts on time.

Run: ``make bench`` or ``.venv/bin/python benchmarks/bench_step.py``.
"""

from __future__ import annotations

import statistics
import time
from dataclasses import replace

import numpy as np

from formnav import load_scenario, simulate
from formnav.state import build_setup, initial_state
from formnav.step import step

REPEATS = 7


def fleet_of(n: int, seed: int = 0) -> tuple:
    """A batch of one with n vehicles on random circle targets (arrays tiled from one scenario)."""
    cfg = load_scenario("target-circle")
    setup = build_setup([cfg])
    state = initial_state([cfg])
    rng = np.random.default_rng(seed)
    tile = lambda a: np.broadcast_to(a, (1, n)).copy()  # noqa: E731
    tracks = type(setup.tracks)(*(tile(f) for f in setup.tracks))
    tracks = tracks._replace(phase=rng.uniform(-np.pi, np.pi, (1, n)))
    setup = replace(setup, tracks=tracks, static_mask=tile(setup.static_mask))
    state = replace(
        state,
        x=rng.uniform(-5, 5, (1, n)),
        y=rng.uniform(-5, 15, (1, n)),
        theta=rng.uniform(-np.pi, np.pi, (1, n)),
        v=tile(state.v),
        gamma=tile(state.gamma),
        stopped=tile(state.stopped),
    )
    return state, setup


def time_steps(n: int, steps: int) -> float:
    state, setup = fleet_of(n)
    for _ in range(5):  # warm-up
        state, _ = step(state, setup)
    samples = []
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        s = state
        for _ in range(steps):
            s, _ = step(s, setup)
        samples.append((time.perf_counter() - t0) / steps)
    return statistics.median(samples)


def main() -> None:
    print("formnav step() cost (numpy engine), median of", REPEATS, "repeats")
    print(f"{'N':>7} {'µs/step':>10} {'ns/vehicle-step':>16} {'steps/s':>10}")
    for n, steps in ((1, 2000), (10, 2000), (100, 1000), (1000, 300), (10000, 50)):
        per_step = time_steps(n, steps)
        print(f"{n:>7} {per_step * 1e6:>10.1f} {per_step / n * 1e9:>16.1f} {1 / per_step:>10.0f}")
    cfg = load_scenario("target-line")
    runs = []
    for _ in range(3):
        t0 = time.perf_counter()
        simulate(cfg)
        runs.append(time.perf_counter() - t0)
    wall = statistics.median(runs)
    print(
        f"target-line: {cfg.time.duration:.0f} s simulated in {wall:.2f} s "
        f"(real-time factor {cfg.time.duration / wall:.0f}x, logging included)"
    )


if __name__ == "__main__":
    main()
