"""Speed of the compiled engine: the issue's table, scaling curves, compile time, memory.

Every row runs in its own subprocess (so its peak memory is its own), times the
compiled loop after a warm-up and reports the median of ``REPEATS`` runs; the
numpy engine is timed on the same workload where that takes seconds, for the
ratio.  The peers' figures are the reference figures of docs/performance.md,
section 'The matched benchmark world' (measured on a machine of this kind);
``benchmarks/peers/run.py`` times IR-SIM and navground *in the same run* as
formnav and prints those ratios.

Run: ``make bench`` (everything) or ``.venv/bin/python benchmarks/bench_engine.py``
(``--quick`` for fewer repeats and shorter horizons, ``--rows a,b`` for some rows).
Benchmarks only print; no test asserts on time.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import matched  # noqa: E402

REPEATS = 5
QUICK = os.environ.get("FORMNAV_BENCH_QUICK") == "1"


# ------------------------------------------------------------------ timing helpers
def _loop_seconds(configs: list[Any], engine: str, steps: int, monitor: bool = True) -> float:
    """Wall time of the time loop of ``steps`` steps, set-up untimed, nothing recorded.

    ``monitor=False``: the run monitor and the online metrics off (the bare simulation).

    ``numba``: the loop's machine code; ``numpy``: its Python source (the same
    chunks).  A LIDAR track store that overflows (flagged by the loop) is enlarged and
    the attempt repeated, as :func:`formnav.sim.run.simulate_batch` does; only the
    attempt that ran to the end is timed.
    """
    from formnav.sensing.stage import TrackStoreFull
    from formnav.sim import engine as fr
    from formnav.sim.state import build_setup, initial_state

    interpret = engine == "numpy"
    chunk = fr.INTERPRETED_CHUNK_STEPS if interpret else fr.CHUNK_STEPS
    max_tracks = None
    while True:
        setup, state = build_setup(configs), initial_state(configs, max_tracks)
        packed = fr.pack(setup, state, monitor=monitor)
        rec = fr.record_buffers(0, *state.shape)
        t0 = time.perf_counter()
        try:
            for k0 in range(0, steps, chunk):
                fr.advance(packed, setup, k0, min(steps, k0 + chunk), 0, rec, interpret=interpret)
        except TrackStoreFull as full:
            max_tracks = 2 * int(full.args[0])
            continue
        return time.perf_counter() - t0


def median_rate(configs: list[Any], engine: str, steps: int, repeats: int = REPEATS) -> float:
    """Median steps/s of the loop over ``repeats`` runs after one warm-up run."""
    _loop_seconds(configs, engine, min(steps, 50))
    times = [_loop_seconds(configs, engine, steps) for _ in range(repeats)]
    return steps / statistics.median(times)


# ------------------------------------------------------------------ workloads
def paper(overrides: list[str] = ()) -> Any:  # type: ignore[assignment]
    from formnav import load_scenario

    return load_scenario("paper", list(overrides))


def randomized_formations(n: int, beams: int, duration: float, seed: int = 0) -> list[Any]:
    """``n`` avoid-formation runs with random starts, gains and obstacle placement."""
    from formnav import load_scenario

    rng = np.random.default_rng(seed)
    lidar = [] if not beams else [
        "perception.mode=lidar", f"lidar.fov={2 * np.pi - 2 * np.pi / beams}",
        f"lidar.resolution={2 * np.pi / beams}", "lidar.scan_every=1",
    ]  # fmt: skip
    return [
        load_scenario(
            "avoid-formation",
            [
                f"time.duration={duration}",
                f"fleet.leader.start.y={rng.uniform(-1.0, 1.0)}",
                f"fleet.leader.start.theta={rng.uniform(-0.3, 0.3)}",
                f"control.gains.kd={rng.uniform(0.7, 1.3)}",
                f"obstacles.0.center=[{rng.uniform(15.0, 25.0)}, {rng.uniform(-1.0, 1.0)}]",
                f"obstacles.0.omega={rng.uniform(-np.pi, np.pi)}",
                *lidar,
            ],
        )
        for _ in range(n)
    ]


def big_formation(n: int, duration: float = 10.0) -> Any:
    """One formation of ``n`` vehicles (a wedge), penalty on, no obstacles."""
    from formnav import load_scenario

    return load_scenario("formation-large", [
        f"fleet.followers.count={n - 1}", "fleet.followers.r_int=2.0",
        "formation.shapes={wedge: {kind: wedge, dh: 3.0, dl: 3.0}}", "formation.initial=wedge",
        "formation.switches=[]", f"time.duration={duration}",
    ])  # fmt: skip


# ------------------------------------------------------------------ rows
def _matched_row(n_cars: int, beams: int, steps: int) -> dict[str, Any]:
    cfg = matched.matched_scenario(n_cars, beams, steps)
    rate = median_rate([cfg], "numba", steps)
    ref_steps = max(steps // (10 if beams else 4), 20)
    ref = median_rate([cfg], "numpy", ref_steps, repeats=1 if beams else 3)
    return {"value": rate, "unit": "steps/s", "numpy": ref}


def row_matched3(quick: bool) -> dict[str, Any]:
    return _matched_row(3, 0, 500 if quick else 2000)


def row_matched3_360(quick: bool) -> dict[str, Any]:
    return _matched_row(3, 360, 250 if quick else 1000)


def row_matched30_360(quick: bool) -> dict[str, Any]:
    return _matched_row(30, 360, 50 if quick else 200)


def _rtf_row(cfg: Any, quick: bool) -> dict[str, Any]:
    steps = cfg.time.steps if not quick else cfg.time.steps // 4
    rate = median_rate([cfg], "numba", steps, repeats=3 if quick else REPEATS)
    return {"value": rate * cfg.time.dt, "unit": "× real time", "steps/s": rate}


def row_paper_oracle(quick: bool) -> dict[str, Any]:
    return _rtf_row(paper(), quick)


def row_paper_lidar(quick: bool) -> dict[str, Any]:
    return _rtf_row(paper(["perception.mode=lidar", "lidar.scan_every=1"]), quick)


def _batch_row(beams: int, quick: bool) -> dict[str, Any]:
    n = 200 if quick else 1000
    duration = (5.0 if beams else 20.0) if not quick else 2.0
    configs = randomized_formations(n, beams, duration)
    steps = configs[0].time.steps
    rate = median_rate(configs, "numba", steps, repeats=3)
    import numba

    return {"value": rate * n * 3, "unit": "vehicle-steps/s", "batch": n, "vehicles": 3,
            "steps": steps, "threads": numba.get_num_threads()}  # fmt: skip


def row_batch(quick: bool) -> dict[str, Any]:
    return _batch_row(0, quick)


def row_batch_100(quick: bool) -> dict[str, Any]:
    return _batch_row(100, quick)


def row_n1000(quick: bool) -> dict[str, Any]:
    cfg = big_formation(1000)
    steps = 200 if quick else 1000
    return {"value": median_rate([cfg], "numba", steps), "unit": "steps/s"}


def row_compile(quick: bool) -> dict[str, Any]:
    """First-call time of the compiled loop with an empty numba cache (set by the parent)."""
    from formnav import load_scenario
    from formnav.sim.engine import compile_seconds
    from formnav.sim.state import build_setup, initial_state

    t0 = time.perf_counter()
    import formnav.sim.loop  # noqa: F401

    t_import = time.perf_counter() - t0
    out: dict[str, Any] = {"unit": "s", "import_s": t_import}
    for label, cfg in (("oracle", load_scenario("paper")),
                       ("lidar", load_scenario("paper", ["perception.mode=lidar"]))):  # fmt: skip
        out[label] = compile_seconds(build_setup([cfg]), initial_state([cfg]))
    out["value"] = out["oracle"]
    return out


def row_memory_long(quick: bool) -> dict[str, Any]:
    """Peak memory of ``paper`` run 10× longer with nothing recorded (``keep="none"``)."""
    from formnav import simulate

    simulate(paper(["time.duration=1300"]), keep="none")
    return {"value": None, "unit": "MB"}


def row_memory_log(quick: bool) -> dict[str, Any]:
    """Peak memory of ``paper`` with its full log (``keep="log"``, every step)."""
    from formnav import simulate

    simulate(paper())
    return {"value": None, "unit": "MB"}


def row_memory_batch(quick: bool) -> dict[str, Any]:
    """Peak memory of metrics of 1,000 randomized runs in groups of 64 (no log kept)."""
    from formnav import batch_metrics

    configs = randomized_formations(200 if quick else 1000, 0, 20.0)
    t0 = time.perf_counter()
    metrics = batch_metrics(configs, group=64)
    return {"value": None, "unit": "MB", "runs": len(metrics),
            "seconds": time.perf_counter() - t0}  # fmt: skip


def row_scaling(quick: bool) -> dict[str, Any]:
    sizes = [3, 10, 30, 100, 300, 1000]
    by_n = [median_rate([big_formation(n)], "numba", 100 if quick else 400, 3) for n in sizes]
    beams = [0, 36, 100, 180, 360, 720]
    by_beams = [
        median_rate([matched.matched_scenario(3, b, 1000)], "numba", 100 if quick else 400, 3)
        for b in beams
    ]
    return {"value": None, "unit": "", "sizes": sizes, "by_n": by_n, "beams": beams,
            "by_beams": by_beams}  # fmt: skip


#: name -> (label, target, target text, IR-SIM, navground, VMAS, function)
ROWS: dict[str, tuple[str, float | None, str, str, str, str, Callable[[bool], dict[str, Any]]]] = {
    "matched3": ("matched world, 3 cars, no LIDAR, steps/s", 1.6e6, "≥ 1.6M",
                 "4.5k", "1.57M (open loop)", "662", row_matched3),
    "matched3_360": ("matched world, 3 cars, 360 beams, steps/s", 5e4, "≥ 50k",
                     "352", "8.7k", "252", row_matched3_360),
    "matched30_360": ("matched world, 30 cars, 360 beams, steps/s", 5e3, "≥ 5k",
                      "22", "639", "13", row_matched30_360),
    "paper_oracle": ("paper, oracle perception, real-time factor", 1e4, "≥ 10,000×",
                     "—", "—", "—", row_paper_oracle),
    "paper_lidar": ("paper, LIDAR scan every step, real-time factor", 300.0, "≥ 300×",
                    "—", "—", "—", row_paper_lidar),
    "batch": ("batch of 1,000 randomized formation runs, no LIDAR, vehicle-steps/s", 1e7,
              "≥ 10M", "—", "—", "1.4M", row_batch),
    "batch_100": ("batch of 1,000, 100 beams, vehicle-steps/s", 1e6, "≥ 1M", "—", "—", "16k",
                  row_batch_100),
    "n1000": ("one formation of N = 1,000 vehicles, steps/s", 1e3, "≥ 1,000", "—", "—", "—",
              row_n1000),
}  # fmt: skip
#: What limits a row whose target is not met (docs/performance.md has the measurements).
LIMITS = {
    "matched3": "the full controller's arithmetic: ~25 transcendental calls per vehicle-step "
    "(law, node, exact arc, wraps) plus the selection test on the obstacles in range",
    "matched3_360": "LIDAR perception (segmentation, refits of the touched tracks), not the "
    "ray casting",
    "matched30_360": "perception of 10,800 returns per step (~750 µs) besides the fleet scan "
    "(~280 µs)",
    "paper_oracle": "as matched3: per-vehicle arithmetic of the controller",
    "paper_lidar": "541 beams × 3 vehicles scanned and perceived every step (the paper scans "
    "every 10th)",
    "batch": "two cores; ~1.45 µs per member-step per core (selection and limit cycle run "
    "every step near the obstacle)",
    "batch_100": "perception per member-step, as the LIDAR rows",
}
EXTRA = {"compile": row_compile, "scaling": row_scaling, "memory_log": row_memory_log,
         "memory_long": row_memory_long, "memory_batch": row_memory_batch}  # fmt: skip


def run_row(name: str, quick: bool, env: dict[str, str] | None = None) -> dict[str, Any]:
    """One row in a fresh interpreter; adds its peak resident memory."""
    cmd = [sys.executable, str(Path(__file__).resolve()), "--row", name]
    if quick:
        cmd.append("--quick")
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, check=False)
    if proc.returncode != 0:
        return {"error": proc.stderr.strip().splitlines()[-1] if proc.stderr else "failed"}
    return dict(json.loads(proc.stdout.strip().splitlines()[-1]))


def _fmt(v: float | None) -> str:
    if v is None:
        return "—"
    if v >= 1e6:
        return f"{v / 1e6:.2f}M"
    if v >= 1e4:
        return f"{v / 1e3:.0f}k"
    return f"{v:,.0f}" if v >= 100 else f"{v:.1f}"


def scaling_plot(data: dict[str, Any], path: Path) -> None:
    """Steps/s against N and against the beam count, on log axes."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10, 4), layout="constrained")
    ax1, ax2 = fig.subplots(1, 2)
    sizes, rates = np.asarray(data["sizes"]), np.asarray(data["by_n"])
    ax1.loglog(sizes, rates, "o-", label="formnav (numba), one formation")
    ref = rates[-1] * sizes[-1] * np.log(sizes[-1]) / (sizes * np.log(sizes))
    ax1.loglog(sizes, ref, "k:", label="∝ 1/(N log N), through N = 1,000")
    ax1.axhline(1000, color="tab:red", lw=0.8, ls="--", label="target at N = 1,000")
    ax1.set(xlabel="vehicles N", ylabel="steps/s", title="Formation size (wedge, penalty on)")
    ax1.legend(fontsize=8)
    ax2.plot(data["beams"], data["by_beams"], "o-", label="formnav (numba), 3 cars")
    ax2.set_yscale("log")
    ax2.set(xlabel="beams per scan", ylabel="steps/s",
            title="Matched world, LIDAR perception every step")  # fmt: skip
    ax2.legend(fontsize=8)
    fig.savefig(path, dpi=120)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--quick", action="store_true", help="shorter horizons, fewer repeats")
    p.add_argument("--rows", default=None, help="comma-separated row names (default: all)")
    p.add_argument("--row", default=None, help=argparse.SUPPRESS)
    p.add_argument("--json", type=Path, default=None, help="also write the results here")
    p.add_argument("--plot", type=Path, default=HERE.parent / "docs/figures/scaling.png")
    args = p.parse_args()
    if args.row:  # child process: one row, JSON on stdout
        fn = {**{k: v[-1] for k, v in ROWS.items()}, **EXTRA}[args.row]
        out = fn(args.quick)
        out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        print(json.dumps(out))
        return
    names = args.rows.split(",") if args.rows else [*ROWS, *EXTRA]
    results: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as cold:
        for name in names:
            env = dict(os.environ, NUMBA_CACHE_DIR=cold) if name == "compile" else None
            print(f"  running {name} …", file=sys.stderr, flush=True)
            results[name] = run_row(name, args.quick, env)
    print("\nformnav compiled engine (numba), medians; peers: docs/performance.md\n")
    print("| workload | IR-SIM | navground | VMAS | target | formnav | numpy engine | met | "
          "peak MB |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|")
    for name in names:
        if name not in ROWS:
            continue
        label, target, target_text, irsim, nav, vmas, _ = ROWS[name]
        r = results[name]
        if "error" in r:
            print(f"| {label} | {irsim} | {nav} | {vmas} | {target_text} | error: {r['error']} "
                  "| | | |")  # fmt: skip
            continue
        met = "yes" if target is not None and r["value"] >= target else "no"
        numpy_rate = _fmt(r.get("numpy"))
        print(f"| {label} | {irsim} | {nav} | {vmas} | {target_text} | {_fmt(r['value'])} | "
              f"{numpy_rate} | {met} | {r['peak_rss_mb']:.0f} |")  # fmt: skip
    missed = [n for n in names if n in ROWS and "error" not in results[n]
              and ROWS[n][1] is not None and results[n]["value"] < ROWS[n][1]]  # fmt: skip
    if missed:
        print("\ntargets not met, and what limits them:")
        for name in missed:
            print(f"  {name}: {_fmt(results[name]['value'])} vs {ROWS[name][2]}: {LIMITS[name]}")
    if "compile" in results and "error" not in results["compile"]:
        c = results["compile"]
        print(f"\nfirst call with an empty cache: oracle loop {c['oracle']:.1f} s, lidar loop "
              f"{c['lidar']:.1f} s more (engine import {c['import_s']:.2f} s)")  # fmt: skip
    mem = {k: results[k] for k in ("memory_log", "memory_long", "memory_batch") if k in results}
    if mem and all("error" not in r for r in mem.values()):
        print("\npeak memory (whole process, MB): "
              + ", ".join(f"{k.removeprefix('memory_')}: {r['peak_rss_mb']:.0f}"
                          for k, r in mem.items())
              + "  (log: paper 130 s, every step kept; long: paper 1300 s, keep='none'; "
                "batch: metrics of 1,000 runs in groups of 64)")  # fmt: skip
    if "scaling" in results and "error" not in results["scaling"]:
        s = results["scaling"]
        print(
            "\nsteps/s vs N: "
            + ", ".join(f"{n}: {_fmt(v)}" for n, v in zip(s["sizes"], s["by_n"], strict=True))
        )
        print(
            "steps/s vs beams (3 cars): "
            + ", ".join(f"{b}: {_fmt(v)}" for b, v in zip(s["beams"], s["by_beams"], strict=True))
        )
        args.plot.parent.mkdir(parents=True, exist_ok=True)
        scaling_plot(s, args.plot)
        print(f"scaling plot: {args.plot}")
    if args.json:
        args.json.write_text(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
