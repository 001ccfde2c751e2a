"""Outputs that survive interrupts, full disks, read-only folders and runs too big to log.

* Ctrl-C and SIGTERM through a subprocess during the simulation, and in-process while
  the outputs are written: one line on stderr, exit 130 / 143, the folder as it was;
* a folder left by a killed process (``UNFINISHED``) is replaced by the next run, and a
  replacement stopped half way is finished;
* a full disk (a small tmpfs when this machine can mount one, and a simulated write
  error) and a read-only folder: one line, exit 1, nothing half-written, checked before
  the simulation where it can be;
* a run log that cannot fit in memory is refused before the run, naming the way out;
* ``trajectory.parquet`` holds what ``trajectory.csv`` holds.
"""

from __future__ import annotations

import csv
import errno
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from tests.processes import default_sigint

from formnav import load_scenario, simulate
from formnav.cli import main
from formnav.results import io
from formnav.results.io import UNFINISHED_NAME, staging_dir
from formnav.sim import run as sim_run
from formnav.sim.run import EngineError

SHORT = ["run", "target-line", "--no-figures", "-q", "--set", "time.duration=5"]


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()
    }


def _no_leftovers(out: Path) -> None:
    siblings = [p.name for p in out.parent.iterdir() if p.name.startswith(f".{out.name}.")]
    assert siblings == []


@pytest.fixture
def finished(tmp_path: Path) -> tuple[Path, dict[str, bytes]]:
    """A finished run directory with a user's note in it, and its bytes."""
    out = tmp_path / "run"
    assert main([*SHORT, "-o", str(out)]) == 0
    (out / "notes.txt").write_text("mine\n")
    return out, _snapshot(out)


# ------------------------------------------------------------------ signals
@pytest.mark.parametrize(("sig", "status", "name"), [(signal.SIGINT, 130, "Ctrl-C"),
                                                     (signal.SIGTERM, 143, "SIGTERM")])  # fmt: skip
def test_signal_during_the_simulation_leaves_the_folder_as_it_was(
    finished: tuple[Path, dict[str, bytes]], sig: int, status: int, name: str
) -> None:
    out, before = finished
    # a LIDAR scan every step keeps the simulation itself busy for about a minute: the
    # oracle run simulates 10,000 s in about a second, and on a loaded machine the signal
    # could come after it (CI, once)
    cmd = [sys.executable, "-m", "formnav.cli", "run", "paper", "-o", str(out), "--no-figures",
           "--set", "time.duration=10000", "--set", "perception.mode=lidar",
           "--set", "lidar.scan_every=1"]  # fmt: skip
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=False,
                            preexec_fn=default_sigint)  # fmt: skip
    assert proc.stderr is not None
    seen = b""
    while b"step" not in seen:  # the progress bar: the simulation runs
        chunk = proc.stderr.read1(256)  # type: ignore[attr-defined]
        assert chunk, f"the run ended before it could be interrupted: {seen!r}"
        seen += chunk
    proc.send_signal(sig)
    err = (seen + proc.stderr.read()).decode(errors="replace")
    assert proc.wait(timeout=60) == status
    assert "Traceback" not in err
    assert f"formnav: interrupted ({name}) during the simulation" in err
    assert _snapshot(out) == before
    _no_leftovers(out)


@pytest.mark.parametrize("exc", [KeyboardInterrupt, "sigterm"])
def test_interrupt_while_writing_keeps_the_earlier_run_whole(
    finished: tuple[Path, dict[str, bytes]],
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    exc: object,
) -> None:
    """Interrupting a *rewrite* leaves the earlier run as it was, not a mix of two."""
    out, before = finished
    from formnav import cli

    def interrupt(*args: object, **kwargs: object) -> None:
        raise KeyboardInterrupt if exc is KeyboardInterrupt else cli._Terminated

    monkeypatch.setattr(io, "_atomic_write", interrupt)  # after the CSV, before metrics
    status = main([*SHORT, "--set", "time.duration=3", "-o", str(out)])
    assert status == (130 if exc is KeyboardInterrupt else 143)
    err = capsys.readouterr().err
    assert "while writing the outputs; the partial outputs were removed" in err
    assert len(err.strip().splitlines()) == 1
    assert _snapshot(out) == before
    _no_leftovers(out)


# ------------------------------------------------------------------ killed processes
def test_a_folder_left_by_a_killed_run_is_replaced(tmp_path: Path) -> None:
    out = tmp_path / "run"
    stage = staging_dir(out)
    (stage / "figures").mkdir(parents=True)
    (stage / UNFINISHED_NAME).write_text("stopped\n")
    (stage / "trajectory.csv").write_text("half")
    assert main([*SHORT, "-o", str(out)]) == 0
    assert (out / "run.json").is_file()
    assert not (out / UNFINISHED_NAME).exists()
    _no_leftovers(out)


def test_a_replacement_stopped_half_way_is_finished(
    finished: tuple[Path, dict[str, bytes]],
) -> None:
    """Killed between moving the earlier run aside and renaming the new one: it comes back."""
    out, before = finished
    aside = out.parent / f".{out.name}.formnav-old"
    os.replace(out, aside)
    assert main([*SHORT, "--set", "time.duration=3", "-o", str(out)]) == 0
    assert (out / "notes.txt").read_text() == "mine\n"  # the user's file carried over
    assert _snapshot(out)["run.json"] != before["run.json"]
    _no_leftovers(out)


def test_a_stranger_folder_under_the_staging_name_is_not_deleted(tmp_path: Path) -> None:
    out = tmp_path / "run"
    stage = staging_dir(out)
    stage.mkdir()
    (stage / "precious.txt").write_text("keep")
    assert main([*SHORT, "-o", str(out)]) == 1
    assert (stage / "precious.txt").read_text() == "keep"


# ------------------------------------------------------------------ full disk, read-only
def test_a_write_error_keeps_the_earlier_run(
    finished: tuple[Path, dict[str, bytes]],
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    out, before = finished

    def full(*args: object, **kwargs: object) -> None:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(np, "savez_compressed", full)
    assert main([*SHORT, "-o", str(out)]) == 1
    err = capsys.readouterr().err
    assert "No space left on device" in err
    assert "is as it was; free some space" in err
    assert "Traceback" not in err
    assert _snapshot(out) == before
    _no_leftovers(out)


def _mount_tmpfs(where: Path, options: str) -> bool:
    where.mkdir(parents=True, exist_ok=True)
    proc = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(where)],
        capture_output=True,
        check=False,
    )
    if proc.returncode != 0:
        print(f"cannot mount a tmpfs here ({proc.stderr.decode().strip()})")
    return proc.returncode == 0


@pytest.fixture(params=["256k", "2m"])
def small_disk(request: pytest.FixtureRequest) -> Iterator[tuple[Path, str]]:
    """A small file system (a real full disk), where this machine lets us mount one.

    256 kB cannot hold the run's log (refused before the run); 2 MB holds the log but
    not the outputs (the writing fails).
    """
    where = Path(tempfile.mkdtemp(prefix="formnav-small-"))
    if not _mount_tmpfs(where, f"size={request.param}"):
        where.rmdir()
        pytest.skip("mounting a tmpfs needs root and CAP_SYS_ADMIN; the simulated error runs")
    yield where, str(request.param)
    subprocess.run(["umount", str(where)], check=False)
    where.rmdir()


def test_a_full_disk_is_one_line_and_leaves_nothing(
    small_disk: tuple[Path, str], capsys: pytest.CaptureFixture[str]
) -> None:
    disk, size = small_disk
    out = disk / "run"
    status = main(["run", "target-line", "-q", "--set", "time.duration=60", "-o", str(out)])
    err = capsys.readouterr().err
    if size == "256k":  # the log itself cannot fit: refused before the run
        assert status == 2
        assert "on disk" in err
    else:
        assert status == 1
        assert "No space left on device" in err
    assert len(err.strip().splitlines()) == 1
    assert list(disk.iterdir()) == []


def test_a_read_only_folder_is_refused_before_the_simulation(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from formnav import cli

    def not_now(*args: object, **kwargs: object) -> None:
        raise AssertionError("simulated although the folder cannot be written")

    monkeypatch.setattr(cli, "simulate", not_now)
    where = Path(tempfile.mkdtemp(prefix="formnav-ro-"))
    try:
        if _mount_tmpfs(where, "size=64k,ro"):
            try:
                assert main([*SHORT, "-o", str(where / "run")]) == 1
            finally:
                subprocess.run(["umount", str(where)], check=False)
            assert "Read-only file system" in capsys.readouterr().err

        def read_only(*args: object, **kwargs: object) -> None:
            raise OSError(errno.EROFS, os.strerror(errno.EROFS))

        monkeypatch.setattr(tempfile, "mkstemp", read_only)  # the same, simulated
        assert main([*SHORT, "-o", str(where / "run")]) == 1
        assert "cannot write to" in capsys.readouterr().err
    finally:
        where.rmdir()


# ------------------------------------------------------------------ memory
def test_a_log_that_cannot_fit_is_refused_before_the_run(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(sim_run, "available_memory", lambda: 100 * 2**20)  # 100 MiB
    cfg = load_scenario("paper", ["time.duration=1000"])  # 100k steps × 3 vehicles, scans
    with pytest.raises(EngineError, match=r"time\.log_every=(\d+) or more") as info:
        simulate(cfg)
    assert "MiB of memory available" in str(info.value)
    assert "lidar.log_period" in str(info.value)
    assert simulate(cfg, keep="none").final.k == cfg.time.steps  # no log: it runs
    suggested = re.search(r"time\.log_every=(\d+)", str(info.value))
    assert suggested is not None
    fits = load_scenario("paper", ["time.duration=1000", f"time.log_every={suggested[1]}"])
    assert simulate(fits, keep="log").t.size > 0  # the way out works
    spilled = simulate(cfg, spill=tmp_path)  # memory-mapped files: no memory limit
    every = int(suggested[1])
    np.testing.assert_array_equal(spilled["x"][::every], simulate(fits)["x"])
    assert _mapped(spilled["x"])


def _mapped(arr: np.ndarray) -> bool:
    """Whether ``arr`` is a view of a memory-mapped file."""
    while arr is not None:
        if isinstance(arr, np.memmap):
            return True
        arr = arr.base  # type: ignore[assignment]
    return False


def test_the_cli_keeps_its_log_in_memory_mapped_files(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Memory does not grow with the run's length; the disk is checked instead."""
    from formnav import cli

    seen = []

    def spy(*args: object, **kwargs: object) -> object:
        log = simulate(*args, **kwargs)  # type: ignore[arg-type]
        seen.append((log, kwargs["spill"]))
        return log

    monkeypatch.setattr(cli, "simulate", spy)
    out = tmp_path / "run"
    assert main([*SHORT, "-o", str(out)]) == 0
    ((log, spill),) = seen
    assert _mapped(log["x"])
    assert not Path(spill).exists()  # removed when the run ended
    _no_leftovers(out)
    np.testing.assert_array_equal(log["x"], simulate(load_scenario(
        "target-line", ["time.duration=5"]))["x"])  # fmt: skip
    monkeypatch.setattr(sim_run.shutil, "disk_usage", lambda p: shutil._ntuple_diskusage(
        10**9, 10**9 - 1000, 1000))  # fmt: skip
    assert main([*SHORT, "-o", str(out)]) == 2
    assert "on disk" in capsys.readouterr().err
    _no_leftovers(out)


def test_figures_of_a_long_log_are_drawn_from_views() -> None:
    log = simulate(load_scenario("target-line", ["time.duration=3"]))
    thin = log.every(7)
    assert thin.t.size == -(-log.t.size // 7)
    assert np.shares_memory(thin["x"], log["x"])
    np.testing.assert_array_equal(thin["x"], log["x"][::7])
    assert log.every(1) is log


# ------------------------------------------------------------------ parquet
def test_trajectory_parquet_holds_what_the_csv_holds(tmp_path: Path) -> None:
    pq = pytest.importorskip("pyarrow.parquet", reason="pyarrow is the 'tables' extra")
    out = tmp_path / "run"
    args = [
        "run", "paper", "-q", "--no-figures", "--set", "time.duration=4", "--trajectory", "both"
    ]  # fmt: skip
    assert main([*args, "-o", str(out)]) == 0
    table = pq.read_table(out / "trajectory.parquet").to_pylist()
    with (out / "trajectory.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(table) == len(rows) == 400 * 3
    for got, want in zip(table[::97], rows[::97], strict=True):
        assert got["vehicle"] == want["vehicle"]
        assert got["mode"] == want["mode"]
        assert got["formation"] == want["formation"]
        assert got["stopped"] == bool(int(want["stopped"]))
        for name in ("x", "y", "theta", "v", "gamma", "d", "psi", "h", "l"):
            assert got[name] == float(want[name])
        assert got["t"] == pytest.approx(float(want["t"]), abs=5e-6)
    assert main([*args[:-2], "-o", str(out)]) == 0  # csv only: the parquet of before goes
    assert not (out / "trajectory.parquet").exists()
