"""Gymnasium views of a scenario: one vehicle as the agent, alone or B at a time.

:class:`FormationEnv` is a ``gymnasium.Env`` whose agent drives one vehicle of the
scenario (a follower by default; the rest of the fleet runs the paper's controller).
:class:`FormationVectorEnv` is a ``gymnasium.vector.VectorEnv`` of B copies stepped in
one call of the compiled batch loop (:class:`formnav.envs.core.BatchCore`), with
next-step autoreset (``metadata["autoreset_mode"]``): the step after an episode ends
returns the new episode's first observation, reward 0 and neither flag set.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from formnav._typing import FloatArray
from formnav.config import ScenarioConfig
from formnav.envs.core import BatchCore, EnvError, StepResult
from formnav.envs.settings import EnvSettings, env_settings

#: The default scenario of the environments.
DEFAULT_SCENARIO = "avoid-formation"
#: Gymnasium ids (``gymnasium.make("formnav/Formation-v0", scenario=...)``).
ENV_ID, VECTOR_ENV_ID = "formnav/Formation-v0", "formnav/FormationVector-v0"


def _spaces(core: BatchCore) -> tuple[spaces.Box, spaces.Box]:
    """One agent's observation and action spaces."""
    obs = spaces.Box(-np.inf, np.inf, (core.observation_dim,), dtype=np.float32)
    act = spaces.Box(-1.0, 1.0, (core.action_dim,), dtype=np.float32)
    return obs, act


def _core(
    scenario: ScenarioConfig | str | Path,
    num_envs: int,
    agent: str | None,
    settings: EnvSettings | dict[str, Any] | None,
    engine: str,
    kw: dict[str, Any],
) -> tuple[EnvSettings, BatchCore]:
    """The settings and the batch of a single-agent view (default agent: the first follower)."""
    valid = env_settings(settings, **kw)
    cfg = BatchCore.config(scenario)
    ids = cfg.vehicle_ids
    chosen = agent if agent is not None else (ids[1] if len(ids) > 1 else ids[0])
    return valid, BatchCore(cfg, num_envs, valid, agent_ids=(chosen,), engine=engine)


class FormationEnv(gym.Env[FloatArray, FloatArray]):
    """One vehicle of a scenario as a Gymnasium agent.

    Parameters
    ----------
    scenario : ScenarioConfig, str or Path
        A packaged scenario's name, a scenario file or a loaded configuration.
    agent : str, optional
        The vehicle the agent drives (default: the first follower; the leader where
        the fleet is one vehicle).
    settings : EnvSettings or dict, optional
        Action mode, observation, rewards (:class:`formnav.envs.settings.EnvSettings`);
        keywords override single settings.
    engine : {"numba", "numpy"}
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}  # type: ignore[misc]

    def __init__(
        self,
        scenario: ScenarioConfig | str | Path = DEFAULT_SCENARIO,
        agent: str | None = None,
        settings: EnvSettings | dict[str, Any] | None = None,
        engine: str = "numba",
        **kw: Any,
    ) -> None:
        self.settings, self.core = _core(scenario, 1, agent, settings, engine, kw)
        self.observation_space, self.action_space = _spaces(self.core)  # type: ignore[assignment]
        self.observation_names = self.core.observation_names()

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[FloatArray, dict[str, Any]]:
        """Back to the scenario's start (jittered, if set) and one period of the paper's law."""
        super().reset(seed=seed)
        if seed is not None:  # the jitter's own stream and the run's noise streams
            self.core.seed_run(int(seed))
        res = self.core.step(None, restart=np.ones(1, dtype=bool))
        return res.observation[0, 0], self.core.info(res)

    def step(self, action: FloatArray) -> tuple[FloatArray, float, bool, bool, dict[str, Any]]:
        """One control period with ``action`` held (``settings.control_period``)."""
        a = np.asarray(action, dtype=np.float64)
        if a.shape != self.action_space.shape:
            raise EnvError(f"action: shape {a.shape}, expected {self.action_space.shape}")
        res = self.core.step(a.reshape(1, 1, -1))
        return (
            res.observation[0, 0],
            float(res.reward[0, 0]),
            bool(res.terminated[0]),
            bool(res.truncated[0]),
            self.core.info(res),
        )


class FormationVectorEnv(gym.vector.VectorEnv[FloatArray, FloatArray, FloatArray]):
    """B copies of :class:`FormationEnv` stepped in one call of the compiled loop.

    Parameters are those of :class:`FormationEnv`, with ``num_envs`` = B.  Autoreset:
    next step (``metadata["autoreset_mode"]``).  ``infos`` holds ``t`` (each member's
    time) and, where an episode ended, ``outcome`` with its mask ``_outcome``.
    """

    metadata: ClassVar[dict[str, Any]] = {  # type: ignore[misc]
        "autoreset_mode": AutoresetMode.NEXT_STEP,
        "render_modes": [],
    }

    def __init__(
        self,
        scenario: ScenarioConfig | str | Path = DEFAULT_SCENARIO,
        num_envs: int = 1,
        agent: str | None = None,
        settings: EnvSettings | dict[str, Any] | None = None,
        engine: str = "numba",
        **kw: Any,
    ) -> None:
        self.settings, self.core = _core(scenario, num_envs, agent, settings, engine, kw)
        self.num_envs = num_envs
        self.single_observation_space, self.single_action_space = _spaces(self.core)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.observation_names = self.core.observation_names()
        self._ended = np.zeros(num_envs, dtype=bool)

    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[FloatArray, dict[str, Any]]:
        """Every member back to its start.

        ``seed``: an int (member ``b`` gets ``seed + b``) or one seed per member.
        """
        seeds: list[int | None]
        if seed is None:
            seeds = [None] * self.num_envs
        elif isinstance(seed, int | np.integer):
            seeds = [int(seed) + b for b in range(self.num_envs)]
        else:
            seeds = [None if s is None else int(s) for s in seed]
        members = np.arange(self.num_envs)
        self.core.seed_members(members, seeds)  # checks there is one seed per member
        if seeds[0] is not None:
            self._np_random, self._np_random_seed = gym.utils.seeding.np_random(seeds[0])
            self.core.seed(seeds[0])
        res = self.core.step(None, restart=np.ones(self.num_envs, dtype=bool))
        self._ended[:] = False
        return res.observation[:, 0], self._infos(res)

    def step(
        self, actions: FloatArray
    ) -> tuple[FloatArray, FloatArray, np.ndarray, np.ndarray, dict[str, Any]]:
        """One control period of every member (members whose episode ended restart)."""
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != self.action_space.shape:
            raise EnvError(f"actions: shape {a.shape}, expected {self.action_space.shape}")
        res = self.core.step(a[:, None, :], restart=self._ended)
        self._ended = res.terminated | res.truncated
        return (
            res.observation[:, 0],
            res.reward[:, 0],
            res.terminated.copy(),
            res.truncated.copy(),
            self._infos(res),
        )

    def _infos(self, res: StepResult) -> dict[str, Any]:
        ended = np.asarray([o is not None for o in res.outcome])
        infos: dict[str, Any] = {
            "t": self.core.member_steps * self.core.dt,
            "_t": np.ones(self.num_envs, dtype=bool),
        }
        if ended.any():
            infos["outcome"] = np.asarray(res.outcome, dtype=object)
            infos["_outcome"] = ended
        return infos


if ENV_ID not in gym.registry:  # what an environment package registers when it is imported
    gym.register(ENV_ID, entry_point="formnav.envs.gym:FormationEnv")
    gym.register(VECTOR_ENV_ID, vector_entry_point="formnav.envs.gym:FormationVectorEnv")
