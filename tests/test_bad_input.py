"""Input that used to crash or be taken silently gets a clear error naming the key and the fix."""

from __future__ import annotations

from pathlib import Path

import pytest

from formnav import load_scenario
from formnav.scenario import MAX_YAML_NODES, ScenarioError

MINIMAL = """name: tiny
fleet:
  leader:
    start: {x: 0.0, y: 0.0}
    target: {kind: static, x: 10.0, y: 0.0}
"""


def _error(source: str | Path, overrides: list[str] | None = None) -> str:
    with pytest.raises(ScenarioError) as exc:
        load_scenario(source, overrides or [])
    return str(exc.value)


def test_duration_that_overflows_the_step_count() -> None:
    msg = _error("paper", ["time.duration=1e308"])
    assert "time.duration" in msg
    assert "raise dt" in msg


def test_boolean_for_a_number_is_refused() -> None:
    msg = _error("paper", ["vehicle.v_max=true"])
    assert "vehicle.v_max: expected a number, got true" in msg
    assert load_scenario("paper", ["stop_rule.enabled=true"]).stop_rule.enabled  # bools stay


def test_duplicate_key_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "dup.yaml"
    path.write_text(MINIMAL + "seed: 1\nseed: 2\n", encoding="utf-8")
    msg = _error(path)
    assert "key 'seed' given twice" in msg
    assert "lines 6 and 7" in msg


def test_alias_bomb_is_refused_before_it_expands(tmp_path: Path) -> None:
    lines = ['a: &a ["x", "x", "x", "x", "x", "x", "x", "x", "x", "x"]']
    for k in range(1, 9):
        prev = chr(ord("a") + k - 1)
        here = chr(ord("a") + k)
        lines.append(f"{here}: &{here} [{', '.join(['*' + prev] * 10)}]")
    path = tmp_path / "bomb.yaml"
    path.write_text(MINIMAL + "\n".join(lines) + "\n", encoding="utf-8")
    assert path.stat().st_size < 1000
    msg = _error(path)
    assert f"more than {MAX_YAML_NODES:,} nodes" in msg


def test_latin1_file_names_the_encoding_and_utf16_is_read(tmp_path: Path) -> None:
    latin = tmp_path / "latin.yaml"
    latin.write_bytes((MINIMAL + "description: caf\xe9\n").encode("latin-1"))
    msg = _error(latin)
    assert "not UTF-8 text (byte 0xe9 on line 6)" in msg
    assert "save the file as UTF-8" in msg
    utf16 = tmp_path / "utf16.yaml"
    utf16.write_bytes((MINIMAL + "description: caf\xe9\n").encode("utf-16"))
    assert load_scenario(utf16).description == "caf\xe9"


def test_too_many_followers_is_refused_quickly() -> None:
    msg = _error("formation-straight", ["fleet.followers.count=100000"])
    assert "fleet.followers.count" in msg


def test_static_goal_inside_an_obstacle_is_refused() -> None:
    cfg = load_scenario("avoid-single")
    obs = cfg.obstacles[0]
    cx, cy = obs.center  # type: ignore[union-attr]
    msg = _error("avoid-single", [f"fleet.leader.target.x={cx}", f"fleet.leader.target.y={cy}"])
    assert "fleet.leader.target: the goal" in msg
    assert "inside obstacles[0]" in msg


def test_log_with_arrays_of_different_lengths_is_refused(tmp_path: Path) -> None:
    import numpy as np

    from formnav import simulate
    from formnav.cli import main
    from formnav.results.log import LogError, RunLog

    run_dir = tmp_path / "run"
    assert main(["run", "paper", "--set", "time.duration=2", "--no-figures", "-q",
                 "-o", str(run_dir)]) == 0  # fmt: skip
    path = run_dir / "log.npz"
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["data/psi"] = arrays["data/psi"][:-5]
    np.savez_compressed(path, **arrays)
    with pytest.raises(LogError, match=r"data/psi has shape \(195, 1, 3\), expected \(200, 1, 3\)"):
        RunLog.load(path)
    assert main(["animate", str(run_dir)]) == 2  # a message, not an IndexError
    assert simulate("target-line").save(tmp_path / "ok.npz").is_file()


def test_dot_dot_cannot_bypass_the_run_directory_check(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    from formnav.cli import main

    user = tmp_path / "user"
    user.mkdir()
    (user / "metrics.json").write_text("mine", encoding="utf-8")
    args = ["run", "paper", "--set", "time.duration=1", "--no-figures", "-q"]
    assert main([*args, "-o", str(user / "missing" / "..")]) == 1
    assert "is not empty and is not a formnav run directory" in capsys.readouterr().err
    assert (user / "metrics.json").read_text(encoding="utf-8") == "mine"
    assert sorted(p.name for p in user.iterdir()) == ["metrics.json"]  # nothing created
    monkeypatch.chdir(user / ".")
    (user / "out").mkdir()
    assert main([*args, "--set", "name=.."]) == 2  # out/.. would be the user's folder
    assert "name" in capsys.readouterr().err
    assert (user / "metrics.json").read_text(encoding="utf-8") == "mine"
