"""The ``formnav`` command: thin adapters over the library.

Subcommands: ``run``, ``animate``, ``replay``, ``warmup``, ``validate``, ``scenarios``, ``sweep``,
``export-ros``.  ``main(argv)`` returns an exit code: 0 on success, 2 on a usage,
scenario or run-directory error, 1 when outputs cannot be written, 3 when ``run --fail-on``
names what the run's outcome shows (the outputs are written first), 130 / 143 when
interrupted by Ctrl-C / SIGTERM (one line on stderr; the output directory is left as it was).
"""

from __future__ import annotations

import argparse
import json
import shutil
import signal
import sys
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any, TextIO

from formnav._version import __version__
from formnav.baselines.settings import CONTROLLERS
from formnav.baselines.study import COMPARED
from formnav.config import ScenarioConfig
from formnav.results.io import (
    ANIMATION_NAME,
    LOG_NAME,
    REPLAY_NAME,
    TRAJECTORY_FORMATS,
    OutputError,
    check_writable,
    open_spill,
    write_run_dir,
)
from formnav.results.log import LogError, RunLog
from formnav.results.report import summary_table
from formnav.results.rosbag import DEFAULT_RATE_HZ as ROS_RATE_HZ
from formnav.scenario import (
    ScenarioError,
    dump_scenario,
    load_scenario,
    packaged_scenarios,
    scenario_warnings,
)
from formnav.sim.run import ENGINES, EngineError, simulate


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
    run.add_argument(
        "--trajectory",
        choices=TRAJECTORY_FORMATS,
        default="csv",
        help="trajectory.csv (default), trajectory.parquet (needs pyarrow) or both",
    )
    run.add_argument(
        "--animate",
        action="store_true",
        help=f"also write {ANIMATION_NAME} (at most about {ANIMATION_TARGET_S:g} s long)",
    )
    run.add_argument(
        "--replay",
        action="store_true",
        help=f"also write {REPLAY_NAME}, a one-file browser replay of the run",
    )
    run.add_argument(
        "--engine",
        choices=ENGINES,
        default="auto",
        help="numba: the compiled loop; numpy: the same loop interpreted (debugging); "
        "auto (default): numba",
    )
    run.add_argument(
        "--controller",
        choices=CONTROLLERS,
        default="paper",
        help="the law every vehicle runs: the paper's (default) or navground's ORCA, HL, HRVO "
        "(formnav[baselines]; docs/baselines.md)",
    )
    run.add_argument(
        "--cbf",
        action="store_true",
        help="filter the commands through the CBF-QP safety filter (formnav[baselines])",
    )
    run.add_argument(
        "--fail-on",
        type=_fail_on,
        default=(),
        metavar="WHAT[,WHAT…]",
        help="exit with status 3 when the run's outcome is one of these (collision, deadlock, "
        "timeout, non_finite; failure = all four) or it breached R_int (r_int)",
    )
    run.add_argument("-q", "--quiet", action="store_true", help="no progress bar or summary")

    anim = sub.add_parser("animate", help=f"animate a run directory's {LOG_NAME} as GIF or MP4")
    anim.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="written by `formnav run`")
    anim.add_argument(
        "-o",
        "--out",
        type=Path,
        metavar="FILE",
        help=f"FILE.gif or FILE.mp4 (default RUN_DIR/{ANIMATION_NAME})",
    )
    anim.add_argument("--fps", type=_positive_int, default=20, help="frames per second (20)")
    anim.add_argument(
        "--speed",
        type=_positive_float,
        help=(
            "simulated seconds per second of playback (default max(1, duration/"
            f"{ANIMATION_TARGET_S:g}))"
        ),
    )
    anim.add_argument("--lidar-rays", action="store_true", help="draw the leader's LIDAR beams")
    anim.add_argument(
        "--batch-index", type=int, default=0, metavar="B", help="batch member to draw (0)"
    )
    anim.add_argument("-q", "--quiet", action="store_true", help="no progress bar or summary")

    rep = sub.add_parser(
        "replay",
        help=f"write a run directory's {LOG_NAME} as a one-file browser replay (HTML)",
        description="One self-contained HTML page (no server, no network): play/pause, a time "
        "slider, speed, zoom and pan, footprints, trails, targets, obstacles, ellipses, the "
        "limit cycle, LIDAR returns and each vehicle's d, eθ, v, γ and ψ.",
    )
    rep.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="written by `formnav run`")
    rep.add_argument(
        "-o", "--out", type=Path, metavar="FILE", help=f"FILE.html (default RUN_DIR/{REPLAY_NAME})"
    )
    rep.add_argument(
        "--rate",
        type=_positive_float,
        default=None,
        metavar="HZ",
        help="at most HZ samples per simulated second (default 25; --every-sample keeps all)",
    )
    rep.add_argument(
        "--every-sample", action="store_true", help="keep every logged sample (larger file)"
    )
    rep.add_argument(
        "--batch-index", type=int, default=0, metavar="B", help="batch member to show (0)"
    )
    rep.add_argument("-q", "--quiet", action="store_true", help="no summary line")

    val = sub.add_parser("validate", help="check a scenario and print it resolved (SI, radians)")
    val.add_argument("scenario", help="a scenario file or a packaged name")
    val.add_argument("--set", dest="overrides", action="append", default=[], metavar="K=V")

    sub.add_parser("scenarios", help="list the packaged scenarios")

    warm = sub.add_parser(
        "warmup",
        help="compile the engine into the on-disk cache now (once per install or worker)",
        description="Compiles formnav's engine ahead of the first run (a minute or two), so "
        "later runs, and the workers of a cluster sharing the cache, start at once.",
    )
    warm.add_argument(
        "--engine",
        choices=("numba", "numpy", "both"),
        default="numba",
        help="the compiled loop (default), the stages the interpreted loop calls, or both",
    )
    warm.add_argument(
        "--prune",
        action="store_true",
        help="also delete the compile caches of every other formnav source version",
    )
    warm.add_argument(
        "--scheduler",
        metavar="tcp://HOST:PORT",
        help="warm up every worker of this Dask cluster, one after the other",
    )
    warm.add_argument("-q", "--quiet", action="store_true", help="no summary line")

    sw = sub.add_parser(
        "sweep",
        help="run a sweep file into a Parquet table (resumable), or `sweep report DIR`",
        description="`formnav sweep SWEEP.yaml -o DIR` runs every run of the sweep file's "
        "space that DIR does not hold yet; `formnav sweep report DIR` draws DIR's table.",
    )
    sw.add_argument("target", metavar="SWEEP.yaml|report", help="a sweep file, or `report`")
    sw.add_argument("folder", nargs="?", type=Path, metavar="DIR", help="with report: the folder")
    sw.add_argument(
        "-o",
        "--out",
        type=Path,
        help="sweep folder (default out/sweeps/<name>/; report: DIR/report)",
    )
    sw.add_argument(
        "--scheduler", metavar="tcp://HOST:PORT", help="run on this Dask cluster (its workers)"
    )
    sw.add_argument(
        "--workers",
        type=_positive_int,
        metavar="N",
        help="run on a local Dask cluster of N workers",
    )
    sw.add_argument(
        "--keep-logs",
        choices=("none", "failed", "all"),
        default="none",
        help="full run folders under DIR/logs/ for no run (default), those not successful, all",
    )
    sw.add_argument(
        "--chunk", type=_positive_int, metavar="N", help="runs per batch (the file's chunk)"
    )
    sw.add_argument(
        "--metrics",
        type=lambda t: tuple(w.strip() for w in t.split(",") if w.strip()),
        metavar="NAME[,NAME…]",
        help="report: the metric columns to draw (default a few margins and errors)",
    )
    sw.add_argument("-q", "--quiet", action="store_true", help="no progress bar or summary")

    base = sub.add_parser(
        "baselines",
        help="compare the paper's method with navground's ORCA and HL, each with the CBF filter",
        description="Run every compared controller on the same draws of a suite level into "
        "DIR (one Parquet table per controller; a stopped comparison resumes) and write the "
        "side-by-side table as Markdown. Needs formnav[baselines,sweep]. See docs/baselines.md.",
    )
    base.add_argument("-o", "--out", type=Path, required=True, metavar="DIR", help="results folder")
    base.add_argument(
        "--sweep", default="suite-1", metavar="SWEEP", help="the suite level (default suite-1)"
    )
    base.add_argument(
        "--samples",
        type=_positive_int,
        default=1000,
        metavar="N",
        help="draws (runs) per controller",
    )
    base.add_argument(
        "--only",
        type=lambda t: tuple(w.strip() for w in t.split(",") if w.strip()),
        metavar="NAME[,NAME…]",
        help=f"controllers to run (default all: {', '.join(COMPARED)})",
    )
    base.add_argument(
        "--workers", type=_positive_int, default=2, metavar="N", help="worker processes (2)"
    )
    base.add_argument(
        "--markdown", type=Path, metavar="FILE", help="the table's Markdown file (DIR/baselines.md)"
    )
    base.add_argument("-q", "--quiet", action="store_true", help="no progress bar or table")

    ros = sub.add_parser(
        "export-ros",
        help="write a run directory's log as a ROS 2 bag (MCAP), needs formnav[ros]",
        description="Write one batch member of RUN_DIR/log.npz as a rosbag2 folder in MCAP "
        "storage (odometry, targets, tf, LIDAR scans, markers; simulated time from 0 s: play "
        "it with use_sim_time). See docs/interop.md.",
    )
    ros.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="written by `formnav run`")
    ros.add_argument(
        "-o", "--out", type=Path, required=True, metavar="BAG_DIR", help="bag folder to write"
    )
    ros.add_argument(
        "--batch-index", type=int, default=0, metavar="B", help="batch member to export (0)"
    )
    ros.add_argument(
        "--rate",
        type=_rate,
        default=ROS_RATE_HZ,
        metavar="HZ|all",
        help=f"export rate: the logged samples nearest to HZ (default {ROS_RATE_HZ:g}), or "
        "`all` for every logged sample",
    )
    ros.add_argument("-q", "--quiet", action="store_true", help="no progress bar or summary")
    return parser


def _rate(text: str) -> float | None:
    """``--rate``: a positive number of Hz, or ``all`` (every logged sample: ``None``)."""
    if text.strip().lower() == "all":
        return None
    return _positive_float(text)


#: ``run --animate`` and ``animate`` pick a speed so that playback lasts at most this long [s].
ANIMATION_TARGET_S = 40.0


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return value


def default_speed(duration: float) -> float:
    """Playback speed ``max(1, duration / 40)``: real time, or at most about 40 s of playback."""
    return max(1.0, duration / ANIMATION_TARGET_S)


class RunDirError(ValueError):
    """A path given as a run directory is not one (or has no saved log)."""


class Interrupted(Exception):
    """Ctrl-C or SIGTERM: ``args = (message, exit status)``."""


class _Terminated(Exception):
    """Raised by the SIGTERM handler (so that cleanup runs as for Ctrl-C)."""


@contextmanager
def _terminate_as_exception() -> Iterator[None]:
    """Turn SIGTERM into :class:`_Terminated` while the command runs (main thread only)."""

    def handler(signum: int, frame: object) -> None:
        raise _Terminated

    try:
        previous = signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread: leave the signal alone
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _interrupted(exc: BaseException, doing: str, result: str) -> Interrupted:
    name, status = ("SIGTERM", 143) if isinstance(exc, _Terminated) else ("Ctrl-C", 130)
    return Interrupted(f"interrupted ({name}) {doing}; {result}", status)


def _summary(metrics: dict[str, Any], out_dir: Path, stream: TextIO) -> None:
    print(summary_table(metrics), file=stream)
    print(f"outputs in {out_dir}/", file=stream)


#: What ``run --fail-on`` accepts: the failed outcomes, ``r_int`` and ``failure`` (all four).
FAIL_ON = ("collision", "deadlock", "timeout", "non_finite", "r_int", "failure")


def _fail_on(text: str) -> tuple[str, ...]:
    items = tuple(w.strip() for w in text.split(",") if w.strip())
    bad = [w for w in items if w not in FAIL_ON]
    if bad or not items:
        raise argparse.ArgumentTypeError(
            f"unknown {', '.join(map(repr, bad)) or 'empty list'}; use a comma-separated "
            f"list of {', '.join(FAIL_ON)}"
        )
    if "failure" in items:
        items = tuple(dict.fromkeys([*items, "collision", "deadlock", "timeout", "non_finite"]))
    return tuple(w for w in items if w != "failure")


def _failed(outcome: dict[str, Any], fail_on: Sequence[str]) -> list[str]:
    """The items of ``--fail-on`` that the run's outcome shows."""
    hits = [outcome["outcome"]] if outcome["outcome"] in fail_on else []
    margin = outcome.get("min_pair_margin_to_r_int_m")
    if "r_int" in fail_on and margin is not None and margin < 0.0:
        hits.append("r_int")
    return hits


def _cmd_run(args: argparse.Namespace, argv: Sequence[str]) -> int:
    overrides = list(args.overrides)
    if args.seed is not None:
        overrides.append(f"seed={args.seed}")
    cfg = load_scenario(args.scenario, overrides)
    _print_warnings(cfg)
    out_dir = args.out if args.out is not None else Path("out") / cfg.name
    # refuse an unsafe or unwritable directory before the run, not after it
    out_dir = check_writable(out_dir)
    if args.trajectory != "csv":
        _need_pyarrow()
    spill = open_spill(out_dir)  # the log lives in memory-mapped files while the run lasts
    try:
        metrics = _simulate_and_write(args, argv, cfg, out_dir, spill)
    finally:
        shutil.rmtree(spill, ignore_errors=True)
    if not args.quiet:
        _summary(metrics, out_dir, sys.stdout)
    hits = _failed(metrics["outcome"], args.fail_on)
    if hits:
        print(
            f"formnav: --fail-on {','.join(args.fail_on)}: the run shows {', '.join(hits)} "
            f"(outcome: {metrics['outcome']['outcome']}; details in {out_dir}/metrics.json)",
            file=sys.stderr,
        )
        return 3
    return 0


def _simulate_and_write(
    args: argparse.Namespace,
    argv: Sequence[str],
    cfg: ScenarioConfig,
    out_dir: Path,
    spill: Path,
) -> dict[str, Any]:
    baseline = args.controller != "paper" or args.cbf
    info = {"controller": args.controller, "cbf_filter": bool(args.cbf)} if baseline else None
    try:
        if baseline:
            log = _run_baseline(args, cfg)
        else:
            log = simulate(cfg, progress=not args.quiet, engine=args.engine, spill=spill)
    except (KeyboardInterrupt, _Terminated) as exc:
        raise _interrupted(
            exc, "during the simulation", f"nothing was written and '{out_dir}' is as it was"
        ) from None

    def animation(folder: Path) -> None:
        from formnav.viz.animate import animate

        animate(
            log,
            folder / ANIMATION_NAME,
            speed=default_speed(cfg.time.duration),
            progress=not args.quiet,
        )

    def replay(folder: Path) -> None:
        from formnav.viz.replay import write_replay

        write_replay(log, folder / REPLAY_NAME)

    def extras(folder: Path) -> None:
        if args.replay:
            replay(folder)
        if args.animate:
            animation(folder)

    try:
        return write_run_dir(
            log,
            out_dir,
            figures=not args.no_figures,
            argv=["formnav", *argv],
            trajectory=args.trajectory,
            extra=extras if args.animate or args.replay else None,
            info=info,
        )
    except (KeyboardInterrupt, _Terminated) as exc:
        raise _interrupted(
            exc,
            "while writing the outputs",
            f"the partial outputs were removed and '{out_dir}' is as it was",
        ) from None


def _run_baseline(args: argparse.Namespace, cfg: ScenarioConfig) -> RunLog:
    """The run under ``--controller`` / ``--cbf`` (:func:`formnav.baselines.run.run_baseline`)."""
    from tqdm import tqdm

    if args.engine == "numpy":
        raise EngineError(
            "--engine numpy: the baseline controllers run on the compiled loop; "
            "leave --engine out (or use numba)"
        )
    try:
        from formnav.baselines.run import run_baseline
        from formnav.baselines.settings import baseline_settings

        settings = baseline_settings(controller=args.controller, cbf=args.cbf)
        with tqdm(
            total=cfg.time.steps, disable=args.quiet, desc=f"{cfg.name} ({settings.label})",
            unit="step", unit_scale=True, leave=False,
        ) as bar:  # fmt: skip

            def tick(k: int, steps: int) -> None:
                bar.n = k
                bar.refresh()

            log, _ = run_baseline([cfg], settings, keep="log", tick=tick)
    except ModuleNotFoundError as exc:
        raise EngineError(f"{exc.args[0]}; pip install 'formnav[baselines]'") from None
    return log


def _need_pyarrow() -> None:
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        raise OutputError(
            "--trajectory parquet needs pyarrow: pip install 'formnav[tables]', or use "
            "--trajectory csv"
        ) from None


def _load_run_dir(run_dir: Path) -> RunLog:
    hint = f"write one with `formnav run SCENARIO -o {run_dir}`"
    if not run_dir.is_dir():
        what = "is not a directory" if run_dir.exists() else "does not exist"
        raise RunDirError(f"run directory '{run_dir}' {what}; {hint}")
    if not (run_dir / "run.json").is_file():
        raise RunDirError(
            f"'{run_dir}' is not a formnav run directory (no run.json, or the run did not "
            f"finish); {hint}"
        )
    if not (run_dir / LOG_NAME).is_file():
        raise RunDirError(
            f"run directory '{run_dir}' has no {LOG_NAME} (written by an older formnav?); "
            f"re-run it: {hint}"
        )
    return RunLog.load(run_dir / LOG_NAME)


def _load_member(run_dir: Path, b: int) -> RunLog:
    """:func:`_load_run_dir`, refusing a ``--batch-index`` the log does not have."""
    log = _load_run_dir(run_dir)
    b_size = log.shape[1]
    if not 0 <= b < b_size:
        raise RunDirError(f"--batch-index {b} is out of range: the log has {b_size} member(s)")
    return log


def _cmd_animate(args: argparse.Namespace) -> int:
    from formnav.viz.animate import SUPPORTED_SUFFIXES, animate

    out = args.out if args.out is not None else args.run_dir / ANIMATION_NAME
    if out.suffix.lower() not in SUPPORTED_SUFFIXES:
        raise RunDirError(
            f"cannot write '{out}': use a file name ending in {' or '.join(SUPPORTED_SUFFIXES)}"
        )
    log = _load_member(args.run_dir, args.batch_index)
    if not out.parent.is_dir():
        raise OutputError(f"cannot write '{out}': directory '{out.parent}' does not exist")
    if args.lidar_rays and log.scans is None:
        raise RunDirError(
            f"--lidar-rays: the run log in '{args.run_dir}' stores no LIDAR scans; re-run it "
            "with lidar.log_period > 0 (the default is 0.25 s), or animate without --lidar-rays"
        )
    speed = args.speed
    if speed is None:
        speed = default_speed(float(log.final.t) - float(log.t[0]))
    frames = animate(
        log,
        out,
        b=args.batch_index,
        fps=args.fps,
        speed=speed,
        lidar_rays=args.lidar_rays,
        progress=not args.quiet,
    )
    if not args.quiet:
        print(
            f"{out}: {frames} frames at {args.fps} fps ({frames / args.fps:.1f} s, "
            f"{speed:g}× real time)"
        )
    return 0


def _cmd_export_ros(args: argparse.Namespace) -> int:
    from formnav.results.rosbag import export_ros, require_rosbags

    require_rosbags()  # OutputError: pip install 'formnav[ros]'
    log = _load_member(args.run_dir, args.batch_index)
    try:
        bag = export_ros(
            log, args.out, args.batch_index, rate_hz=args.rate, progress=not args.quiet
        )
    except (KeyboardInterrupt, _Terminated) as exc:
        raise _interrupted(
            exc,
            "while writing the bag",
            f"the partial bag was removed and '{args.out}' is as it was",
        ) from None
    if not args.quiet:
        print(
            f"{bag.path}: {len(bag.topics)} topics, {bag.messages} messages, "
            f"{bag.duration_s:.2f} s of simulated time (use_sim_time)"
        )
    return 0


def _cmd_replay(args: argparse.Namespace) -> int:
    from formnav.viz.replay import DEFAULT_RATE_HZ, write_replay

    out = args.out if args.out is not None else args.run_dir / REPLAY_NAME
    if out.suffix.lower() not in (".html", ".htm"):
        raise RunDirError(f"cannot write '{out}': use a file name ending in .html")
    if args.every_sample and args.rate is not None:
        raise RunDirError("--rate and --every-sample exclude each other; give one of them")
    log = _load_member(args.run_dir, args.batch_index)
    if not out.parent.is_dir():
        raise OutputError(f"cannot write '{out}': directory '{out.parent}' does not exist")
    rate = None if args.every_sample else (args.rate or DEFAULT_RATE_HZ)
    path = write_replay(log, out, b=args.batch_index, rate_hz=rate)
    if not args.quiet:
        size = path.stat().st_size
        print(f"{path}: {size / 1e6:.2f} MB; open it in a browser (no server needed)")
    return 0


def _cmd_warmup(args: argparse.Namespace) -> int:
    from formnav.sim.run import warmup

    engines = ("numba", "numpy") if args.engine == "both" else (args.engine,)
    if not args.quiet:
        print("formnav: compiling the engine (a minute or two the first time)…", file=sys.stderr)
    if args.scheduler is None:
        done = {"this process": warmup(engines)}
    else:
        done = _warmup_cluster(args.scheduler, engines)
    if not args.quiet:
        for where, report in done.items():
            what = "compiled" if report.compiled else "already compiled; loaded"
            print(f"{where}: engine {what} in {report.seconds:.1f} s; cache: {report.cache}")
    if args.prune:
        from formnav._jit import prune_cache

        folders, freed = prune_cache()
        if not args.quiet:
            print(f"pruned {folders} cache folder(s) of other versions, {freed / 1e6:.1f} MB")
    return 0


def _warmup_cluster(scheduler: str, engines: tuple[str, ...]) -> dict[str, Any]:
    """:func:`formnav.warmup` on each worker of a Dask cluster, one after the other."""
    from formnav.sim.run import warmup
    from formnav.sweep import SweepError, open_client
    from formnav.sweep.runner import each_worker_in_turn

    try:
        with open_client(scheduler, None) as (client, _):
            return each_worker_in_turn(client, warmup, engines)
    except SweepError as exc:
        raise EngineError(str(exc)) from None


def _cmd_validate(args: argparse.Namespace) -> int:
    cfg = load_scenario(args.scenario, list(args.overrides))
    _print_warnings(cfg)
    sys.stdout.write(dump_scenario(cfg))
    return 0


def _print_warnings(cfg: ScenarioConfig) -> None:
    for warning in scenario_warnings(cfg):
        print(f"formnav: warning: {warning}", file=sys.stderr)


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
        with _terminate_as_exception():
            try:
                return _command(args, argv)
            except (KeyboardInterrupt, _Terminated) as exc:  # outside a run's own handling
                raise _interrupted(exc, f"during `formnav {args.command}`", "stopped") from None
    except Interrupted as exc:
        print(f"formnav: {exc.args[0]}", file=sys.stderr)
        return int(exc.args[1])
    except (ScenarioError, LogError, RunDirError, EngineError) as exc:
        print(f"formnav: {exc}", file=sys.stderr)
        return 2
    except OutputError as exc:
        print(f"formnav: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:  # an output file or directory that cannot be written
        if args.command not in ("animate", "replay"):
            raise
        what = "animation" if args.command == "animate" else "replay"
        print(f"formnav: cannot write the {what}: {exc}", file=sys.stderr)
        return 1


def _command(args: argparse.Namespace, argv: Sequence[str]) -> int:
    if args.command == "run":
        return _cmd_run(args, argv)
    if args.command == "animate":
        return _cmd_animate(args)
    if args.command == "replay":
        return _cmd_replay(args)
    if args.command == "warmup":
        return _cmd_warmup(args)
    if args.command == "validate":
        return _cmd_validate(args)
    if args.command == "sweep":
        return _cmd_sweep(args, argv)
    if args.command == "export-ros":
        return _cmd_export_ros(args)
    if args.command == "baselines":
        return _cmd_baselines(args, argv)
    return _cmd_scenarios()


def _cmd_sweep(args: argparse.Namespace, argv: Sequence[str]) -> int:
    from formnav.sweep import SweepError, sweep
    from formnav.sweep.report import DEFAULT_METRICS, summary_text, write_report

    try:
        if args.target == "report" and args.folder is not None:
            dest = write_report(args.folder, args.metrics or DEFAULT_METRICS, args.out)
            if not args.quiet:
                print(f"report in {dest}/ (report.md and PNG figures)")
            return 0
        if args.target == "report" and not Path("report").is_file():
            raise SweepError("sweep report: give the sweep folder, e.g. formnav sweep report DIR")
        if args.folder is not None:
            raise SweepError(f"unexpected argument '{args.folder}'; give the folder with -o")
        try:
            result = sweep(
                args.target, args.out, scheduler=args.scheduler, workers=args.workers,
                keep_logs=args.keep_logs, chunk=args.chunk, progress=not args.quiet,
                argv=["formnav", *argv],
            )  # fmt: skip
        except (KeyboardInterrupt, _Terminated) as exc:
            raise _interrupted(
                exc, "during the sweep", "every finished chunk is stored; rerun the same "
                "command to run only what is missing",
            ) from None  # fmt: skip
    except SweepError as exc:
        print(f"formnav: {exc}", file=sys.stderr)
        return 2
    if not args.quiet:
        manifest_cols = json.loads((result.out_dir / "sweep.json").read_text("utf-8"))["columns"]
        print(summary_text(result.out_dir, manifest_cols))
        print(
            f"{result.done_now} runs now, {result.done_before} stored before; "
            f"{result.wall_s:.1f} s; table in {result.out_dir}/runs.parquet"
        )
    return 0


def _cmd_baselines(args: argparse.Namespace, argv: Sequence[str]) -> int:
    from tqdm import tqdm

    from formnav.baselines.study import StudyError, run_comparison, write_markdown
    from formnav.sweep.spec import SweepError

    bars: dict[str, Any] = {}

    def progress(label: str, done: int, total: int) -> None:
        if args.quiet:
            return
        if label not in bars:
            bars[label] = tqdm(total=total, desc=label, unit="run", leave=True)
        bars[label].n = done
        bars[label].refresh()

    try:
        try:
            run_comparison(
                args.out, sweep=args.sweep, samples=args.samples,
                labels=args.only or tuple(COMPARED), workers=args.workers, progress=progress,
            )  # fmt: skip
        except (KeyboardInterrupt, _Terminated) as exc:
            raise _interrupted(
                exc, "during the comparison", "every finished controller is stored; rerun the "
                "same command to run only the others",
            ) from None  # fmt: skip
        finally:
            for bar in bars.values():
                bar.close()
        dest = write_markdown(args.out, args.markdown, command=["formnav", *argv])
    except (StudyError, SweepError) as exc:
        print(f"formnav: {exc}", file=sys.stderr)
        return 2
    except ModuleNotFoundError as exc:
        print(f"formnav: {exc}; pip install 'formnav[baselines,sweep]'", file=sys.stderr)
        return 2
    if not args.quiet:
        print(dest.read_text(encoding="utf-8"))
        print(f"table in {dest}; runs in {args.out}/*.parquet")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
