"""Metrics on hand-made logs and on short real runs."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from formnav.results.log import RECORD_FIELDS, RunLog
from formnav.results.metrics import compute_metrics, time_to_converge
from formnav.scenario import load_scenario
from formnav.sim.run import simulate
from formnav.sim.state import initial_state
from runcache import SharedRun

VEHICLE_KEYS = {
    "final_d_m",
    "final_etheta_deg",
    "final_ey_m",
    "d_at_s",
    "max_d_m",
    "time_to_converge_s",
    "stop_time_s",
    "max_abs_gamma_deg",
    "gamma_saturated_fraction",
    "max_gamma_step_deg",
    "v_saturated_fraction",
    "max_v_mps",
    "distance_travelled_m",
    "penalty_stop_time_s",
    "min_psi",
    "rms_d_after_converge_m",
    "max_d_after_converge_m",
    "rms_etheta_after_converge_deg",
    "max_etheta_after_converge_deg",
    "node_infeasible_steps",
}
TOP_KEYS = {
    "scenario",
    "duration_s",
    "steps",
    "vehicles_count",
    "non_finite_values",
    "min_distance_m",
    "min_distance_any_pair_m",
    "r_int_m",
    "r_ext_m",
    "reconfigurations",
    "settling_time_s",
    "collisions",
    "vehicle_obstacle_collisions",
    "vehicle_vehicle_collisions",
    "min_clearance_m",
    "min_point_clearance_m",
    "time_in_avoidance_s",
    "avoidance_on_s",
    "avoidance_off_s",
    "outcome",
    "vehicles",
}
UNIT_SUFFIXES = ("_m", "_s", "_deg", "_mps")
#: Keys without a unit, so without a unit suffix: text, flags, counts, fractions, ψ.
DIMENSIONLESS_TOP_KEYS = {
    "scenario",
    "steps",
    "vehicles_count",
    "non_finite_values",
    "reconfigurations",
    "collisions",
    "vehicle_obstacle_collisions",
    "vehicle_vehicle_collisions",
    "outcome",
    "vehicles",
}
#: Keys of the ``outcome`` block without a unit.
DIMENSIONLESS_OUTCOME_KEYS = {
    "outcome",
    "settled",
    "closest_pair",
    "vehicle_vehicle_contacts",
    "vehicle_obstacle_contacts",
}
DIMENSIONLESS_VEHICLE_KEYS = {
    "gamma_saturated_fraction",
    "v_saturated_fraction",
    "min_psi",
    "node_infeasible_steps",
}
GMAX = math.radians(30.0)
#: Values of a lone vehicle that are not zero: no penalty, no neighbour, feasible node.
LONE_DEFAULTS = {"psi": 1.0, "nearest": math.inf, "feasible": True}


def _hand_log(dt: float = 0.5, **arrays: list[float]) -> RunLog:
    """A one-vehicle RunLog built from hand-written per-sample values.

    Quantities not given are zero, except those of :data:`LONE_DEFAULTS` and the
    leader's limit cycle ``cycle``, NaN as in a run that never avoids.  Shapes are
    those of a real log: ``(T, 1, 1)``, ``cycle`` ``(T, 1, 5)`` and ``m`` ``(T, 1)``.
    """
    samples = len(next(iter(arrays.values())))
    cfg = load_scenario(
        "target-line", [f"time.dt={dt}", f"time.duration={samples * dt}", "fleet.leader.start.v=0"]
    )
    data = {}
    for name in RECORD_FIELDS:
        dtype = {"mode": np.int64, "shape": np.int64, "stopped": np.bool_, "feasible": np.bool_}
        if name == "cycle":
            default = np.full((samples, 5), np.nan)
        else:
            default = np.full(samples, LONE_DEFAULTS.get(name, 0))
        values = np.asarray(arrays.get(name, default), dtype=dtype.get(name, np.float64))
        per_sample = {"cycle": (1, 5), "m": (1,)}.get(name, (1, 1))
        data[name] = values.reshape(samples, *per_sample)
    assert set(arrays) <= set(data), set(arrays) - set(data)
    one = np.zeros((1, 1))
    final = replace(
        initial_state([cfg]),
        t=samples * dt,
        k=samples,
        x=one,
        y=one,
        theta=one,
        v=one,
        gamma=one,
        stopped=one > 0,
    )
    return RunLog(t=np.arange(samples) * dt, data=data, final=final, configs=(cfg,))


# --------------------------------------------------------------------------- time_to_converge


def test_time_to_converge_reentering_band_counts_last_entry():
    t = np.arange(5.0)
    d = np.array([1.0, 0.05, 1.0, 0.05, 0.01])
    assert time_to_converge(t, d, np.zeros(5), 0.1, 0.1) == 3.0


def test_time_to_converge_outside_at_last_sample_is_none():
    t = np.arange(4.0)
    d = np.array([0.01, 0.01, 0.01, 0.5])
    assert time_to_converge(t, d, np.zeros(4), 0.1, 0.1) is None


def test_time_to_converge_never_inside_is_none():
    t = np.linspace(0.0, 1.0, 6)
    assert time_to_converge(t, np.full(6, 2.0), np.full(6, 0.5), 0.1, 0.1) is None


def test_time_to_converge_inside_from_start_is_first_time():
    t = np.array([2.5, 3.0, 3.5])
    assert time_to_converge(t, np.full(3, 0.01), np.full(3, -0.01), 0.1, 0.1) == 2.5


def test_time_to_converge_heading_out_of_band_delays_convergence():
    t = np.arange(5.0)
    d = np.full(5, 0.01)
    etheta = np.array([0.0, -0.3, 0.0, -0.2, 0.05])
    assert time_to_converge(t, d, etheta, 0.1, 0.1) == 4.0


def test_time_to_converge_band_edges_are_outside():
    t = np.arange(3.0)
    assert time_to_converge(t, np.array([0.1, 0.0, 0.0]), np.zeros(3), 0.1, 0.1) == 1.0
    assert time_to_converge(t, np.zeros(3), np.array([0.0, 0.0, -0.1]), 0.1, 0.1) is None


def test_time_to_converge_empty_input_is_none():
    empty = np.array([])
    assert time_to_converge(empty, empty, empty, 0.1, 0.1) is None


# --------------------------------------------------------------------------- hand-made RunLog


def test_compute_metrics_hand_log_final_and_max_values():
    log = _hand_log(
        d=[3.0, 5.0, 1.0, 0.5],
        etheta=[0.0, 0.2, 0.1, -math.radians(2.0)],
        ey=[0.0, 0.0, 0.0, -0.25],
        gamma=[0.0, 0.1, -0.3, -0.2],
        v=[0.2, 0.7, 1.1, 0.9],
    )
    m = compute_metrics(log)["vehicles"]["L"]
    assert m["final_d_m"] == 0.5
    assert m["final_etheta_deg"] == pytest.approx(2.0)
    assert m["final_ey_m"] == 0.25
    assert m["max_d_m"] == 5.0
    assert m["max_abs_gamma_deg"] == pytest.approx(math.degrees(0.3))
    assert m["max_gamma_step_deg"] == pytest.approx(math.degrees(0.4))
    assert m["max_v_mps"] == 1.1
    assert m["time_to_converge_s"] is None


def test_compute_metrics_hand_log_converges_in_band():
    eps = math.radians(0.5)
    log = _hand_log(d=[1.0, 0.5, 0.05, 0.02], etheta=[0.0, 0.0, eps, -eps])
    assert compute_metrics(log)["vehicles"]["L"]["time_to_converge_s"] == 1.0


def test_compute_metrics_hand_log_gamma_saturated_fraction_counts_raw_at_limit():
    log = _hand_log(gamma_raw=[0.0, GMAX, -2.0, 0.1])
    assert compute_metrics(log)["vehicles"]["L"]["gamma_saturated_fraction"] == 0.5


def test_compute_metrics_hand_log_v_saturated_fraction_counts_both_limits():
    log = _hand_log(v_raw=[0.05, 0.1, 0.8, 1.5, 3.0])
    assert compute_metrics(log)["vehicles"]["L"]["v_saturated_fraction"] == pytest.approx(0.8)


def test_compute_metrics_hand_log_distance_is_sum_of_segments():
    log = _hand_log(x=[0.0, 3.0, 3.0, 0.0], y=[0.0, 4.0, 0.0, 0.0])
    assert compute_metrics(log)["vehicles"]["L"]["distance_travelled_m"] == pytest.approx(12.0)


def test_compute_metrics_hand_log_stop_time_needs_latch_and_zero_speed():
    log = _hand_log(stopped=[0, 1, 1, 1], v=[1.0, 0.5, 0.0, 0.0])
    assert compute_metrics(log)["vehicles"]["L"]["stop_time_s"] == 1.0
    never = _hand_log(stopped=[0, 0, 0, 0], v=[1.0, 0.0, 0.0, 0.0])
    assert compute_metrics(never)["vehicles"]["L"]["stop_time_s"] is None


def test_compute_metrics_hand_log_d_at_s_samples_nearest_and_none_outside():
    d = list(np.arange(30.0))  # t = 0, 0.5, ..., 14.5
    m = compute_metrics(_hand_log(d=d))["vehicles"]["L"]
    assert m["d_at_s"] == {"5": 10.0, "10": 20.0, "20": None, "40": None}


def test_compute_metrics_hand_log_non_finite_values_flagged():
    assert compute_metrics(_hand_log(d=[1.0, 2.0]))["non_finite_values"] is False
    assert compute_metrics(_hand_log(d=[1.0, 2.0], lyapunov=[0.0, np.nan]))["non_finite_values"]
    assert compute_metrics(_hand_log(d=[1.0, 2.0], lyapunov=[0.0, np.inf]))["non_finite_values"]


def test_compute_metrics_hand_log_nan_cycle_is_not_flagged_but_nan_m_is():
    """``cycle`` is NaN by design before the first avoidance; ``m`` must always be finite."""
    log = _hand_log(d=[1.0, 2.0])
    assert np.isnan(log["cycle"]).all()  # the guard: the NaN really is there
    assert compute_metrics(log)["non_finite_values"] is False
    assert compute_metrics(_hand_log(d=[1.0, 2.0], m=[1.0, np.nan]))["non_finite_values"] is True


def test_compute_metrics_hand_log_avoidance_times_from_leader_mode():
    m = compute_metrics(_hand_log(mode=[0, 1, 1, 0, 0, 1]))
    assert m["time_in_avoidance_s"] == 1.5  # three samples of dt = 0.5 s in mode 1
    assert m["avoidance_on_s"] == [0.5, 2.5]
    assert m["avoidance_off_s"] == [1.5]
    starts_on = compute_metrics(_hand_log(mode=[1, 1, 0]))
    assert starts_on["avoidance_on_s"] == [0.0]
    assert starts_on["avoidance_off_s"] == [1.0]


def test_compute_metrics_hand_log_without_obstacles_has_no_clearances_or_collisions():
    m = compute_metrics(_hand_log(d=[1.0, 2.0]))
    assert m["collisions"] == 0
    assert m["vehicle_obstacle_collisions"] == 0
    assert m["vehicle_vehicle_collisions"] == 0
    assert m["min_clearance_m"] == {"L": None}
    assert m["min_point_clearance_m"] == {"L": None}
    assert m["time_in_avoidance_s"] == 0.0
    assert (m["avoidance_on_s"], m["avoidance_off_s"]) == ([], [])


def test_compute_metrics_hand_log_nearest_inf_is_not_flagged_but_nan_is():
    """``nearest`` is inf by design when nobody is within R_ext; a NaN there is a fault."""
    assert compute_metrics(_hand_log(nearest=[np.inf, np.inf]))["non_finite_values"] is False
    assert compute_metrics(_hand_log(nearest=[np.inf, 3.0]))["non_finite_values"] is False
    assert compute_metrics(_hand_log(nearest=[np.inf, np.nan]))["non_finite_values"] is True


def test_compute_metrics_hand_log_penalty_stop_time_and_min_psi():
    m = compute_metrics(_hand_log(psi=[1.0, 0.0, 0.0, 0.5, 0.0]))["vehicles"]["L"]
    assert m["penalty_stop_time_s"] == 1.5  # three samples of dt = 0.5 s with ψ = 0
    assert m["min_psi"] == 0.0
    free = compute_metrics(_hand_log(psi=[1.0, 0.75, 1.0]))["vehicles"]["L"]
    assert free["penalty_stop_time_s"] == 0.0
    assert free["min_psi"] == 0.75


def test_compute_metrics_hand_log_node_infeasible_steps_counts_false():
    log = _hand_log(feasible=[True, False, False, True, False])
    assert compute_metrics(log)["vehicles"]["L"]["node_infeasible_steps"] == 3
    assert compute_metrics(_hand_log(d=[0.0, 0.0]))["vehicles"]["L"]["node_infeasible_steps"] == 0


def test_compute_metrics_hand_log_after_converge_from_first_band_entry():
    """RMS/max after convergence cover every sample from the *first* entry on, exits included."""
    half, fifth = math.radians(0.5), math.radians(0.2)
    log = _hand_log(d=[1.0, 0.05, 0.2, 0.03], etheta=[0.5, 0.0, half, -fifth])
    m = compute_metrics(log)["vehicles"]["L"]
    assert m["rms_d_after_converge_m"] == pytest.approx(math.sqrt((0.05**2 + 0.2**2 + 0.03**2) / 3))
    assert m["max_d_after_converge_m"] == 0.2
    assert m["rms_etheta_after_converge_deg"] == pytest.approx(math.sqrt((0.25 + 0.04) / 3))
    assert m["max_etheta_after_converge_deg"] == pytest.approx(0.5)


def test_compute_metrics_hand_log_after_converge_none_when_never_in_band():
    m = compute_metrics(_hand_log(d=[1.0, 0.5, 0.2]))["vehicles"]["L"]
    for key in (
        "rms_d_after_converge_m",
        "max_d_after_converge_m",
        "rms_etheta_after_converge_deg",
        "max_etheta_after_converge_deg",
    ):
        assert m[key] is None, key


def test_compute_metrics_hand_log_single_vehicle_fleet_keys():
    m = compute_metrics(_hand_log(d=[1.0, 2.0]))
    assert m["vehicles_count"] == 1
    assert m["min_distance_m"] == {}
    assert m["min_distance_any_pair_m"] is None
    assert m["r_int_m"] == {"L": 1.8}
    assert m["r_ext_m"] == 2.7
    assert m["reconfigurations"] == 0
    assert m["settling_time_s"] == {}


# --------------------------------------------------------------------------- real runs


@pytest.fixture(scope="module")
def line_metrics(engine: str, shared_run: SharedRun) -> dict:
    return compute_metrics(shared_run(load_scenario("target-line", ["time.duration=5"]), engine))


@pytest.fixture(scope="module")
def switch_log(engine: str, shared_run: SharedRun) -> RunLog:
    """formation-switch past its first switch (20 s): three vehicles, one reconfiguration."""
    return shared_run(load_scenario("formation-switch", ["time.duration=25"]), engine)


@pytest.fixture(scope="module")
def switch_metrics(switch_log: RunLog) -> dict:
    return compute_metrics(switch_log)


def test_compute_metrics_short_run_has_documented_keys(line_metrics):
    assert set(line_metrics) == TOP_KEYS
    assert line_metrics["scenario"] == "target-line"
    assert line_metrics["duration_s"] == pytest.approx(5.0)
    assert line_metrics["steps"] == 500
    assert line_metrics["vehicles_count"] == 1
    assert line_metrics["non_finite_values"] is False
    assert set(line_metrics["vehicles"]) == {"L"}
    assert set(line_metrics["vehicles"]["L"]) == VEHICLE_KEYS
    # no obstacles: nothing to collide with or to avoid, no clearance to measure
    assert line_metrics["collisions"] == 0
    assert line_metrics["min_clearance_m"] == {"L": None}
    assert line_metrics["min_point_clearance_m"] == {"L": None}
    assert line_metrics["time_in_avoidance_s"] == 0.0
    assert line_metrics["avoidance_on_s"] == []
    assert line_metrics["avoidance_off_s"] == []


@pytest.fixture(scope="module")
def avoid_log(engine: str) -> RunLog:
    """avoid-single with its obstacle moved 15 m closer: one avoidance (≈ 3-20 s) in 25 s."""
    return simulate(
        load_scenario(
            "avoid-single",
            [
                "time.duration=25",
                "obstacles=[{kind: ellipse, center: [15.0, 0.5], a: 3.0, b: 1.5, omega_deg: 30}]",
            ],
        ),
        engine=engine,
    )


@pytest.fixture(scope="module")
def avoid_metrics(avoid_log: RunLog) -> dict:
    return compute_metrics(avoid_log)


def test_compute_metrics_obstacle_run_has_documented_keys(avoid_log, avoid_metrics):
    assert set(avoid_metrics) == TOP_KEYS
    assert set(avoid_metrics["vehicles"]["L"]) == VEHICLE_KEYS
    assert avoid_metrics["non_finite_values"] is False  # the NaN cycle before avoiding is fine
    assert np.isnan(avoid_log["cycle"][0]).all()  # the guard: the NaN really is there


def test_compute_metrics_obstacle_run_values_match_log(avoid_log, avoid_metrics):
    mode = avoid_log["mode"][:, 0, 0]
    assert (mode == 1).any()  # the guard: the leader does avoid
    assert avoid_metrics["time_in_avoidance_s"] == pytest.approx(np.count_nonzero(mode) * 0.01)
    on = avoid_log.t[1:][np.diff(mode) > 0]
    off = avoid_log.t[1:][np.diff(mode) < 0]
    assert avoid_metrics["avoidance_on_s"] == on.tolist()
    assert avoid_metrics["avoidance_off_s"] == off.tolist()
    assert len(avoid_metrics["avoidance_on_s"]) == len(avoid_metrics["avoidance_off_s"]) == 1
    assert 0.0 < avoid_metrics["avoidance_on_s"][0] < avoid_metrics["avoidance_off_s"][0]
    assert avoid_metrics["collisions"] == 0
    assert avoid_metrics["vehicle_obstacle_collisions"] == 0
    assert avoid_metrics["vehicle_vehicle_collisions"] == 0
    clearance = avoid_metrics["min_clearance_m"]["L"]
    point = avoid_metrics["min_point_clearance_m"]["L"]
    assert set(avoid_metrics["min_clearance_m"]) == {"L"}
    assert set(avoid_metrics["min_point_clearance_m"]) == {"L"}
    assert 0.0 < clearance < 5.0
    assert point > 0.0


@pytest.mark.parametrize("which", ["line", "switch", "avoid"])
def test_compute_metrics_short_run_keys_carry_units(request, which, engine):
    metrics = request.getfixturevalue(f"{which}_metrics")
    for key in metrics:
        if key in DIMENSIONLESS_TOP_KEYS:
            assert not key.endswith(UNIT_SUFFIXES), key
        else:
            assert key.endswith(UNIT_SUFFIXES), key
    for vehicle in metrics["vehicles"].values():
        for key in vehicle:
            if key in DIMENSIONLESS_VEHICLE_KEYS:
                assert not key.endswith(UNIT_SUFFIXES), key
            else:
                assert key.endswith(UNIT_SUFFIXES), key
        assert set(vehicle["d_at_s"]) == {"5", "10", "20", "40"}
    for key in metrics["outcome"]:
        assert key.endswith(UNIT_SUFFIXES) != (key in DIMENSIONLESS_OUTCOME_KEYS), key
    # the allow-lists name real keys, not stale ones
    assert set(metrics["outcome"]) >= DIMENSIONLESS_OUTCOME_KEYS
    assert set(metrics) >= DIMENSIONLESS_TOP_KEYS
    assert set(metrics["vehicles"]["L"]) >= DIMENSIONLESS_VEHICLE_KEYS


@pytest.mark.parametrize("which", ["line", "switch", "avoid"])
def test_compute_metrics_short_run_is_json_ready(request, which, engine):
    metrics = request.getfixturevalue(f"{which}_metrics")
    text = json.dumps(metrics, allow_nan=False)  # strict JSON: no NaN/Infinity literals
    assert json.loads(text) == metrics


def test_compute_metrics_target_line_never_saturates_gamma(line_metrics):
    m = line_metrics["vehicles"]["L"]
    assert m["gamma_saturated_fraction"] == 0.0
    assert m["max_abs_gamma_deg"] < 30.0


def test_compute_metrics_small_gamma_max_saturates_gamma(engine: str):
    log = simulate(
        load_scenario("target-line", ["time.duration=2", "vehicle.gamma_max_deg=5"]), engine=engine
    )
    m = compute_metrics(log)["vehicles"]["L"]
    assert m["gamma_saturated_fraction"] > 0.0
    assert m["max_abs_gamma_deg"] == pytest.approx(5.0)


def test_compute_metrics_real_run_values_match_log(engine: str):
    log = simulate(load_scenario("target-circle", ["time.duration=2"]), engine=engine)
    m = compute_metrics(log)["vehicles"]["L"]
    assert m["final_d_m"] == log["d"][-1, 0, 0]
    assert m["max_abs_gamma_deg"] == pytest.approx(np.degrees(np.abs(log["gamma"][:, 0, 0]).max()))
    assert m["max_v_mps"] == log["v"][:, 0, 0].max()


def test_compute_metrics_log_every_duration_is_simulated_time(engine: str):
    log = simulate(
        load_scenario("target-line", ["time.duration=1", "time.log_every=10"]), engine=engine
    )
    assert log.shape[0] == 10
    assert compute_metrics(log)["duration_s"] == pytest.approx(1.0)


# --------------------------------------------------------------------------- formation run


def test_compute_metrics_fleet_run_has_documented_keys(switch_metrics):
    assert set(switch_metrics) == TOP_KEYS
    assert switch_metrics["scenario"] == "formation-switch"
    assert switch_metrics["duration_s"] == pytest.approx(25.0)
    assert switch_metrics["steps"] == 2500
    assert switch_metrics["vehicles_count"] == 3
    assert list(switch_metrics["vehicles"]) == ["L", "F1", "F2"]
    for vehicle in switch_metrics["vehicles"].values():
        assert set(vehicle) == VEHICLE_KEYS
    # one entry per vehicle, None without obstacles; no footprints touch in this run
    assert switch_metrics["min_clearance_m"] == {"L": None, "F1": None, "F2": None}
    assert switch_metrics["min_point_clearance_m"] == {"L": None, "F1": None, "F2": None}
    assert switch_metrics["vehicle_vehicle_collisions"] == 0
    assert switch_metrics["collisions"] == 0


def test_compute_metrics_fleet_run_inf_nearest_is_not_a_non_finite_value(
    switch_log, switch_metrics
):
    assert np.isinf(switch_log["nearest"]).any()  # the guard: inf really occurs
    assert not np.isnan(switch_log["nearest"]).any()
    assert switch_metrics["non_finite_values"] is False


def test_compute_metrics_fleet_run_pair_distances_match_log(switch_log, switch_metrics):
    x, y = switch_log["x"][:, 0, :], switch_log["y"][:, 0, :]
    ids = ["L", "F1", "F2"]
    expected = {
        f"{ids[i]}-{ids[j]}": float(np.hypot(x[:, i] - x[:, j], y[:, i] - y[:, j]).min())
        for i, j in ((0, 1), (0, 2), (1, 2))
    }
    pairs = switch_metrics["min_distance_m"]
    assert pairs == expected
    assert list(pairs) == list(expected)
    assert switch_metrics["min_distance_any_pair_m"] == min(expected.values())


def test_compute_metrics_fleet_run_radii_and_reconfigurations(switch_metrics):
    assert switch_metrics["r_int_m"] == {"L": 1.8, "F1": 2.2, "F2": 2.0}
    assert switch_metrics["r_ext_m"] == 2.7
    assert switch_metrics["reconfigurations"] == 1  # the switch at 20 s; the one at 60 s not yet
    settling = switch_metrics["settling_time_s"]
    assert set(settling) == {"F1", "F2"}
    for times in settling.values():
        # one entry per switch that happened (scheduled, obstacle or corridor): 1 here
        assert len(times) == switch_metrics["reconfigurations"]
        assert all(t is None or 0.0 <= t <= 5.0 for t in times)


def test_compute_metrics_fleet_run_penalty_and_node_values_match_log(switch_log, switch_metrics):
    for i, vid in enumerate(["L", "F1", "F2"]):
        m = switch_metrics["vehicles"][vid]
        psi = switch_log["psi"][:, 0, i]
        assert m["min_psi"] == psi.min()
        assert m["penalty_stop_time_s"] == pytest.approx(np.count_nonzero(psi == 0.0) * 0.01)
        assert m["node_infeasible_steps"] == np.count_nonzero(~switch_log["feasible"][:, 0, i])
