"""formnav: reactive leader-follower formation control of car-like vehicles.

Implements the control architecture of Vilca, Adouane & Mezouar (tricycle
model, Lyapunov target-reaching law, ...) as pure, batched kernels composed once
into a time loop (:mod:`formnav.sim.loop`), with scenario files, a CLI and run logs.

Examples
--------
>>> import formnav
>>> log = formnav.simulate(formnav.load_scenario("target-line", ["time.duration=2"]))
>>> log.shape
(200, 1, 1)
"""

from __future__ import annotations

from formnav._version import __version__
from formnav.config import ScenarioConfig
from formnav.results.log import RunLog
from formnav.results.metrics import compute_metrics, run_metrics
from formnav.scenario import ScenarioError, load_scenario, packaged_scenarios, scenario_warnings
from formnav.sim.run import EngineError, batch_metrics, simulate, simulate_batch, warmup

__all__ = [
    "EngineError",
    "RunLog",
    "ScenarioConfig",
    "ScenarioError",
    "__version__",
    "batch_metrics",
    "compute_metrics",
    "load_scenario",
    "packaged_scenarios",
    "run_metrics",
    "scenario_warnings",
    "simulate",
    "simulate_batch",
    "warmup",
]
