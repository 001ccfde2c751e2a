"""The ``formnav`` command, in-process through ``main([...])``; every file under tmp_path."""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from matplotlib import image as mpimg

import formnav
from formnav.cli import main
from formnav.model.geometry import wrap_to_pi
from formnav.model.vehicle import integrate_arc
from formnav.scenario import load_scenario, read_scenario_text

REQUIRED_COLUMNS = (
    "t",
    "vehicle",
    "x",
    "y",
    "theta",
    "v",
    "gamma",
    "mode",
    "target_x",
    "target_y",
    "target_theta",
    "target_v",
    "target_c",
    "ex",
    "ey",
    "etheta",
    "d",
    "psi",
    "h",
    "l",
    "formation",
)
TEXT_COLUMNS = ("vehicle", "mode", "formation")
METRIC_KEYS = (
    "final_d_m",
    "final_etheta_deg",
    "time_to_converge_s",
    "max_abs_gamma_deg",
    "gamma_saturated_fraction",
)
OWN_FILES = ("trajectory.csv", "run.json", "metrics.json", "scenario.resolved.yaml")
FIGURES = ("trajectory", "errors", "commands")
FLEET_FIGURES = (*FIGURES, "distances", "formation")
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
SHORT = ["--set", "time.duration=0.5", "--no-figures", "-q"]


@pytest.fixture(scope="module")
def line_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[int, Path]:
    """One full run of target-line (3 s, with figures), shared by the file checks."""
    out = tmp_path_factory.mktemp("cli") / "line"
    code = main(["run", "target-line", "-o", str(out), "--set", "time.duration=3", "-q"])
    return code, out


@pytest.fixture(scope="module")
def rows(line_run: tuple[int, Path]) -> list[dict[str, str]]:
    with (line_run[1] / "trajectory.csv").open(newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def fleet_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[int, Path]:
    """formation-switch just past its first switch (20 s), with figures."""
    out = tmp_path_factory.mktemp("cli") / "fleet"
    code = main(["run", "formation-switch", "-o", str(out), "--set", "time.duration=21", "-q"])
    return code, out


@pytest.fixture(scope="module")
def fleet_rows(fleet_run: tuple[int, Path]) -> list[dict[str, str]]:
    with (fleet_run[1] / "trajectory.csv").open(newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def _read_json(path: Path) -> dict:
    return json.loads(path.read_text(encoding="utf-8"))


# --------------------------------------------------------------------------- run: files


def test_cli_run_target_line_returns_zero_and_writes_every_output(line_run):
    code, out = line_run
    assert code == 0
    for name in OWN_FILES:
        assert (out / name).is_file(), name
    for name in FIGURES:
        assert (out / "figures" / f"{name}.png").is_file(), name


def test_cli_run_trajectory_csv_header_has_required_columns(line_run):
    with (line_run[1] / "trajectory.csv").open(newline="", encoding="utf-8") as fh:
        header = next(csv.reader(fh))
    assert header[:2] == ["t", "vehicle"]
    missing = set(REQUIRED_COLUMNS) - set(header)
    assert not missing


def test_cli_run_trajectory_csv_has_one_row_per_step_and_vehicle(rows):
    cfg = load_scenario("target-line", ["time.duration=3"])
    assert cfg.vehicle_ids == ["L"]
    assert len(rows) == cfg.time.steps * cfg.n_vehicles == 300
    assert {r["vehicle"] for r in rows} == {"L"}
    t = np.array([float(r["t"]) for r in rows])
    np.testing.assert_allclose(t, np.arange(300) * 0.01, atol=1e-9)


def test_cli_run_trajectory_csv_values_parse_as_finite_floats(rows):
    for row in rows:
        for key, value in row.items():
            if key in TEXT_COLUMNS:
                continue
            assert math.isfinite(float(value)), (key, value)
    assert {r["mode"] for r in rows} == {"target"}
    assert {r["formation"] for r in rows} == {""}  # a single vehicle has no formation
    assert {float(r["h"]) for r in rows} == {float(r["l"]) for r in rows} == {0.0}


def test_cli_run_trajectory_csv_first_row_is_start_pose(rows):
    first = rows[0]
    assert (float(first["x"]), float(first["y"]), float(first["theta"])) == (-1.0, -0.5, 0.0)
    assert float(first["t"]) == 0.0


def test_cli_run_trajectory_csv_pose_is_state_at_t_integrated_by_row_commands(rows):
    """Row k+1's pose is row k's pose moved along the arc of row k's (v, γ) over dt."""
    col = {k: np.array([float(r[k]) for r in rows]) for k in ("x", "y", "theta", "v", "gamma")}
    x1, y1, th1 = integrate_arc(
        col["x"][:-1], col["y"][:-1], col["theta"][:-1], col["v"][:-1], col["gamma"][:-1], 2.6, 0.01
    )
    np.testing.assert_allclose(col["x"][1:], x1, rtol=0, atol=1e-12)
    np.testing.assert_allclose(col["y"][1:], y1, rtol=0, atol=1e-12)
    np.testing.assert_allclose(wrap_to_pi(col["theta"][1:] - th1), 0.0, atol=1e-12)
    assert np.ptp(col["gamma"]) > 0  # the check is not trivially a straight line


def test_cli_run_run_json_has_provenance_and_vehicle_limits(line_run):
    info = _read_json(line_run[1] / "run.json")
    assert info["formnav_version"] == formnav.__version__
    assert info["scenario"] == "target-line"
    assert info["seed"] == 0
    assert info["dt_s"] == 0.01
    (veh,) = info["vehicles"]
    assert veh["id"] == "L"
    assert veh["role"] == "leader"
    assert veh["wheelbase_m"] == 2.6
    assert veh["v_min_mps"] == 0.1
    assert veh["v_max_mps"] == 1.5
    assert veh["gamma_max_deg"] == pytest.approx(30.0)
    assert veh["a_max_mps2"] == 1.0
    assert veh["r_int_m"] == 1.8
    assert veh["target"]["kind"] == "line"
    assert info["r_ext_m"] == 2.7
    assert info["formation_shapes"] == ["F", "Fn"]  # the paper's default shapes


def test_cli_run_metrics_json_has_documented_keys(line_run):
    metrics = _read_json(line_run[1] / "metrics.json")
    assert metrics["scenario"] == "target-line"
    vehicle = metrics["vehicles"]["L"]
    for key in METRIC_KEYS:
        assert key in vehicle, key
    assert vehicle["final_d_m"] >= 0.0
    assert 0.0 <= vehicle["gamma_saturated_fraction"] <= 1.0
    assert metrics["vehicles_count"] == 1
    assert metrics["duration_s"] == pytest.approx(3.0)


def test_cli_run_resolved_yaml_loads_back_equal(line_run):
    cfg = load_scenario(line_run[1] / "scenario.resolved.yaml")
    assert cfg == load_scenario("target-line", ["time.duration=3"])


@pytest.mark.parametrize("name", FIGURES)
def test_cli_run_figures_are_valid_non_empty_pngs(line_run, name):
    path = line_run[1] / "figures" / f"{name}.png"
    assert path.read_bytes()[:8] == PNG_MAGIC
    img = mpimg.imread(path)
    assert img.ndim == 3
    assert img.shape[0] > 100
    assert img.shape[1] > 100
    assert np.ptp(img) > 0  # not a blank canvas


# --------------------------------------------------------------------------- run: a fleet


def test_cli_run_fleet_returns_zero_and_writes_fleet_figures(fleet_run):
    code, out = fleet_run
    assert code == 0
    for name in OWN_FILES:
        assert (out / name).is_file(), name
    assert sorted(p.name for p in (out / "figures").iterdir()) == sorted(
        f"{name}.png" for name in FLEET_FIGURES
    )


@pytest.mark.parametrize("name", ["distances", "formation"])
def test_cli_run_fleet_figures_are_valid_non_empty_pngs(fleet_run, name):
    path = fleet_run[1] / "figures" / f"{name}.png"
    assert path.read_bytes()[:8] == PNG_MAGIC
    img = mpimg.imread(path)
    assert img.shape[0] > 100
    assert img.shape[1] > 100
    assert np.ptp(img) > 0


def test_cli_run_fleet_csv_has_every_vehicle_per_step_leader_first(fleet_rows):
    cfg = load_scenario("formation-switch", ["time.duration=21"])
    assert len(fleet_rows) == cfg.time.steps * cfg.n_vehicles == 2100 * 3
    ids = [r["vehicle"] for r in fleet_rows]
    assert ids == cfg.vehicle_ids * 2100 == ["L", "F1", "F2"] * 2100
    t = np.array([float(r["t"]) for r in fleet_rows[::3]])
    np.testing.assert_allclose(t, np.arange(2100) * 0.01, atol=1e-9)


def test_cli_run_fleet_csv_numeric_columns_finite_and_formation_is_shape_name(fleet_rows):
    for row in fleet_rows:
        for key, value in row.items():
            if key in TEXT_COLUMNS:
                continue
            assert math.isfinite(float(value)), (key, value)
    t = np.array([float(r["t"]) for r in fleet_rows])
    shape = np.array([r["formation"] for r in fleet_rows])
    assert set(shape[t < 20.0 - 1e-9]) == {"F"}
    assert set(shape[t >= 20.0 - 1e-9]) == {"Fn"}  # the switch at 20 s


def test_cli_run_fleet_csv_h_l_are_formation_nodes(fleet_rows):
    first = {r["vehicle"]: (float(r["h"]), float(r["l"])) for r in fleet_rows[:3]}
    assert first == {"L": (0.0, 0.0), "F1": (-4.0, -2.0), "F2": (-4.0, 2.0)}  # shape F
    last = {r["vehicle"]: float(r["l"]) for r in fleet_rows[-3:]}
    assert last == {"L": 0.0, "F1": 0.0, "F2": 0.0}  # Fn: l steps to 0 at the switch


def test_cli_run_fleet_run_json_has_followers_radii_and_shapes(fleet_run):
    info = _read_json(fleet_run[1] / "run.json")
    assert info["scenario"] == "formation-switch"
    assert info["r_ext_m"] == 2.7
    assert info["formation_shapes"] == ["F", "Fn"]
    vehicles = info["vehicles"]
    assert [v["id"] for v in vehicles] == ["L", "F1", "F2"]
    assert [v["role"] for v in vehicles] == ["leader", "follower", "follower"]
    assert [v["r_int_m"] for v in vehicles] == [1.8, 2.2, 2.0]
    assert vehicles[0]["target"]["kind"] == "sine"
    for follower in vehicles[1:]:
        assert "target" not in follower, follower["id"]
        assert follower["start"]["v"] == 0.0
        assert follower["gamma_max_deg"] == pytest.approx(30.0)


def test_cli_run_fleet_metrics_json_has_fleet_keys(fleet_run):
    metrics = _read_json(fleet_run[1] / "metrics.json")
    assert metrics["vehicles_count"] == 3
    assert list(metrics["vehicles"]) == ["L", "F1", "F2"]
    assert set(metrics["min_distance_m"]) == {"L-F1", "L-F2", "F1-F2"}
    assert metrics["r_int_m"] == {"L": 1.8, "F1": 2.2, "F2": 2.0}
    assert metrics["reconfigurations"] == 1
    assert metrics["non_finite_values"] is False


# --------------------------------------------------------------------------- run: options


def test_cli_run_seed_option_is_recorded(tmp_path):
    out = tmp_path / "seeded"
    assert main(["run", "target-line", "-o", str(out), "--seed", "5", *SHORT]) == 0
    info = _read_json(out / "run.json")
    assert info["seed"] == 5
    assert "--seed" in info["command"]
    assert load_scenario(out / "scenario.resolved.yaml").seed == 5


def test_cli_run_quiet_prints_nothing_and_default_prints_summary(tmp_path, capsys):
    assert main(["run", "target-line", "-o", str(tmp_path / "a"), *SHORT]) == 0
    assert capsys.readouterr().out == ""
    loud = [a for a in SHORT if a != "-q"]
    assert main(["run", "target-line", "-o", str(tmp_path / "b"), *loud]) == 0
    out = capsys.readouterr().out
    assert "target-line" in out
    assert "outputs in" in out


def test_cli_run_no_figures_writes_no_pngs(tmp_path):
    out = tmp_path / "nofig"
    assert main(["run", "target-static", "-o", str(out), *SHORT]) == 0
    assert (out / "run.json").is_file()
    assert list((out / "figures").glob("*.png")) == []


def test_cli_run_no_figures_removes_own_old_figures_keeps_user_files(tmp_path):
    out = tmp_path / "refig"
    with_figures = [a for a in SHORT if a != "--no-figures"]
    assert main(["run", "target-static", "-o", str(out), *with_figures]) == 0
    assert sorted(p.stem for p in (out / "figures").glob("*.png")) == sorted(FIGURES)
    sketch = out / "figures" / "sketch.png"
    sketch.write_bytes(PNG_MAGIC + b"mine")
    assert main(["run", "target-static", "-o", str(out), *SHORT]) == 0
    assert sorted(p.name for p in (out / "figures").iterdir()) == ["sketch.png"]
    assert sketch.read_bytes() == PNG_MAGIC + b"mine"


def test_cli_run_default_output_dir_is_out_name_under_cwd(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["run", "target-line", *SHORT]) == 0
    assert (tmp_path / "out" / "target-line" / "run.json").is_file()
    assert (tmp_path / "out" / "target-line" / "trajectory.csv").is_file()


def test_cli_run_unknown_scenario_returns_2_with_message(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["run", "target-lin", *SHORT]) == 2
    err = capsys.readouterr().err
    assert "did you mean 'target-line'?" in err
    assert "Traceback" not in err
    assert not (tmp_path / "out").exists()


def test_cli_run_bad_set_syntax_returns_2_with_expected_form(tmp_path, capsys):
    code = main(["run", "target-line", "-o", str(tmp_path / "x"), "--set", "time.duration"])
    assert code == 2
    assert "expected KEY.PATH=VALUE" in capsys.readouterr().err


def test_cli_unknown_command_exits_with_usage_error(capsys):
    with pytest.raises(SystemExit) as info:
        main(["frobnicate"])
    assert info.value.code == 2
    assert "usage: formnav" in capsys.readouterr().err


# --------------------------------------------------------------------------- output safety


def test_cli_run_into_non_run_directory_returns_1_and_keeps_user_file(tmp_path, capsys):
    out = tmp_path / "mine"
    out.mkdir()
    user = out / "thesis.tex"
    user.write_text("my precious work\n", encoding="utf-8")
    assert main(["run", "target-line", "-o", str(out), *SHORT]) == 1
    assert user.read_text(encoding="utf-8") == "my precious work\n"
    assert sorted(p.name for p in out.iterdir()) == ["thesis.tex"]
    err = capsys.readouterr().err
    assert "not a formnav run directory" in err
    assert "-o" in err


def test_cli_run_into_non_run_directory_fails_before_simulating(tmp_path, monkeypatch, capsys):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "data.csv").write_text("1,2\n", encoding="utf-8")

    def no_simulation(*args, **kwargs):
        pytest.fail("simulate() ran although the output directory is refused")

    monkeypatch.setattr("formnav.cli.simulate", no_simulation)
    code = main(["run", "target-line", "-o", str(out), "-q"])
    assert code == 1
    assert "not a formnav run directory" in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == ["data.csv"]


def test_cli_run_onto_existing_file_returns_1_and_keeps_it(tmp_path):
    target = tmp_path / "results"
    target.write_text("keep\n", encoding="utf-8")
    assert main(["run", "target-line", "-o", str(target), *SHORT]) == 1
    assert target.read_text(encoding="utf-8") == "keep\n"


def test_cli_run_into_existing_run_directory_overwrites_own_files_keeps_others(tmp_path):
    out = tmp_path / "again"
    assert main(["run", "target-line", "-o", str(out), "--seed", "1", *SHORT]) == 0
    notes = out / "notes.txt"
    notes.write_text("observations\n", encoding="utf-8")
    assert main(["run", "target-line", "-o", str(out), "--seed", "2", *SHORT]) == 0
    assert _read_json(out / "run.json")["seed"] == 2
    assert load_scenario(out / "scenario.resolved.yaml").seed == 2
    assert notes.read_text(encoding="utf-8") == "observations\n"
    assert not list(out.glob(".*.tmp"))


# --------------------------------------------------------------------------- validate, scenarios


def test_cli_validate_packaged_prints_yaml_that_loads_back(capsys):
    assert main(["validate", "target-circle"]) == 0
    printed = capsys.readouterr().out
    assert load_scenario(yaml.safe_load(printed)) == load_scenario("target-circle")


def test_cli_validate_with_set_applies_override(capsys):
    assert main(["validate", "target-line", "--set", "seed=9"]) == 0
    assert yaml.safe_load(capsys.readouterr().out)["seed"] == 9


def test_cli_validate_bad_file_returns_2_and_names_key_path(tmp_path, capsys):
    path = tmp_path / "bad.yaml"
    good = yaml.safe_load(read_scenario_text("target-line")[0])
    good["time"]["dt"] = -0.5
    path.write_text(yaml.safe_dump(good), encoding="utf-8")
    assert main(["validate", str(path)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert "time.dt" in captured.err
    assert str(path) in captured.err
    assert "Traceback" not in captured.err


def test_cli_scenarios_lists_every_packaged_name_with_description(capsys):
    assert main(["scenarios"]) == 0
    lines = capsys.readouterr().out.splitlines()
    names = [line.split()[0] for line in lines]
    packaged = formnav.packaged_scenarios()
    assert names == list(packaged) == sorted(packaged)
    assert {"target-circle", "target-line", "target-static"} <= set(names)
    for line, name in zip(lines, names, strict=True):
        assert line.split(maxsplit=1)[1] == packaged[name]  # each has its description


# --------------------------------------------------------------------------- entry point


def test_cli_console_script_version_prints_package_version():
    script = Path(sys.executable).with_name("formnav")
    cmd = [str(script)] if script.is_file() else [sys.executable, "-m", "formnav.cli"]
    result = subprocess.run(
        [*cmd, "--version"], capture_output=True, text=True, timeout=120, check=False
    )
    assert result.returncode == 0
    assert result.stdout.strip() == f"formnav {formnav.__version__}"
