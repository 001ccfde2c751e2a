"""Each ``examples/NN_*.py`` runs headless into ``tmp_path`` with a short duration."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _load(name: str) -> ModuleType:
    spec = importlib.util.spec_from_file_location(f"example_{name}", EXAMPLES / f"{name}.py")
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _run(
    name: str, tmp_path: Path, capsys: pytest.CaptureFixture[str], **kw: Any
) -> tuple[Path, str]:
    out = tmp_path / name
    _load(name).main(out, **kw)
    return out, capsys.readouterr().out


def _number(pattern: str, text: str) -> float:
    match = re.search(pattern, text)
    assert match, f"{pattern!r} not in output:\n{text}"
    return float(match.group(1))


def test_every_example_is_tested() -> None:
    tested = {"01_single_vehicle", "02_formation", "03_obstacle", "04_paper"}
    tested |= {"05_custom_formation", "06_gain_sweep", "07_learning_envs"}
    assert {p.stem for p in EXAMPLES.glob("[0-9][0-9]_*.py")} == tested


def test_01_single_vehicle(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out, text = _run("01_single_vehicle", tmp_path, capsys, duration=25.0)
    assert 10.0 < _number(r"converged after: ([\d.]+) s", text) < 25.0  # 18.26 s
    assert _number(r"final distance to the target: ([\d.]+) m", text) < 0.1
    assert {p.name for p in out.iterdir()} == {"trajectory.png", "errors.png"}


def test_02_formation(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out, text = _run("02_formation", tmp_path, capsys, duration=25.0)
    assert _number(r"min distance F1-F2: ([\d.]+) m", text) > 2.0  # min R_int of the pair
    assert _number(r"min distance L-F1: ([\d.]+) m", text) > 2.2
    assert _number(r"F1 stopped by the penalty: ([\d.]+) s", text) > 0.0  # waits for its node
    assert {p.name for p in out.iterdir()} == {"distances.png", "formation.png"}


def test_03_obstacle(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out, text = _run("03_obstacle", tmp_path, capsys, duration=37.0)
    assert 0.3 < _number(r"footprint: ([\d.]+) m", text) < 2.0  # 0.71 m
    assert 0.3 < _number(r"ellipse: ([\d.]+) m", text) < 3.0  # 1.11 m
    on = _number(r"avoiding from ([\d.]+) s", text)
    off = _number(r"avoiding from [\d.]+ s to ([\d.]+) s", text)
    assert 10.0 < on < off < 37.0  # 17.81 → 35.29 s
    assert "collisions: 0" in text
    assert (out / "trajectory.png").stat().st_size > 0


def test_04_paper(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out, text = _run("04_paper", tmp_path, capsys, duration=40.0)
    assert text.startswith("paper: 40.00 s simulated")
    assert _number(r"F1-F2\s+([\d.]+) m", text) > 2.0
    assert "collisions: 0" in text
    for name in ("trajectory.csv", "run.json", "metrics.json", "scenario.resolved.yaml"):
        assert (out / name).is_file(), name
    figures = {p.name for p in (out / "figures").iterdir()}
    assert {"trajectory.png", "errors.png", "distances.png", "formation.png"} <= figures


def test_05_custom_formation(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    module = _load("05_custom_formation")
    module.main(tmp_path / "05", duration=20.0, switch_at=5.0)
    rows = [line.split() for line in capsys.readouterr().out.splitlines()[1:]]
    assert [float(r[0]) for r in rows] == list(module.K_R)
    distances = [float(r[1]) for r in rows]
    assert all(2.7 < d < 10.0 for d in distances)  # never inside R_ext = 2.7 m
    assert distances == sorted(distances)  # a faster k_r opens the column sooner
    assert len(list((tmp_path / "05").glob("distances_kr*.png"))) == len(module.K_R)


def test_06_gain_sweep(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out, text = _run("06_gain_sweep", tmp_path, capsys, duration=40.0)
    assert _number(r"runs: (\d+)", text) == 40
    assert _number(r"collisions in the sweep: (\d+)", text) == 0
    assert _number(r"closest approach over the sweep: ([\d.]+) m", text) > 1.0
    assert {p.name for p in out.iterdir()} == {"sweep.csv", "sweep.png"}
    with (out / "sweep.csv").open() as f:
        assert sum(1 for _ in f) == 41


def test_07_learning_envs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("gymnasium", reason="the envs extra (gymnasium) is not installed")
    out, text = _run("07_learning_envs", tmp_path, capsys, duration=20.0, batches=(1, 4))
    assert _number(r"random policy: episodes (\d+)", text) >= 8  # 8 envs: each ends once or more
    assert _number(r"scripted policy: episodes (\d+)", text) == 8  # 20 s: every one times out
    assert "timeout 8" in text
    assert _number(r"B = 4: ([\d,]+) env steps/s", text.replace(",", "")) > 0
    assert (out / "summary.txt").read_text().count("\n") == 4


def test_safety_suite_names_who_is_short_of_goal_or_node() -> None:
    pd = pytest.importorskip("pandas", reason="the sweep extra (pandas) is not installed")
    pytest.importorskip("pyarrow", reason="the sweep extra (pyarrow) is not installed")
    spec = importlib.util.spec_from_file_location(
        "safety_suite", EXAMPLES / "studies" / "safety_suite.py"
    )
    assert spec is not None
    assert spec.loader is not None
    study = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(study)
    fleet = pd.DataFrame({
        "vehicle": ["L", "F1", "F2"], "vehicle_index": [0, 1, 2],
        "settled": [True, True, False], "final_goal_distance_m": [0.5, 0.4, 2.54],
        "stalled_time_s": [0.0, 0.0, 49.2],
    })  # fmt: skip
    assert study.reason("deadlock", fleet) == "F2 2.5 m from its node, stalled 49 s"
    fleet.loc[0, "settled"] = False
    fleet.loc[0, "final_goal_distance_m"] = 12.0
    fleet.loc[2, "stalled_time_s"] = 0.0
    assert study.reason("timeout", fleet) == "L 12.0 m from its goal; F2 2.5 m from its node"
    fleet["settled"] = True
    assert study.reason("timeout", fleet) == "timeout"
