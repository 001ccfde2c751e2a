"""Time loop: scenarios in, :class:`~formnav.log.RunLog` out.  No plotting, no files."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from tqdm.auto import tqdm

from formnav.config import ScenarioConfig
from formnav.log import Recorder, RunLog
from formnav.scenario import load_scenario
from formnav.state import build_setup, initial_state
from formnav.step import step

__all__ = ["simulate", "simulate_batch"]


def _as_config(source: ScenarioConfig | str | Path) -> ScenarioConfig:
    return source if isinstance(source, ScenarioConfig) else load_scenario(source)


def simulate_batch(
    scenarios: Sequence[ScenarioConfig | str | Path],
    *,
    progress: bool = False,
    callback: Callable[[int, int], Any] | None = None,
) -> RunLog:
    """Run B structurally equal scenarios side by side as one batch.

    Parameters
    ----------
    scenarios : sequence of ScenarioConfig, path or packaged name
        Batch members; they must share N, ``dt`` and the number of steps.
    progress : bool
        Show a progress bar on stderr.
    callback : callable, optional
        Called as ``callback(k, steps)`` after each step.

    Returns
    -------
    RunLog
        ``(T, B, N)`` arrays.
    """
    configs = tuple(_as_config(s) for s in scenarios)
    setup = build_setup(configs)
    state = initial_state(configs)
    steps = configs[0].time.steps
    every = configs[0].time.log_every
    recorder = Recorder((steps + every - 1) // every, state.shape)
    label = configs[0].name if len(configs) == 1 else f"batch of {len(configs)}"
    with tqdm(
        total=steps, disable=not progress, desc=label, unit="step", unit_scale=True, leave=False
    ) as bar:
        for k in range(steps):
            t = state.t
            state, rec = step(state, setup)
            if k % every == 0:
                recorder.add(t, rec)
            if progress and (k % 200 == 0 or k == steps - 1):
                bar.n = k + 1
                bar.refresh()
            if callback is not None:
                callback(k, steps)
    return recorder.finish(state, configs)


def simulate(scenario: ScenarioConfig | str | Path, *, progress: bool = False) -> RunLog:
    """Run one scenario (a batch of one).

    Parameters
    ----------
    scenario : ScenarioConfig, path or packaged name
    progress : bool
        Show a progress bar on stderr.

    Returns
    -------
    RunLog
        ``(T, 1, N)`` arrays.

    Examples
    --------
    >>> log = simulate("target-line")
    >>> log.shape
    (6000, 1, 1)
    """
    return simulate_batch([scenario], progress=progress)
