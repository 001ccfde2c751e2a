"""The step pipeline: batch invariance (exact), shape polymorphism, determinism, record timing.

STYLE §3.6 point 6: stacking runs into one batch must not change any of them, bit for bit.
Every comparison here is ``np.array_equal``: on this platform the kernels give the same
last bit whatever the array size (no loosening was needed).
"""

from __future__ import annotations

import numpy as np
import pytest

from formnav import load_scenario, simulate, simulate_batch
from formnav.config import ScenarioConfig
from formnav.model.vehicle import integrate_arc
from formnav.results.log import RunLog
from formnav.sim.records import StepRecord
from formnav.sim.state import build_setup, initial_state
from formnav.sim.step import step
from runcache import SharedRun

SHORT = ["time.duration=4"]
#: Formation scenarios with their switches moved early so that short runs see them.
EARLY_SWITCHES = "formation.switches=[{at_s: 1.5, to: Fn}, {at_s: 3, to: F}]"


def _single_vehicle_batch() -> list[ScenarioConfig]:
    """Five N = 1 runs: different starts, gains, limits and target kinds in one batch."""
    return [
        load_scenario("target-line", [*SHORT, "fleet.leader.start.y=0.7"]),
        load_scenario("target-circle", [*SHORT, "control.gains.kd=1.5", "control.eps_s=0.1"]),
        load_scenario("target-static", [*SHORT, "fleet.leader.start.theta_deg=10"]),
        load_scenario(
            "target-line", [*SHORT, "fleet.leader.target.speed=0.6", "vehicle.a_max=0.5"]
        ),
        load_scenario(
            "target-circle",
            [*SHORT, "fleet.leader.target.direction=right", "fleet.leader.target.center=[0, -10]"],
        ),
    ]


def _formation_batch() -> list[ScenarioConfig]:
    """Three N = 3 formations with uneven switch lists (2, 0 and 1 switches)."""
    return [
        load_scenario("formation-switch", [*SHORT, EARLY_SWITCHES]),
        load_scenario(
            "formation-straight",
            [*SHORT, "fleet.followers.offset=[-1.0, 0.5]", "control.gains.kx=0.15"],
        ),
        load_scenario(
            "formation-switch",
            [*SHORT, "formation.switches=[{at_s: 0.8, to: Fn}]", "fleet.leader.start.y=1.0"],
        ),
    ]


def _large_formation_batch() -> list[ScenarioConfig]:
    """Two N = 60 fleets, above the dense/k-d-tree switch of the penalty (48 vehicles)."""
    common = [
        "time.duration=2",
        "fleet.followers.count=59",
        "formation.shapes={V: {kind: v, dh: 1.5, dl: 1.5}, column: {kind: line, dh: 2.0}}",
    ]
    return [
        load_scenario(
            "formation-large",
            [*common, "fleet.followers.r_int=2.2", "formation.switches=[{at_s: 1, to: column}]"],
        ),
        load_scenario(
            "formation-large",
            [*common, "fleet.followers.r_int=2.0", "fleet.followers.offset=[-0.5, 0.3]"],
        ),
    ]


def _avoid_batch() -> list[ScenarioConfig]:
    """Three avoid-single runs: avoiding from 2.8 s, from 1.5 s (two obstacles), never."""
    short = ["time.duration=6"]
    return [
        load_scenario(
            "avoid-single",
            [*short, "obstacles=[{kind: ellipse, center: [15, 0.5], a: 3, b: 1.5, omega_deg: 30}]"],
        ),
        load_scenario(
            "avoid-single",
            [
                *short,
                "fleet.leader.start.y=0.5",
                "obstacles=[{kind: circle, center: [13, 1.5], radius: 2},"
                " {kind: rectangle, center: [30, -3], length: 4, width: 2}]",
            ],
        ),
        load_scenario("avoid-single", [*short, "obstacles=[]"]),
    ]


def _assert_member_equal(batch: RunLog, b: int, alone: RunLog) -> None:
    assert alone.shape[1] == 1
    np.testing.assert_array_equal(batch.t, alone.t)
    for name, values in alone.data.items():
        assert np.array_equal(batch[name][:, b], values[:, 0], equal_nan=True), name


# ------------------------------------------------------------------ batch invariance


@pytest.mark.parametrize(
    "make", [_single_vehicle_batch, _formation_batch, _large_formation_batch, _avoid_batch]
)
def test_simulate_batch_mixed_members_equal_each_run_alone(make, engine: str) -> None:  # type: ignore[no-untyped-def]
    configs = make()
    batch = simulate_batch(configs, engine=engine)
    assert batch.shape[1] == len(configs)
    for b, cfg in enumerate(configs):
        _assert_member_equal(batch, b, simulate(cfg, engine=engine))
    # the members really are different runs
    assert not np.array_equal(batch["x"][:, 0], batch["x"][:, 1])


def test_simulate_batch_large_formation_exercises_penalty(engine: str) -> None:
    """Guard for the N = 60 case above: vehicles do come within R_ext of each other."""
    log = simulate(_large_formation_batch()[0], engine=engine)
    assert np.isfinite(log["nearest"]).any()
    assert log["psi"].min() < 1.0


def test_simulate_batch_avoid_members_start_avoiding_at_different_times(engine: str) -> None:
    """Guard for the obstacle case above: NaN cycles and avoidance onsets differ by member."""
    log = simulate_batch(_avoid_batch(), engine=engine)
    mode = log["mode"][:, :, 0]
    onsets = [int(np.argmax(mode[:, b] == 1)) for b in (0, 1)]
    assert 0 < onsets[1] < onsets[0]
    assert not mode[:, 2].any()
    assert np.isnan(log["cycle"][:, 2]).all()
    assert np.isnan(log["cycle"][: onsets[0], 0]).all()
    assert np.isfinite(log["cycle"][onsets[1] :, 1]).all()


def test_step_batch_state_equals_each_member_stepped_alone() -> None:
    """One call of step() on a (B, N) state equals B calls on (1, N) states, field by field."""
    configs = _formation_batch()
    setup, state = build_setup(configs), initial_state(configs)
    alone = [(build_setup([c]), initial_state([c])) for c in configs]
    for _ in range(120):  # past the switch of member 2 at 0.8 s
        state, rec = step(state, setup)
        stepped = []
        for s_alone, st_alone in alone:
            stepped.append(step(st_alone, s_alone))
        alone = [(a[0], st) for a, (st, _) in zip(alone, stepped, strict=True)]
        for b, (_, rec_b) in enumerate(stepped):
            for name in StepRecord.__dataclass_fields__:
                got = np.asarray(getattr(rec, name))[b]
                want = np.asarray(getattr(rec_b, name))[0]
                assert np.array_equal(got, want, equal_nan=True), name
    assert int(state.formation.switches[2]) == 1


# --------------------------------------------------------------- shape polymorphism


def _straight_without_penalty(followers: int) -> ScenarioConfig:
    vehicles = ["{id: F1, r_int: 2.2}", "{id: F2, r_int: 2.0}"][:followers]
    nodes_f = ["[-4.0, -2.0]", "[-4.0, 2.0]"][:followers]
    nodes_fn = ["[-6.0, 0.0]", "[-3.0, 0.0]"][:followers]
    shapes = (
        f"formation.shapes={{F: {{kind: explicit, nodes: [{', '.join(nodes_f)}]}}, "
        f"Fn: {{kind: explicit, nodes: [{', '.join(nodes_fn)}]}}}}"
    )
    return load_scenario(
        "formation-straight",
        [
            *SHORT,
            "penalty.enabled=false",
            f"fleet.followers.vehicles=[{', '.join(vehicles)}]",
            shapes,
        ],
    )


@pytest.fixture(scope="module")
def fleets_without_penalty(engine: str) -> dict[int, RunLog]:
    """The same leader with 0, 1 and 2 followers, penalty off (vehicles do not interact)."""
    return {n: simulate(_straight_without_penalty(n), engine=engine) for n in (0, 1, 2)}


def test_step_leader_column_independent_of_fleet_size(
    fleets_without_penalty: dict[int, RunLog],
) -> None:
    """N = 1, 2, 3: without the penalty the leader's record is the same to the last bit."""
    logs = fleets_without_penalty
    assert [logs[n].shape[2] for n in (0, 1, 2)] == [1, 2, 3]
    for n in (1, 2):
        for name in ("x", "y", "theta", "v", "gamma", "v_raw", "gamma_raw", "d", "lyapunov"):
            assert np.array_equal(logs[n][name][:, :, 0], logs[0][name][:, :, 0]), (n, name)


def test_step_follower_column_independent_of_other_followers(
    fleets_without_penalty: dict[int, RunLog],
) -> None:
    logs = fleets_without_penalty
    for name in ("x", "y", "theta", "v", "gamma", "target_x", "target_y", "d", "h", "l"):
        assert np.array_equal(logs[2][name][:, :, 1], logs[1][name][:, :, 1]), name
    assert logs[2]["v"][:, 0, 1].max() > 0.1  # the follower does move


# ---------------------------------------------------------------------- determinism


@pytest.fixture(scope="module")
def switch_run(engine: str, shared_run: SharedRun) -> tuple[ScenarioConfig, RunLog]:
    cfg = load_scenario("formation-switch", [*SHORT, EARLY_SWITCHES])
    return cfg, shared_run(cfg, engine)


def test_simulate_same_scenario_twice_gives_identical_logs(
    switch_run: tuple[ScenarioConfig, RunLog],
    engine: str,
) -> None:
    cfg, first = switch_run
    second = simulate(cfg, engine=engine)
    assert first.data.keys() == second.data.keys()
    np.testing.assert_array_equal(first.t, second.t)
    for name in first.data:
        assert np.array_equal(first[name], second[name], equal_nan=True), name
        assert first[name].dtype == second[name].dtype, name
    for name in ("x", "y", "theta", "v", "gamma", "stopped"):
        assert np.array_equal(getattr(first.final, name), getattr(second.final, name)), name
    assert (first.final.t, first.final.k) == (second.final.t, second.final.k)


# -------------------------------------------------------------------- record timing


def test_record_pose_is_state_at_t_and_commands_are_applied_over_step(
    switch_run: tuple[ScenarioConfig, RunLog],
) -> None:
    """Integrating record k's commands from record k's pose gives record k+1's pose exactly."""
    cfg, log = switch_run
    lb = cfg.vehicle.wheelbase
    x, y, theta = integrate_arc(
        log["x"][:-1],
        log["y"][:-1],
        log["theta"][:-1],
        log["v"][:-1],
        log["gamma"][:-1],
        lb,
        log.dt,
    )
    assert np.array_equal(x, log["x"][1:])
    assert np.array_equal(y, log["y"][1:])
    assert np.array_equal(theta, log["theta"][1:])
    # ... and the last record's commands give the final state
    last = integrate_arc(
        log["x"][-1], log["y"][-1], log["theta"][-1], log["v"][-1], log["gamma"][-1], lb, log.dt
    )
    for got, name in zip(last, ("x", "y", "theta"), strict=True):
        assert np.array_equal(got, getattr(log.final, name)), name
    np.testing.assert_array_equal(log.final.v, log["v"][-1])


def test_record_first_pose_is_the_start_and_times_are_k_dt(
    switch_run: tuple[ScenarioConfig, RunLog],
) -> None:
    cfg, log = switch_run
    start = initial_state([cfg])
    for name in ("x", "y", "theta"):
        assert np.array_equal(log[name][0], getattr(start, name)), name
    np.testing.assert_allclose(log.t, np.arange(log.shape[0]) * cfg.time.dt, rtol=0, atol=1e-12)
    assert log.final.k == cfg.time.steps


def test_record_speed_respects_acceleration_limit_from_previous_command(
    switch_run: tuple[ScenarioConfig, RunLog],
) -> None:
    cfg, log = switch_run
    v_prev = np.concatenate((initial_state([cfg]).v[None], log["v"][:-1]))
    dv = np.abs(log["v"] - v_prev)
    assert dv.max() <= cfg.vehicle.a_max * cfg.time.dt * (1 + 1e-12)
    assert dv.max() > 0.5 * cfg.vehicle.a_max * cfg.time.dt  # the limit is reached


def test_step_returns_batch_shaped_record_and_advances_time() -> None:
    configs = _formation_batch()
    state = initial_state(configs)
    new, rec = step(state, build_setup(configs))
    assert (new.k, new.t) == (1, configs[0].time.dt)
    batch_level = {"cycle": (3, 5), "m": (3,)}  # the leader's limit cycle and direction
    for name in StepRecord.__dataclass_fields__:
        assert np.shape(getattr(rec, name)) == batch_level.get(name, (3, 3)), name
    assert np.isnan(rec.cycle).all()  # no obstacles: never avoided
    assert np.isfinite(rec.m).all()
    assert np.array_equal(rec.x, state.x)
    assert np.array_equal(rec.v, new.v)
    assert np.array_equal(rec.gamma, new.gamma)
