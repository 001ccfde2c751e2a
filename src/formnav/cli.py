"""The ``formnav`` command: thin adapters over the library.

Subcommands: ``run``, ``validate``, ``scenarios``.  ``main(argv)`` returns an
exit code: 0 on success, 2 on a usage or scenario error, 1 when outputs cannot
be written.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any, TextIO

from formnav import __version__
from formnav.io import OutputError, prepare_run_dir, write_run_dir
from formnav.run import simulate
from formnav.scenario import (
    ScenarioError,
    dump_scenario,
    load_scenario,
    packaged_scenarios,
)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="formnav",
        description="Formation navigation of car-like vehicles (Vilca, Adouane & Mezouar).",
    )
    parser.add_argument("--version", action="version", version=f"formnav {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    run = sub.add_parser("run", help="run a scenario headless and write its outputs")
    run.add_argument(
        "scenario", help="a scenario file or a packaged name (see `formnav scenarios`)"
    )
    run.add_argument("-o", "--out", type=Path, help="output directory (default out/<name>/)")
    run.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY.PATH=VALUE",
        help="override a scenario key, e.g. --set time.duration=20 (repeatable)",
    )
    run.add_argument("--seed", type=int, help="override the scenario's seed")
    run.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    run.add_argument("-q", "--quiet", action="store_true", help="no progress bar or summary")

    val = sub.add_parser("validate", help="check a scenario and print it resolved (SI, radians)")
    val.add_argument("scenario", help="a scenario file or a packaged name")
    val.add_argument("--set", dest="overrides", action="append", default=[], metavar="K=V")

    sub.add_parser("scenarios", help="list the packaged scenarios")
    return parser


def _fmt(value: Any, unit: str = "", digits: int = 3) -> str:
    if value is None:
        return "—"
    return f"{value:.{digits}f}{unit}"


def _summary(metrics: dict[str, Any], out_dir: Path, stream: TextIO) -> None:
    print(f"{metrics['scenario']}: {metrics['duration_s']:.2f} s simulated", file=stream)
    header = f"  {'vehicle':<8} {'final d':>10} {'final |eθ|':>11} {'converged':>10} {'stopped':>9}"
    print(header, file=stream)
    for vid, m in metrics["vehicles"].items():
        print(
            f"  {vid:<8} {_fmt(m['final_d_m'], ' m'):>10} "
            f"{_fmt(m['final_etheta_deg'], '°', 2):>11} "
            f"{_fmt(m['time_to_converge_s'], ' s', 1):>10} {_fmt(m['stop_time_s'], ' s', 1):>9}",
            file=stream,
        )
    print(f"outputs in {out_dir}/", file=stream)


def _cmd_run(args: argparse.Namespace, argv: Sequence[str]) -> int:
    overrides = list(args.overrides)
    if args.seed is not None:
        overrides.append(f"seed={args.seed}")
    cfg = load_scenario(args.scenario, overrides)
    out_dir = args.out if args.out is not None else Path("out") / cfg.name
    prepare_run_dir(out_dir, create=False)  # refuse an unsafe directory before the run, not after
    log = simulate(cfg, progress=not args.quiet)
    metrics = write_run_dir(log, out_dir, figures=not args.no_figures, argv=["formnav", *argv])
    if not args.quiet:
        _summary(metrics, out_dir, sys.stdout)
    return 0


def _cmd_validate(args: argparse.Namespace) -> int:
    cfg = load_scenario(args.scenario, list(args.overrides))
    sys.stdout.write(dump_scenario(cfg))
    return 0


def _cmd_scenarios() -> int:
    scenarios = packaged_scenarios()
    width = max(len(n) for n in scenarios)
    for name, description in scenarios.items():
        print(f"{name:<{width}}  {description}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``formnav`` console script."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = _parser().parse_args(argv)
    try:
        if args.command == "run":
            return _cmd_run(args, argv)
        if args.command == "validate":
            return _cmd_validate(args)
        return _cmd_scenarios()
    except ScenarioError as exc:
        print(f"formnav: {exc}", file=sys.stderr)
        return 2
    except OutputError as exc:
        print(f"formnav: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
