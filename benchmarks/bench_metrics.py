"""The metrics' share of a Monte Carlo: what the run monitor and the loop's metrics cost.

A 1,000-run Monte Carlo of ``avoid-formation`` (3 vehicles; random start, gain and
obstacle; 200 s each, 60M vehicle-steps) runs as one batch on the compiled engine, keeping
no log, three ways:

* **bare** — the run monitor and metrics switched off (``pack(..., monitor=False)``);
* **with metrics** — as every run does: outcomes, margins and all metrics accumulated
  inside the loop, then turned into dictionaries (``run_metrics``) for every member;
* **from logs** — the previous way: a full log per run and ``compute_metrics`` on it
  (numpy and shapely), timed on the first ``LOGGED_RUNS`` runs and scaled to the batch
  (labelled as such).

It prints the median of ``REPEATS`` runs of each and the metrics' share
``(with metrics − bare) / bare`` (target ≤ 10 %): the median over the repeats of each
repeat's own share, the two ways timed back to back in alternating order, since the
machine's speed drifts by more than the share between repeats (the medians of the two
ways' times, taken apart, once gave a negative share); the smallest and largest of the
repeats' shares are printed beside it.  Benchmarks only print; no test asserts on time.

Run: ``make bench`` or ``.venv/bin/python benchmarks/bench_metrics.py`` (``--quick``:
200 runs of 50 s, one repeat).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from bench_engine import randomized_formations  # noqa: E402

REPEATS = 7
LOGGED_RUNS = 20


def _batch_seconds(configs: list[Any], monitor: bool) -> tuple[float, Any]:
    """Wall time of the whole batch's loop (set-up untimed) and the packed result."""
    from formnav.sim import engine as fr
    from formnav.sim.state import build_setup, initial_state

    setup, state = build_setup(configs), initial_state(configs)
    packed = fr.pack(setup, state, monitor=monitor)
    rec = fr.record_buffers(0, *state.shape)
    steps = configs[0].time.steps
    t0 = time.perf_counter()
    for k0 in range(0, steps, fr.CHUNK_STEPS):
        fr.advance(packed, setup, k0, min(steps, k0 + fr.CHUNK_STEPS), 0, rec)
    return time.perf_counter() - t0, (packed, setup, state)


def _with_metrics_seconds(configs: list[Any]) -> tuple[float, float]:
    """The loop with its monitor and metrics, and ``run_metrics`` of every member (seconds each)."""
    from formnav.results.log import RunLog
    from formnav.results.metrics import run_metrics
    from formnav.sim import engine as fr

    loop_s, (packed, setup, state) = _batch_seconds(configs, monitor=True)
    t0 = time.perf_counter()
    final = fr.unpack(packed, state, configs[0].time.steps, setup.dt)
    log = RunLog(t=np.zeros(0), data={}, final=final, configs=tuple(configs))
    metrics = [run_metrics(log, b) for b in range(len(configs))]
    assert len(metrics) == len(configs)
    return loop_s, time.perf_counter() - t0


def _logged_seconds_per_run(configs: list[Any]) -> float:
    """A full log and ``compute_metrics`` per run, per run (the first ``LOGGED_RUNS``)."""
    from formnav import simulate_batch
    from formnav.results.metrics import compute_metrics

    part = configs[:LOGGED_RUNS]
    simulate_batch(part[:1])  # warm
    t0 = time.perf_counter()
    log = simulate_batch(part)
    for b in range(len(part)):
        compute_metrics(log, b)
    return (time.perf_counter() - t0) / len(part)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="200 runs of 50 s, one repeat")
    args = parser.parse_args()
    runs, duration, repeats = (200, 50.0, 1) if args.quick else (1000, 200.0, REPEATS)
    configs = randomized_formations(runs, 0, duration)
    _batch_seconds(configs[:2], True)  # compile / load the cache
    _batch_seconds(configs[:2], False)
    bare, loop, dicts = [], [], []
    for r in range(repeats):  # interleaved, in alternating order: drifts hit both alike
        if r % 2 == 0:
            bare.append(_batch_seconds(configs, monitor=False)[0])
        loop_s, dicts_s = _with_metrics_seconds(configs)
        loop.append(loop_s)
        dicts.append(dicts_s)
        if r % 2 == 1:
            bare.append(_batch_seconds(configs, monitor=False)[0])
    t_bare, t_loop, t_dicts = (statistics.median(x) for x in (bare, loop, dicts))
    t_full = t_loop + t_dicts
    shares = [(lp + dc - b) / b for b, lp, dc in zip(bare, loop, dicts, strict=True)]
    loop_shares = [(lp - b) / b for b, lp in zip(bare, loop, strict=True)]
    per_run = _logged_seconds_per_run(configs)
    n = len(configs[0].fleet.followers.resolved()) + 1
    vsteps = runs * configs[0].time.steps * n
    print(f"Monte Carlo of {runs} avoid-formation runs, {duration:g} s each "
          f"({vsteps / 1e6:.0f}M vehicle-steps), median of {repeats}")  # fmt: skip
    print(f"  bare simulation (no monitor, no metrics): {t_bare:8.2f} s  "
          f"{vsteps / t_bare / 1e6:6.2f}M vehicle-steps/s")  # fmt: skip
    print(f"  with outcomes and all metrics in the loop: {t_full:7.2f} s  "
          f"{vsteps / t_full / 1e6:6.2f}M vehicle-steps/s")  # fmt: skip
    print(f"    of which the loop with its monitor {t_loop:.2f} s "
          f"({100 * statistics.median(loop_shares):+.1f} %), run_metrics of every member "
          f"{t_dicts:.2f} s ({100 * t_dicts / t_bare:+.1f} %)")  # fmt: skip
    print(f"  metrics' share: {100 * statistics.median(shares):+.1f} % of the simulation "
          f"(target ≤ 10 %; median of the {repeats} repeats' own shares, which ranged "
          f"{100 * min(shares):+.1f} … {100 * max(shares):+.1f} %)")  # fmt: skip
    print(f"  from logs (full log + compute_metrics per run, {LOGGED_RUNS} runs scaled to "
          f"{runs}): {per_run * runs:.1f} s")  # fmt: skip


if __name__ == "__main__":
    main()
