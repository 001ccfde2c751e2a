"""A gain sweep: 40 runs of ``avoid-formation`` in compiled batches, metrics only.

Sweeps the law's ``Kd`` and the SFR rate ``k_r`` on a grid (and a random start offset
per run), runs every point through ``formnav.batch_metrics`` — the compiled engine, 64
members at a time, keeping only each run's metrics, never the logs — and writes a tidy
CSV (one row per run) and a heat map of the closest approach between any two vehicles.
"""

from __future__ import annotations

import csv
import time
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

import formnav

KD = np.linspace(0.5, 1.5, 5)
KR = np.linspace(0.1, 0.5, 8)


def main(out_dir: Path, duration: float = 60.0, seed: int = 0) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    grid = [(kd, kr) for kd in KD for kr in KR]
    configs = [
        formnav.load_scenario(
            "avoid-formation",
            [
                f"time.duration={duration}",
                f"control.gains.kd={kd}",
                f"formation.sfr.k_r={kr}",
                f"fleet.leader.start.y={rng.uniform(-0.5, 0.5)}",
            ],
        )
        for kd, kr in grid
    ]
    t0 = time.perf_counter()
    metrics = formnav.batch_metrics(configs, group=64)
    seconds = time.perf_counter() - t0
    rows = []
    for (kd, kr), m in zip(grid, metrics, strict=True):
        rows.append({
            "kd": kd, "k_r": kr,
            "min_pair_distance_m": min(m["min_distance_m"].values()),
            "collisions": m["collisions"],
            "worst_final_d_m": max(v["final_d_m"] for v in m["vehicles"].values()),
        })  # fmt: skip
    with (out_dir / "sweep.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    closest = np.array([r["min_pair_distance_m"] for r in rows]).reshape(len(KD), len(KR))
    fig = Figure(figsize=(7, 4), layout="constrained")
    ax = fig.subplots()
    mesh = ax.pcolormesh(KR, KD, closest, shading="nearest", cmap="viridis")
    fig.colorbar(mesh, ax=ax, label="closest approach of any two vehicles [m]")
    ax.set(xlabel="SFR rate k_r [1/s]", ylabel="law gain Kd", title="avoid-formation sweep")
    fig.savefig(out_dir / "sweep.png", dpi=110)
    print(f"runs: {len(rows)} in {seconds:.1f} s")
    print(f"collisions in the sweep: {sum(r['collisions'] for r in rows)}")
    print(f"closest approach over the sweep: {closest.min():.2f} m")
    best = max(rows, key=lambda r: r["min_pair_distance_m"])
    print(f"widest spacing at Kd = {best['kd']:.2f}, k_r = {best['k_r']:.2f}")


if __name__ == "__main__":
    main(Path("out/examples/06_gain_sweep"))
