"""Baselines on formnav's scenarios: navground's ORCA, HL and HRVO, and a CBF-QP safety filter.

* :mod:`formnav.baselines.settings` — every default of the baselines, validated;
* :mod:`formnav.baselines.cbf` — the control-barrier-function filter (one sparse QP per
  control period, OSQP through qpsolvers), on top of any controller;
* :mod:`formnav.baselines.navground` — navground's behaviours driving formnav's vehicles
  (bicycle kinematics; the followers steer to their virtual targets);
* :mod:`formnav.baselines.run` — :func:`~formnav.baselines.run.run_baseline`: a batch under
  one controller, with or without the filter, on the same time loop, outcomes and metrics
  as every run;
* :mod:`formnav.baselines.study` — the side-by-side comparison behind ``formnav baselines``
  and docs/baselines.md.

navground, qpsolvers and OSQP come with the ``baselines`` extra
(``pip install 'formnav[baselines]'``); docs/baselines.md describes the comparison.
"""

from __future__ import annotations

from formnav.baselines.settings import (
    CONTROLLERS,
    BaselineSettings,
    BaselineSettingsError,
    CbfSettings,
    NavgroundSettings,
    baseline_settings,
)

__all__ = [
    "CONTROLLERS",
    "BaselineSettings",
    "BaselineSettingsError",
    "CbfSettings",
    "NavgroundSettings",
    "baseline_settings",
]
