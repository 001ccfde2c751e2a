"""Matched peer benchmark: IR-SIM and navground against formnav on the matched world.

Run with formnav's venv (the peers run in their own venv, made by ``setup.sh``)::

    bash benchmarks/peers/setup.sh                      # once
    .venv/bin/python benchmarks/peers/run.py            # full run (≈ 10 min on 2 cores)
    .venv/bin/python benchmarks/peers/run.py --quick    # smoke test (3 repeats, ¼ horizons)
    .venv/bin/python benchmarks/peers/run.py --only irsim --check-only

1. Scan agreement, before any timing: every car's LIDAR at the initial poses, per beam,
   against formnav's (``formnav.reference.sensing.fleet_scan`` on
   ``build_setup([...]).worlds[0]``),
   tolerance 0.02 m; other cars must be visible. A peer whose check fails is not timed
   (``--force`` times it anyway, flagged).
2. Timing: median steps/s of the whole world for the matched rows, the peers open loop (in
   their venv, by subprocess, one at a time) and formnav's closed loop in this process.
3. One table on stdout, the same data as JSON in ``benchmarks/peers/results.json``.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))  # benchmarks/ for matched.py

import matched  # noqa: E402

PEER_PYTHON = HERE / ".venv" / "bin" / "python"
PEERS = {"irsim": HERE / "irsim_bench.py", "navground": HERE / "navground_bench.py"}
TOL = 0.02
#: the matched rows: (n_cars, beams, steps)
ROWS = [(3, 0, 2000), (3, 100, 2000), (3, 360, 1000), (30, 0, 500), (30, 100, 200), (30, 360, 200)]
SCAN_CONFIGS = [(3, 100), (3, 360), (30, 100), (30, 360)]


# ---------------------------------------------------------------- formnav side


def formnav_scans(n_cars: int, beams: int) -> dict[str, Any]:
    """formnav's ranges at the initial poses, with the cars and of the static world only."""
    from formnav.reference.sensing import LidarSetup, fleet_scan, world_scan
    from formnav.sensing.lidar import beam_angles
    from formnav.sim.state import build_setup

    cfg = matched.matched_scenario(n_cars, beams, 10)
    world = build_setup([cfg]).worlds[0]
    angles = beam_angles(cfg.lidar.fov, cfg.lidar.resolution)
    lidar = LidarSetup(beams=angles, spec=cfg.lidar, perception=cfg.perception, vehicle=cfg.vehicle)
    poses = matched.car_poses(n_cars)
    x, y, th = (np.ascontiguousarray(poses[:, k]) for k in range(3))
    with_cars = fleet_scan(x, y, th, world, lidar)
    static = np.stack([world_scan(float(a), float(b), float(c), world, lidar)
                       for a, b, c in poses])  # fmt: skip
    return {"angles": angles, "poses": poses, "ranges": with_cars, "static": static,
            "cfg": cfg, "world": world}  # fmt: skip


def own_geometry_scans(peer: str, peer_scan: dict[str, Any], ref: dict[str, Any]) -> np.ndarray:
    """formnav's ray caster on the peer's own representation of the world.

    navground: the other cars as its discs (exact circles and pentagon walls as formnav's);
    IR-SIM: its own obstacle boundaries (circles are 64-gons) and formnav's footprints (IR-SIM's
    rectangles are the same). Differences against these are the peer's ray casting; the rest
    of the difference against formnav's exact world is the representation.
    """
    from formnav.reference.lidar import scan
    from formnav.sensing.world import footprint_segments

    cfg, world, poses = ref["cfg"], ref["world"], ref["poses"]
    n = poses.shape[0]
    x, y, th = (np.ascontiguousarray(poses[:, k]) for k in range(3))
    out = np.empty_like(ref["ranges"])
    if peer == "navground":
        car = peer_scan["car_disc"]
        r, ahead = car["radius"], car["centre_ahead_of_rear_axle"]
        discs = np.column_stack((x + ahead * np.cos(th), y + ahead * np.sin(th), np.full(n, r),
                                 np.full(n, r), np.zeros(n)))  # fmt: skip
        owner = np.full(world.segments.shape[0], -1, dtype=np.int64)
        for i in range(n):  # each sensor sees the other cars' discs, not its own
            ell = np.concatenate((world.ellipses, np.delete(discs, i, axis=0)))
            out[i] = scan(
                x[i : i + 1],
                y[i : i + 1],
                th[i : i + 1],
                ref["angles"],
                cfg.lidar.max_range,
                ell,
                world.segments,
                owner,
                np.array([-1]),
            )[0]
        return out
    edges = [np.column_stack((np.asarray(p), np.roll(np.asarray(p), -1, axis=0)))
             for p in peer_scan["obstacle_polygons"]]  # fmt: skip
    feet = footprint_segments(x, y, th, cfg.vehicle).reshape(-1, 4)
    segments = np.concatenate([*edges, feet])
    owner = np.concatenate((np.full(sum(e.shape[0] for e in edges), -1, dtype=np.int64),
                            np.repeat(np.arange(n), 4)))  # fmt: skip
    return np.asarray(scan(x, y, th, ref["angles"], cfg.lidar.max_range, np.zeros((0, 5)),
                           segments, owner, np.arange(n)))  # fmt: skip


def _stats(diff: np.ndarray) -> dict[str, Any]:
    if diff.size == 0:
        return {"beams": 0, "within_tol": 0, "fraction_within_tol": None, "max_abs_diff": None}
    ok = int((diff <= TOL).sum())
    return {"beams": int(diff.size), "within_tol": ok, "fraction_within_tol": ok / diff.size,
            "max_abs_diff": float(diff.max())}  # fmt: skip


def _through_vertex(peer_scan: dict[str, Any], ref: dict[str, Any], own: np.ndarray,
                    i: int, j: int) -> bool:  # fmt: skip
    """Does beam ``j`` of car ``i`` meet the peer's polygons within 1e-6 m of a vertex?"""
    verts = np.concatenate([np.asarray(p) for p in peer_scan.get("obstacle_polygons", [])]
                           or [np.zeros((0, 2))])  # fmt: skip
    if verts.size == 0:
        return False
    x, y, th = ref["poses"][i]
    a = th + ref["angles"][j]
    hit = np.array([x + own[i, j] * np.cos(a), y + own[i, j] * np.sin(a)])
    return bool(np.min(np.hypot(*(verts - hit).T)) < 1e-6)


def compare_scans(peer: str, peer_scan: dict[str, Any]) -> dict[str, Any]:
    n_cars, beams = peer_scan["n_cars"], peer_scan["beams"]
    ref = formnav_scans(n_cars, beams)
    own = own_geometry_scans(peer, peer_scan, ref)
    got = np.asarray(peer_scan["ranges"], dtype=float)
    angle_err = float(np.max(np.abs(np.asarray(peer_scan["angles"]) - ref["angles"])))
    pose_err = float(np.max(np.abs(np.asarray(peer_scan["poses"]) - ref["poses"])))
    origin_err = float(np.max(np.abs(np.asarray(peer_scan["sensor_origins"])[:, :2]
                                     - ref["poses"][:, :2])))  # fmt: skip
    diff = np.abs(got - ref["ranges"])
    own_diff = np.abs(got - own)
    car_beam = ref["ranges"] < ref["static"] - 1e-9  # formnav's beam ends on another car
    peer_car_beam = got < ref["static"] - TOL  # the peer's beam ends short of the static world
    representation = np.abs(own - ref["ranges"]) > TOL  # the representations differ here
    residual = [(int(i), int(j)) for i, j in zip(*np.nonzero(own_diff > TOL), strict=True)]
    vertex = [b for b in residual if _through_vertex(peer_scan, ref, own, *b)]
    out: dict[str, Any] = {
        "n_cars": n_cars, "beams": beams, "angle_max_abs_diff": angle_err,
        "pose_max_abs_diff": pose_err, "sensor_origin_max_abs_diff": origin_err,
        "all": _stats(diff.ravel()),
        "static_beams": _stats(diff[~car_beam & ~peer_car_beam]),
        "car_beams": _stats(diff[car_beam | peer_car_beam]),
        "formnav_car_beams": int(car_beam.sum()),
        "peer_car_beams": int(peer_car_beam.sum()),
        "cars_visible": bool(peer_car_beam.any()) and bool(car_beam.any()),
        "vs_formnav_on_peer_geometry": _stats(own_diff.ravel()),
        "representation_beams": int(representation.sum()),
        "residual_beams": [{"car": i, "beam": j, "angle_deg": float(np.degrees(ref["angles"][j])),
                            "peer": float(got[i, j]), "formnav": float(ref["ranges"][i, j]),
                            "formnav_on_peer_geometry": float(own[i, j]),
                            "through_vertex": (i, j) in vertex}
                           for i, j in residual],
    }  # fmt: skip
    geometry_ok = angle_err < 1e-5 and pose_err < 1e-5 and origin_err < 1e-5
    explained = len(residual) == len(vertex)  # every residual beam is a vertex case
    if not geometry_ok or not out["cars_visible"]:
        out["verdict"] = "FAIL"
    elif out["all"]["max_abs_diff"] <= TOL:
        out["verdict"] = "PASS"
    elif not residual:
        out["verdict"] = "PASS*"  # all the difference is the peer's representation
    elif explained and len(residual) <= 0.005 * diff.size:
        out["verdict"] = f"PASS* ({len(residual)} vertex)"
    else:
        out["verdict"] = "FAIL"
    out["passed"] = out["verdict"] != "FAIL"
    return out


def time_formnav(
    n_cars: int, beams: int, steps: int, repeats: int, monitor: bool = True
) -> dict[str, Any]:
    """``matched.time_formnav``, numba engine first; labelled fallbacks.

    ``monitor=False`` times the simulation without the run monitor and online metrics
    (the ``formnav_bare`` column: what the engine costs without the outcome detector).

    The numba engine may refuse a scenario (formnav's ``EngineError``, e.g. for ``lidar``
    perception) or fail; then the numpy engine is timed and the reason kept in ``notes``.
    Before ``simulate`` had the ``engine`` / ``keep`` arguments (``TypeError``), plain
    ``simulate(cfg)`` is timed.
    """
    import formnav

    notes = []
    for engine in ("numba", "numpy"):
        try:
            res = matched.time_formnav(n_cars, beams, steps, repeats, engine, monitor)
            return {**res, "engine": engine, "keep": "none", "notes": notes}
        except TypeError as exc:  # simulate() has no engine/keep arguments (yet)
            notes.append(f"simulate(engine={engine!r}, keep='none') unavailable: {exc}")
            break
        except Exception as exc:  # refused (EngineError) or broken: note it, try the next
            msg = " ".join(str(exc).split())[:300]
            notes.append(f"engine {engine!r} failed: {type(exc).__name__}: {msg}")
    cfg = matched.matched_scenario(n_cars, beams, steps)
    formnav.simulate(cfg)  # warm-up
    rates = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        formnav.simulate(cfg)
        rates.append(steps / (time.perf_counter() - t0))
    return {"median": statistics.median(rates), "min": min(rates), "max": max(rates),
            "engine": "default (fallback), full log", "keep": "default",
            "notes": notes}  # fmt: skip


# ---------------------------------------------------------------- peer side


def run_peer(peer: str, scans: list[tuple[int, int]], rows: list[tuple[int, int, int]],
             repeats: int) -> dict[str, Any]:  # fmt: skip
    cmd = [str(PEER_PYTHON), str(PEERS[peer]), "--repeats", str(repeats)]
    cmd += [a for n, b in scans for a in ("--scan", f"{n},{b}")]
    cmd += [a for n, b, s in rows for a in ("--time", f"{n},{b},{s}")]
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1",
               MPLBACKEND="Agg")  # fmt: skip
    env.pop("PYTHONPATH", None)
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, check=False)
    if proc.returncode != 0:
        raise RuntimeError(f"{peer} failed ({proc.returncode}):\n{proc.stderr[-3000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def fmt_rate(v: float | None) -> str:
    if v is None:
        return "—"
    return f"{v:,.0f}" if v >= 100 else f"{v:,.1f}"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--quick", action="store_true", help="3 repeats and a quarter of the horizons")
    p.add_argument("--only", choices=sorted(PEERS), help="one peer only")
    p.add_argument("--repeats", type=int, default=None, help="timed repeats (default 5; quick 3)")
    p.add_argument("--check-only", action="store_true", help="scan agreement only, no timing")
    p.add_argument("--force", action="store_true", help="time a peer even if its check fails")
    p.add_argument("--skip-formnav", action="store_true", help="do not time formnav")
    p.add_argument("--out", type=Path, default=HERE / "results.json")
    args = p.parse_args()
    repeats = args.repeats or (3 if args.quick else 5)
    rows = [(n, b, max(20, s // 4) if args.quick else s) for n, b, s in ROWS]
    peers = [args.only] if args.only else list(PEERS)
    if not PEER_PYTHON.exists():
        sys.exit(f"no peer venv at {PEER_PYTHON}: run `bash {HERE / 'setup.sh'}` first")

    results: dict[str, Any] = {
        "date": datetime.datetime.now().isoformat(timespec="seconds"),
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform(),
                    "python": platform.python_version(),
                    "load_avg_at_start": list(os.getloadavg())},
        "quick": args.quick, "repeats": repeats, "tolerance_m": TOL,
        "rows": [list(r) for r in rows], "scan_check": {}, "timing": {}, "peers": {},
    }  # fmt: skip

    # 1. scan agreement first
    passed: dict[str, bool] = {}
    for peer in peers:
        print(f"[{peer}] scans at the initial poses ...", file=sys.stderr)
        try:
            data = run_peer(peer, SCAN_CONFIGS, [], repeats)
        except Exception as exc:
            results["peers"][peer] = {"error": str(exc)}
            print(f"[{peer}] FAILED: {exc}", file=sys.stderr)
            passed[peer] = False
            continue
        results["peers"][peer] = {"simulator": data["simulator"], "version": data["version"]}
        checks = [compare_scans(peer, s) for s in data["scans"]]
        results["scan_check"][peer] = checks
        passed[peer] = all(c["passed"] for c in checks)
    print_check(results)
    if args.check_only:
        write(args.out, results)
        return

    # 2. timing, one simulator at a time
    for peer in peers:
        if not passed[peer] and not args.force:
            print(f"[{peer}] scan check failed: not timed (use --force)", file=sys.stderr)
            continue
        print(f"[{peer}] timing {len(rows)} rows, {repeats} repeats ...", file=sys.stderr)
        try:
            data = run_peer(peer, [], rows, repeats)
        except Exception as exc:
            results["peers"][peer]["timing_error"] = str(exc)
            print(f"[{peer}] FAILED: {exc}", file=sys.stderr)
            continue
        results["timing"][peer] = data["timing"]
        if not passed[peer]:
            results["peers"][peer]["timed_despite_failed_check"] = True
    if not args.skip_formnav:
        results["timing"]["formnav"], results["timing"]["formnav_bare"] = [], []
        for n, b, s in rows:
            print(f"[formnav] {n} cars {b} beams {s} steps ...", file=sys.stderr)
            for key, monitor in (("formnav", True), ("formnav_bare", False)):
                res = time_formnav(n, b, s, repeats, monitor)
                results["timing"][key].append({"n_cars": n, "beams": b, "steps": s, **res})
    results["machine"]["load_avg_at_end"] = list(os.getloadavg())
    print_table(results)
    write(args.out, results)


def print_check(results: dict[str, Any]) -> None:
    print("\nScan agreement at the initial poses (per beam, tolerance 0.02 m)")
    print("  vs formnav: the peer against formnav's world; on own geometry: against formnav's ray")
    print("  caster on the peer's own representation (IR-SIM 64-gon circles, navground disc cars)")
    print(f"{'peer':<10} {'cars':>4} {'beams':>5} {'vs formnav: within':>20} {'max diff':>8} "
          f"{'car beams fn/peer':>17} {'on own geometry':>22}  verdict")  # fmt: skip
    for peer, checks in results["scan_check"].items():
        for c in checks:
            a, o = c["all"], c["vs_formnav_on_peer_geometry"]
            print(f"{peer:<10} {c['n_cars']:>4} {c['beams']:>5} "
                  f"{a['within_tol']:>6}/{a['beams']:<5} {a['fraction_within_tol']:>7.2%} "
                  f"{a['max_abs_diff']:>8.4f} {c['formnav_car_beams']:>8}/{c['peer_car_beams']:<8} "
                  f"{o['fraction_within_tol']:>7.2%} max {o['max_abs_diff']:>8.4f}  "
                  f"{c['verdict']}")  # fmt: skip


def print_table(results: dict[str, Any]) -> None:
    timing = results["timing"]
    sims = [s for s in ("formnav", "formnav_bare", "irsim", "navground") if s in timing]
    by = {s: {(r["n_cars"], r["beams"]): r for r in timing[s]} for s in sims}
    fn = by.get("formnav", {})
    print(f"\nMedian steps/s of the whole world ({results['repeats']} repeats after a warm-up; "
          "formnav closed loop with its run monitor and online metrics, formnav_bare without "
          "them, peers open loop)")  # fmt: skip
    head = f"{'cars':>4} {'beams':>5} {'steps':>5} " + " ".join(f"{s:>12}" for s in sims)
    peers = [s for s in sims if not s.startswith("formnav")]
    ours = [s for s in sims if s.startswith("formnav")]
    head += "".join(f" {o + '/' + s:>23}" for o in ours for s in peers)
    print(head + ("  formnav engine" if fn else ""))
    for n, b, s in results["rows"]:
        line = f"{n:>4} {b:>5} {s:>5} "
        line += " ".join(f"{fmt_rate(by[x].get((n, b), {}).get('median')):>12}" for x in sims)
        for o in ours:
            for peer in peers:
                f, q = by[o].get((n, b), {}).get("median"), by[peer].get((n, b), {}).get("median")
                line += f" {(f / q if f and q else float('nan')):>22.3g}×"
        if fn:
            line += f"  {fn.get((n, b), {}).get('engine', '—')}"
        print(line)
    notes = sorted({n for r in timing.get("formnav", []) for n in r.get("notes", [])})
    for note in notes:
        print(f"formnav note: {note}")
    print(f"load average at start {results['machine']['load_avg_at_start']}, "
          f"at end {results['machine'].get('load_avg_at_end')}")  # fmt: skip


def write(path: Path, results: dict[str, Any]) -> None:
    path.write_text(json.dumps(results, indent=1) + "\n")
    print(f"\nwrote {path}", file=sys.stderr)


if __name__ == "__main__":
    main()
