"""Speed of the learning environments: the vector environment at B = 1, 64 and 1,024.

``formnav.envs.FormationVectorEnv`` on ``avoid-formation`` (3 vehicles, follower F1 the
agent, residual actions, control period 0.1 s = 10 loop steps), zero actions pre-drawn,
``STEPS`` vector steps after a warm-up, median of ``REPEATS``.  Beside it, the bare batch
engine on the same B members and the same number of loop steps in chunks of 2,000 with
its monitor and metrics (what every run has), so the ratio shows what the environment
layer costs (observations, rewards, 10-step calls).  VMAS's figure is the one measured on
a machine of this kind (docs/performance.md: 1.46M agent-steps/s, 1,000 environments, 3
agents, no LIDAR, CPU).

Run: ``make bench`` or ``.venv/bin/python benchmarks/bench_envs.py`` (``--quick``: fewer
steps, one repeat).  Benchmarks only print; no test asserts on time.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

SCENARIO = "avoid-formation"
BATCHES = (1, 64, 1024)
STEPS = 100
REPEATS = 3
VMAS_AGENT_STEPS = 1.46e6  # docs/performance.md, VMAS 1.5.2 batched, 1,000 envs, no LIDAR


def env_rate(b: int, steps: int) -> tuple[float, float]:
    """``(env steps/s, vehicle-steps/s)`` of the vector environment at batch size ``b``."""
    from formnav.envs import FormationVectorEnv

    env = FormationVectorEnv(SCENARIO, num_envs=b)
    env.reset(seed=0)
    actions = np.zeros((b, 2))
    for _ in range(3):
        env.step(actions)
    t0 = time.perf_counter()
    for _ in range(steps):
        env.step(actions)
    seconds = time.perf_counter() - t0
    per_env = env.core.steps_per_action * env.core.n
    return b * steps / seconds, b * steps * per_env / seconds


def engine_rate(b: int, loop_steps: int) -> float:
    """Vehicle-steps/s of the bare batch engine on ``b`` members (monitor on, chunks of 2,000)."""
    from formnav import load_scenario
    from formnav.sim import engine as fe
    from formnav.sim.state import build_setup, initial_state

    configs = [load_scenario(SCENARIO)] * b
    setup, state = build_setup(configs), initial_state(configs)
    packed = fe.pack(setup, state)
    rec = fe.record_buffers(0, b, state.shape[1])
    fe.advance(packed, setup, 0, 30, 0, rec)  # the same start as the env (its reset and warm-up)
    t0 = time.perf_counter()
    for k0 in range(30, 30 + loop_steps, fe.CHUNK_STEPS):
        fe.advance(packed, setup, k0, min(30 + loop_steps, k0 + fe.CHUNK_STEPS), 0, rec)
    return b * loop_steps * state.shape[1] / (time.perf_counter() - t0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer steps, one repeat")
    args = parser.parse_args()
    steps, repeats = (20, 1) if args.quick else (STEPS, REPEATS)
    env_rate(1, 2)  # compile / load the cache
    print(f"Vector environment, {SCENARIO}, F1 the agent, control period 0.1 s (10 loop steps); "
          f"median of {repeats}")  # fmt: skip
    print("| B | env steps/s | vehicle-steps/s | bare engine, vehicle-steps/s | env ÷ engine |")
    print("|---|---|---|---|---|")
    for b in BATCHES:
        env = [env_rate(b, steps) for _ in range(repeats)]
        rate = statistics.median(e[0] for e in env)
        vsteps = statistics.median(e[1] for e in env)
        bare = statistics.median(engine_rate(b, steps * 10) for _ in range(repeats))
        print(f"| {b:,} | {rate:,.0f} | {vsteps / 1e6:.2f}M | {bare / 1e6:.2f}M | "
              f"{vsteps / bare:.2f} |")  # fmt: skip
    print(f"VMAS 1.5.2 (CPU, 1,000 envs, 3 agents, no LIDAR, docs/performance.md): "
          f"{VMAS_AGENT_STEPS / 1e6:.2f}M agent-steps/s")  # fmt: skip


if __name__ == "__main__":
    main()
