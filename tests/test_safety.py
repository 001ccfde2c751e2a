"""Safety options beyond the paper (scenario section ``safety``, the ``robust`` preset).

The kernels on hand-made states, the preset's key filling, and each option on the
constructed case that makes the paper's method fail (``tests/cases``): a static goal
behind or beside the start, a follower entering the penalty band at ``v_max``, a node
that sweeps through an obstacle, a limit cycle tighter than the turning radius,
five and seven vehicles whose nodes swap sides and freeze, two followers that cross
at a column switch and stop face to face, and a column whose followers are out of order.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from formnav import ScenarioError, load_scenario, simulate
from formnav.behaviour.ellipse import growth_room
from formnav.behaviour.selection import (
    SIDE_COMMIT,
    AvoidState,
    follower_growth,
    follower_member,
    settle_side,
)
from formnav.behaviour.switching import SWAP_GAIN, FormationState, swap_member, swap_pair
from formnav.config import PRESETS
from formnav.model.control import forward_steering, tracking_errors
from formnav.model.limitcycle import drivable_growth
from formnav.model.params import VehicleLimits
from formnav.model.penalty import (
    SIDE_STEP_COS,
    braking_cap,
    fleet_ahead_into,
    fleet_back_offs_into,
    fleet_gaps_into,
    fleet_side_steps_into,
    side_step_steering,
)
from formnav.model.vehicle import actuator_response, rate_limit_steering
from formnav.results.log import RunLog
from formnav.results.metrics import compute_metrics
from formnav.results.outcomes import classify
from formnav.scenario import apply_preset
from formnav.sensing.contact import backs_away

CASES = Path(__file__).parent / "cases"
LIM = VehicleLimits(2.6, 0.1, 1.5, math.radians(30.0), 1.0, math.inf)
R_TURN = 2.6 / math.tan(math.radians(30.0))


def _run(name: str, *overrides: str, engine: str = "numba") -> tuple[RunLog, dict]:
    cfg = load_scenario(CASES / f"{name}.yaml", list(overrides))
    log = simulate(cfg, engine=engine)
    return log, compute_metrics(log)


# --------------------------------------------------------------------------- kernels


def test_forward_steering_turns_towards_a_target_behind_and_latches() -> None:
    behind_left = tracking_errors(0.0, 0.0, 0.0, -20.0, 5.0, math.pi, 1e-3)
    gamma, on = forward_steering(-0.3, -2.0, behind_left, 0.0, LIM, False, 1.0)
    assert bool(on)
    assert float(gamma) == pytest.approx(LIM.gamma_max)
    behind_right = tracking_errors(0.0, 0.0, 0.0, -20.0, -5.0, math.pi, 1e-3)
    gamma, on = forward_steering(0.3, -2.0, behind_right, 0.0, LIM, False, 1.0)
    assert bool(on)
    assert float(gamma) == pytest.approx(-LIM.gamma_max)
    # inside the left turning circle (centre (0, 4.5)): straight ahead first
    inside = tracking_errors(0.0, 0.0, 0.0, -1.0, 3.0, 0.0, 1e-3)
    gamma, on = forward_steering(0.3, -2.0, inside, 0.0, LIM, False, 1.0)
    assert bool(on)
    assert float(gamma) == 0.0
    # latched: the law's speed above v_min no longer releases it while the target is behind
    gamma, on = forward_steering(-0.3, 0.5, behind_left, 0.0, LIM, True, 1.0)
    assert bool(on)
    assert float(gamma) == pytest.approx(LIM.gamma_max)
    gamma, on = forward_steering(-0.3, 0.5, behind_left, 0.0, LIM, False, 1.0)
    assert not bool(on)
    assert float(gamma) == -0.3


def test_forward_steering_turns_towards_a_heading_only_target_far_off_the_heading() -> None:
    # the limit cycle's target sits at the vehicle and gives only a heading: 98 deg to the
    # left asks the law for a reversal, and its steering for that turns right
    for e_theta, side in ((math.radians(98.0), 1.0), (math.radians(-98.0), -1.0)):
        at = tracking_errors(0.0, 0.0, 0.0, 0.0, 0.0, e_theta, 1e-3)
        gamma, on = forward_steering(-side * LIM.gamma_max, -0.4, at, 0.75, LIM, False, 0.0)
        assert float(gamma) == pytest.approx(side * LIM.gamma_max)
        assert not bool(on)  # nothing latched
    # within 90 deg, or the law's speed at least v_min: the law's steering stays
    ahead = tracking_errors(0.0, 0.0, 0.0, 0.0, 0.0, math.radians(60.0), 1e-3)
    assert float(forward_steering(0.2, -0.4, ahead, 0.75, LIM, False, 0.0)[0]) == 0.2
    far = tracking_errors(0.0, 0.0, 0.0, 0.0, 0.0, math.radians(98.0), 1e-3)
    assert float(forward_steering(-0.2, 0.3, far, 0.75, LIM, False, 0.0)[0]) == -0.2


def test_forward_steering_keeps_the_law_when_the_target_catches_up_or_is_ahead() -> None:
    behind = tracking_errors(0.0, 0.0, 0.0, -1.0, 0.5, 0.0, 1e-3)
    gamma, on = forward_steering(0.2, -0.5, behind, 1.0, LIM, False, 1.0)  # v_T = 1 > v_min
    assert not bool(on)
    assert float(gamma) == 0.2
    ahead = tracking_errors(0.0, 0.0, 0.0, 5.0, 5.0, math.pi, 1e-3)
    gamma, on = forward_steering(0.2, -0.5, ahead, 0.0, LIM, True, 1.0)
    assert not bool(on)
    assert float(gamma) == 0.2


def test_forward_steering_broadcasts_over_a_batch() -> None:
    e = tracking_errors(
        np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 3)),
        np.array([[-20.0, 5.0, -20.0], [-20.0, -20.0, 5.0]]),
        np.array([[5.0, 0.0, -5.0], [5.0, -5.0, 0.0]]), np.full((2, 3), math.pi), 1e-3,
    )  # fmt: skip
    gamma, on = forward_steering(np.zeros((2, 3)), -np.ones((2, 3)), e, 0.0, LIM, False, 1.0)
    assert gamma.shape == on.shape == (2, 3)
    assert on.tolist() == [[True, False, True], [True, True, False]]
    for b, i in np.ndindex(2, 3):
        g, o = forward_steering(
            0.0,
            -1.0,
            tracking_errors(0.0, 0.0, 0.0, float(e.ex[b, i]), float(e.ey[b, i]), math.pi, 1e-3),
            0.0,
            LIM,
            False,
            1.0,
        )
        assert (float(g), bool(o)) == (float(gamma[b, i]), bool(on[b, i]))


def test_rate_limit_steering_bounds_each_step() -> None:
    lim = LIM._replace(gamma_rate=math.radians(60.0))
    out = rate_limit_steering(np.array([0.5, -0.5, 0.001]), np.zeros(3), lim, 0.01)
    step = math.radians(0.6)
    np.testing.assert_allclose(out, [step, -step, 0.001])
    np.testing.assert_array_equal(rate_limit_steering(0.5, 0.0, LIM, 0.01), 0.5)  # inf: none


def test_braking_cap_stops_within_the_gap() -> None:
    """Braking at a_max from the capped speed covers at most the gap (discrete steps)."""
    dt, a = 0.01, 1.0
    for gap in (0.05, 0.3, 1.0, 2.5):
        v = float(braking_cap(50.0, 0.0, gap, a, dt))  # from rest: the floor is 0
        travelled, speed = 0.0, v
        while speed > 0.0:
            travelled += speed * dt
            speed = max(speed - a * dt, 0.0)
        assert travelled <= gap + 1e-12
    assert float(braking_cap(1.5, 1.5, -0.2, a, dt)) == pytest.approx(1.49)  # a_max holds
    assert float(braking_cap(0.005, 0.0, -0.2, a, dt)) == 0.0


def test_drivable_growth_reaches_the_turning_radius() -> None:
    a = np.array([[6.0, 3.0], [10.0, 1.0]])
    b = np.array([[2.0, 3.0], [0.5, 0.8]])
    g = drivable_growth(a, b, R_TURN)
    big, small = np.maximum(a, b) + g, np.minimum(a, b) + g
    bend = small**2 / big
    assert np.all(bend >= R_TURN - 1e-9)
    tight = (np.minimum(a, b) ** 2 / np.maximum(a, b)) < R_TURN
    np.testing.assert_allclose(bend[tight], R_TURN, rtol=1e-12)  # the least growth
    assert np.all(g[~tight] == 0.0)


def test_ahead_penalty_ignores_vehicles_behind() -> None:
    x, y = np.array([0.0, -2.1]), np.zeros(2)
    theta = np.zeros(2)  # vehicle 1 follows vehicle 0, 2.1 m behind
    psi, near = np.ones(2), np.full(2, np.inf)
    fleet_ahead_into(x, y, theta, np.array([2.2, 2.0]), 2.7, psi, near)
    assert psi[0] == 1.0  # the one behind does not hold vehicle 0 (paper: psi = 0)
    assert psi[1] == pytest.approx((2.1 - 2.0) / 0.7)
    np.testing.assert_allclose(near, [2.1, 2.1])


def test_gaps_share_the_distance_only_where_both_close() -> None:
    r = np.array([2.0, 2.0])
    gap = np.zeros(2)
    # head-on: both close, half each; paper rule: half each whatever the headings
    fleet_gaps_into(np.array([0.0, 4.0]), np.zeros(2), np.array([0.0, math.pi]), r, 10.0,
                    True, gap)  # fmt: skip
    np.testing.assert_allclose(gap, [1.0, 1.0])
    # one behind the other, same heading: only the rear one closes, with the whole gap
    fleet_gaps_into(np.array([0.0, 4.0]), np.zeros(2), np.zeros(2), r, 10.0, True, gap)
    np.testing.assert_allclose(gap, [2.0, np.inf])
    fleet_gaps_into(np.array([0.0, 4.0]), np.zeros(2), np.zeros(2), r, 10.0, False, gap)
    np.testing.assert_allclose(gap, [1.0, 1.0])
    fleet_gaps_into(np.array([0.0, 40.0]), np.zeros(2), np.zeros(2), r, 10.0, False, gap)
    assert np.all(np.isinf(gap))  # beyond reach


def test_side_steps_turn_a_mutual_pair_away_from_each_other() -> None:
    r = np.array([2.0, 2.0])
    step = np.zeros(2)
    # facing each other, 2.35 m apart along x and 0.5 m across: both turn right
    x, y, th = np.array([0.0, 2.35]), np.array([0.0, 0.5]), np.array([0.0, math.pi])
    fleet_side_steps_into(x, y, th, r, 2.7, step)
    w = min(2.0 * (1.0 - (math.hypot(2.35, 0.5) - 2.0) / 0.7), 1.0)
    np.testing.assert_allclose(step, [-w, -w])
    # mirrored across the x axis: both turn left
    fleet_side_steps_into(x, -y, th, r, 2.7, step)
    np.testing.assert_allclose(step, [w, w])
    # one behind the other, same heading: no mutual wait, no side-step
    fleet_side_steps_into(np.array([0.0, 2.35]), np.zeros(2), np.zeros(2), r, 2.7, step)
    np.testing.assert_array_equal(step, [0.0, 0.0])
    # beyond R_ext: nothing; half-way into the band and closer: full lock
    fleet_side_steps_into(np.array([0.0, 2.8]), np.zeros(2), th, r, 2.7, step)
    np.testing.assert_array_equal(step, [0.0, 0.0])
    fleet_side_steps_into(np.array([0.0, 2.3]), np.zeros(2), th, r, 2.7, step)
    np.testing.assert_array_equal(np.abs(step), [1.0, 1.0])
    # j well inside the band, heading almost at i, seen from i at a bearing whose cosine
    # is half the fade's: the pair's weight halves; j on i's left, i on j's right
    bearing = math.acos(SIDE_STEP_COS / 2)
    xj, yj = 2.2 * math.cos(bearing), 2.2 * math.sin(bearing)
    th = np.array([0.0, bearing + math.pi + 0.05])
    fleet_side_steps_into(np.array([0.0, xj]), np.array([0.0, yj]), th, r, 2.7, step)
    np.testing.assert_allclose(step, [-0.5, 0.5])
    # beyond 90° of i's heading: no side-step for either
    fleet_side_steps_into(
        np.array([0.0, -0.1]), np.array([0.0, 2.2]), np.array([0.0, -math.pi / 2]), r, 2.7, step
    )
    np.testing.assert_array_equal(step, [0.0, 0.0])


def test_side_step_steering_blends_towards_full_lock() -> None:
    gamma = np.array([0.2, 0.2, -0.1, 0.3])
    step = np.array([0.0, 1.0, -0.5, -1.0])
    out = side_step_steering(gamma, step, 0.5)
    np.testing.assert_allclose(out, [0.2, 0.5, -0.3, -0.5])
    assert np.all(np.abs(out) <= 0.5)


# --------------------------------------------------------------------------- presets


def test_robust_preset_fills_only_what_the_file_leaves_out() -> None:
    cfg = load_scenario("paper", ["preset=robust"])
    for key, value in PRESETS["robust"].items():
        section, name = key.split(".")
        assert getattr(getattr(cfg, section), name) == value
    kept = load_scenario("paper", ["preset=robust", "safety.braking=false"])
    assert kept.safety.braking is False
    assert kept.safety.follower_avoidance is True
    paper = load_scenario("paper")
    assert paper.preset == "paper"
    assert paper.safety.reverse == "turn"
    assert not (paper.safety.braking)
    assert not (paper.safety.follower_avoidance)
    assert apply_preset({"preset": "robust", "safety": 3})["safety"] == 3  # left to the schema


def test_unknown_preset_names_the_key() -> None:
    with pytest.raises(ScenarioError) as exc:
        load_scenario("paper", ["preset=safe"])
    assert any(p.startswith("preset") and "robust" in p for p in exc.value.problems)


def test_dumped_robust_scenario_loads_back_equal() -> None:
    from formnav.scenario import dump_scenario, parse_yaml

    cfg = load_scenario("paper", ["preset=robust", "safety.braking=false"])
    again = load_scenario(parse_yaml(dump_scenario(cfg), "dump"))
    assert again == cfg


# --------------------------------------------------------------------------- runs


@pytest.mark.parametrize("case", ["goal-behind", "goal-beside"])
def test_a_goal_behind_or_beside_is_reached(case: str) -> None:
    _, paper = _run(case)
    assert paper["outcome"]["outcome"] == "success"
    _, literal = _run(case, "safety.reverse=clip")  # the literal law drives away
    assert literal["outcome"]["outcome"] == "timeout"
    assert literal["outcome"]["final_goal_distance_m"]["L"] > 20.0


def test_braking_keeps_r_int_for_a_pair_entering_the_band_at_v_max() -> None:
    log, paper = _run("band-at-vmax")
    assert paper["outcome"]["min_pair_distance_m"] < 2.0  # breach under the paper's order
    assert float(np.max(log.data["v"][:, 0, 1])) == pytest.approx(1.5)
    log, braked = _run("band-at-vmax", "safety.braking=true")
    o = braked["outcome"]
    assert o["min_pair_distance_m"] >= 2.0
    assert o["time_below_r_int_s"] == 0.0
    assert float(np.max(log.data["v"][:, 0, 1])) == pytest.approx(1.5)  # at v_max before
    dv = np.abs(np.diff(log.data["v"][:, 0, :], axis=0))
    assert float(dv.max()) <= 1.0 * 0.01 + 1e-12  # never brakes harder than a_max


def test_follower_avoidance_keeps_a_follower_off_an_obstacle_its_node_sweeps_through() -> None:
    _, paper = _run("sweep-through")
    assert paper["outcome"]["outcome"] == "collision"
    log, safe = _run("sweep-through", "safety.follower_avoidance=true")
    assert safe["outcome"]["outcome"] == "success"
    assert min(safe["min_clearance_m"].values()) > 0.25  # paper: 0 (contact)
    mode = log.data["mode"][:, 0, :]
    assert mode[:, 2].max() == 1
    assert mode[-1, 2] == 0
    assert not mode[:, 1].any()  # the other wing never needed to


def test_drivable_cycles_follow_the_turning_radius() -> None:
    _, paper = _run("tight-cycle")
    assert paper["outcome"]["outcome"] == "collision"
    log, safe = _run("tight-cycle", "safety.drivable_cycles=true")
    assert safe["outcome"]["outcome"] == "success"
    cyc = log.data["cycle"][:, 0]
    on = log.data["mode"][:, 0, 0] == 1
    a, b = np.maximum(cyc[on, 2], cyc[on, 3]), np.minimum(cyc[on, 2], cyc[on, 3])
    assert float(np.min(b**2 / a)) >= R_TURN - 1e-9


def test_growth_room_is_the_gap_between_bounding_circles() -> None:
    obs = np.array(
        [[0.0, 0.0, 3.0, 1.0, 0.0], [20.0, 0.0, 2.0, 2.0, 0.0], [0.0, 7.0, 3.5, 0.7, 0.0]]
    )
    assert math.isinf(growth_room(obs, 1, 0, 0.0, 0.0, 4.0, 2.0, 1.0))  # alone
    # obstacle 1 only: 20 − 2 (its radius) − 4 (the cycle's) − 1 (clearance)
    assert growth_room(obs, 2, 0, 0.0, 0.0, 4.0, 2.0, 1.0) == pytest.approx(13.0)
    assert growth_room(obs, 3, 0, 0.0, 0.0, 4.0, 2.0, 1.0) == 0.0  # a wall 7 m away
    assert growth_room(obs, 3, -1, 0.0, 0.0, 4.0, 2.0, 1.0) == 0.0  # its own obstacle too


WIDE_CORRIDOR = [f"obstacles.{k}.center.1={3.5 if k % 2 == 0 else -3.5}" for k in range(12)]


def test_drivable_cycles_keep_the_paper_size_between_walls() -> None:
    """corridor, 6 m between the walls (a draw of suite-5): grown to the turning radius,
    the leader's cycle round a wall segment reached the opposite wall, and it hit it."""
    over = [*WIDE_CORRIDOR, "fleet.leader.start.x=-0.346", "fleet.leader.start.y=-0.181",
            "fleet.followers.offset=[-0.887,-0.716]", "formation.sfr.k_r=0.481"]  # fmt: skip
    runs = {}
    for drivable in ("true", "false"):
        cfg = load_scenario(
            "corridor", ["preset=robust", f"safety.drivable_cycles={drivable}", *over]
        )
        log = simulate(cfg)
        runs[drivable] = (log, compute_metrics(log)["outcome"])
    log, outcome = runs["true"]
    assert outcome["outcome"] == "success"
    assert outcome["vehicle_obstacle_contacts"] == 0
    # no room between the walls: every cycle the leader drove keeps the size it has without
    # drivable cycles (the obstacle enlarged by M_v + R_f)
    sizes = {}
    for key, (run, _) in runs.items():
        on = run.data["mode"][:, 0, 0] == 1
        assert on.any()
        sizes[key] = np.unique(np.round(run.data["cycle"][on, 0, 2:4], 9), axis=0)
    np.testing.assert_array_equal(sizes["true"], sizes["false"])


def test_a_cycle_without_room_to_grow_is_warned_of_at_load_time(capsys) -> None:
    from formnav import scenario_warnings
    from formnav.cli import main

    warned = scenario_warnings(load_scenario("corridor", ["preset=robust"]))
    assert len(warned) == 12  # every wall segment: its neighbours leave no room
    assert warned[0].startswith("obstacles[0]: its limit cycle needs 2.76 m of growth")
    assert "leave 0.00 m" in warned[0]
    assert scenario_warnings(load_scenario("corridor")) == []  # paper: cycles not grown
    assert scenario_warnings(load_scenario("cluttered", ["preset=robust"])) == []  # room
    assert main(["validate", "corridor", "--set", "preset=robust"]) == 0
    err = capsys.readouterr().err
    assert err.count("formnav: warning: obstacles[") == 12


def test_yield_frees_a_vehicle_held_back_by_one_behind_it() -> None:
    """band-at-vmax: F1 comes up behind F2, and the paper's penalty holds both for good."""
    _, paper = _run("band-at-vmax")
    assert paper["outcome"]["outcome"] == "deadlock"
    assert paper["outcome"]["final_goal_distance_m"]["F2"] > 4.0  # held by F1 behind it
    _, freed = _run("band-at-vmax", "safety.deadlock=yield", "safety.braking=true")
    o = freed["outcome"]
    assert o["deadlock_time_s"] == 0.0
    assert o["time_below_r_int_s"] == 0.0
    assert o["final_goal_distance_m"]["F2"] < 0.1  # drove on to its node
    # F1's node is ahead of F2 in the same column: it cannot overtake, the run times out
    assert o["outcome"] == "timeout"


@pytest.mark.parametrize("case", ["deadlock-5", "deadlock-7", "v-mirror-5"])
def test_robust_preset_keeps_r_int_in_the_side_swap(case: str) -> None:
    _, paper = _run(case)
    assert paper["outcome"]["outcome"] in ("deadlock", "collision")
    _, robust = _run(case, "preset=robust")
    assert robust["outcome"]["time_below_r_int_s"] == 0.0
    assert robust["outcome"]["vehicle_vehicle_contacts"] == 0


def test_side_step_resolves_the_crossing_at_a_column_switch() -> None:
    """crossing: both followers head for the centre line and stop face to face under yield."""
    _, held = _run("crossing", "preset=robust", "safety.deadlock=yield")
    assert held["outcome"]["outcome"] == "deadlock"
    _, robust = _run("crossing", "preset=robust", "safety.deadlock=side_step")
    o = robust["outcome"]
    assert o["outcome"] == "success"
    assert o["time_below_r_int_s"] == 0.0
    assert o["vehicle_vehicle_contacts"] == 0
    assert o["vehicle_obstacle_contacts"] == 0
    assert o["deadlock_time_s"] == 0.0


@pytest.mark.parametrize("case", ["deadlock-5", "deadlock-7"])
def test_robust_preset_resolves_the_side_swap_freeze(case: str) -> None:
    _, held = _run(case, "preset=robust", "safety.deadlock=yield")
    assert held["outcome"]["outcome"] == "deadlock"
    _, robust = _run(case, "preset=robust")
    assert robust["outcome"]["outcome"] == "success"


def test_back_off_resolves_the_mirrored_v() -> None:
    """Two followers cross 8 m at v_max and meet almost head-on: too fast to side-step.

    The turning circle is too wide to leave the other's half-plane before both stop, so
    under side_step they stand face to face for good; under back_off one reverses.
    """
    _, held = _run("v-mirror-5", "preset=robust", "safety.deadlock=side_step")
    assert held["outcome"]["outcome"] == "deadlock"
    _, robust = _run("v-mirror-5", "preset=robust")  # back_off
    o = robust["outcome"]
    assert o["outcome"] == "success"
    assert o["time_below_r_int_s"] == 0.0
    assert o["vehicle_vehicle_contacts"] == 0


#: Draw 3 of level 2 (wedge-5): at the first column switch F3 crawls on its turn towards
#: a node that swept behind it while F4 comes in fast, and the two stand face to face.
LEVEL_2_DRAW_3 = [
    "preset=robust", "fleet.leader.start.y=0.5635422515304214",
    "fleet.leader.start.theta_deg=16.27814945306892",
    "fleet.followers.offset=[-0.7895167220385022,1.0449903549521502]",
    "control.gains.kd=1.2705591259103681", "control.gains.ko=8.334053227673202",
    "formation.sfr.k_r=0.3600314890508848", "obstacles.0.center=[30.0,3.8358181508274476]",
    "obstacles.1.center=[80.0,-3.6877637162007537]",
]  # fmt: skip


def test_back_off_resolves_the_converging_wait_at_a_column_switch(engine: str) -> None:
    side = simulate(load_scenario("wedge-5", [*LEVEL_2_DRAW_3, "safety.deadlock=side_step"]))
    assert classify(side)["outcome"] == "deadlock"
    log = simulate(load_scenario("wedge-5", LEVEL_2_DRAW_3), engine=engine)
    o = classify(log)
    assert o["outcome"] == "success"
    assert o["time_below_r_int_s"] == 0.0
    backed = log.data["v"][:, 0, 1:] < 0.0
    assert backed[:, 3].any()  # F4 alone, the later of the two
    assert not backed[:, :3].any()
    assert log.data["v"].min() >= -0.3 - 1e-12  # safety.back_off_speed


#: Draw 350 of level 1: F2 overshoots its node, which ends 2.5 m behind and to the left of
#: it, inside its turning circle, and stands 2 m from the leader at rest on its goal; F1,
#: at rest on its own node, is within F2's rear reach, so F2 may not back off.
LEVEL_1_DRAW_350 = [
    "preset=robust", "time.duration=200", "fleet.leader.start.x=-0.454158539400789",
    "fleet.leader.start.y=-0.8818377212021544",
    "fleet.leader.start.theta_deg=29.542345875463617",
    "fleet.followers.offset=[-0.2548924733675153,-0.2372869512989464]",
    "control.gains.kd=1.1728814268290124", "control.gains.kl=3.145160250929805",
    "control.gains.ko=6.709082256101265", "control.gains.kx=0.09890373772327549",
    "formation.sfr.k_r=0.29136471657728114",
    "obstacles=[{kind: ellipse, center: [45.0, -1.0], a: 4.0, b: 1.0, omega_deg: -60}]",
]  # fmt: skip


def test_reverse_back_reverses_onto_a_node_just_behind(engine: str) -> None:
    held = classify(simulate(load_scenario("avoid-formation", LEVEL_1_DRAW_350)))
    assert held["outcome"] == "deadlock"
    log = simulate(
        load_scenario("avoid-formation", [*LEVEL_1_DRAW_350, "safety.reverse=back"]),
        engine=engine,
    )
    o = classify(log)
    assert o["outcome"] == "success"
    assert o["time_below_r_int_s"] == 0.0
    assert o["vehicle_vehicle_contacts"] == 0
    # the run goes otherwise from 59.6 s, when F1 reverses onto its node (0.17 m/s at
    # most) instead of looping round at v_min, and F2 never overshoots
    assert (log["v"][:, 0, 1] < 0.0).any()
    assert log["v"].min() >= -0.3 - 1e-12  # at most back_off_speed
    assert (log["v"][:, 0, 0] >= 0.0).all()  # the leader never reverses


FREE3 = np.ones(3, dtype=bool)  # the loop lets every vehicle back off


def _back_offs(
    x: np.ndarray, y: np.ndarray, th: np.ndarray, v: np.ndarray, stopped: np.ndarray,
    free: np.ndarray, backing: np.ndarray,
) -> None:  # fmt: skip
    # R_ext 2.7 m; the rear checked out to 4.5 m (about the braking reach)
    fleet_back_offs_into(x, y, th, v, stopped, free, 2.7, 4.5, backing, np.zeros(x.size, bool))


def _standing(poses: list[tuple[float, float, float]]) -> tuple[np.ndarray, ...]:
    x, y, th = (np.array(c, dtype=float) for c in zip(*poses, strict=True))
    return x, y, th, np.zeros(len(poses)), np.zeros(len(poses), dtype=bool)


def test_back_off_picks_one_of_a_face_to_face_pair() -> None:
    # F1 and F2 stand 2 m apart, each seeing the other 45° off its heading
    x, y, th, v, stopped = _standing([(-20.0, 0.0, 0.0), (0.0, 0.0, math.pi / 4),
                                      (0.0, 2.0, -math.pi / 4)])  # fmt: skip
    backing = np.zeros(3, dtype=bool)
    _back_offs(x, y, th, v, stopped, FREE3, backing)
    assert backing.tolist() == [False, False, True]  # the later in the fleet's order
    # something behind F2: F1 backs off instead
    x2, y2, th2, v2, st2 = _standing([(-20.0, 0.0, 0.0), (0.0, 0.0, math.pi / 4),
                                      (0.0, 2.0, -math.pi / 4), (-1.0, 5.0, 0.0)])  # fmt: skip
    backing = np.zeros(4, dtype=bool)
    _back_offs(x2, y2, th2, v2, st2, np.ones(4, bool), backing)
    assert backing.tolist() == [False, True, False, False]
    # F2 may not back off (near an obstacle, say): F1 gives way instead
    backing = np.zeros(3, dtype=bool)
    _back_offs(x, y, th, v, stopped, np.array([True, True, False]), backing)
    assert backing.tolist() == [False, True, False]
    # still moving: the side-step's business, nobody backs off
    backing = np.zeros(3, dtype=bool)
    _back_offs(x, y, th, np.array([0.0, 0.2, 0.0]), stopped, FREE3, backing)
    assert not backing.any()


def test_back_off_waits_behind_a_vehicle_that_waits_and_not_behind_one_at_rest() -> None:
    # F2 stands 2 m behind F1, which stands too (held by something else): F2 waits
    x, y, th, v, stopped = _standing([(-20.0, 0.0, 0.0), (2.0, 0.0, 0.0), (0.0, 0.0, 0.0)])
    backing = np.zeros(3, dtype=bool)
    _back_offs(x, y, th, v, stopped, FREE3, backing)
    assert not backing.any()
    # F1 at rest on its node for good (its stop rule): F2 backs off
    _back_offs(x, y, th, v, np.array([False, True, False]), FREE3, backing)
    assert backing.tolist() == [False, False, True]
    # it keeps backing while F1 is within R_ext ahead, and stops once F1 is beyond it
    _back_offs(x, y, th, np.array([0.0, 0.0, -0.3]), stopped, FREE3, backing)
    assert backing[2]
    x[2] = -0.8
    _back_offs(x, y, th, np.array([0.0, 0.0, -0.3]), stopped, FREE3, backing)
    assert not backing[2]
    # the leader never backs off, even behind a follower at rest
    x, y, th, v, _ = _standing([(0.0, 0.0, 0.0), (2.0, 0.0, 0.0)])
    backing = np.zeros(2, dtype=bool)
    _back_offs(x, y, th, v, np.array([False, True]), np.ones(2, bool), backing)
    assert not backing.any()


def test_back_off_makes_room_from_the_back_of_a_queue() -> None:
    # level 7's commonest wait: F1 and F2 stand side by side 2 m apart, each just in the
    # other's forward half-plane, and F3 stands 2 m behind F2, within the rear reach of both
    lead = (-20.0, 0.0, 0.0)
    pair = [(27.83, -3.47, math.radians(-11.0)), (27.66, -5.46, math.radians(1.0))]
    tail = (25.67, -5.64, math.radians(6.0))
    x, y, th, v, stopped = _standing([lead, *pair, tail])
    free = np.ones(4, dtype=bool)
    backing = np.zeros(4, dtype=bool)
    _back_offs(x, y, th, v, stopped, free, backing)
    assert backing.tolist() == [False, False, False, True]  # F3 makes room
    # F3, backing, keeps on past F2's rear reach (4.5 m) while F2 still wants to ...
    x[3], y[3] = 22.8, -5.9
    v[3] = -0.3
    _back_offs(x, y, th, v, stopped, free, backing)
    assert backing.tolist() == [False, False, True, True]  # ... and F2, the later, backs off
    # once F1 is beyond R_ext of F2, both stop backing and follow their own laws
    x[2], y[2] = 25.5, -5.5
    v[2] = -0.3
    _back_offs(x, y, th, v, stopped, free, backing)
    assert not backing.any()
    # a queue two deep: F4 behind F3 makes room first; F3 waits, its rear blocked
    x, y, th, v, stopped = _standing([lead, *pair, tail, (23.2, -5.9, 0.0)])
    backing = np.zeros(5, dtype=bool)
    _back_offs(x, y, th, v, stopped, np.ones(5, dtype=bool), backing)
    assert backing.tolist() == [False, False, False, False, True]
    # nobody makes room when one of the pair can back off itself: F3 blocks F2's rear
    # only, so F1 gives way and F3 stays
    x, y, th, v, stopped = _standing([lead, *pair, (25.0, -7.5, 0.0)])
    backing = np.zeros(4, dtype=bool)
    _back_offs(x, y, th, v, stopped, free, backing)
    assert backing.tolist() == [False, True, False, False]


#: Draw 15 of level 7 (nine vehicles): after the second column switch F4 and F5 stand
#: side by side, F6 and F7 stand behind them, and before the queue rule none could back off.
LEVEL_7_DRAW_15 = [
    "preset=robust", "time.duration=260",
    "fleet.followers={count: 8, r_int: [2.2, 2.0, 2.2, 2.0, 2.2, 2.0, 2.2, 2.0], "
    "offset: [1.0315476711760092, -0.5504266971037517]}",
    "fleet.leader.start.y=1.8868112229278728",
    "fleet.leader.start.theta_deg=3.6668886499463014", "control.gains.kd=0.9980815421531308",
    "control.gains.ko=5.705403941221245", "formation.sfr.k_r=0.30360561836422917",
    "obstacles.0.center=[30.0,3.865581664627098]",
    "obstacles.1.center=[80.0,-2.4003365999300317]",
]  # fmt: skip


def test_back_off_frees_the_nine_vehicle_queue() -> None:
    log = simulate(load_scenario("wedge-5", LEVEL_7_DRAW_15))
    o = classify(log)
    assert o["outcome"] == "success"
    assert o["time_below_r_int_s"] == 0.0
    assert o["vehicle_vehicle_contacts"] == 0
    assert o["vehicle_obstacle_contacts"] == 0


def test_engines_agree_on_the_side_step() -> None:
    # the side-step acts from 26.5 s to 34.3 s; from about 36 s F2's own law chatters
    # (full lock and back from one step to the next), which amplifies last bits
    over = ["preset=robust", "safety.deadlock=side_step", "time.duration=35.5"]
    fast, _ = _run("crossing", *over)
    slow, _ = _run("crossing", *over, engine="numpy")
    for key in ("x", "y", "theta", "v", "gamma"):
        np.testing.assert_allclose(fast.data[key], slow.data[key], rtol=0, atol=1e-8)
    # the side-step acted in that window: the followers steered otherwise under yield
    held, _ = _run("crossing", *over, "safety.deadlock=yield")
    turned = np.abs(fast.data["gamma"][:, 0, 1:] - held.data["gamma"][:, 0, 1:]).max(axis=0)
    assert np.all(turned > 0.3)


def test_steering_rate_limit_bounds_the_largest_step() -> None:
    cfg = load_scenario("paper", ["vehicle.gamma_rate_max_deg=90", "time.duration=60"])
    metrics = compute_metrics(simulate(cfg))
    steps = [v["max_gamma_step_deg"] for v in metrics["vehicles"].values()]
    assert max(steps) <= 0.9 + 1e-9
    paper = compute_metrics(simulate(load_scenario("paper", ["time.duration=60"])))
    assert max(v["max_gamma_step_deg"] for v in paper["vehicles"].values()) > 10.0


def test_engines_agree_with_every_option_on() -> None:
    over = [
        "safety.follower_avoidance=true", "safety.braking=true", "safety.deadlock=yield",
        "vehicle.gamma_rate_max_deg=90", "time.duration=52",
    ]  # fmt: skip
    fast, _ = _run("sweep-through", *over)
    slow, _ = _run("sweep-through", *over, engine="numpy")
    for key in ("x", "y", "theta", "v", "gamma"):
        np.testing.assert_allclose(fast.data[key], slow.data[key], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(fast.data["mode"], slow.data["mode"])
    assert fast.data["mode"][:, 0, 2].max() == 1  # the follower's own cycle was exercised


# --------------------------------------------------------------------------- faults

FAULTS = [
    "faults.localization.sigma_xy=0.05", "faults.localization.sigma_theta_deg=1",
    "faults.localization.bias=[0.2, -0.1]", "faults.leader_link.delay=0.2",
    "faults.leader_link.loss=0.3", "faults.actuator.tau_v=0.2", "faults.actuator.tau_gamma=0.1",
]  # fmt: skip


def test_engines_agree_on_the_back_off_and_the_pose_margin() -> None:
    over = [*LEVEL_2_DRAW_3, "faults.localization.sigma_xy=0.02", "time.duration=60"]
    fast = simulate(load_scenario("wedge-5", over))
    slow = simulate(load_scenario("wedge-5", over), engine="numpy")
    assert (fast.data["v"] < 0.0).any()  # a follower backed off in that minute
    for key in ("x", "y", "theta", "v", "gamma"):
        np.testing.assert_allclose(fast.data[key], slow.data[key], rtol=0, atol=1e-9)


def test_faults_are_seeded_and_agree_on_both_engines() -> None:
    over = [*FAULTS, "time.duration=20"]
    fast = simulate(load_scenario("paper", over))
    again = simulate(load_scenario("paper", over))
    slow = simulate(load_scenario("paper", over), engine="numpy")
    other = simulate(load_scenario("paper", [*over, "seed=1"]))
    for key in ("x", "y", "theta", "v", "gamma"):
        np.testing.assert_array_equal(fast.data[key], again.data[key])
        np.testing.assert_allclose(fast.data[key], slow.data[key], rtol=0, atol=1e-9)
    assert not np.array_equal(fast.data["x"], other.data["x"])  # the seed draws the noise
    clean = simulate(load_scenario("paper", ["time.duration=20"]))
    assert not np.allclose(fast.data["x"], clean.data["x"])


def test_a_biased_estimate_moves_the_true_fleet_by_the_bias() -> None:
    """Every vehicle's estimate is off by the same bias: the true fleet ends offset by it."""
    bias = (0.3, 0.2)
    cfg = load_scenario("paper", [f"faults.localization.bias=[{bias[0]}, {bias[1]}]"])
    m = compute_metrics(simulate(cfg))["outcome"]
    assert m["outcome"] == "success"
    # the followers' nodes come from the leader's biased estimate and the followers
    # steer their own biased estimates there: the true formation is exact
    assert m["final_goal_distance_m"]["F1"] < 0.05
    assert m["final_goal_distance_m"]["F2"] < 0.05


def test_a_lost_link_brings_the_followers_to_a_safe_stop() -> None:
    over = ["faults.leader_link.loss=0.9999", "faults.leader_link.max_age=0.5"]
    log = simulate(load_scenario("paper", [*over, "time.duration=20"]))
    v = log.data["v"][:, 0, 1:]
    assert float(v.max()) <= 1.0 * 0.5 + 0.01  # moved only while a message was fresh
    dv = np.diff(log.data["v"][:, 0, 1:], axis=0)
    assert float(dv.min()) >= -0.01 - 1e-12  # braking at a_max, no harder
    assert float(v[-100:].max()) == 0.0


def test_a_delayed_link_is_extrapolated_to_the_present() -> None:
    """On a straight line at constant speed the extrapolated leader state is exact."""
    base = ["fleet.leader.target={kind: line, x: 0.0, y: 0.0, speed: 1.0}", "obstacles=[]",
            "fleet.leader.start.v=1.0", "time.duration=40"]  # fmt: skip
    clean = simulate(load_scenario("formation-straight", base))
    late = simulate(load_scenario("formation-straight", [*base, "faults.leader_link.delay=0.5"]))
    k = len(clean.t) - 1
    np.testing.assert_allclose(late.data["target_x"][k, 0, 1:], clean.data["target_x"][k, 0, 1:],
                               atol=1e-6)  # fmt: skip


def test_actuator_lag_follows_a_first_order_response() -> None:
    """The limits shape the commands; the applied speed lags them by a first-order response."""
    tau, dt = 0.5, 0.01
    cfg = load_scenario("formation-straight", [f"faults.actuator.tau_v={tau}", "time.duration=3"])
    v = simulate(cfg).data["v"][:, 0, 0]
    free = simulate(load_scenario("formation-straight", ["time.duration=3"])).data["v"][:, 0, 0]
    np.testing.assert_allclose(np.diff(free[:50]), 0.01, rtol=1e-9)  # the command: a_max ramp
    alpha = -math.expm1(-dt / tau)
    lagged = np.zeros(50)  # v_k = v_{k-1} + α (u_k − v_{k-1}), u_k = (k + 1) a_max dt
    prev = 0.0
    for k in range(50):
        prev = lagged[k] = prev + alpha * (free[k] - prev)
    np.testing.assert_allclose(v[:50], lagged, rtol=1e-9, atol=1e-15)


def test_actuator_settles_on_its_command() -> None:
    """Under a lag the actuator takes the command once within ACTUATOR_SETTLE; without, never."""
    assert float(actuator_response(2e-6, 0.0, 0.1, True)) == pytest.approx(1.8e-6)
    assert float(actuator_response(1e-6, 0.0, 0.1, True)) == 0.0
    assert float(actuator_response(1e-6, 0.0, 0.1, False)) == pytest.approx(0.9e-6)
    assert float(actuator_response(0.3, 0.3 + 5e-7, 1.0, False)) == 0.3 + 5e-7


def test_a_lagged_leader_stops_and_its_followers_settle() -> None:
    """A speed lag must still let the leader stop for good, so the nodes stop too.

    The followers' stop rule waits for the leader's speed to be exactly 0; a lag that
    only tends to its command kept the leader a few ulps above it, and the followers
    crept on at v_min past their nodes for the rest of the run (level 3 of the suite
    timed out in 883 of 1,000 robust runs).
    """
    cfg = load_scenario("avoid-formation", ["preset=robust", "faults.actuator.tau_v=0.1",
                                            "faults.actuator.tau_gamma=0.05"])  # fmt: skip
    log = simulate(cfg)
    assert log.data["v"][-1, 0, 0] == 0.0
    assert classify(log)["outcome"] == "success"
    assert float(np.max(log.data["d"][-1, 0, 1:])) < cfg.outcome.node_tolerance


def test_pose_margin_is_sized_to_the_pose_error() -> None:
    """``safety.pose_margin`` σ of a pair's estimated distance, √2 σ_xy; nothing without error."""
    from formnav.config import safety_params

    noisy = load_scenario(CASES / "pose-error.yaml", ["preset=robust"])
    assert safety_params(noisy.safety, noisy.faults).spacing_margin == pytest.approx(
        4.0 * math.sqrt(2.0) * 0.05
    )
    clean = load_scenario("avoid-formation", ["preset=robust"])
    assert safety_params(clean.safety, clean.faults).spacing_margin == 0.0


def test_pose_margin_keeps_r_int_under_pose_error() -> None:
    """The spacing rules act on estimates; the margin keeps the true pairs out of R_int."""
    bare = simulate(load_scenario(CASES / "pose-error.yaml", ["preset=robust",
                                                              "safety.pose_margin=0"]))  # fmt: skip
    assert classify(bare)["time_below_r_int_s"] > 2.0
    log = simulate(load_scenario(CASES / "pose-error.yaml", ["preset=robust"]))
    out = classify(log)
    assert out["time_below_r_int_s"] == 0.0
    assert out["min_pair_margin_to_r_int_m"] > 0.0
    assert out["outcome"] == "success"


def test_link_max_age_must_exceed_the_delay() -> None:
    with pytest.raises(ScenarioError) as exc:
        load_scenario("paper", ["faults.leader_link.delay=1.0", "faults.leader_link.max_age=0.5"])
    assert any("faults.leader_link.max_age" in p for p in exc.value.problems)


# --------------------------------------------------------------------------- suite


LEVELS = {  # what sets each level apart, read from its resolved runs
    "suite-1": lambda c: len(c.r_int) == 3 and len(c.obstacles) == 1,
    "suite-2": lambda c: len(c.r_int) == 5 and len(c.obstacles) == 3,
    "suite-3": lambda c: c.faults.localization.sigma_xy > 0 and c.faults.leader_link.loss > 0,
    "suite-4": lambda c: c.perception.mode == "lidar",
    "suite-5": lambda c: c.avoidance.corridor.enabled and len(c.obstacles) == 12,
    "suite-6": lambda c: c.fleet.leader.target.kind == "path",
    "suite-7": lambda c: len(c.r_int) == 9,
}


@pytest.mark.parametrize("name", sorted(LEVELS))
def test_suite_levels_resolve_to_valid_paired_runs(name: str) -> None:
    """Each level's sweep file is valid; both presets run every draw with the same seed."""
    pytest.importorskip("pyarrow", reason="the sweep extra (formnav[sweep]) is not installed")
    from formnav.sweep.spec import load_sweep, packaged_sweeps, resolve_runs

    assert name in packaged_sweeps()
    spec, base, _ = load_sweep(name)
    small = spec.model_copy(update={"space": spec.space.model_copy(update={"samples": 3})})
    runs = resolve_runs(small, base)
    zipped = len(next(iter(spec.space.zip.values()))) if spec.space.zip else 1
    assert len(runs) == 2 * 3 * zipped
    assert all(LEVELS[name](run.config) for run in runs)
    by_preset: dict[str, list[int]] = {}
    for run in runs:
        by_preset.setdefault(run.config.preset, []).append(run.seed)
    assert sorted(by_preset) == ["paper", "robust"]
    assert by_preset["paper"] == by_preset["robust"]  # common random numbers
    robust = next(r.config for r in runs if r.config.preset == "robust")
    assert robust.safety.braking
    assert robust.safety.follower_avoidance


@pytest.mark.parametrize("compiled", [True, False])
def test_follower_cycle_follows_a_growing_perceived_obstacle(compiled: bool) -> None:
    """A perceived ellipse that grows while the follower goes round it: its cycle is the
    latest ellipse enlarged by the margin (not the first one's size, moved)."""
    run = follower_member if compiled else follower_member.py_func
    avoid = AvoidState.initial(1, 2)
    margin = 0.8
    obs = np.array([[10.0, 0.0, 1.0, 0.5, 0.0]])
    ids = np.array([7])
    near, dist = np.zeros(1), np.zeros(1)
    # the follower at the origin, its node beyond the obstacle: the way is blocked
    here = (0.0, 0.0)  # no motion to check
    assert run(0, 1, 0.0, 0.0, 20.0, 0.0, *here, obs, ids, 1, avoid, margin, 0.0, 15.0, near, dist,
               -1.0)  # fmt: skip
    np.testing.assert_allclose(avoid.f_cycle[0, 1], [10.0, 0.0, 1.8, 1.3, 0.0])
    m0, alpha0 = avoid.f_m[0, 1], avoid.f_alpha[0, 1]
    grown = np.array([[10.5, 0.2, 2.0, 1.2, 0.1]])  # more of it seen: larger, re-centred
    assert run(0, 1, 1.0, 0.0, 20.0, 0.0, 1.0, 0.0, grown, ids, 1, avoid, margin, 0.0, 15.0, near,
               dist, -1.0)  # fmt: skip
    np.testing.assert_allclose(avoid.f_cycle[0, 1], [10.5, 0.2, 2.8, 2.0, 0.1])
    assert (avoid.f_m[0, 1], avoid.f_alpha[0, 1]) == (m0, alpha0)  # frozen at activation
    assert avoid.f_id[0, 1] == 7


def test_follower_cycle_starts_on_an_obstacle_its_own_motion_meets() -> None:
    # the way to the node (20, 0) misses the obstacle; the follower's heading does not
    avoid = AvoidState.initial(1, 2)
    obs = np.array([[5.0, 3.0, 1.0, 1.0, 0.0]])
    ids, near, dist = np.array([4]), np.zeros(1), np.zeros(1)
    probe = (5.0 * np.cos(0.6), 5.0 * np.sin(0.6))  # 5 m ahead, 34 deg to the left
    assert not follower_member(0, 1, 0.0, 0.0, 20.0, 0.0, 0.0, 0.0, obs, ids, 1, avoid, 0.8,
                               0.0, 15.0, near, dist, -1.0)  # fmt: skip
    assert follower_member(0, 1, 0.0, 0.0, 20.0, 0.0, *probe, obs, ids, 1, avoid, 0.8, 0.0,
                           15.0, near, dist, -1.0)  # fmt: skip
    assert avoid.f_id[0, 1] == 4
    # past the obstacle, the way to the node clear: it hands back only once its motion is
    # clear too
    assert follower_member(0, 1, 6.5, 4.5, 20.0, 0.0, 4.0, 3.0, obs, ids, 1, avoid, 0.8, 0.0,
                           15.0, near, dist, -1.0)  # fmt: skip
    assert not follower_member(0, 1, 6.5, 4.5, 20.0, 0.0, 10.5, 4.5, obs, ids, 1, avoid, 0.8,
                               0.0, 15.0, near, dist, -1.0)  # fmt: skip


def test_follower_goes_round_the_way_it_already_turns() -> None:
    # west of the obstacle, heading east-south-east, its node north-east beyond it: the
    # node's side says clockwise (round the north), a U-turn beside the obstacle; the
    # heading says anticlockwise (round the south)
    avoid = AvoidState.initial(1, 2)
    obs = np.array([[80.0, -5.3, 2.1, 1.4, -0.35]])
    ids, near, dist = np.array([1]), np.zeros(1), np.zeros(1)
    x, y, heading = 73.7, -6.0, math.radians(-12.0)
    probe = (x + 6.0 * math.cos(heading), y + 6.0 * math.sin(heading))
    assert follower_member(0, 1, x, y, 81.2, 2.5, *probe, obs, ids, 1, avoid, 1.0, 0.0, 10.0,
                           near, dist, -1.0)  # fmt: skip
    assert avoid.f_m[0, 1] == -1.0
    # heading 30 deg to the left instead: clockwise, as the node's side says
    avoid = AvoidState.initial(1, 2)
    probe = (x + 6.0 * math.cos(math.radians(30.0)), y + 6.0 * math.sin(math.radians(30.0)))
    assert follower_member(0, 1, x, y, 81.2, 2.5, *probe, obs, ids, 1, avoid, 1.0, 0.0, 10.0,
                           near, dist, -1.0)  # fmt: skip
    assert avoid.f_m[0, 1] == 1.0


@pytest.mark.parametrize("compiled", [True, False])
def test_follower_cycle_grows_no_further_than_where_it_was_taken_up(compiled: bool) -> None:
    run = follower_growth if compiled else follower_growth.py_func
    avoid = AvoidState.initial(1, 2)
    avoid.f_cycle[0, 1] = [0.0, 0.0, 3.0, 1.5, 0.0]  # a thin ellipse: 4.5 m turns need g > 2
    avoid.f_id[0, 1] = 0
    obs, ids = np.array([[0.0, 0.0, 2.0, 0.5, 0.0]]), np.array([0])
    avoid.f_activation[0, 1] = [0.0, 20.0]  # far out: the drivable growth
    full = run(0, 1, avoid, obs, ids, 1, 4.5, 1.0)
    assert full == pytest.approx(float(drivable_growth(3.0, 1.5, 4.5)))
    assert full > 2.0
    avoid.f_activation[0, 1] = [0.0, 2.5]  # taken up 1 m off the enlarged ellipse
    assert run(0, 1, avoid, obs, ids, 1, 4.5, 1.0) == pytest.approx(1.0)
    avoid.f_activation[0, 1] = [0.0, 1.0]  # inside it already: no growth
    assert run(0, 1, avoid, obs, ids, 1, 4.5, 1.0) == 0.0


#: Draw 116 of level 7: the leader takes up the rectangle's cycle 7 m from its centre, its
#: field 98 deg to the left; the law's steering for the reversal it asked for turned the
#: leader right, into the obstacle, at v_min for 50 s.
LEVEL_7_DRAW_116 = [
    "preset=robust", "time.duration=260",
    "fleet.followers={count: 8, r_int: [2.2, 2.0, 2.2, 2.0, 2.2, 2.0, 2.2, 2.0], "
    "offset: [0.20772338887953, -0.9567509676978977]}",
    "fleet.leader.start.y=-0.13860153023092892",
    "fleet.leader.start.theta_deg=-20.797414587130234", "control.gains.kd=1.3191478240114236",
    "control.gains.ko=11.349809603967373", "formation.sfr.k_r=0.20931443828708995",
    "obstacles.0.center=[30.0,3.928013420329446]",
    "obstacles.1.center=[80.0,-5.289934048033638]",
]  # fmt: skip


def test_the_leader_turns_towards_its_cycle_heading_instead_of_away() -> None:
    log = simulate(load_scenario("wedge-5", LEVEL_7_DRAW_116))
    o = classify(log)
    assert o["vehicle_obstacle_contacts"] == 0
    k = int(np.searchsorted(log.t, 86.0))  # on the cycle, turning left (towards 98 deg)
    assert log["mode"][k, 0, 0] == 1
    assert log["gamma"][k, 0, 0] > 0.0


#: Draw 143 of level 2: F4, 32 m behind its node after the column switch, turns hard
#: at v_max towards the rectangle while the straight way to its node passes beside it.
LEVEL_2_DRAW_143 = [
    "preset=robust", "fleet.leader.start.y=0.7346758963966642",
    "fleet.leader.start.theta_deg=24.344250355062734",
    "fleet.followers.offset=[1.4648576593112885,-0.5671474796666365]",
    "control.gains.kd=0.7705722146507928", "control.gains.ko=9.21015011227201",
    "formation.sfr.k_r=0.25111277920228725", "obstacles.0.center=[30.0,3.9865620419826597]",
    "obstacles.1.center=[80.0,-3.7260179671823126]",
]  # fmt: skip


def test_a_follower_far_behind_its_node_keeps_off_the_obstacle_its_path_meets() -> None:
    o = classify(simulate(load_scenario("wedge-5", LEVEL_2_DRAW_143)))
    assert o["vehicle_obstacle_contacts"] == 0
    assert o["outcome"] == "success"


# --------------------------------------------------------------------------- stable side


@pytest.mark.parametrize("compiled", [True, False])
def test_settle_side_flips_only_beyond_the_band_and_before_commitment(compiled: bool) -> None:
    run = settle_side if compiled else settle_side.py_func
    goal = (60.0, 0.0)
    start = np.array([[18.0, 0.0]])

    def case(cy: float, leader_x: float) -> float:
        cycle = np.array([30.0, cy, 4.0, 2.5, 0.6])  # the grown ellipse
        # m = +1 and alpha = 0 were chosen on a first, near-face ellipse
        m, alpha = run(leader_x, 0.0, *goal, cycle, 1.0, 0.0, *start[0], 0.2)
        if m == 1.0:
            assert alpha == 0.0
        else:
            assert alpha == pytest.approx(np.arctan2(-cy, 30.0))
        return float(m)

    # the activation point lies 0.35 m on the other side of the grown ellipse's centre
    m_far = case(0.35, 19.0)
    assert m_far != 1.0
    # the same within the hysteresis band: no change
    assert case(0.08, 19.0) == 1.0
    # the leader has come near the cycle: committed, no change
    assert case(0.35, 30.0 - 0.9 * SIDE_COMMIT * 4.0) == 1.0
    # on the side already chosen: no change
    m_same = case(-0.35, 19.0)
    assert m_same == 1.0


def _side_passed(log: RunLog, x_obs: float, y_obs: float) -> float:
    x, y = log["x"][:, 0, 0], log["y"][:, 0, 0]
    return float(np.sign(y[np.argmin(np.abs(x - x_obs))] - y_obs))


def test_stable_side_passes_a_lidar_obstacle_on_the_oracle_side(engine: str) -> None:
    """A first ellipse fitted to the near face puts the centre on the wrong side of the path;
    judged again as the ellipse grows, the leader passes where the oracle passes."""
    obstacle = "obstacles=[{kind: ellipse, center: [30.0, -0.3], a: 3.0, b: 1.5, omega_deg: -35}]"
    oracle = simulate(load_scenario("avoid-single", [obstacle]), engine=engine)
    lidar = [obstacle, "perception.mode=lidar"]
    first = simulate(load_scenario("avoid-single", lidar), engine=engine)
    settled = simulate(
        load_scenario("avoid-single", [*lidar, "safety.stable_side=true"]), engine=engine
    )
    side = _side_passed(oracle, 30.0, -0.3)
    assert _side_passed(first, 30.0, -0.3) == -side  # the problem, as measured
    assert _side_passed(settled, 30.0, -0.3) == side
    for log in (first, settled):
        assert compute_metrics(log)["collisions"] == 0
    # with the oracle's fixed ellipse the option changes nothing
    same = simulate(
        load_scenario("avoid-single", [obstacle, "safety.stable_side=true"]), engine=engine
    )
    np.testing.assert_array_equal(same["x"], oracle["x"])


@pytest.mark.parametrize("band", [-1.0, 0.2])
def test_follower_side_is_judged_again_with_stable_side(band: float) -> None:
    avoid = AvoidState.initial(1, 2)
    near, dist = np.zeros(1), np.zeros(1)
    ids = np.array([3])
    first = np.array([[10.0, 0.5, 1.0, 0.5, 0.0]])  # near face: the centre left of the path
    assert follower_member(0, 1, 0.0, 0.0, 20.0, 0.0, 0.0, 0.0, first, ids, 1, avoid, 0.8, 0.0,
                           15.0, near, dist, band)  # fmt: skip
    assert avoid.f_m[0, 1] == -1.0
    np.testing.assert_array_equal(avoid.f_activation[0, 1], [0.0, 0.0])
    grown = np.array([[10.5, -0.5, 2.0, 1.2, 0.0]])  # more seen: the centre right of it
    assert follower_member(0, 1, 1.0, 0.0, 20.0, 0.0, 1.0, 0.0, grown, ids, 1, avoid, 0.8, 0.0,
                           15.0, near, dist, band)  # fmt: skip
    assert avoid.f_m[0, 1] == (-1.0 if band < 0 else 1.0)


# --------------------------------------------------------------------------- node swaps


def _column_state(h: list[float]) -> FormationState:
    n = len(h) + 1
    hs = np.array([[0.0, *h]])
    zeros = np.zeros((1, n))
    return FormationState(
        hs, zeros.copy(), zeros.copy(), zeros.copy(), np.zeros((1, 1)),
        np.zeros(1, np.int64), np.zeros(1, np.int64), np.zeros(1, np.int64),
    )  # fmt: skip


def test_swap_pair_trades_the_nodes_of_a_follower_stuck_behind_one_at_rest() -> None:
    # leader at 0 heading +x; column nodes at -3.5, -7, -10.5: F1's node is the first,
    # but F1 stands at -12.5, behind F3 at rest on its node at -10.5
    fs = _column_state([-3.5, -7.0, -10.5])
    x = np.array([0.0, -12.5, -7.0, -10.5])
    y, th, v = np.zeros(4), np.zeros(4), np.zeros(4)
    stopped = np.array([True, False, True, True])
    cycling = np.zeros(4, dtype=bool)

    def pair(fs: FormationState, **change: np.ndarray) -> tuple[int, int]:
        a = {"x": x, "v": v, "stopped": stopped, "cycling": cycling, **change}
        return swap_pair(
            0, fs, a["x"], y, th, a["v"], a["stopped"], a["cycling"], 2.7, 0.0, 0.0, 0.0
        )  # fmt: skip

    assert pair(fs) == (1, 3)
    swap_member(0, 1, 3, fs)
    assert fs.h_new[0].tolist() == [0.0, -10.5, -7.0, -3.5]
    assert fs.e_h[0, 1] == fs.e_h[0, 3] == 0.0  # at once: no moving node for the stop rule
    # undone, the trade would raise the pair's sum (53 -> 81 m²): F3 still at rest, no swap back
    assert pair(fs) == (-1, -1)
    # F1 still moving, F3 not latched or not standing, beyond R_ext, on its own cycle
    fresh = _column_state([-3.5, -7.0, -10.5])
    v_f1, v_f3 = np.array([0.0, 0.2, 0.0, 0.0]), np.array([0.0, 0.0, 0.0, 0.2])
    unlatched = np.array([True, False, True, False])
    far, cyc = np.array([0.0, -13.5, -7.0, -10.5]), np.array([False, False, False, True])
    assert pair(fresh, v=v_f1) == (-1, -1)
    assert pair(fresh, v=v_f3) == (-1, -1)
    assert pair(fresh, stopped=unlatched) == (-1, -1)
    assert pair(fresh, x=far) == (-1, -1)
    assert pair(fresh, cycling=cyc) == (-1, -1)
    # the gain threshold: F1's node at h, F3 on its own: the trade gains 4 h + 42 m²
    assert SWAP_GAIN == 1.0
    assert pair(_column_state([-10.375, -7.0, -10.5])) == (-1, -1)  # gains 0.5 m²
    assert pair(_column_state([-10.125, -7.0, -10.5])) == (1, 3)  # gains 1.5 m²
    # the gain is that of the nodes handed over (the nominal ones), not of where a switch
    # still settling has them now: with e_h = 31 m, k_r = 0.3 and 5 s since the switch,
    # F1's node lies at -3.5 - 31 e^-1.5 = -10.42 m, where trading would gain under 1 m²
    settling = _column_state([-3.5, -7.0, -10.5])
    settling.e_h[0, 1] = 31.0
    assert pair(settling) == (1, 3)


def test_swap_nodes_sorts_a_column_out_of_order(engine: str) -> None:
    over = ["preset=robust"]
    log = simulate(load_scenario(CASES / "out-of-order.yaml", over), engine=engine)
    o = classify(log)
    assert o["outcome"] == "success"
    assert o["time_below_r_int_s"] == 0.0
    assert o["vehicle_vehicle_contacts"] == 0
    # the column ends sorted: F2, F3, F1 from the front; nobody reversed
    x = log["x"][-1, 0]
    assert x[0] > x[2] > x[3] > x[1]
    assert log["v"].min() >= 0.0
    # without the trade F1 backs off and comes again until the run ends
    held = simulate(load_scenario(CASES / "out-of-order.yaml", [*over, "safety.swap_nodes=false"]))
    assert classify(held)["outcome"] != "success"
    assert held["v"].min() < 0.0


#: Draw 0 of level 7 (nine vehicles): F4 ends the run squeezed between F6 and F7 in the
#: final column, 9 m behind its node, with F6 at rest on its own node 2 m ahead of it.
LEVEL_7_DRAW_0 = [
    "preset=robust", "time.duration=260",
    "fleet.followers={count: 8, r_int: [2.2, 2.0, 2.2, 2.0, 2.2, 2.0, 2.2, 2.0], "
    "offset: [0.45440599401261883, 1.28486625122224]}",
    "fleet.leader.start.y=0.9378592794161729", "fleet.leader.start.theta_deg=4.387552590611399",
    "control.gains.kd=1.3196504382122627", "control.gains.ko=10.43249498344882",
    "formation.sfr.k_r=0.11755903484819163", "obstacles.0.center=[30.0,4.57356262743197]",
    "obstacles.1.center=[80.0,-3.7830520544892416]",
]  # fmt: skip


def test_swap_nodes_frees_the_nine_vehicle_column() -> None:
    held = classify(
        simulate(load_scenario("wedge-5", [*LEVEL_7_DRAW_0, "safety.swap_nodes=false"]))
    )
    assert held["outcome"] == "deadlock"
    o = classify(simulate(load_scenario("wedge-5", LEVEL_7_DRAW_0)))
    assert o["outcome"] == "success"
    assert o["time_below_r_int_s"] == 0.0
    assert o["vehicle_obstacle_contacts"] == 0


# ------------------------------------------------------------- back-off near obstacles


def test_backs_away_only_from_obstacles_its_reverse_leaves() -> None:
    quad = np.zeros((4, 2))

    def away(cx: float, cy: float, theta: float = 0.0) -> bool:
        obs = np.array([[cx, cy, 1.5, 1.0, 0.3]])
        return bool(backs_away(quad, 0.0, 0.0, theta, 4.0, 1.8, 0.8, obs, 1, 4.0))

    assert away(6.0, 0.0)  # ahead: reversing leaves it
    assert not away(-5.0, 0.0)  # behind: reversing closes on it
    assert away(1.0, 3.0)  # beside the front half: the footprint slides along or away
    assert not away(-2.5, 2.8)  # beside the rear: the rear corner closes on it
    assert away(-30.0, 0.0)  # beyond the reach: not looked at
    assert not away(0.5, 0.0)  # in contact
    assert away(-5.0, 0.0, math.pi)  # turned round, the same obstacle lies ahead
