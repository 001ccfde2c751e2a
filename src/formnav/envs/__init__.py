"""Learning environments on the batch engine: Gymnasium and PettingZoo views of a scenario.

* :class:`~formnav.envs.parallel.FormationParallelEnv` — PettingZoo ``ParallelEnv``: the
  followers (or every vehicle) are agents; the others run the paper's controller;
* :class:`~formnav.envs.gym.FormationEnv` — Gymnasium ``Env``: one vehicle is the agent;
* :class:`~formnav.envs.gym.FormationVectorEnv` — Gymnasium ``VectorEnv``: B copies of that
  environment in one compiled call (next-step autoreset).

All three are views of :class:`formnav.envs.core.BatchCore`, which runs the scenario
through the same time loop as every run; their settings (action mode, observation,
rewards) are :class:`~formnav.envs.settings.EnvSettings`.  Gymnasium and PettingZoo come
with the ``envs`` extra (``pip install formnav[envs]``); docs/envs.md describes every
observation entry and reward term.
"""

from __future__ import annotations

from typing import Any

from formnav.envs.settings import EnvSettings, EnvSettingsError, RewardWeights

# the environment classes come from __getattr__ (they need gymnasium / pettingzoo) and are
# documented in formnav.envs.gym and formnav.envs.parallel
__all__ = ["EnvSettings", "EnvSettingsError", "RewardWeights"]

_LAZY = {
    "FormationEnv": "formnav.envs.gym",
    "FormationVectorEnv": "formnav.envs.gym",
    "FormationParallelEnv": "formnav.envs.parallel",
}


def __getattr__(name: str) -> Any:
    """The environment classes, imported on first use (they need the ``envs`` extra)."""
    if name in _LAZY:
        import importlib

        try:
            module = importlib.import_module(_LAZY[name])
        except ModuleNotFoundError as exc:
            raise ModuleNotFoundError(
                f"formnav.envs.{name} needs {exc.name}: pip install 'formnav[envs]'"
            ) from exc
        return getattr(module, name)
    raise AttributeError(f"module 'formnav.envs' has no attribute {name!r}")
