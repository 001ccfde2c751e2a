"""Per-step cost of the single-step API ``formnav.sim.step.step`` (pack, one step, unpack).

Prints a table of median wall time per step (and per vehicle-step) for
B = 1, 10, 100 and 1000 independent single vehicles tracking circle targets,
the cost of a whole formation step (leader, N − 1 followers in a ``v``, penalty)
for N = 3, 20, 100, 1000, and the real-time factor of ``target-line``.
Benchmarks only print; no test asserts on time.

Run: ``make bench`` or ``.venv/bin/python benchmarks/bench_step.py``.
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from formnav import load_scenario, simulate
from formnav.sim.state import build_setup, initial_state
from formnav.sim.step import step

REPEATS = 7


def batch_of(n: int, seed: int = 0) -> tuple:
    """n independent single vehicles (a batch B = n of N = 1) on circle targets."""
    rng = np.random.default_rng(seed)
    configs = [
        load_scenario(
            "target-circle",
            [
                f"fleet.leader.target.phase={rng.uniform(-np.pi, np.pi)}",
                f"fleet.leader.start.x={rng.uniform(-5, 5)}",
                f"fleet.leader.start.theta={rng.uniform(-1, 1)}",
            ],
        )
        for _ in range(n)
    ]
    return initial_state(configs), build_setup(configs)


def median_step_time(state, setup, steps: int) -> float:
    """Median wall time of one ``step()`` over ``REPEATS`` runs of ``steps`` steps."""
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


def time_steps(n: int, steps: int) -> float:
    return median_step_time(*batch_of(n), steps)


def formation_step(n: int, steps: int) -> float:
    """Median cost of one full formation step (law, nodes, penalty) for N vehicles."""
    cfg = load_scenario(
        "formation-large",
        [f"fleet.followers.count={n - 1}", f"fleet.followers.r_int={2.0}", "formation.switches=[]"],
    )
    return median_step_time(initial_state([cfg]), build_setup([cfg]), steps)


def main() -> None:
    print("step() for B independent single vehicles (numpy engine), median of", REPEATS)
    print(f"{'N':>7} {'µs/step':>10} {'ns/vehicle-step':>16} {'steps/s':>10}")
    for n, steps in ((1, 2000), (10, 2000), (100, 1000), (1000, 300)):
        per_step = time_steps(n, steps)
        print(f"{n:>7} {per_step * 1e6:>10.1f} {per_step / n * 1e9:>16.1f} {1 / per_step:>10.0f}")
    print("\nformation step() (leader + followers in a v, penalty on), median of", REPEATS)
    print(f"{'N':>7} {'µs/step':>10} {'steps/s':>10}")
    for n, steps in ((3, 1000), (20, 1000), (100, 300), (1000, 50)):
        per_step = formation_step(n, steps)
        print(f"{n:>7} {per_step * 1e6:>10.1f} {1 / per_step:>10.0f}")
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
