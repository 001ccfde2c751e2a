"""The compiled engine (``engine="numba"``) against the readable numpy engine.

Both engines call the same kernels (compiled on scalars in one, vectorised in the
other); the compiled loop re-composes the stages of :func:`formnav.sim.step.step`.
These tests hold the two to the same runs: every recorded float field within
``RUN_ATOL`` over whole scenarios, every integer and boolean field (modes, shapes,
stop flags, feasibility) exactly, and the loop forms of the reductions (selection,
penalty) equal to their numpy originals on random inputs.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from formnav import load_scenario, packaged_scenarios, simulate, simulate_batch
from formnav.config import ScenarioConfig
from formnav.model.geometry import ellipse_signed_distance
from formnav.model.penalty import COMBINE_MIN, COMBINE_PRODUCT, SCOPE_ALL, SCOPE_FRONT
from formnav.reference.behaviour import boundary_distance, select_obstacle, way_blocked
from formnav.reference.penalty import inter_vehicle_penalty as np_penalty
from formnav.results.log import RECORD_FIELDS, RunLog
from formnav.sim.run import EngineError, choose_engine
from runcache import SharedRun

fk = pytest.importorskip("formnav.model.penalty")
fe = pytest.importorskip("formnav.behaviour.ellipse")

#: Whole runs: largest difference of a recorded float between the engines.  The kernels
#: agree to a few ulps per call (numba's and numpy's libm differ in the last bit); over a
#: closed-loop run of 10^4 steps that stays below 1e-9 on every scenario here.
RUN_ATOL = 1e-8

#: Every packaged scenario (oracle perception; ``corridor`` and ``urban`` also scan for the
#: corridor trigger, ``urban`` follows a path).
PACKAGED = sorted(packaged_scenarios())


def assert_same_runs(a: RunLog, b: RunLog, atol: float = RUN_ATOL) -> None:
    assert a.t.shape == b.t.shape
    np.testing.assert_array_equal(a.t, b.t)
    for name in RECORD_FIELDS:
        x, y = a.data[name], b.data[name]
        assert x.shape == y.shape, name
        if x.dtype.kind == "f":
            np.testing.assert_allclose(x, y, rtol=0, atol=atol, err_msg=name)
        else:
            np.testing.assert_array_equal(x, y, err_msg=name)
    for name in ("x", "y", "theta", "v", "gamma"):
        np.testing.assert_allclose(
            getattr(a.final, name), getattr(b.final, name), rtol=0, atol=atol, err_msg=name
        )
    np.testing.assert_array_equal(a.final.stopped, b.final.stopped)
    np.testing.assert_array_equal(a.final.formation.shape, b.final.formation.shape)
    np.testing.assert_array_equal(a.final.formation.switches, b.final.formation.switches)
    np.testing.assert_array_equal(a.final.avoid.active, b.final.avoid.active)


def _short(name: str, seconds: float | None = None) -> ScenarioConfig:
    cfg = load_scenario(name)
    if seconds is not None and cfg.time.duration > seconds:
        cfg = load_scenario(name, [f"time.duration={seconds}"])
    return cfg


#: Compared over their first minute only: from about 77 s a follower's steering chatters
#: between consecutive steps (−0.22 → +0.52 → +0.06 rad), which amplifies last-bit
#: differences until the engines end millimetres apart (a known limit of the paper's law).
CHATTERING = {"wedge-5": 60.0}


@pytest.mark.slow
@pytest.mark.parametrize("name", PACKAGED)
def test_whole_runs_agree(name: str, shared_run: SharedRun) -> None:
    """Whole packaged runs, full duration: the runs the smoke test checks, shared with it.

    (``make test-fast`` leaves these out; its engine comparisons are the shorter runs below.)
    """
    cfg = _short(name, CHATTERING.get(name))
    assert_same_runs(shared_run(cfg, "numpy"), shared_run(cfg, "numba"))


@pytest.mark.slow
def test_paper_metrics_identical_between_engines(shared_run: SharedRun) -> None:
    from formnav.results.metrics import compute_metrics

    cfg = load_scenario("paper")
    ma = compute_metrics(shared_run(cfg, "numpy"))
    mb = compute_metrics(shared_run(cfg, "numba"))
    assert_close_metrics(ma, mb)


def assert_close_metrics(a: object, b: object, path: str = "") -> None:
    """Metrics equal: floats to 1e-9, everything else exactly, recursively."""
    if isinstance(a, dict):
        assert isinstance(b, dict), path
        assert a.keys() == b.keys(), path
        for key in a:
            assert_close_metrics(a[key], b[key], f"{path}.{key}")
    elif isinstance(a, list | tuple):
        assert isinstance(b, list | tuple), path
        assert len(a) == len(b), path
        for i, (u, w) in enumerate(zip(a, b, strict=True)):
            assert_close_metrics(u, w, f"{path}[{i}]")
    elif isinstance(a, float) and not isinstance(a, bool):
        assert b == pytest.approx(a, rel=1e-9, abs=1e-9, nan_ok=True), path
    else:
        assert a == b, path


def _heterogeneous_batch() -> list[ScenarioConfig]:
    """Nine ``avoid-formation`` runs of 40 s, each with its own gains, speed and start."""
    rng = np.random.default_rng(3)
    return [
        load_scenario(
            "avoid-formation",
            [
                "time.duration=40",
                f"control.gains.kd={rng.uniform(0.5, 1.5)}",
                f"vehicle.v_max={rng.uniform(1.0, 2.0)}",
                f"fleet.leader.start.y={rng.uniform(-1, 1)}",
                f"formation.sfr.k_r={rng.uniform(0.1, 0.4)}",
            ],
        )
        for _ in range(9)  # >= PARALLEL_MIN_BATCH: the parallel loop
    ]


def test_heterogeneous_parallel_batch_is_each_run_alone() -> None:
    """The threaded loop over a batch gives every member the bits of its run alone."""
    configs = _heterogeneous_batch()
    batch = simulate_batch(configs, engine="numba")
    for b, cfg in enumerate(configs):
        single = simulate(cfg, engine="numba")
        for name in RECORD_FIELDS:
            np.testing.assert_array_equal(single.data[name][:, 0], batch.data[name][:, b])


@pytest.mark.slow
def test_heterogeneous_batch_matches_the_numpy_engine() -> None:
    configs = _heterogeneous_batch()
    assert_same_runs(simulate_batch(configs, engine="numpy"), simulate_batch(configs))


def test_keep_none_records_nothing_and_ends_in_the_same_state() -> None:
    cfg = load_scenario("formation-switch", ["time.duration=30"])
    full = simulate(cfg, engine="numba")
    bare = simulate(cfg, engine="numba", keep="none")
    bare_np = simulate(cfg, engine="numpy", keep="none")
    assert bare.t.size == bare_np.t.size == 0
    assert list(bare.data) == list(bare_np.data) == list(RECORD_FIELDS)
    for name in RECORD_FIELDS:
        assert bare.data[name].shape == bare_np.data[name].shape, name
        assert bare.data[name].shape[0] == 0
        assert bare.data[name].shape[1:] == full.data[name].shape[1:], name
        assert bare.data[name].dtype == full.data[name].dtype == bare_np.data[name].dtype
    np.testing.assert_allclose(bare_np.final.x, bare.final.x, atol=RUN_ATOL)
    np.testing.assert_array_equal(full.final.x, bare.final.x)
    np.testing.assert_array_equal(full.final.theta, bare.final.theta)


def test_log_decimation_samples_the_same_steps() -> None:
    cfg = load_scenario("avoid-single", ["time.duration=20", "time.log_every=7"])
    a, b = simulate(cfg, engine="numpy"), simulate(cfg, engine="numba")
    assert a.t.size == b.t.size == -(-2000 // 7)
    assert_same_runs(a, b)


@pytest.mark.parametrize(
    ("name", "overrides"),
    [
        ("avoid-formation", ["perception.mode=lidar", "time.duration=60"]),
        ("cluttered", ["perception.mode=lidar", "time.duration=50"]),
        ("paper", ["perception.mode=lidar", "lidar.noise_sigma=0.02", "lidar.dropout=0.05",
                   "time.duration=50"]),
        ("corridor", ["time.duration=80"]),
        ("corridor", ["time.duration=40", "perception.mode=lidar"]),
        ("urban", ["time.duration=60"]),
    ],
)  # fmt: skip
def test_lidar_perception_corridor_and_paths_agree(name: str, overrides: list[str]) -> None:
    cfg = load_scenario(name, overrides)
    a, b = simulate(cfg, engine="numpy"), simulate(cfg, engine="numba")
    assert_same_runs(a, b)
    ta, tb = a.final.tracks[0], b.final.tracks[0]
    assert [t.id for t in ta] == [t.id for t in tb]
    for u, w in zip(ta, tb, strict=True):
        np.testing.assert_allclose(tuple(u.ellipse), tuple(w.ellipse), atol=1e-9)
        np.testing.assert_allclose(u.points, w.points, atol=1e-9)
    if "perception.mode=lidar" in overrides and name != "corridor":
        assert ta  # the run did detect something


def test_full_track_store_reruns_with_more_room_and_matches_numpy() -> None:
    from formnav.sim.run import _simulate

    cfg = load_scenario("cluttered", ["perception.mode=lidar", "time.duration=60"])
    log = _simulate((cfg,), False, None, "numba", "log", max_tracks=1)
    reference = simulate(cfg, engine="numpy")
    assert len(reference.final.tracks[0]) > 1  # a store of 1 track did overflow
    assert_same_runs(reference, log)
    assert [t.id for t in log.final.tracks[0]] == [t.id for t in reference.final.tracks[0]]


def test_optimal_assignment_runs_on_both_engines_alike() -> None:
    """The SciPy assignment is called from the one composition, compiled or interpreted."""
    mirrored = [
        "time.duration=24",
        "formation.shapes.Fm={kind: explicit, nodes: [[-4.0, 2.0], [-4.0, -2.0]]}",
        "formation.switches=[{at_s: 20, to: Fm}]",
    ]
    cfg = load_scenario("formation-switch", [*mirrored, "formation.assignment=optimal"])
    compiled, interpreted = simulate(cfg, engine="numba"), simulate(cfg, engine="numpy")
    assert (compiled.engine, interpreted.engine) == ("numba", "numpy")
    assert_same_runs(interpreted, compiled)
    plain = simulate(load_scenario("formation-switch", mirrored))
    assert compiled["shape"][-1, 0, 0] == plain["shape"][-1, 0, 0] == 2  # both switched to Fm
    np.testing.assert_allclose(compiled["l"][-1, 0], -plain["l"][-1, 0])  # nodes kept / swapped


def test_unknown_engine_or_keep_is_refused_with_the_key() -> None:
    assert choose_engine("auto") == "numba"
    assert choose_engine("numpy") == "numpy"
    with pytest.raises(EngineError, match="engine: unknown engine 'fortran'"):
        choose_engine("fortran")
    with pytest.raises(EngineError, match="keep: unknown value"):
        simulate("target-line", keep="everything")


# ------------------------------------------------------------------ kernels on random inputs
ellipse = st.tuples(
    st.floats(-20, 20), st.floats(-20, 20), st.floats(0.3, 6), st.floats(0.3, 6),
    st.floats(-np.pi, np.pi),
)  # fmt: skip
point = st.tuples(st.floats(-30, 30), st.floats(-30, 30))


@settings(max_examples=300, deadline=None)
@given(p=point, q=point, e=ellipse, grow=st.floats(0, 3))
def test_way_blocked_matches_numpy(p, q, e, grow) -> None:
    grown = np.array([e[0], e[1], e[2] + grow, e[3] + grow, e[4]])
    expected = bool(way_blocked(p[0], p[1], q[0], q[1], grown))
    assert fe.way_blocked(p[0], p[1], q[0], q[1], e, grow) == expected


@settings(max_examples=300, deadline=None)
@given(p=point, e=ellipse, axis=st.booleans())
def test_ellipse_distance_matches_numpy(p, e, axis) -> None:
    arr = np.array([e])
    ref = float(ellipse_signed_distance(p[0], p[1], arr)[0])
    got = fe.ellipse_signed_distance(p[0], p[1], e, axis)
    # the numpy call adds the axis starts only when the point is inside one of the
    # ellipses of the call; with a single ellipse that is exactly "inside this one"
    inside = ref < 0.0
    assert (got < 0.0) == inside or abs(ref) < 1e-12
    if axis == inside:
        assert got == pytest.approx(ref, abs=1e-12)
    elif axis:  # more starts than numpy: the nearest root can only be nearer
        assert abs(got) <= abs(ref) + 1e-12
    else:  # fewer starts than numpy
        assert abs(got) >= abs(ref) - 1e-12


@settings(max_examples=200, deadline=None)
@given(
    p=point,
    goal=point,
    obstacles=st.lists(ellipse, min_size=0, max_size=8),
    detect=st.floats(1.0, 15.0),
    grow=st.floats(0.0, 3.0),
)
def test_select_obstacle_matches_numpy(p, goal, obstacles, detect, grow) -> None:
    obs = np.array(obstacles, dtype=np.float64).reshape(-1, 5)
    dist = boundary_distance(p[0], p[1], obs, detect)
    expected = select_obstacle(p[0], p[1], goal[0], goal[1], obs, dist, detect, grow)
    work = np.zeros((2, max(len(obstacles), 1)))
    got = fe.select_obstacle(
        p[0], p[1], goal[0], goal[1], obs, obs.shape[0], detect, grow, work[0], work[1]
    )
    assert got == expected


@pytest.mark.parametrize("n", [2, 3, 7, 48, 49, 200, 1000])
@pytest.mark.parametrize(("combine", "scope"), [(COMBINE_MIN, SCOPE_ALL),
                                                (COMBINE_PRODUCT, SCOPE_FRONT)])  # fmt: skip
def test_penalty_matches_numpy_dense_and_grid(n: int, combine: int, scope: int) -> None:
    rng = np.random.default_rng(n + 10 * combine)
    side = 2.0 * np.sqrt(n)
    x, y = rng.uniform(0, side, (1, n)), rng.uniform(0, side, (1, n))
    x[0, 1], y[0, 1] = x[0, 0] + 1.1, y[0, 0] + 0.2  # at least one close pair
    theta = rng.uniform(-np.pi, np.pi, (1, n))
    theta[0, 0] = 0.0  # vehicle 1 ahead of vehicle 0 (front scope)
    r_int = rng.uniform(0.8, 1.4, (1, n))
    psi_ref, near_ref = np_penalty(x, y, theta, r_int, 1.5, combine, scope)
    psi, near = np.ones(n), np.ones(n)
    keys, order = np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64)
    for _ in range(2):  # second call: insertion sort from the previous order
        fk.fleet_penalty_into(
            x[0], y[0], theta[0], r_int[0], 1.5, combine, scope, psi, near, keys, order
        )
        np.testing.assert_allclose(psi, psi_ref[0], rtol=1e-14, atol=1e-15)
        np.testing.assert_array_equal(near, near_ref[0])
        if n > 48:  # the grid path keeps its sort order for the next call
            assert sorted(order) == list(range(n))
    assert (psi < 1.0).any()  # the test saw close pairs
