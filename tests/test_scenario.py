"""Scenario loading: every bad input gets a clear error; units, defaults, overrides, round trips."""

from __future__ import annotations

import copy
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from hypothesis import given
from hypothesis import strategies as st
from pydantic import ValidationError

from formnav.config import ScenarioConfig, VehicleConfig
from formnav.scenario import (
    ScenarioError,
    apply_overrides,
    dump_scenario,
    load_scenario,
    packaged_scenarios,
    read_scenario_text,
)
from formnav.sim.run import simulate

#: Every packaged scenario, as the package itself lists them.
PACKAGED = tuple(packaged_scenarios())
#: The single-vehicle target scenarios that must always ship.
TARGETS = ("target-circle", "target-line", "target-static")

MINIMAL: dict[str, Any] = {
    "name": "minimal",
    "fleet": {
        "leader": {
            "start": {"x": 0.0, "y": 0.0},
            "target": {"kind": "static", "x": 5.0, "y": 1.0},
        }
    },
}


def _raw(name: str = "target-line") -> dict[str, Any]:
    """Raw (unvalidated) data of a packaged scenario."""
    text, _ = read_scenario_text(name)
    return yaml.safe_load(text)


def _error(source: Any, overrides: tuple[str, ...] | list[str] = ()) -> ScenarioError:
    with pytest.raises(ScenarioError) as info:
        load_scenario(source, overrides)
    return info.value


def _message(err: ScenarioError) -> str:
    return "\n".join(err.problems)


def _write(tmp_path: Path, text: str, name: str = "scenario.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


# --------------------------------------------------------------------------- error type


def test_scenario_error_bad_input_is_value_error_with_problem_list():
    err = _error(_raw(), ["tiem.dt=0.01"])
    assert isinstance(err, ValueError)
    assert isinstance(err.problems, list)
    assert err.problems
    assert all(isinstance(p, str) for p in err.problems)
    assert err.problems[0] in str(err)


# --------------------------------------------------------------------------- unknown keys


def test_load_unknown_top_level_key_suggests_closest_key():
    msg = _message(_error(_raw(), ["tiem.dt=0.01"]))
    assert msg.startswith("tiem:")
    assert "unknown key" in msg
    assert "did you mean 'time'?" in msg


def test_load_unknown_deep_key_names_full_path_and_suggests_closest():
    msg = _message(_error(_raw(), ["fleet.leader.strat.x=0"]))
    assert msg.startswith("fleet.leader.strat:")
    assert "unknown key" in msg
    assert "did you mean 'start'?" in msg


def test_load_unknown_key_without_close_match_lists_allowed_keys():
    msg = _message(_error(_raw(), ["vehicle.zzzzzz=1"]))
    assert msg.startswith("vehicle.zzzzzz:")
    assert "allowed keys:" in msg
    assert "gamma_max_deg" in msg
    assert "wheelbase" in msg


# --------------------------------------------------------------------------- types and ranges


def test_load_string_for_number_names_path_and_asks_for_number():
    msg = _message(_error(_raw(), ["time.dt=fast"]))
    assert msg.startswith("time.dt:")
    assert "'fast'" in msg
    assert "give a number" in msg


def test_load_string_for_degrees_names_deg_key_and_asks_for_number():
    msg = _message(_error(_raw(), ["vehicle.gamma_max_deg=wide"]))
    assert msg.startswith("vehicle.gamma_max_deg:")
    assert "expected a number of degrees" in msg
    assert "'wide'" in msg


def test_load_negative_dt_names_path_and_bound():
    msg = _message(_error(_raw(), ["time.dt=-0.01"]))
    assert msg.startswith("time.dt:")
    assert "greater than 0" in msg
    assert "-0.01" in msg


def test_load_gamma_max_deg_95_is_rejected_at_vehicle_gamma_max():
    msg = _message(_error(_raw(), ["vehicle.gamma_max_deg=95"]))
    assert msg.startswith("vehicle.gamma_max")
    assert "must be < 90° (got 95)" in msg


def test_load_gamma_max_deg_95_names_deg_key_and_bound_in_degrees():
    msg = _message(_error(_raw(), ["vehicle.gamma_max_deg=95"]))
    assert msg == "vehicle.gamma_max_deg: must be < 90° (got 95)"
    assert "1.57" not in msg  # no radian numbers for a key written in degrees


def test_load_gamma_max_deg_zero_names_deg_key_and_lower_bound():
    msg = _message(_error(_raw(), ["vehicle.gamma_max_deg=0"]))
    assert msg == "vehicle.gamma_max_deg: must be > 0° (got 0)"


@pytest.mark.parametrize(
    "overrides",
    [["vehicle.v_min=1.5"], ["vehicle.v_min=2.0"], ["vehicle.v_max=0.05"]],
    ids=["equal", "above", "v_max-below-default-v_min"],
)
def test_load_v_min_not_below_v_max_names_v_min_and_both_values(overrides):
    msg = _message(_error(_raw(), overrides))
    assert msg.startswith("vehicle.v_min:")
    assert "must be below v_max" in msg
    assert "[m/s]" in msg


def test_load_start_speed_above_v_max_names_start_v_and_limit():
    msg = _message(_error(_raw(), ["fleet.leader.start.v=2.0"]))
    assert msg.startswith("fleet.leader.start.v:")
    assert "exceeds vehicle.v_max = 1.5 m/s" in msg


def test_load_start_speed_equal_to_v_max_is_accepted():
    cfg = load_scenario(_raw(), ["fleet.leader.start.v=1.5"])
    assert cfg.fleet.leader.start.v == 1.5


def test_load_fractional_seed_names_seed_and_asks_for_whole_number():
    msg = _message(_error(_raw(), ["seed=1.5"]))
    assert msg.startswith("seed:")
    assert "valid integer" in msg
    assert "(got 1.5)" in msg
    assert msg.endswith("; give a whole number")


# --------------------------------------------------------------------------- NaN and Inf


@pytest.mark.parametrize(
    ("key", "literal"),
    [
        ("time.dt", ".nan"),
        ("vehicle.wheelbase", ".inf"),
        ("fleet.leader.target.x", "-.inf"),
        ("vehicle.gamma_max_deg", ".nan"),
        ("fleet.leader.start.theta_deg", ".inf"),
        ("fleet.leader.target.theta_deg", "-.inf"),
    ],
)
def test_load_yaml_nan_or_inf_names_path_and_asks_for_finite(tmp_path, key, literal):
    data = apply_overrides(_raw(), [f"{key}=PLACEHOLDER"])
    text = yaml.safe_dump(data).replace("PLACEHOLDER", literal)
    assert literal in text
    err = _error(_write(tmp_path, text))
    msg = _message(err)
    assert msg.startswith(f"{key}:")
    assert "not allowed; give a finite number" in msg


def test_load_nan_in_list_item_names_indexed_path(tmp_path):
    text = read_scenario_text("target-circle")[0].replace(
        "center: [0.0, 10.0]", "center: [.nan, 10]"
    )
    msg = _message(_error(_write(tmp_path, text)))
    assert msg.startswith("fleet.leader.target.center[0]:")
    assert "give a finite number" in msg


def test_load_phase_deg_inf_on_circle_names_phase_deg(tmp_path):
    text = read_scenario_text("target-circle")[0].replace("phase_deg: -90", "phase_deg: .inf")
    msg = _message(_error(_write(tmp_path, text)))
    assert msg.startswith("fleet.leader.target.phase_deg:")
    assert "give a finite number" in msg


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_vehicle_config_non_finite_deg_value_rejected_by_schema(value):
    """The schema itself (not only the YAML pre-check) refuses non-finite degrees."""
    with pytest.raises(ValidationError, match="finite number of degrees"):
        VehicleConfig.model_validate({"gamma_max_deg": value})


# --------------------------------------------------------------------------- structure


def test_load_missing_required_key_names_path_and_says_add_it():
    data = _raw()
    del data["fleet"]["leader"]["start"]["x"]
    msg = _message(_error(data))
    assert msg.startswith("fleet.leader.start.x:")
    assert "add this key" in msg


def test_load_missing_fleet_names_fleet_and_says_add_it():
    data = _raw()
    del data["fleet"]
    msg = _message(_error(data))
    assert msg.startswith("fleet:")
    assert "add this key" in msg


def test_load_unknown_target_kind_names_target_and_lists_kinds():
    msg = _message(_error(_raw(), ["fleet.leader.target.kind=spiral"]))
    assert msg == (
        "fleet.leader.target.kind: unknown kind 'spiral'; "
        "use one of static, line, circle, sine, path"
    )


def test_load_missing_target_kind_says_add_kind_with_choices():
    data = _raw()
    del data["fleet"]["leader"]["target"]["kind"]
    msg = _message(_error(data))
    assert msg == (
        "fleet.leader.target.kind: missing; add kind: static | line | circle | sine | path"
    )


def test_load_theta_and_theta_deg_both_given_names_key_and_says_pick_one():
    data = _raw()
    start = data["fleet"]["leader"]["start"]
    assert "theta_deg" in start
    start["theta"] = 0.1  # written in the file next to theta_deg (not via --set)
    msg = _message(_error(data))
    assert msg.startswith("fleet.leader.start.theta_deg:")
    assert "give either 'theta' [rad] or 'theta_deg' [deg], not both" in msg


def test_load_missing_file_path_says_check_the_path(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    err = _error("nope.yaml")
    msg = _message(err)
    assert "'nope.yaml'" in msg
    assert "neither an existing file nor a packaged scenario name" in msg
    assert "check the path" in msg


def test_load_misspelled_packaged_name_suggests_right_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    msg = _message(_error("target-lin"))
    assert "'target-lin'" in msg
    assert "did you mean 'target-line'?" in msg


def test_load_unrelated_name_points_to_scenarios_command(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    msg = _message(_error("zzz"))
    assert "`formnav scenarios` lists them" in msg


def test_load_yaml_syntax_error_reports_line(tmp_path):
    path = _write(tmp_path, "name: x\nfleet:\n  leader: {start: [1, 2\n  other: 3\n")
    err = _error(path)
    msg = _message(err)
    assert msg.startswith("YAML syntax error at line 4")
    assert str(path) in str(err)


@pytest.mark.parametrize("text", ["- a\n- b\n", "just text\n", ""], ids=["list", "str", "empty"])
def test_load_top_level_not_mapping_says_mapping_needed(tmp_path, text):
    msg = _message(_error(_write(tmp_path, text)))
    assert msg.startswith("(top level):")
    assert "must be a mapping" in msg


@pytest.mark.parametrize("item", ["time.duration", "=3", "time.duration 3"])
def test_apply_overrides_without_key_value_syntax_shows_expected_form(item):
    with pytest.raises(ScenarioError) as info:
        apply_overrides(_raw(), [item])
    msg = _message(info.value)
    assert f"override '{item}'" in msg
    assert "expected KEY.PATH=VALUE" in msg


def test_apply_overrides_through_a_value_says_not_a_section():
    with pytest.raises(ScenarioError, match="'name' is not a section"):
        apply_overrides(_raw(), ["name.x=3"])


# --------------------------------------------------------------------------- formation and fleet


def test_load_explicit_shape_with_wrong_node_count_names_nodes_and_says_one_per_follower():
    msg = _message(_error(_raw("formation-switch"), ["formation.shapes.F.nodes=[[-4, -2]]"]))
    assert msg == (
        "formation.shapes.F.nodes: 1 nodes for 2 followers; give one [h, l] per follower"
    )


def test_load_explicit_shape_without_nodes_says_add_nodes():
    msg = _message(_error(_raw("formation-large"), ["formation.shapes.V.kind=explicit"]))
    assert msg.startswith("formation.shapes.V.nodes:")
    assert "kind 'explicit' needs nodes: [[h, l], ...]" in msg


def test_load_switch_to_unknown_shape_names_switch_and_suggests_closest():
    msg = _message(_error(_raw("formation-large"), ["formation.switches=[{at_s: 30, to: colum}]"]))
    # list index as [0] or .0 (see the xfail below); the rest pinned exactly
    pattern = r"formation\.switches(\[0\]|\.0)\.to: unknown shape 'colum'; did you mean 'column'\?"
    assert re.fullmatch(pattern, msg), msg


def test_load_unknown_initial_shape_names_initial_and_suggests_closest():
    msg = _message(_error(_raw("formation-large"), ["formation.initial=column2"]))
    assert msg == "formation.initial: unknown shape 'column2'; did you mean 'column'?"


def test_load_switches_out_of_time_order_names_later_switch_time():
    switches = "formation.switches=[{at_s: 60, to: F}, {at_s: 20, to: Fn}]"
    msg = _message(_error(_raw("formation-switch"), [switches]))
    # the second switch is the one out of order; list index as [1] or .1 (see the xfail below)
    pattern = r"formation\.switches(\[1\]|\.1)\.at_s: switches must be in time order"
    assert re.fullmatch(pattern, msg), msg


def test_load_switches_at_the_same_time_are_accepted():
    cfg = load_scenario(
        "formation-switch", ["formation.switches=[{at_s: 20, to: Fn}, {at_s: 20, to: F}]"]
    )
    assert [sw.at_s for sw in cfg.formation.switches] == [20.0, 20.0]


def test_load_switch_errors_index_the_list_like_every_other_error():
    switches = "formation.switches=[{at_s: 20, to: Fn}, {at_s: 10, to: F}]"
    msg = _message(_error(_raw("formation-switch"), [switches]))
    assert "switches must be in time order" in msg  # the error of this validator, not another
    assert msg.startswith("formation.switches[1].at_s:")


def test_load_negative_switch_time_names_indexed_path():
    msg = _message(_error(_raw("formation-switch"), ["formation.switches=[{at_s: -1, to: F}]"]))
    assert msg.startswith("formation.switches[0].at_s:")
    assert "greater than or equal to 0" in msg


def test_load_nodes_for_non_explicit_kind_names_nodes_and_kind():
    msg = _message(_error(_raw("formation-large"), ["formation.shapes.V.nodes=[[-3, 3]]"]))
    assert msg == "formation.shapes.V.nodes: nodes are only for kind 'explicit', not 'v'"


def test_load_r_int_list_of_wrong_length_names_r_int_and_both_counts():
    msg = _message(_error(_raw("formation-large"), ["fleet.followers.r_int=[2.0, 2.2]"]))
    assert msg.startswith("fleet.followers.r_int:")
    assert "2 values given for 19 followers" in msg


def test_load_follower_count_not_matching_list_names_count():
    msg = _message(_error(_raw("formation-switch"), ["fleet.followers.count=3"]))
    assert msg == "fleet.followers.count: count = 3 but 2 vehicles are listed"


@pytest.mark.parametrize(
    ("overrides", "repeated", "path"),
    [
        (["fleet.followers.vehicles=[{id: F1}, {id: F1}]"], "F1", "fleet.followers.vehicles[1].id"),
        (["fleet.leader.id=F2"], "F2", "fleet.followers.vehicles[1].id"),
    ],
    ids=["two-followers", "leader-and-follower"],
)
def test_load_duplicate_vehicle_ids_names_the_repeated_entry(overrides, repeated, path):
    msg = _message(_error(_raw("formation-switch"), overrides))
    assert msg == f"{path}: vehicle id '{repeated}' is used twice; ids must be unique"


@pytest.mark.parametrize("r_ext", [2.0, 2.2], ids=["below", "equal"])
def test_load_r_ext_not_above_every_r_int_names_r_ext_and_largest_r_int(r_ext):
    msg = _message(_error(_raw("formation-switch"), [f"penalty.r_ext={r_ext}"]))
    assert msg == (f"penalty.r_ext: R_ext = {r_ext} m must exceed every R_int (largest 2.2 m)")


def test_load_r_ext_below_r_int_is_accepted_without_penalty_or_followers():
    off = load_scenario("formation-switch", ["penalty.r_ext=2.0", "penalty.enabled=false"])
    assert off.penalty.r_ext == 2.0
    alone = load_scenario("target-line", ["penalty.r_ext=1.0"])
    assert alone.n_vehicles == 1


def test_load_followers_resolve_ids_radii_and_offsets():
    cfg = load_scenario("formation-switch")
    assert cfg.vehicle_ids == ["L", "F1", "F2"]
    assert cfg.n_vehicles == 3
    assert cfg.fleet.followers.resolved() == [("F1", 2.2, (1.0, 0.5)), ("F2", 2.0, (1.0, 0.5))]
    large = load_scenario("formation-large")
    assert large.n_vehicles == 20
    assert large.vehicle_ids == ["L"] + [f"F{k}" for k in range(1, 20)]


# --------------------------------------------------------------------------- units and defaults


def test_load_gamma_max_deg_30_gives_pi_over_6():
    cfg = load_scenario(_raw(), ["vehicle.gamma_max_deg=30"])
    assert cfg.vehicle.gamma_max == pytest.approx(math.pi / 6, rel=1e-15)


def test_load_theta_deg_converts_to_radians():
    cfg = load_scenario(
        _raw(), ["fleet.leader.start.theta_deg=90", "fleet.leader.target.theta_deg=-45"]
    )
    assert cfg.fleet.leader.start.theta == pytest.approx(math.pi / 2, rel=1e-15)
    assert cfg.fleet.leader.target.theta == pytest.approx(-math.pi / 4, rel=1e-15)


def test_load_phase_deg_converts_to_radians():
    assert load_scenario("target-circle").fleet.leader.target.phase == pytest.approx(-math.pi / 2)
    cfg = load_scenario("target-circle", ["fleet.leader.target.phase_deg=60"])
    assert cfg.fleet.leader.target.phase == pytest.approx(math.pi / 3, rel=1e-15)


@given(deg=st.floats(min_value=-720.0, max_value=720.0, allow_nan=False))
def test_load_any_finite_theta_deg_equals_math_radians(deg):
    data = copy.deepcopy(MINIMAL)
    data["fleet"]["leader"]["start"]["theta_deg"] = deg
    assert load_scenario(data).fleet.leader.start.theta == math.radians(deg)


def test_load_minimal_scenario_has_paper_defaults():
    cfg = load_scenario(MINIMAL)
    veh, ctl = cfg.vehicle, cfg.control
    assert veh.wheelbase == 2.6
    assert (veh.v_min, veh.v_max) == (0.1, 1.5)
    assert veh.gamma_max == pytest.approx(math.radians(30.0), rel=1e-15)
    assert veh.a_max == 1.0
    assert (veh.length, veh.width, veh.rear_overhang) == (1.4, 0.8, 0.5)  # footprint
    assert cfg.obstacles == []
    assert cfg.time.dt == 0.01
    g = ctl.gains
    assert (g.kd, g.kl, g.ko, g.kx, g.krt, g.ktheta) == (1.0, 2.2, 8.0, 0.1, 0.01, 0.6)
    assert ctl.eps_s == 0.05
    assert ctl.curvature_in_v == "applied"
    assert cfg.seed == 0


# --------------------------------------------------------------------------- round trips


@pytest.mark.parametrize("name", PACKAGED)
def test_dump_scenario_packaged_loads_back_equal(tmp_path, name):
    cfg = load_scenario(name)
    text = dump_scenario(cfg)
    assert "_deg" not in text  # resolved: radians only
    assert load_scenario(_write(tmp_path, text)) == cfg


def test_dump_scenario_with_overrides_loads_back_equal():
    cfg = load_scenario(
        "target-static",
        ["seed=7", "control.gains.kd=1.5", "vehicle.gamma_max_deg=25", "time.log_every=4"],
    )
    back = load_scenario(yaml.safe_load(dump_scenario(cfg)))
    assert back == cfg
    assert back.seed == 7
    assert back.control.gains.kd == 1.5


# --------------------------------------------------------------------------- overrides


def test_apply_overrides_parses_values_as_yaml():
    out = apply_overrides(
        {"time": {"dt": 0.01}}, ["time.dt=0.02", "seed=3", "name=abc", "x=[1, 2]"]
    )
    assert out == {"time": {"dt": 0.02}, "seed": 3, "name": "abc", "x": [1, 2]}


def test_apply_overrides_missing_sections_are_created():
    out = apply_overrides({}, ["control.gains.kd=2", "control.eps_s=0"])
    assert out == {"control": {"gains": {"kd": 2}, "eps_s": 0}}


def test_apply_overrides_input_is_not_mutated():
    data = _raw()
    before = copy.deepcopy(data)
    out = apply_overrides(data, ["time.duration=3", "fleet.leader.start.x=9"])
    assert data == before
    assert out["time"]["duration"] == 3
    assert out["fleet"]["leader"]["start"]["x"] == 9


def test_apply_overrides_later_item_wins():
    assert apply_overrides({}, ["seed=1", "seed=2"]) == {"seed": 2}


def test_load_overrides_reach_the_config():
    cfg = load_scenario("target-line", ["time.duration=5", "control.gains.ko=4"])
    assert cfg.time.steps == 500
    assert cfg.control.gains.ko == 4.0


# --------------------------------------------------------------------------- packaged


def test_packaged_scenarios_include_the_three_targets_with_descriptions():
    found = packaged_scenarios()
    assert set(TARGETS) <= set(found)
    for name, description in found.items():
        assert len(description) > 10, name


def test_packaged_scenarios_are_listed_in_name_order():
    found = packaged_scenarios()
    assert list(found) == sorted(found)


def test_packaged_scenarios_include_obstacle_scenarios():
    for name in ("avoid-single", "avoid-formation"):
        assert load_scenario(name).obstacles, name


def test_packaged_scenarios_include_formation_scenarios_with_followers():
    formations = [name for name in packaged_scenarios() if name.startswith("formation-")]
    assert formations  # the formation layer ships examples
    for name in formations:
        assert load_scenario(name).fleet.followers.n > 0, name


@pytest.mark.parametrize("name", PACKAGED)
def test_packaged_scenario_loads_and_runs_with_finite_outputs(name, engine: str):
    cfg = load_scenario(name, ["time.duration=2"])
    assert isinstance(cfg, ScenarioConfig)
    assert cfg.name == name
    n = cfg.n_vehicles
    assert len(cfg.vehicle_ids) == n
    log = simulate(cfg, engine=engine)
    assert log.shape == (200, 1, n)
    # the leader's limit cycle: NaN until its first avoidance, finite from then on
    ever_avoided = np.maximum.accumulate(log["mode"][:, 0, 0] == 1)
    for key, arr in log.data.items():
        if key == "cycle":
            assert arr.shape == (200, 1, 5), key
            assert np.all(np.isnan(arr[~ever_avoided, 0])), key
            assert np.all(np.isfinite(arr[ever_avoided, 0])), key
            if not cfg.obstacles:
                assert not ever_avoided.any(), key
            continue
        assert arr.shape == ((200, 1) if key == "m" else (200, 1, n)), key
        if arr.dtype.kind != "f":
            continue
        if key == "nearest":  # +inf by design when nobody is within R_ext; never NaN
            assert not np.any(np.isnan(arr)), key
            assert np.all(np.isfinite(arr) | (arr == np.inf)), key
        else:
            assert np.all(np.isfinite(arr)), key
    assert np.all(np.isfinite([log.final.x, log.final.y, log.final.theta]))


# --------------------------------------------------------------------------- obstacles, starts

#: MINIMAL with one circular obstacle well clear of the start, between it and the goal.
WITH_OBSTACLE: dict[str, Any] = {
    **copy.deepcopy(MINIMAL),
    "obstacles": [{"kind": "circle", "center": [10.0, 0.0], "radius": 1.0}],
}


def _with_obstacles(*obstacles: dict[str, Any]) -> dict[str, Any]:
    data = copy.deepcopy(MINIMAL)
    data["obstacles"] = list(obstacles)
    return data


def test_load_obstacle_clear_of_the_start_is_accepted():
    cfg = load_scenario(WITH_OBSTACLE)
    assert len(cfg.obstacles) == 1


def test_load_leader_starting_inside_an_obstacle_names_start_and_obstacle():
    data = _with_obstacles(
        {"kind": "circle", "center": [10.0, 0.0], "radius": 1.0},
        {"kind": "circle", "center": [0.3, 0.2], "radius": 1.0},
    )
    problems = _error(data).problems
    assert len(problems) == 1, problems
    assert problems[0].startswith("fleet.leader.start:")
    assert "obstacles[1]" in problems[0]
    assert "obstacles[0]" not in problems[0]


def test_load_leader_footprint_touching_an_obstacle_is_rejected():
    """The footprint (length 1.4 m from 0.5 m behind the reference point), not the point."""
    front = 1.4 - 0.5
    clear = _with_obstacles({"kind": "circle", "center": [front + 1.05, 0.0], "radius": 1.0})
    assert load_scenario(clear).obstacles
    touching = _with_obstacles({"kind": "circle", "center": [front + 0.95, 0.0], "radius": 1.0})
    msg = _message(_error(touching))
    assert msg.startswith("fleet.leader.start:")
    assert "obstacles[0]" in msg


def test_load_follower_starting_inside_an_obstacle_names_the_follower():
    # formation-straight: F1 starts at node (-4, -2) plus offset (1, 0.5) = (-3, -1.5)
    msg = _message(
        _error(
            "formation-straight", ["obstacles=[{kind: circle, center: [-3.0, -1.5], radius: 0.5}]"]
        )
    )
    assert msg.startswith("fleet.followers.vehicles[0]")
    assert "F1" in msg
    assert "obstacles[0]" in msg


def test_load_vehicles_overlapping_at_the_start_are_rejected():
    # F1 at (-3, -1.5), F2 at (-3, -1.1): 0.4 m apart laterally, footprints 0.8 m wide
    msg = _message(
        _error(
            "formation-straight",
            ["formation.shapes.F={kind: explicit, nodes: [[-4.0, -2.0], [-4.0, -1.6]]}"],
        )
    )
    assert msg.startswith("fleet.followers.vehicles[1]")
    assert "F2" in msg
    assert "F1" in msg
    assert "overlapping" in msg


def test_load_vehicles_spaced_out_at_the_start_are_accepted():
    cfg = load_scenario(
        "formation-straight",
        ["formation.shapes.F={kind: explicit, nodes: [[-4.0, -2.0], [-4.0, -1.1]]}"],
    )
    assert cfg.n_vehicles == 3


def test_load_obstacle_kind_typo_lists_obstacle_kinds():
    msg = _message(_error(_with_obstacles({"kind": "circel", "center": [10, 0], "radius": 1})))
    assert msg.startswith("obstacles[0].kind: unknown kind 'circel'")
    for kind in ("circle", "ellipse", "rectangle", "polygon"):
        assert kind in msg, kind
    for kind in ("static", "line", "sine"):  # the target kinds do not belong here
        assert kind not in msg, kind


def test_load_obstacle_without_kind_lists_obstacle_kinds():
    msg = _message(_error(_with_obstacles({"center": [10, 0], "radius": 1})))
    assert msg.startswith("obstacles[0].kind: missing")
    assert "circle | ellipse | rectangle | polygon" in msg
    assert "static" not in msg


@pytest.mark.parametrize(
    "vertices",
    [
        [[0.0, 5.0], [1.0, 5.0]],  # two vertices
        [[0.0, 5.0], [2.0, 7.0], [2.0, 5.0], [0.0, 7.0]],  # a bow tie: self-intersecting
        [[0.0, 5.0], [1.0, 5.0], [2.0, 5.0]],  # collinear: zero area
    ],
    ids=["two-vertices", "self-intersecting", "zero-area"],
)
def test_load_bad_polygon_names_its_vertices(vertices):
    data = _with_obstacles(
        {"kind": "circle", "center": [10.0, 0.0], "radius": 1.0},
        {"kind": "polygon", "vertices": vertices},
    )
    problems = _error(data).problems
    assert len(problems) == 1, problems
    assert problems[0].startswith("obstacles[1].vertices:")


def test_load_good_polygon_is_accepted():
    square = [[9.0, -1.0], [11.0, -1.0], [11.0, 1.0], [9.0, 1.0]]
    cfg = load_scenario(_with_obstacles({"kind": "polygon", "vertices": square}))
    assert len(cfg.obstacles) == 1
