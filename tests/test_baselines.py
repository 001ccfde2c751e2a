"""The baselines: the CBF-QP filter, navground's controllers and the side-by-side comparison."""

from __future__ import annotations

import subprocess
import sys
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from formnav.baselines.cbf import Fleet, constraints, disc_geometry, excess, filter_commands
from formnav.baselines.settings import BaselineSettingsError, CbfSettings, baseline_settings
from formnav.results.metrics import run_metrics
from formnav.scenario import load_scenario

shapely = pytest.importorskip("shapely")


def _needs(module: str) -> Any:
    try:
        return __import__(module)
    except ModuleNotFoundError:
        pytest.skip(f"{module} is not installed (pip install 'formnav[baselines]')")


def _fleet(x: Any, y: Any, theta: Any, obstacles: Any = ((),), r_int: float = 2.0) -> Fleet:
    x, y, theta = (np.atleast_2d(np.asarray(a, dtype=float)) for a in (x, y, theta))
    full = lambda v: np.full(x.shape, float(v))  # noqa: E731
    b = x.shape[0]
    return Fleet(
        x, y, theta, full(1.5), full(np.radians(30)), full(2.6), full(r_int),
        np.full(b, 0.2), np.full(b, 0.806), tuple(obstacles),
    )  # fmt: skip


def _suite(samples: int, duration: float) -> dict[str, list[Any]]:
    """The first draws of suite-1, shortened to ``duration`` (the same seeds)."""
    from formnav.sweep.spec import load_sweep, resolve_runs

    spec, base, _ = load_sweep("suite-1")
    spec = spec.model_copy(
        update={
            "set": {**spec.set, "time.duration": duration},
            "space": spec.space.model_copy(update={"samples": samples}),
        }
    )
    out: dict[str, list[Any]] = {}
    for run in resolve_runs(spec, base):
        out.setdefault(run.values["variant"], []).append(run.config)
    return out


# --------------------------------------------------------------------------- settings


def test_settings_errors_name_the_key() -> None:
    with pytest.raises(BaselineSettingsError, match="controller"):
        baseline_settings(controller="dwa")
    with pytest.raises(BaselineSettingsError, match=r"filter\.alpha"):
        baseline_settings({"filter": {"alpha": -1.0}})
    with pytest.raises(BaselineSettingsError, match="speed_gain"):
        baseline_settings({"navground": {"speed_gain": 1.0}})
    assert baseline_settings(controller="orca", cbf=True).label == "orca+cbf"


# --------------------------------------------------------------------------- CBF filter


def test_filter_leaves_a_safe_command_alone_and_slows_one_into_an_obstacle() -> None:
    pytest.importorskip("qpsolvers")
    wall = shapely.Point(3.0, 0.0).buffer(1.0)
    # member 0: driving away from the obstacle; member 1: straight at it (its centre 1.8 m
    # from it: h = 1.8 − 0.806 − 0.2 = 0.79 m, and ḣ = −1.5 m/s < −α h)
    fleet = _fleet([[0.0], [0.0]], [[0.0], [0.0]], [[np.pi], [0.0]], ((wall,), (wall,)))
    res = filter_commands(fleet, np.full((2, 1), 1.5), np.zeros((2, 1)), CbfSettings())
    assert not res.changed[0, 0]
    assert res.v[0, 0] == 1.5
    assert res.changed[1, 0]
    assert res.v[1, 0] < 1.5
    assert not res.fallback.any()
    # what it returns keeps every condition
    w = res.v * np.tan(res.gamma) / 2.6
    assert excess(constraints(fleet, CbfSettings()), res.v, w).max() <= 1e-4


def test_filter_keeps_a_head_on_pair_apart() -> None:
    pytest.importorskip("qpsolvers")
    fleet = _fleet([[0.0, 4.0]], [[0.0, 0.1]], [[0.0, np.pi]])
    res = filter_commands(fleet, np.full((1, 2), 1.5), np.zeros((1, 2)), CbfSettings())
    w = res.v * np.tan(res.gamma) / 2.6
    assert res.changed.all()
    gaps = excess(constraints(fleet, CbfSettings()), res.v, w)
    assert gaps.max() <= 1e-4
    # the pair's row (the first: no obstacle) is active: the barrier falls at exactly alpha h
    assert abs(gaps[0, 0]) < 1e-4


@settings(max_examples=30, deadline=None)
@given(
    st.lists(st.floats(-6, 6), min_size=6, max_size=6),
    st.lists(st.floats(-np.pi, np.pi), min_size=3, max_size=3),
)
def test_stopping_keeps_every_condition(coords: list[float], theta: list[float]) -> None:
    """u = 0 satisfies every barrier condition: the filter's QP is always feasible."""
    wall = shapely.box(-1.0, -8.0, 1.0, -7.0)
    fleet = _fleet([coords[:3]], [coords[3:]], [theta], ((wall,),))
    con = constraints(fleet, CbfSettings())
    assert excess(con, np.zeros((1, 3)), np.zeros((1, 3))).max() <= 0.0


def test_filter_matches_an_independent_solver() -> None:
    """The OSQP solution of the assembled QP equals SciPy's SLSQP on the same problem."""
    pytest.importorskip("qpsolvers")
    from scipy.optimize import minimize

    rng = np.random.default_rng(7)
    wall = shapely.Point(3.0, 1.0).buffer(1.2)
    for _ in range(5):
        x, y = rng.uniform(-2, 2, (1, 3)), rng.uniform(-2, 2, (1, 3))
        th = rng.uniform(-0.5, 0.5, (1, 3))
        fleet = _fleet(x, y, th, ((wall,),))
        v_nom, g_nom = np.full((1, 3), 1.5), rng.uniform(-0.3, 0.3, (1, 3))
        res = filter_commands(fleet, v_nom, g_nom, CbfSettings())
        con = constraints(fleet, CbfSettings())
        w_nom = v_nom * np.tan(g_nom) / 2.6
        w_max = 1.5 * np.tan(np.radians(30)) / 2.6

        def cost(u: np.ndarray, v0: np.ndarray = v_nom[0], w0: np.ndarray = w_nom[0]) -> float:
            v, w = u[0::2], u[1::2]
            return float(((v - v0) ** 2).sum() + ((w - w0) ** 2).sum())

        def cons(u: np.ndarray, con: Any = con) -> np.ndarray:
            return -excess(con, u[None, 0::2], u[None, 1::2])[0]

        start = np.zeros(6)
        ref = minimize(
            cost, start, method="SLSQP", constraints=[{"type": "ineq", "fun": cons}],
            bounds=[(0.0, 1.5), (-w_max, w_max)] * 3, options={"ftol": 1e-12, "maxiter": 500},
        )  # fmt: skip
        assert ref.success
        w = res.v * np.tan(res.gamma) / 2.6
        got = np.stack((res.v[0], w[0]), axis=-1).reshape(-1)
        assert cost(got) == pytest.approx(ref.fun, abs=1e-5)
        np.testing.assert_allclose(got, ref.x, atol=2e-3)


# --------------------------------------------------------------------------- runner


def test_paper_without_filter_is_the_plain_run() -> None:
    from formnav.baselines.run import run_baseline
    from formnav.sim.run import simulate_batch

    cfgs = [load_scenario({**load_scenario("avoid-formation").model_dump(), "seed": s})
            for s in (1, 2)]  # fmt: skip
    log, extra = run_baseline(cfgs, baseline_settings())
    ref = simulate_batch(cfgs, keep="none")
    for b in range(2):
        assert run_metrics(log, b) == run_metrics(ref, b)
    assert not extra["filter_periods"].any()
    assert np.isfinite(extra["time_to_goal"]).all()  # the paper's run ends settled
    assert 60.0 < extra["time_to_goal"][0, 0] < 130.0


def test_look_ahead_is_undone(monkeypatch: pytest.MonkeyPatch) -> None:
    """The step run and undone each period leaves no trace, random streams included.

    With a filter that changes nothing, ``paper+cbf`` looks ahead every period and sends
    nothing: its runs must be the plain runs, under LIDAR noise, dropouts and every fault.
    """
    pytest.importorskip("qpsolvers")
    import formnav.baselines.run as runner
    from formnav.baselines.cbf import FilterResult
    from formnav.sim.run import simulate_batch

    def unchanged(fleet: Fleet, v: Any, g: Any, s: Any) -> FilterResult:
        none = np.zeros(v.shape, dtype=bool)
        return FilterResult(v, g, none, none[:, 0], none[:, 0])

    monkeypatch.setattr(runner, "filter_commands", unchanged)
    data = load_scenario("avoid-formation").model_dump(mode="json")
    data["time"]["duration"] = 30.0
    data["perception"] = {"mode": "lidar"}
    data["lidar"] = {**data["lidar"], "noise_sigma": 0.02, "dropout": 0.05}
    data["faults"] = {
        "localization": {"sigma_xy": 0.05, "sigma_theta_deg": 0.5, "tau": 1.0},
        "leader_link": {"delay": 0.1, "loss": 0.2, "max_age": 1.0},
        "actuator": {"tau_v": 0.1, "tau_gamma": 0.05},
    }
    cfgs = [load_scenario({**data, "seed": s}) for s in (3, 4)]
    log, _ = runner.run_baseline(cfgs, baseline_settings(cbf=True))
    ref = simulate_batch(cfgs, keep="none")
    for b in range(2):
        assert run_metrics(log, b) == run_metrics(ref, b)
    np.testing.assert_array_equal(log.final.x, ref.final.x)


def test_joint_qp_equals_each_fleet_alone() -> None:
    """Fleets solved together as one sparse QP get the commands each gets alone."""
    pytest.importorskip("qpsolvers")
    rng = np.random.default_rng(11)
    wall = shapely.Point(3.0, 0.0).buffer(1.0)
    x, y = rng.uniform(-1.0, 1.0, (3, 3)), rng.uniform(-2.5, 2.5, (3, 3))
    th = rng.uniform(-0.3, 0.3, (3, 3))
    v, g = np.full((3, 3), 1.5), rng.uniform(-0.2, 0.2, (3, 3))
    together = filter_commands(_fleet(x, y, th, ((wall,),) * 3), v, g, CbfSettings())
    assert together.solved.all()
    for b in range(3):
        fleet = _fleet(x[b : b + 1], y[b : b + 1], th[b : b + 1], ((wall,),))
        alone = filter_commands(fleet, v[b : b + 1], g[b : b + 1], CbfSettings())
        np.testing.assert_allclose(together.v[b], alone.v[0], atol=1e-4)
        np.testing.assert_allclose(together.gamma[b], alone.gamma[0], atol=1e-3)


def test_filter_turns_a_paper_collision_into_a_safe_run() -> None:
    """Draw 5 of suite-1: the paper's follower touches the obstacle at 50.35 s."""
    pytest.importorskip("qpsolvers")
    from formnav.baselines.run import run_baseline

    cfg = _suite(6, 70.0)["paper"][5]
    plain, _ = run_baseline([cfg], baseline_settings())
    filtered, extra = run_baseline([cfg], baseline_settings(cbf=True))
    before, after = run_metrics(plain, 0), run_metrics(filtered, 0)
    assert before["outcome"]["first_collision_s"] == pytest.approx(50.35)
    assert after["outcome"]["first_collision_s"] is None
    assert after["collisions"] == 0
    assert after["outcome"]["time_below_r_int_s"] == 0.0
    assert extra["filter_periods"][0] > 0
    assert extra["filter_fallbacks"][0] == 0


def test_orca_drives_the_fleet_through_the_loop() -> None:
    _needs("navground")
    from formnav.baselines.run import run_baseline

    cfg = load_scenario("avoid-formation")
    log, _ = run_baseline([cfg], baseline_settings(controller="orca"), keep="log")
    m = run_metrics(log, 0)
    assert m["outcome"]["outcome"] == "success"  # the leader at its goal, followers on nodes
    assert m["collisions"] == 0
    # the log holds the samples, as a plain run's does (plots and animations read it)
    every = cfg.time.log_every
    assert log["x"].shape == (cfg.time.steps // every, 1, 3)
    assert log.t[1] == pytest.approx(every * cfg.time.dt)
    reach = 1.5 * every * cfg.time.dt  # the last sample is at most one interval old
    assert (
        np.hypot(log["x"][-1, 0] - log.final.x[0], log["y"][-1, 0] - log.final.y[0]).max() <= reach
    )


def test_obstacles_become_navground_primitives_that_hold_them() -> None:
    from formnav.baselines.navground import obstacle_primitives
    from formnav.sensing.world import build_world

    cfg = load_scenario("cluttered")
    assert {o.kind for o in cfg.obstacles} >= {"circle", "ellipse", "rectangle", "polygon"}
    world = build_world(cfg.obstacles)
    for spec, geom in zip(cfg.obstacles, world.geometries, strict=True):
        discs, segments = obstacle_primitives(spec, 32)
        if discs:
            ((x, y, r),) = discs
            assert shapely.Point(x, y).buffer(r, quad_segs=256).buffer(1e-6).contains(geom)
        else:
            ring = shapely.Polygon([s[:2] for s in segments])
            assert ring.buffer(1e-6).contains(geom), spec.kind


def test_disc_holds_the_footprint() -> None:
    from formnav.sensing.world import footprint_corners

    cfg = load_scenario("paper")
    ahead, radius = disc_geometry([cfg])
    corners = footprint_corners(np.array(0.0), np.array(0.0), np.array(0.0), cfg.vehicle)
    assert np.hypot(corners[:, 0] - ahead[0], corners[:, 1]).max() == pytest.approx(radius[0])


# --------------------------------------------------------------------------- study


def test_comparison_stores_resumes_and_tabulates(tmp_path: Any) -> None:
    _needs("navground")
    pytest.importorskip("pyarrow")
    from formnav.baselines.study import (
        StudyError,
        load_runs,
        run_comparison,
        summary,
        write_markdown,
    )

    out = tmp_path / "cmp"
    walls = run_comparison(out, samples=2, labels=("paper", "orca+cbf"), workers=1)
    assert set(walls) == {"paper", "orca+cbf"}
    stamp = (out / "paper.parquet").stat().st_mtime_ns
    assert run_comparison(out, samples=2, labels=("paper",), workers=1) == {}  # stored
    assert (out / "paper.parquet").stat().st_mtime_ns == stamp
    table = load_runs(out)
    assert len(table) == 2 * 2 * 3  # controllers × runs × vehicles
    # each row carries its draw's sampled values, the same for every controller
    draws = table.groupby(["controller", "sample"])["control.gains.kd"].first().unstack(0)
    assert (draws["paper"] == draws["orca+cbf"]).all()
    assert draws["paper"].between(0.5, 1.5).all()
    df = summary(table)
    assert list(df.index) == ["paper", "orca+cbf"]
    assert (df.runs == 2).all()
    assert df.loc["paper", "filter"] == 0.0
    assert 0.0 <= df.loc["paper", "converged"] <= 100.0
    with pytest.raises(StudyError, match="samples"):  # a folder of other runs is refused
        run_comparison(out, samples=3, labels=("paper",), workers=1)
    dest = write_markdown(out, tmp_path / "b.md", command=["formnav", "baselines"])
    text = dest.read_text()
    assert "| `orca+cbf` | 2 |" in text
    assert "formnav baselines" in text


def test_cli_rejects_an_unknown_controller(tmp_path: Any) -> None:
    res = subprocess.run(
        [sys.executable, "-m", "formnav.cli", "baselines", "-o", str(tmp_path), "--only", "dwa"],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert res.returncode == 2
    assert "unknown controller 'dwa'" in res.stderr
    assert "orca+cbf" in res.stderr


def test_run_command_with_a_baseline_controller(tmp_path: Any, capsys: Any) -> None:
    """``formnav run --controller orca --cbf`` writes a run directory that says so."""
    _needs("navground")
    pytest.importorskip("qpsolvers")
    import json

    from formnav.cli import main
    from formnav.results.log import RunLog

    out = tmp_path / "run"
    args = ["run", "avoid-formation", "--set", "time.duration=20", "-o", str(out), "-q"]
    assert main([*args, "--controller", "orca", "--cbf", "--no-figures"]) == 0
    info = json.loads((out / "run.json").read_text())
    assert info["controller"] == "orca"
    assert info["cbf_filter"] is True
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["outcome"]["outcome"] == "timeout"  # 20 s: still on its way
    log = RunLog.load(out / "log.npz")
    assert log["x"].shape[0] == 2000 // load_scenario("avoid-formation").time.log_every
    assert main([*args, "--controller", "hl", "--engine", "numpy"]) == 2
    assert "compiled loop" in capsys.readouterr().err
