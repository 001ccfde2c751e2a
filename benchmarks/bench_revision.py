"""The compiled loop of this checkout against an earlier git revision, interleaved.

    .venv/bin/python benchmarks/bench_revision.py 848ce71              # the six matched rows
    .venv/bin/python benchmarks/bench_revision.py 848ce71 --rounds 41 --rows 30,0,500

Ratios between two versions of formnav measured on one machine drift with the machine's
speed (here up to 2× within minutes), so each version runs in its own long-lived worker
process (its own ``src`` and ``benchmarks`` first on ``sys.path``, its own compiled cache)
and the workers take turns: every round times each version once on each row, in
alternating order, and the figure reported is the median of the per-round ratios.
The revision is checked out into a temporary git worktree (removed at the end); its first
run compiles its engine (minutes with an empty cache).

The rows are the matched world's (docs/performance.md, "The matched benchmark world");
each timing is one ``simulate``-like loop with the world built untimed
(``bench_engine._loop_seconds`` of each version).  This checkout is timed with its run
monitor on and off; a revision whose loop has no monitor switch is timed as it is.
"""

from __future__ import annotations

import argparse
import inspect
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROWS = ((3, 0, 2000), (30, 0, 500), (3, 100, 2000), (30, 100, 200), (3, 360, 1000),
        (30, 360, 200))  # fmt: skip


def worker(monitor: str) -> None:
    """Answer ``N_CARS BEAMS STEPS`` lines with steps/s (one warm-up per new row).

    The version timed is the one on ``PYTHONPATH``: this script's own folder, which Python
    puts first, is taken off the path.
    """
    if sys.path and Path(sys.path[0]).resolve() == HERE:
        del sys.path[0]
    from bench_engine import _loop_seconds
    from matched import matched_scenario

    takes_monitor = "monitor" in inspect.signature(_loop_seconds).parameters
    extra = (monitor == "on",) if takes_monitor and monitor != "-" else ()
    print("ready", flush=True)
    configs: dict[tuple[int, ...], list[object]] = {}
    for line in sys.stdin:
        row = tuple(int(v) for v in line.split())
        if row not in configs:
            configs[row] = [matched_scenario(*row)]
            _loop_seconds(configs[row], "numba", min(row[2], 50), *extra)
        print(row[2] / _loop_seconds(configs[row], "numba", row[2], *extra), flush=True)


def _start(root: Path, monitor: str) -> subprocess.Popen[str]:
    env_path = f"{root / 'src'}:{root / 'benchmarks'}"
    proc = subprocess.Popen(
        [sys.executable, str(HERE / "bench_revision.py"), "--worker", monitor],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONPATH": env_path},
        cwd=root,
    )
    assert proc.stdout is not None
    if proc.stdout.readline().strip() != "ready":
        raise SystemExit(f"bench_revision: the worker of {root} did not start")
    return proc


def _ask(proc: subprocess.Popen[str], row: tuple[int, int, int]) -> float:
    assert proc.stdin is not None
    assert proc.stdout is not None
    proc.stdin.write(f"{row[0]} {row[1]} {row[2]}\n")
    proc.stdin.flush()
    return float(proc.stdout.readline())


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("revision", nargs="?", help="a git revision (commit, tag, branch)")
    p.add_argument("--rounds", type=int, default=21, help="rounds (default 21)")
    p.add_argument("--rows", nargs="*", default=None, help="rows N_CARS,BEAMS,STEPS")
    p.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.worker is not None:
        worker(args.worker)
        return
    if not args.revision:
        p.error("give the revision to compare with, e.g. 848ce71")
    rows = [tuple(int(v) for v in r.split(",")) for r in args.rows] if args.rows else ROWS
    repo = HERE.parent
    with tempfile.TemporaryDirectory(prefix="formnav-rev-") as tmp:
        tree = Path(tmp) / "tree"
        subprocess.run(["git", "-C", str(repo), "worktree", "add", "--detach", "-q", str(tree),
                        args.revision], check=True)  # fmt: skip
        try:
            print("starting the workers (the revision's first run compiles) …", file=sys.stderr)
            procs = {"revision": _start(tree, "-"), "this, monitor on": _start(repo, "on"),
                     "this, monitor off": _start(repo, "off")}  # fmt: skip
            rates: dict[tuple[str, tuple[int, ...]], list[float]] = {}
            for rnd in range(args.rounds):
                print(f"  round {rnd + 1}/{args.rounds}", file=sys.stderr, flush=True)
                for row in rows:
                    order = list(procs) if rnd % 2 == 0 else list(procs)[::-1]
                    for name in order:
                        rates.setdefault((name, row), []).append(_ask(procs[name], row))
            for proc in procs.values():
                proc.terminate()
        finally:
            subprocess.run(["git", "-C", str(repo), "worktree", "remove", "--force", str(tree)],
                           check=False)  # fmt: skip
    print(f"\nsteps/s, medians of {args.rounds} interleaved rounds; ratio = median of the "
          f"per-round ratios to revision {args.revision}\n")  # fmt: skip
    print(
        "| cars | beams | steps | revision | this, monitor on | ratio | this, monitor off | ratio |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for row in rows:
        base = rates[("revision", row)]
        cells = [f"{statistics.median(base):,.0f}"]
        for name in ("this, monitor on", "this, monitor off"):
            own = rates[(name, row)]
            ratio = statistics.median(a / b for a, b in zip(own, base, strict=True))
            cells += [f"{statistics.median(own):,.0f}", f"{ratio:.3f}"]
        print(f"| {row[0]} | {row[1]} | {row[2]} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
