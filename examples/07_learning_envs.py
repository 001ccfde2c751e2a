"""Policies through the learning environments: a random one and a scripted one, B at a time.

Follower F1 of ``avoid-formation`` is the agent of a Gymnasium vector environment
(``formnav.envs.FormationVectorEnv``, the compiled batch loop underneath); the leader and
F2 run the paper's controller.  Actions are residuals added to the paper's law.  The
random policy draws uniform residuals; the scripted one damps the heading error the
observation reports (a small proportional steering residual).  Both run
``episodes`` episodes per environment; then the vector environment's speed is timed at
B = 1, 64 and 1,024.  Nothing is trained: this shows the API and what it costs.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from formnav import load_scenario
from formnav.config import ScenarioConfig
from formnav.envs import FormationVectorEnv


def rollout(env: FormationVectorEnv, policy: str, steps: int, seed: int) -> dict[str, float]:
    """Run ``steps`` vector steps of ``policy``; returns the mean episode return and outcomes."""
    rng = np.random.default_rng(seed)
    names = env.observation_names
    etheta = names.index("etheta")
    obs, _ = env.reset(seed=seed)
    returns, episode = [], np.zeros(env.num_envs)
    outcomes: dict[str, int] = {}
    for _ in range(steps):
        if policy == "random":
            actions = rng.uniform(-1.0, 1.0, (env.num_envs, 2))
        else:  # steer against the heading error (eθ > 0: the target is to the left)
            actions = np.zeros((env.num_envs, 2))
            actions[:, 1] = np.clip(0.5 * obs[:, etheta], -1.0, 1.0)
        obs, reward, terminated, truncated, infos = env.step(actions)
        episode += reward
        for b in np.flatnonzero(terminated | truncated):
            returns.append(episode[b])
            episode[b] = 0.0
            outcomes[infos["outcome"][b]] = outcomes.get(infos["outcome"][b], 0) + 1
    mean = float(np.mean(returns)) if returns else float("nan")
    return {"episodes": len(returns), "mean_return": mean, **outcomes}


def steps_per_second(scenario: ScenarioConfig, b: int, steps: int) -> float:
    """Environment steps per second of the vector environment at batch size ``b``."""
    env = FormationVectorEnv(scenario, num_envs=b)
    env.reset(seed=0)
    actions = np.zeros((steps, b, 2))
    t0 = time.perf_counter()
    for a in actions:
        env.step(a)
    return b * steps / (time.perf_counter() - t0)


def main(out_dir: Path, duration: float = 130.0, batches: tuple[int, ...] = (1, 64, 1024)) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    scenario = load_scenario("avoid-formation", [f"time.duration={duration}"])
    env = FormationVectorEnv(scenario, num_envs=8, agent="F1")
    steps = round(duration / env.core.period)  # an episode each (the random one: or more)
    lines = []
    for policy in ("random", "scripted"):
        result = rollout(env, policy, steps, seed=0)
        line = f"{policy} policy: " + ", ".join(
            f"{k} {v:.1f}" if isinstance(v, float) else f"{k} {v}" for k, v in result.items()
        )
        print(line)
        lines.append(line)
    for b in batches:
        rate = steps_per_second(scenario, b, 50)
        line = (
            f"B = {b}: {rate:,.0f} env steps/s "
            f"({rate * env.core.steps_per_action * env.core.n / 1e6:.2f}M vehicle-steps/s)"
        )
        print(line)
        lines.append(line)
    (out_dir / "summary.txt").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main(Path("out/examples/07_learning_envs"))
