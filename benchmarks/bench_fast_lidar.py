"""Cost of one fleet LIDAR scan: compiled (``formnav.sensing.lidar``) against numpy.

The matched benchmark world of docs/performance.md, section 'The matched benchmark
world' (``matched.py``: six
circles, four pentagons, cars 1.0 m × 0.5 m in three lanes, LIDAR of 10 m over 2π minus
one beam step) with 3 and 30 cars and 100 or 360 beams. Every car scans, the other
cars' footprints are visible. Prints, in one run, the median time per fleet scan of
``formnav.reference.sensing.fleet_scan`` (numpy) and ``formnav.sensing.lidar.fleet_scan_into``
(compiled, preallocated outputs), the number of ray tests left by the culling, and the
first-call compile time of the compiled kernel (in a fresh, temporary numba cache, so
that it is a real compilation and the package's cache is left alone).

Run: ``.venv/bin/python benchmarks/bench_fast_lidar.py``.  No test asserts on time.
"""

from __future__ import annotations

import os
import tempfile

_CACHE = tempfile.TemporaryDirectory(prefix="formnav-bench-numba-")
os.environ["NUMBA_CACHE_DIR"] = _CACHE.name  # before numba is imported

import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))

from matched import car_poses, matched_scenario  # noqa: E402

from formnav.reference.sensing import fleet_scan  # noqa: E402
from formnav.sensing.lidar import fleet_scan_into  # noqa: E402
from formnav.sim.state import build_setup  # noqa: E402

REPEATS_NUMPY = 21
REPEATS_FAST = 201


def _median(fn, repeats: int) -> float:
    fn()  # warm-up
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - t0)
    return statistics.median(samples)


def case(n_cars: int, n_beams: int) -> tuple[float, float, int, float]:
    """(numpy µs, compiled µs, ray tests, max |difference|) per fleet scan."""
    cfg = matched_scenario(n_cars, n_beams)
    setup = build_setup([cfg])
    world, lidar = setup.worlds[0], setup.lidar
    poses = car_poses(n_cars)
    x, y, th = (np.ascontiguousarray(poses[:, k]) for k in range(3))
    v = lidar.vehicle
    ell = np.ascontiguousarray(world.ellipses)
    static = np.ascontiguousarray(world.segments)
    beams = np.ascontiguousarray(lidar.beams)
    out = np.empty((n_cars, beams.size))
    work_seg = np.empty((static.shape[0] + 4 * n_cars, 4))
    work_own = np.empty(static.shape[0] + 4 * n_cars, dtype=np.int64)
    max_range = lidar.spec.max_range

    def fast() -> int:
        return int(
            fleet_scan_into(out, x, y, th, beams, max_range, ell, static, v.length, v.width,
                            v.rear_overhang, work_seg, work_own)
        )  # fmt: skip

    t_numpy = _median(lambda: fleet_scan(x, y, th, world, lidar), REPEATS_NUMPY)
    t_fast = _median(fast, REPEATS_FAST)
    tests = fast()
    diff = float(np.abs(out - fleet_scan(x, y, th, world, lidar)).max())
    return t_numpy * 1e6, t_fast * 1e6, tests, diff


def main() -> None:
    cfg = matched_scenario(3, 100)
    setup = build_setup([cfg])
    world, lidar = setup.worlds[0], setup.lidar
    poses = car_poses(3)
    x, y, th = (np.ascontiguousarray(poses[:, k]) for k in range(3))
    v = lidar.vehicle
    static = np.ascontiguousarray(world.segments)
    out = np.empty((3, lidar.beams.size))
    t0, c0 = time.perf_counter(), time.process_time()
    fleet_scan_into(out, x, y, th, lidar.beams, lidar.spec.max_range, world.ellipses, static,
                    v.length, v.width, v.rear_overhang, np.empty((static.shape[0] + 12, 4)),
                    np.empty(static.shape[0] + 12, dtype=np.int64))  # fmt: skip
    compile_s, compile_cpu = time.perf_counter() - t0, time.process_time() - c0
    print("fleet LIDAR scan, matched world (median per fleet scan)")
    print(f"first call of fleet_scan_into (compilation, empty cache): {compile_s:.1f} s "
          f"({compile_cpu:.1f} s CPU)")  # fmt: skip
    print(f"\n{'cars':>5} {'beams':>6} {'numpy µs':>10} {'compiled µs':>12} {'speed-up':>9} "
          f"{'ray tests':>10} {'max |diff|':>11}")  # fmt: skip
    for n in (3, 30):
        for r in (100, 360):
            t_np, t_fast, tests, diff = case(n, r)
            print(f"{n:>5} {r:>6} {t_np:>10.1f} {t_fast:>12.1f} {t_np / t_fast:>9.1f} "
                  f"{tests:>10} {diff:>11.1e}")  # fmt: skip


if __name__ == "__main__":
    main()
