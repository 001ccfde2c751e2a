"""`formnav sweep`: sweep files, seeds, the Parquet table, Dask, resume, reports."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import formnav
from formnav.cli import main
from formnav.results.metrics import run_metrics

pa = pytest.importorskip("pyarrow", reason="the sweep extra (pyarrow) is not installed")
pd = pytest.importorskip("pandas", reason="the sweep extra (pandas) is not installed")

from tests.processes import default_sigint  # noqa: E402

from formnav.sweep import SweepError, load_sweep, load_table, resolve_runs, sweep  # noqa: E402
from formnav.sweep.runner import chunks, run_sweep  # noqa: E402
from formnav.sweep.spec import run_seed  # noqa: E402
from formnav.sweep.table import metric_rows  # noqa: E402

#: Columns that describe where and how fast a run ran, not what it did.
WHERE = ["wall_time_s", "chunk_runs", "host"]


def _write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


HUGE = """\
scenario: paper
seeds: 1001
space: {samples: 1000, random: {control.gains.kd: {uniform: [1, 2]}}}
"""

SMALL = """\
scenario: target-static
set: {time.duration: 12}
seed: 5
seeds: 2
chunk: 3
space:
  grid:
    fleet.leader.target.x: [5.0, 9.0]
  samples: 2
  random:
    fleet.leader.start.theta_deg: {uniform: [2.0, 8.0]}
"""


@pytest.fixture
def small(tmp_path: Path) -> Path:
    return _write(tmp_path / "small.yaml", SMALL)


# ------------------------------------------------------------------------- sweep files


def test_space_order_seeds_and_common_random_numbers(small: Path):
    spec, base, name = load_sweep(small)
    assert name == "small"
    assert spec.n_runs == 2 * 2 * 2
    runs = resolve_runs(spec, base)
    assert [r.index for r in runs] == list(range(8))
    assert spec.columns == ["fleet.leader.target.x", "fleet.leader.start.theta_deg"]
    # grid point outermost, then sample, then seed
    assert [r.values["fleet.leader.target.x"] for r in runs] == [5.0] * 4 + [9.0] * 4
    # every grid point runs on the same draws and seeds (common random numbers)
    first, second = runs[:4], runs[4:]
    assert [r.seed for r in first] == [r.seed for r in second]
    assert [r.values["fleet.leader.start.theta_deg"] for r in first] == [
        r.values["fleet.leader.start.theta_deg"] for r in second
    ]
    assert len({r.seed for r in first}) == 4
    assert len({r.run_id for r in runs}) == 8
    for r in runs:
        assert r.config.seed == r.seed
        theta = r.values["fleet.leader.start.theta_deg"]
        assert r.config.fleet.leader.start.theta == pytest.approx(np.radians(theta), abs=1e-15)
        assert 2.0 <= theta < 8.0
    # the seed derives from the sweep seed and the indices only
    assert runs[1].seed == run_seed(spec, 0, 1)
    again = resolve_runs(*load_sweep(small)[:2])
    assert [r.run_id for r in again] == [r.run_id for r in runs]


def test_samplers_draw_what_they_say(tmp_path: Path):
    path = _write(
        tmp_path / "s.yaml",
        """\
scenario: target-static
space:
  samples: 400
  random:
    control.gains.kd: {log_uniform: [0.1, 10.0]}
    control.gains.kx: {normal: [0.1, 0.01]}
    stop_rule.enabled: {choice: [true, false]}
    lidar.resolution_deg: {integers: [1, 3]}
""",
    )
    runs = resolve_runs(*load_sweep(path)[:2])
    kd = np.array([r.values["control.gains.kd"] for r in runs])
    kx = np.array([r.values["control.gains.kx"] for r in runs])
    assert kd.min() >= 0.1
    assert kd.max() < 10.0
    assert abs(np.median(np.log10(kd))) < 0.15  # log-uniform: half below 1
    assert abs(kx.mean() - 0.1) < 0.003
    assert 0.008 < kx.std() < 0.012
    assert {r.values["stop_rule.enabled"] for r in runs} == {True, False}
    assert {r.values["lidar.resolution_deg"] for r in runs} == {1, 2, 3}


@pytest.mark.parametrize(
    ("space", "expected"),
    [
        ("grid: {control.k1: [1, 2]}", "control.k1: unknown key"),
        ("grid: {seed: [1, 2]}", "grid.seed: 'seed' is set by the sweep"),
        ("grid: {control.gains.kd: []}", "grid.control.gains.kd: an empty list"),
        ("zip: {control.gains.kd: [1, 2], control.gains.kx: [1]}", "zip: every list"),
        ("random: {control.gains.kd: {gauss: [0, 1]}}", "space.random.control.gains.kd"),
        ("random: {control.gains.kd: {uniform: [1]}}", "space.random.control.gains.kd"),
        ("grid: {control.gains.kd: [-1.0]}", "control.gains.kd: Input should be greater"),
        ("grid: {control.gains.kd: [1.0, 1.0]}", "are the same scenario and seed"),
        ("grid: {control.gains.kd: [1.0]}\n  zip: {control.gains.kd: [2.0]}", "already swept"),
        ("sample: 3", "space.sample: unknown key"),
    ],
)
def test_bad_sweep_files_name_the_key(tmp_path: Path, space: str, expected: str):
    path = _write(tmp_path / "bad.yaml", f"scenario: target-static\nspace:\n  {space}\n")

    def attempt() -> None:
        spec, base, name = load_sweep(path)
        run_sweep(spec, base, name, tmp_path / "out", runs=resolve_runs(spec, base))

    with pytest.raises(SweepError) as info:
        attempt()
    assert expected in str(info.value)


def test_bad_sweep_file_tops(tmp_path: Path):
    with pytest.raises(SweepError, match="a sweep file is a mapping"):
        load_sweep(_write(tmp_path / "a.yaml", "- 1\n"))
    with pytest.raises(SweepError, match="scenario: Field required"):
        load_sweep(_write(tmp_path / "b.yaml", "space: {}\n"))
    with pytest.raises(SweepError, match=r"neither an existing file nor a packaged"):
        load_sweep(_write(tmp_path / "c.yaml", "scenario: no-such-scenario\n"))
    with pytest.raises(SweepError, match="more than 1,000,000"):
        load_sweep(_write(tmp_path / "d.yaml", HUGE))
    assert main(["sweep", str(tmp_path / "a.yaml"), "-q"]) == 2


def test_scenario_beside_the_sweep_file(tmp_path: Path):
    (tmp_path / "mine.yaml").write_text(
        (Path(formnav.__file__).parent / "scenarios" / "target-static.yaml").read_text()
    )
    path = _write(tmp_path / "s.yaml", "scenario: mine.yaml\nspace: {grid: {seed_x: []}}\n")
    with pytest.raises(SweepError, match=r"grid\.seed_x: an empty list"):
        load_sweep(path)
    path = _write(tmp_path / "s.yaml", "scenario: mine.yaml\n")
    spec, base, _ = load_sweep(path)
    assert base["name"] == "target-static"
    assert spec.n_runs == 1


# ------------------------------------------------------------------------- the table


def test_rows_hold_the_run_metrics(small: Path, tmp_path: Path):
    result = sweep(small, tmp_path / "out")
    assert result.complete
    assert result.done_now == 8
    table = load_table(tmp_path / "out").to_pandas()
    assert len(table) == 8  # one vehicle per run
    assert sorted(table["run"]) == list(range(8))
    assert not (tmp_path / "out" / "parts").exists() or not any(
        (tmp_path / "out" / "parts").iterdir()
    )
    spec, base, _ = load_sweep(small)
    runs = resolve_runs(spec, base)
    log = formnav.simulate_batch([r.config for r in runs], keep="none")
    for r in runs:
        row = table[table["run"] == r.index].iloc[0]
        metrics = run_metrics(log, r.index)
        assert row["run_id"] == r.run_id
        assert row["seed"] == r.seed
        assert row["fleet.leader.target.x"] == r.values["fleet.leader.target.x"]
        assert row["outcome"] == metrics["outcome"]["outcome"]
        assert row["max_d_m"] == metrics["vehicles"]["L"]["max_d_m"]
        assert row["distance_travelled_m"] == metrics["vehicles"]["L"]["distance_travelled_m"]
        assert row["formnav_version"] == formnav.__version__
    # target x = 5 arrives within 12 s, x = 9 does not: the table shows both
    by_x = table.groupby("fleet.leader.target.x")["outcome"].agg(set)
    assert by_x[5.0] == {"success"}
    assert by_x[9.0] == {"timeout"}
    manifest = json.loads((tmp_path / "out" / "sweep.json").read_text())
    assert manifest["status"] == "complete"
    assert manifest["runs"] == 8
    assert manifest["sweep"]["space"]["grid"] == {"fleet.leader.target.x": [5.0, 9.0]}


def test_metric_rows_per_vehicle():
    cfg = formnav.load_scenario("avoid-formation", ["time.duration=6"])
    metrics = formnav.batch_metrics([cfg])[0]
    rows = metric_rows(metrics, cfg.vehicle_ids)
    assert [r["vehicle"] for r in rows] == ["L", "F1", "F2"]
    assert [r["role"] for r in rows] == ["leader", "follower", "follower"]
    for row in rows:
        vid = row["vehicle"]
        assert row["r_int_m"] == metrics["r_int_m"][vid]
        assert row["settled"] == metrics["outcome"]["settled"][vid]
        assert row["final_d_m"] == metrics["vehicles"][vid]["final_d_m"]
        assert row["d_at_5s_m"] == metrics["vehicles"][vid]["d_at_s"]["5"]
        assert row["outcome"] == metrics["outcome"]["outcome"]
        near = [d for pair, d in metrics["min_distance_m"].items() if vid in pair.split("-")]
        assert row["min_distance_to_other_m"] == min(near)


def test_structures_are_batched_apart(tmp_path: Path):
    path = _write(
        tmp_path / "s.yaml",
        """\
scenario: formation-straight
set: {time.duration: 4}
chunk: 8
space:
  variants:
    triangle: {}
    pair:
      fleet.followers.vehicles: [{id: F1, r_int: 2.2}]
      formation.shapes:
        F: {kind: explicit, nodes: [[-4.0, -2.0]]}
        Fn: {kind: explicit, nodes: [[-3.0, 0.0]]}
  grid:
    formation.sfr.k_r: [0.1, 0.4]
""",
    )
    spec, base, name = load_sweep(path)
    runs = resolve_runs(spec, base)
    groups = chunks(runs, spec.chunk)
    assert sorted(len(g) for g in groups) == [2, 2]
    assert {len({r.config.n_vehicles for r in g}) for g in groups} == {1}
    run_sweep(spec, base, name, tmp_path / "out", runs=runs)
    table = load_table(tmp_path / "out").to_pandas()
    assert table.groupby("run").size().tolist() == [3, 3, 2, 2]
    assert table.groupby("variant")["vehicles_count"].first().to_dict() == {
        "pair": 2,
        "triangle": 3,
    }
    for r in runs:  # each as run alone
        alone = formnav.batch_metrics([r.config])[0]
        row = table[(table["run"] == r.index) & (table["vehicle_index"] == 1)].iloc[0]
        assert row["final_d_m"] == alone["vehicles"]["F1"]["final_d_m"]


# ------------------------------------------------------------------------- folders, resume


def test_folder_safety(small: Path, tmp_path: Path):
    stranger = tmp_path / "mine"
    stranger.mkdir()
    (stranger / "notes.txt").write_text("keep me")
    with pytest.raises(SweepError, match="not a formnav sweep folder"):
        sweep(small, stranger)
    assert (stranger / "notes.txt").read_text() == "keep me"
    sweep(small, tmp_path / "out")
    other = _write(tmp_path / "other.yaml", SMALL.replace("seed: 5", "seed: 6"))
    with pytest.raises(SweepError, match="holds the runs of another sweep"):
        sweep(other, tmp_path / "out")
    # the same sweep again: nothing to do, the table as it was
    before = load_table(tmp_path / "out")
    result = sweep(small, tmp_path / "out", chunk=1)  # a chunk size changes no result
    assert result.done_now == 0
    assert result.done_before == 8
    assert load_table(tmp_path / "out").equals(before)


def _cli(*args: str) -> list[str]:
    script = Path(sys.executable).with_name("formnav")
    return [str(script)] if script.is_file() else [sys.executable, "-m", "formnav.cli"]


def _wait_for_parts(folder: Path, proc: subprocess.Popen[str], n: int) -> None:
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline:
        parts = list((folder / "parts").glob("*.parquet")) if (folder / "parts").is_dir() else []
        if len(parts) >= n:
            return
        if proc.poll() is not None:
            pytest.fail(f"the sweep ended before it was stopped: {proc.communicate()}")
        time.sleep(0.05)
    pytest.fail("no chunk was stored within 300 s")


@pytest.mark.parametrize("how", ["kill", "interrupt"])
def test_stopped_sweep_resumes_with_every_run_once(tmp_path: Path, how: str):
    path = _write(
        tmp_path / "s.yaml",
        SMALL.replace("chunk: 3", "chunk: 1")
        .replace("seeds: 2", "seeds: 6")
        .replace("time.duration: 12", "time.duration: 30"),
    )
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [*_cli(), "sweep", str(path), "-o", str(out), "-q"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=default_sigint,
    )  # fmt: skip
    _wait_for_parts(out, proc, 2)
    proc.send_signal(signal.SIGKILL if how == "kill" else signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    if how == "interrupt":
        assert proc.returncode == 130
        assert "Traceback" not in err
        assert "rerun the same command" in err
    stored = {p.name for p in (out / "parts").glob("*.parquet")}
    assert 2 <= len(stored) < 24
    manifest = json.loads((out / "sweep.json").read_text())
    assert manifest["status"] == "running"
    assert main(["sweep", str(path), "-o", str(out), "-q"]) == 0
    table = load_table(out).to_pandas()
    spec, base, _ = load_sweep(path)
    ids = [r.run_id for r in resolve_runs(spec, base)]
    assert sorted(table["run_id"]) == sorted(ids)  # every run, exactly once
    assert table["run"].tolist() == list(range(24))
    assert json.loads((out / "sweep.json").read_text())["status"] == "complete"
    assert not list((out / "parts").glob(".*")), "a chunk being written when killed is removed"


def test_keep_failed_logs_reproduce_the_row(small: Path, tmp_path: Path):
    result = sweep(small, tmp_path / "out", keep_logs="failed")
    table = load_table(tmp_path / "out").to_pandas()
    failed = table[table["outcome"] != "success"]
    assert len(failed) == 4  # target x = 9: timeouts
    kept = sorted(p.name for p in (tmp_path / "out" / "logs").iterdir())
    assert kept == sorted(failed["run_id"])
    for _, row in failed.iterrows():
        folder = tmp_path / "out" / "logs" / row["run_id"]
        metrics = json.loads((folder / "metrics.json").read_text())
        assert metrics["outcome"]["outcome"] == row["outcome"]
        assert metrics["vehicles"]["L"]["final_d_m"] == row["final_d_m"]
        log = formnav.RunLog.load(folder / "log.npz")
        assert log.shape[1] == 1
        assert log.configs[0].seed == row["seed"]
    assert result.outcomes == {"success": 4, "timeout": 4}


# ------------------------------------------------------------------------- Dask


def test_local_cluster_gives_the_same_table(small: Path, tmp_path: Path):
    pytest.importorskip("distributed", reason="the sweep extra (dask.distributed) is missing")
    sweep(small, tmp_path / "here")
    sweep(small, tmp_path / "dask", workers=2, chunk=2)
    here = load_table(tmp_path / "here").to_pandas().drop(columns=WHERE)
    there = load_table(tmp_path / "dask").to_pandas().drop(columns=WHERE)
    pd.testing.assert_frame_equal(here, there)


# ------------------------------------------------------------------------- report


def test_report_draws_the_table(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    path = _write(
        tmp_path / "r.yaml",
        SMALL.replace("samples: 2", "samples: 3").replace("seeds: 2", "seeds: 1"),
    )
    assert main(["sweep", str(path), "-o", str(tmp_path / "out")]) == 0
    printed = capsys.readouterr().out
    assert "6 runs: success 3, timeout 3" in printed
    assert "| 5 | 0.0 | 0.0 | 0.0 | 100.0 | 0.0 | 3 |" in printed
    assert main(["sweep", "report", str(tmp_path / "out")]) == 0
    report = tmp_path / "out" / "report"
    text = (report / "report.md").read_text()
    assert "| success | 3 | 50.0 |" in text
    assert "fleet.leader.target.x" in text
    pngs = (
        "outcomes_by_fleet_leader_target_x.png",
        "metrics_by_fleet_leader_start_theta_deg.png",
        "success_fleet_leader_target_x_fleet_leader_start_theta_deg.png",
    )
    for png in pngs:
        assert (report / png).stat().st_size > 5_000
    assert main(["sweep", "report", str(tmp_path / "out"), "--metrics", "nope_m"]) == 2
    assert "no column 'nope_m'" in capsys.readouterr().err
    assert main(["sweep", "report", str(tmp_path)]) == 2
    assert "not a sweep folder" in capsys.readouterr().err
    assert main(["sweep", "report"]) == 2
    assert "give the sweep folder" in capsys.readouterr().err
    assert main(["sweep", str(path), "extra"]) == 2
    assert "unexpected argument 'extra'" in capsys.readouterr().err
    assert os.path.isdir(report)


def test_a_worker_dying_mid_sweep_costs_only_its_chunk(small: Path, tmp_path: Path):
    pytest.importorskip("distributed", reason="the sweep extra (dask.distributed) is missing")
    from formnav.sweep import open_client

    spec, base, name = load_sweep(small)
    spec = spec.model_copy(update={"chunk": 1})
    runs = resolve_runs(spec, base)
    killed: list[str] = []
    with open_client(None, 2) as (client, threads):

        def kill_one(done: int, total: int) -> None:
            if killed:
                return
            worker = sorted(client.scheduler_info()["workers"])[0]
            killed.append(worker)
            with contextlib.suppress(Exception):  # the call dies with the worker
                client.run(os._exit, 1, workers=[worker], wait=False)

        result = run_sweep(
            spec, base, name, tmp_path / "out", runs=runs, client=client, threads=threads,
            on_chunk=kill_one,
        )  # fmt: skip
    assert killed
    assert result.complete
    table = load_table(tmp_path / "out").to_pandas()
    assert sorted(table["run_id"]) == sorted(r.run_id for r in runs)  # each run once
    alone = load_table_of_local(small, tmp_path)
    pd.testing.assert_frame_equal(table.drop(columns=WHERE), alone.drop(columns=WHERE))


def load_table_of_local(path: Path, tmp_path: Path) -> pd.DataFrame:
    sweep(path, tmp_path / "local")
    return load_table(tmp_path / "local").to_pandas()
