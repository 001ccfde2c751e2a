"""Run outcomes and safety margins from the run monitor (formnav.sim.monitor, results.outcomes).

Constructed cases of each outcome, the runs that merely wait (follower 1 in ``paper``),
the monitor's figures against the shapely metrics of the same runs on both engines, the
loop's metrics (:func:`run_metrics`) equal to the log's (:func:`compute_metrics`), the
summary's warnings and ``formnav run --fail-on``.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from formnav import load_scenario, simulate
from formnav.cli import main
from formnav.results.log import RunLog
from formnav.results.metrics import compute_metrics, run_metrics
from formnav.results.outcomes import OUTCOMES, classify, warnings
from formnav.results.report import summary_table
from formnav.sim.monitor import PAIR_VEHICLES_MAX
from formnav.sim.state import build_setup, initial_state
from formnav.sim.step import step
from runcache import SharedRun

FM = "formation.shapes.Fm={kind: explicit, nodes: [[-4.0, 2.0], [-4.0, -2.0]]}"
SIDE_SWAP = [FM, "formation.switches=[{at_s: 20, to: Fm}]"]
CASES = {
    # the paper's run: follower 1 waits behind follower 2 (psi = 0) and arrives
    "paper": ("paper", [], "success"),
    "paper-short": ("paper", ["time.duration=30"], "timeout"),
    # followers swap sides, meet and stall for good while the leader tracks its sine
    "side-swap": ("formation-switch", ["time.duration=120", *SIDE_SWAP], "deadlock"),
    # the same crossing without the penalty: their footprints touch
    "crossing": (
        "formation-switch",
        ["time.duration=40", *SIDE_SWAP, "penalty.enabled=false"],
        "collision",
    ),
    # no avoidance: the leader drives through the obstacle
    "no-avoidance": ("avoid-single", ["avoidance.enabled=false"], "collision"),
    # ellipses, rectangles and a polygon; reconfigurations and avoidance on and off
    "cluttered": ("cluttered", [], "success"),
}


@pytest.fixture(scope="module", params=list(CASES))
def case(request: pytest.FixtureRequest, engine: str, shared_run: SharedRun) -> tuple[str, RunLog]:
    scenario, overrides, expected = CASES[request.param]
    return expected, shared_run(load_scenario(scenario, overrides), engine)


def test_outcome_of_each_constructed_case(case: tuple[str, RunLog]) -> None:
    expected, log = case
    out = classify(log)
    assert out["outcome"] == expected
    assert out["outcome"] in OUTCOMES
    if expected == "success":
        assert all(out["settled"].values())
        assert out["first_collision_s"] is None
    if all(out["settled"].values()):  # also after a collision (crossing: both end on their nodes)
        _assert_time_to_goal(log, out)
    else:
        assert out["time_to_goal_s"] is None
    if expected == "deadlock":
        assert not out["settled"]["F1"]
        assert not out["settled"]["F2"]
        assert out["settled"][
            "L"
        ]  # the leader tracks its reference: it is the formation that froze
        assert 20.0 < out["deadlocked_since_s"] < 40.0
        assert out["stalled_time_s"]["F1"] > 60.0
    if expected == "collision":
        assert out["first_collision_s"] is not None
        assert out["vehicle_obstacle_contacts"] + out["vehicle_vehicle_contacts"] >= 1


def _assert_time_to_goal(log: RunLog, out: dict[str, object]) -> None:
    """Each vehicle's settled time against the last logged step with ``d`` outside the tolerance.

    Oracle perception and no faults: the logged ``d`` is the distance the monitor judges
    (to the leader's static goal, to a follower's node).
    """
    cfg = log.configs[0]
    since = out["settled_since_s"]
    assert isinstance(since, dict)
    for i, vid in enumerate(log.vehicle_ids()):
        tol = cfg.outcome.goal_tolerance if i == 0 else cfg.outcome.node_tolerance
        outside = np.flatnonzero(log["d"][:, 0, i] >= tol)
        expected = log.t[outside[-1]] + log.dt if outside.size else 0.0
        assert since[vid] == pytest.approx(expected, abs=1e-9), vid
    assert out["time_to_goal_s"] == max(since.values())


def test_monitor_agrees_with_the_shapely_metrics(case: tuple[str, RunLog]) -> None:
    """Online contacts, pair distances and clearances equal the log-based metrics."""
    _, log = case
    out, metrics = classify(log), compute_metrics(log)
    assert out["vehicle_obstacle_contacts"] == metrics["vehicle_obstacle_collisions"]
    assert out["vehicle_vehicle_contacts"] == metrics["vehicle_vehicle_collisions"]
    if metrics["min_distance_any_pair_m"] is None:  # a single vehicle
        assert out["min_pair_distance_m"] is None
    else:
        assert out["min_pair_distance_m"] == pytest.approx(
            metrics["min_distance_any_pair_m"], rel=0, abs=1e-9
        )
    for pair, dist in metrics["min_distance_m"].items():
        a, b = (log.vehicle_ids().index(v) for v in pair.split("-"))
        assert log.final.stats.pair_min[0, a, b] == pytest.approx(dist, rel=0, abs=1e-9)
    for i, vid in enumerate(log.vehicle_ids()):
        expected = metrics["min_point_clearance_m"].get(vid)
        if expected is not None and expected > 0.0:
            got = log.final.stats.min_clearance[0, i]
            assert got == pytest.approx(expected, rel=0, abs=1e-7)
    radii = np.asarray(log.configs[0].r_int)
    x, y = log["x"][:, 0], log["y"][:, 0]
    below = np.zeros(x.shape[0], dtype=bool)
    for i in range(len(radii)):
        for j in range(i + 1, len(radii)):
            below |= np.hypot(x[:, i] - x[:, j], y[:, i] - y[:, j]) < min(radii[i], radii[j])
    assert out["time_below_r_int_s"] == pytest.approx(below.sum() * log.dt, abs=1e-9)


#: Shapely sees circles and ellipses as inscribed 512-gons (within 2e-5·a of the curve):
#: its footprint clearances may exceed the loop's exact ones by that much.
POLYGON_SAGITTA = 2e-5


def _assert_same(online: object, logged: object, path: str, clearance_tol: float) -> None:
    """``run_metrics`` against ``compute_metrics``, key by key (floats to rounding)."""
    if isinstance(logged, dict):
        assert isinstance(online, dict)
        for key, value in logged.items():
            assert key in online, f"{path}{key} missing from run_metrics"
            _assert_same(online[key], value, f"{path}{key}.", clearance_tol)
    elif isinstance(logged, list):
        assert isinstance(online, list), path
        assert len(online) == len(logged), path
        for j, (p, q) in enumerate(zip(online, logged, strict=True)):
            _assert_same(p, q, f"{path}{j}.", clearance_tol)
    elif isinstance(logged, float) and path.startswith("min_clearance_m."):
        assert isinstance(online, float)
        assert logged - clearance_tol <= online <= logged + 1e-9, path
    elif isinstance(logged, float):
        assert online == pytest.approx(logged, rel=1e-9, abs=1e-9), path
    else:
        assert online == logged, path


def test_loop_metrics_equal_the_logged_metrics(case: tuple[str, RunLog]) -> None:
    """Every figure the loop accumulates equals the same figure from the log's samples."""
    _, log = case
    cfg = log.configs[0]
    radii = [getattr(o, "radius", None) or getattr(o, "a", 0.0) for o in cfg.obstacles]
    tol = POLYGON_SAGITTA * max([*radii, 0.0]) + 1e-9
    online, logged = run_metrics(log), compute_metrics(log)
    _assert_same(online, logged, "", tol)
    assert online["events_truncated"] is False


def test_loop_metrics_do_not_depend_on_the_log() -> None:
    """Without samples (``keep="none"``) or with sparse ones, the loop's metrics are the same."""
    cfg = load_scenario("cluttered", ["time.duration=60"])
    full = run_metrics(simulate(cfg))
    sparse = run_metrics(
        simulate(load_scenario("cluttered", ["time.duration=60", "time.log_every=7"]))
    )
    bare = simulate(cfg, keep="none")
    assert bare.t.size == 0
    assert run_metrics(bare) == full
    assert sparse == full
    assert full["reconfigurations"] >= 1
    assert full["avoidance_on_s"]


def test_waiting_is_not_a_deadlock() -> None:
    """Follower 1 in ``paper`` waits with psi = 0 while the leader drives on: no stall."""
    log = simulate("paper")
    assert (log["psi"][:, 0, 1] == 0.0).sum() * log.dt > 5.0  # it did wait
    out = classify(log)
    assert out["outcome"] == "success"
    assert out["stalled_time_s"] == {}
    assert out["deadlock_time_s"] == 0.0
    # a window shorter than its wait reports the stall, but the run still succeeds
    short = classify(simulate(load_scenario("paper", ["outcome.deadlock_window=2"])))
    assert short["outcome"] == "success"
    assert short["stalled_time_s"].get("F1", 0.0) > 0.0
    assert any("F1 was stalled" in w for w in warnings(short))


def test_non_finite_state_is_flagged() -> None:
    cfg = load_scenario("paper", ["time.duration=1"])
    setup, state = build_setup([cfg]), initial_state([cfg])
    bad = state.x.copy()
    bad[0, 2] = np.nan
    new, _ = step(replace(state, x=bad), setup)
    assert new.stats.t_non_finite[0] == 0.0


def test_summary_warns_and_fail_on_exits_3(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["run", "formation-switch", "--no-figures", "--set", "time.duration=40"]
    args += [f"--set={o}" for o in (*SIDE_SWAP, "penalty.enabled=false")]
    assert main([*args, "-o", str(tmp_path / "a"), "--fail-on", "deadlock"]) == 0
    text = capsys.readouterr().out
    assert "outcome: COLLISION" in text
    assert "WARNING: collision at t =" in text
    assert "WARNING: R_int breached: pair F1-F2" in text
    assert main([*args, "-o", str(tmp_path / "b"), "--fail-on", "collision", "-q"]) == 3
    err = capsys.readouterr().err
    assert "--fail-on collision: the run shows collision" in err
    assert (tmp_path / "b" / "metrics.json").is_file()  # the outputs are written first
    assert main([*args, "-o", str(tmp_path / "c"), "--fail-on", "r_int", "-q"]) == 3
    with pytest.raises(SystemExit):
        main([*args, "-o", str(tmp_path / "d"), "--fail-on", "crash"])
    assert "unknown 'crash'" in capsys.readouterr().err


def test_tolerance_within_d_stop_is_refused() -> None:
    from formnav.scenario import ScenarioError

    with pytest.raises(ScenarioError, match=r"outcome\.goal_tolerance.*d_stop"):
        load_scenario("paper", ["outcome.goal_tolerance=0.3"])


def test_summary_of_a_success_has_no_warning() -> None:
    text = summary_table(compute_metrics(simulate("paper")))
    assert "outcome: SUCCESS" in text
    assert "WARNING" not in text


@pytest.mark.parametrize("penalty", ["true", "false"])
def test_large_fleet_pair_skipping_misses_nothing(penalty: str) -> None:
    """Above 12 vehicles the monitor skips pairs that cannot matter: still exact, from every pair.

    The reference is every pair's distance at every logged step (``log_every = 1``): the
    fleet's smallest distance, the smallest margin to the pair's smaller ``R_int`` and the
    time with some pair below it.  Without the penalty, and with ``R_int`` above the
    column's 3.5 m spacing, pairs come closer than ``R_int``.
    """
    sets = ["time.duration=45", f"penalty.enabled={penalty}"]
    if penalty == "false":
        sets += ["fleet.followers.r_int=3.8", "fleet.leader.r_int=3.8"]
    cfg = load_scenario("formation-large", sets)
    n = len(cfg.fleet.followers.resolved()) + 1
    assert n > PAIR_VEHICLES_MAX
    log = simulate(cfg)
    x, y = log["x"][:, 0, :], log["y"][:, 0, :]
    st = log.final.stats
    iu, ju = np.triu_indices(n, 1)
    d = np.hypot(x[:, ju] - x[:, iu], y[:, ju] - y[:, iu])  # (T, pairs)
    out = classify(log)
    assert out["min_pair_distance_m"] == pytest.approx(d.min(), abs=1e-12)
    radii = np.asarray(build_setup([cfg]).r_int)[0]
    r_pair = np.minimum(radii[iu], radii[ju])
    assert out["min_pair_margin_to_r_int_m"] == pytest.approx((d - r_pair).min(), abs=1e-12)
    below = (d < r_pair).any(axis=1).sum() * log.dt
    assert out["time_below_r_int_s"] == pytest.approx(below, abs=1e-9)
    if penalty == "false":
        assert below > 0.0  # the case exercised pairs inside R_int
    assert st.pair_next[0].max() > 0.0  # pairs were skipped
    assert 0 < st.pair_listed[0, 0] < n * (n - 1) // 2  # and the list held only some


def test_pair_list_holds_every_pair_within_its_span() -> None:
    """A large fleet's pair list (grid of cells) against every pair's distance.

    The points are clustered (several per cell, empty cells between), the list made
    three times as they move (the grid's order kept from one list to the next); a
    non-finite position lists every pair; a pair in contact that leaves the list is
    no longer marked as touching.
    """
    from formnav.sim.monitor import PAIR_HORIZON_M, _list_pairs

    rng = np.random.default_rng(7)
    n = 80
    centres = rng.uniform(-40.0, 40.0, (8, 2))
    pts = centres[rng.integers(0, 8, n)] + rng.normal(0.0, 2.5, (n, 2))
    cells = np.full((2, n), -1, dtype=np.int64)
    pair_list = np.zeros(n * (n - 1) // 2, dtype=np.int64)
    listed = np.array([-1])
    touching = np.zeros((n, n), dtype=bool)
    iu, ju = np.triu_indices(n, 1)
    got: list[tuple[int, int]] = []
    for trial in range(3):
        x, y = pts[:, 0].copy(), pts[:, 1].copy()
        if trial == 2:
            i0, j0 = got[0]  # a listed pair in contact leaves the list
            touching[i0, j0] = True
            x[j0] = x[i0] + 200.0
        travelled = np.full(n, float(trial))
        # span: max(fleet minimum 1.2, R_int 1.0 + margin 0.4, R_int, reach 1.6) + horizon
        _list_pairs(x, y, np.ones(n), travelled, 1.6, 1.2, 0.4, touching, pair_list, listed,
                    np.zeros(n), cells)  # fmt: skip
        span = 1.6 + PAIR_HORIZON_M
        d = np.hypot(x[ju] - x[iu], y[ju] - y[iu])
        want = {(int(i), int(j)) for i, j, dd in zip(iu, ju, d, strict=True) if dd <= span}
        got = [(int(c) // n, int(c) % n) for c in pair_list[: listed[0]]]
        assert len(got) == len(set(got))
        assert set(got) == want
        assert 20 < len(want) < len(iu) // 4  # clustered: some pairs, far from all
        pts += rng.normal(0.0, 0.3, (n, 2))
    assert (i0, j0) not in got
    assert not touching[i0, j0]
    x[5] = np.nan
    _list_pairs(x, y, np.ones(n), travelled, 1.6, 1.2, 0.4, touching, pair_list, listed,
                np.zeros(n), cells)  # fmt: skip
    assert listed[0] == len(iu)


def _every_step_minima(log: RunLog) -> tuple[np.ndarray, np.ndarray]:
    """Smallest point and footprint clearances, every logged step and obstacle evaluated."""
    from formnav.sensing.contact import footprint_into
    from formnav.sim.monitor import footprint_clearance, monitor_world, point_clearance

    setup = build_setup(list(log.configs))
    mw, mp = monitor_world(setup.worlds), setup.monitor
    x, y, th = (np.asarray(log[k][:, 0], dtype=np.float64) for k in ("x", "y", "theta"))
    n_obs = int(mw.n_obstacles[0])
    n = x.shape[1]
    min_p, min_q = np.full(n, np.inf), np.full(n, np.inf)
    quad, line = np.zeros((4, 2)), np.zeros(9)
    near_t, near_k = np.full(n_obs, np.nan), np.full(n_obs, -2, dtype=np.int64)
    for k in range(x.shape[0]):
        for i in range(n):
            footprint_into(quad, x[k, i], y[k, i], th[k, i], mp.length, mp.width, mp.rear_overhang)
            for o in range(n_obs):
                gap = footprint_clearance(quad, o, mw.prim[0], mw.ellipses[0], mw.edges[0], line)
                min_q[i] = min(min_q[i], gap)
                c, s = mw.rot[0, o, 0], mw.rot[0, o, 1]
                dist = point_clearance(
                    x[k, i],
                    y[k, i],
                    mw.enclosing[0, o],
                    c,
                    s,
                    near_t,
                    near_k,
                    o,
                    np.int64(-2),
                    line,
                )
                min_p[i] = min(min_p[i], dist)
    return min_p, min_q


@pytest.mark.parametrize(
    ("scenario", "overrides"),
    [
        ("avoid-formation", ["time.duration=47.13"]),  # not a whole number of blocks
        ("cluttered", ["time.duration=30"]),
        ("paper", ["time.duration=25"]),  # follower 1 waits: blocks of one pose
        # every vehicle starts beside a small square and drives away from it: the first
        # block's walk back from its last pose meets a new minimum at every step, and
        # takes the steps left best first (point and footprint, circle and polygons)
        (
            "avoid-formation",
            [
                "time.duration=20",
                "obstacles=[{kind: circle, center: [-8.0, -1.5], radius: 1.5}, {kind: "
                "rectangle, center: [-2.0, 0.5], length: 0.8, width: 0.8}, {kind: polygon, "
                "vertices: [[-9, 2], [-7, 2], [-8, 4]]}]",
            ],
        ),
    ],
)
def test_block_minima_equal_every_step_evaluated(scenario: str, overrides: list[str]) -> None:
    """The smallest clearances, looked at in blocks of steps, are those of every step.

    :func:`formnav.sim.monitor.monitor_block` rules most steps out by bounds; every
    step of the log evaluated exactly with the same functions gives the same minima.
    """
    log = simulate(load_scenario(scenario, overrides))
    assert log["x"].shape[0] == log.configs[0].time.steps  # the poses the monitor saw
    min_p, min_q = _every_step_minima(log)
    stats = log.final.stats
    np.testing.assert_allclose(stats.min_fp[0], min_q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(stats.min_clearance[0], min_p, rtol=0, atol=1e-12)
