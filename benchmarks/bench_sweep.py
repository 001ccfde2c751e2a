"""What `formnav sweep` costs: a 1,000-run sweep against the same batch run directly.

The sweep file (written to a temporary folder) draws ``avoid-formation`` runs with a
random start, gain and obstacle (the Monte Carlo of ``bench_metrics.py``), 200 s each.
Three ways of running the same 1,000 resolved scenarios:

* **direct** — ``batch_metrics(configs, group=chunk)``: the batch engine with its online
  metrics, the dictionaries in memory, nothing written;
* **sweep, this machine** — ``formnav.sweep.sweep``: resolving and validating every run,
  the batch engine in chunks, the rows, one Parquet part per chunk, the merged table;
* **sweep, LocalCluster** — the same on a ``dask.distributed`` LocalCluster of two
  single-threaded workers (the cluster's start-up timed apart).

It prints runs/s, vehicle-steps/s and the sweep machinery's overhead against direct
(target ≤ 10 %), medians of ``REPEATS``.  Benchmarks only print; no test asserts on time.

Run: ``make bench`` or ``.venv/bin/python benchmarks/bench_sweep.py`` (``--quick``: 200
runs of 50 s, one repeat).
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

REPEATS = 3
SWEEP = """\
scenario: avoid-formation
set: {{time.duration: {duration}}}
seed: 11
chunk: {chunk}
space:
  samples: {runs}
  random:
    fleet.leader.start.y: {{uniform: [-1.0, 1.0]}}
    fleet.leader.start.theta: {{uniform: [-0.3, 0.3]}}
    control.gains.kd: {{uniform: [0.7, 1.3]}}
    obstacles.0.center:
      choice: [[15.0, -1.0], [18.0, 0.5], [20.0, 1.0], [22.0, -0.5], [25.0, 0.0]]
    obstacles.0.omega: {{uniform: [-3.14, 3.14]}}
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="200 runs of 50 s, one repeat")
    parser.add_argument("--chunk", type=int, default=50, help="runs per batch (50)")
    args = parser.parse_args()
    runs, duration, repeats = (200, 50.0, 1) if args.quick else (1000, 200.0, REPEATS)

    from formnav import batch_metrics
    from formnav.sweep import load_sweep, open_client, resolve_runs, sweep
    from formnav.sweep.runner import run_sweep

    tmp = Path(tempfile.mkdtemp(prefix="formnav-bench-sweep-"))
    path = tmp / "bench.yaml"
    path.write_text(SWEEP.format(duration=duration, chunk=args.chunk, runs=runs))
    spec, base, name = load_sweep(path)
    resolved = resolve_runs(spec, base)
    configs = [r.config for r in resolved]
    vehicle_steps = sum(c.n_vehicles * c.time.steps for c in configs)
    batch_metrics(configs[:2], group=2)  # compile / load the engine once

    def direct() -> float:
        t0 = time.perf_counter()
        batch_metrics(configs, group=args.chunk)
        return time.perf_counter() - t0

    def local(i: int) -> float:
        t0 = time.perf_counter()
        sweep(path, tmp / f"local-{i}")
        return time.perf_counter() - t0

    cluster_s: list[float] = []

    def on_cluster(i: int) -> float:
        t0 = time.perf_counter()
        with open_client(None, 2) as (client, threads):
            up = time.perf_counter()
            cluster_s.append(up - t0)
            run_sweep(spec, base, name, tmp / f"dask-{i}", runs=resolve_runs(spec, base),
                      client=client, threads=threads)  # fmt: skip
            return time.perf_counter() - up

    rows = {"direct": [], "sweep, this machine": [], "sweep, LocalCluster 2×1": []}
    for i in range(repeats):  # interleaved, so that drifts of the machine hit all three
        rows["direct"].append(direct())
        rows["sweep, this machine"].append(local(i))
        rows["sweep, LocalCluster 2×1"].append(on_cluster(i))
    print(f"{runs} runs of avoid-formation × {duration:g} s ({vehicle_steps / 1e6:.0f}M "
          f"vehicle-steps), chunks of {args.chunk}, {os.cpu_count()} cores, median of "
          f"{repeats}")  # fmt: skip
    print(f"{'way':<26} {'wall [s]':>9} {'runs/s':>8} {'veh-steps/s':>12} {'vs direct':>10}")
    base_s = statistics.median(rows["direct"])
    for label, times in rows.items():
        wall = statistics.median(times)
        print(
            f"{label:<26} {wall:9.2f} {runs / wall:8.1f} {vehicle_steps / wall / 1e6:11.2f}M "
            f"{100.0 * (wall - base_s) / base_s:+9.1f}%"
        )
    print(f"LocalCluster start-up (not in the row above): {statistics.median(cluster_s):.1f} s")
    local_s = statistics.median(rows["sweep, this machine"])
    print("sweep machinery overhead (this machine vs direct), target ≤ 10 %: "
          f"{100.0 * (local_s - base_s) / base_s:+.1f} %")  # fmt: skip


if __name__ == "__main__":
    main()
