"""A PettingZoo ``ParallelEnv`` whose agents are the fleet's followers (or every vehicle).

Every agent acts at once, once per control period; the vehicles that are not agents
(the leader, by default) run the paper's controller.  The episode ends for every agent
together, as a run's outcome is the fleet's (:mod:`formnav.results.outcomes`).
``state()`` is the global state for centralised training
(:meth:`formnav.envs.core.BatchCore.state`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from formnav._typing import FloatArray
from formnav.config import ScenarioConfig
from formnav.envs.core import BatchCore, EnvError
from formnav.envs.gym import DEFAULT_SCENARIO, _spaces
from formnav.envs.settings import EnvSettings, env_settings


class FormationParallelEnv(ParallelEnv[str, FloatArray, FloatArray]):  # type: ignore[misc]
    """The followers of a scenario (``agents="all"``: the leader too) as PettingZoo agents.

    Parameters
    ----------
    scenario : ScenarioConfig, str or Path
    settings : EnvSettings or dict, optional
        Keywords override single settings (:class:`formnav.envs.settings.EnvSettings`).
    engine : {"numba", "numpy"}
    """

    metadata: ClassVar[dict[str, Any]] = {"name": "formnav_formation_v0", "render_modes": []}

    def __init__(
        self,
        scenario: ScenarioConfig | str | Path = DEFAULT_SCENARIO,
        settings: EnvSettings | dict[str, Any] | None = None,
        engine: str = "numba",
        **kw: Any,
    ) -> None:
        self.settings = env_settings(settings, **kw)
        self.core = BatchCore(BatchCore.config(scenario), 1, self.settings, engine=engine)
        self.possible_agents = list(self.core.agent_ids)
        self.agents: list[str] = []
        obs, act = _spaces(self.core)
        self._observation_spaces = {a: obs for a in self.possible_agents}
        self._action_spaces = {  # one object per agent (each is seeded on its own)
            a: spaces.Box(act.low, act.high, act.shape, dtype=act.dtype)
            for a in self.possible_agents
        }
        self.state_space = spaces.Box(-np.inf, np.inf, (self.core.state_dim,), dtype=np.float32)
        self.observation_names = self.core.observation_names()

    def observation_space(self, agent: str) -> spaces.Box:
        """Agent ``agent``'s observation space (the same object at every call)."""
        return self._observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Box:
        """Agent ``agent``'s action space (the same object at every call)."""
        return self._action_spaces[agent]

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, FloatArray], dict[str, dict[str, Any]]]:
        """Back to the scenario's start (jittered, if set) and one period of the paper's law."""
        if seed is not None:  # the jitter's own stream and the run's noise streams
            self.core.seed_run(int(seed))
        res = self.core.step(None, restart=np.ones(1, dtype=bool))
        self.agents = self.possible_agents[:]
        return self._per_agent(res.observation), {a: self.core.info(res) for a in self.agents}

    def step(self, actions: dict[str, FloatArray]) -> tuple[
        dict[str, FloatArray], dict[str, float], dict[str, bool], dict[str, bool],
        dict[str, dict[str, Any]],
    ]:  # fmt: skip
        """One control period with every agent's action held (every live agent must act)."""
        if not self.agents:
            raise EnvError("step: the episode has ended (no agents left); call reset() first")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"actions: no action for agent(s) {missing}")
        a = np.stack([np.asarray(actions[name], dtype=np.float64) for name in self.agents])
        res = self.core.step(a[None])
        agents = self.agents
        obs = self._per_agent(res.observation)
        rewards = {name: float(res.reward[0, j]) for j, name in enumerate(agents)}
        terminated = {name: bool(res.terminated[0]) for name in agents}
        truncated = {name: bool(res.truncated[0]) for name in agents}
        infos = {name: self.core.info(res) for name in agents}
        if res.terminated[0] or res.truncated[0]:
            self.agents = []
        return obs, rewards, terminated, truncated, infos

    def state(self) -> FloatArray:
        """The global state (every vehicle, world frame; :meth:`BatchCore.state`)."""
        state: FloatArray = self.core.state()[0]
        return state

    def _per_agent(self, observation: FloatArray) -> dict[str, FloatArray]:
        return {name: observation[0, j] for j, name in enumerate(self.possible_agents)}
