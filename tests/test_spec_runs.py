"""Closed-loop SPEC checks on the packaged single-vehicle scenarios: C4, C5, C6, C8, §8.1.

Runs that share their structure (time base, ``curvature_in_v``, ``stop_rule.enabled``)
are simulated as one batch: a batch of five costs about as much as one run, and
``simulate_batch`` equals ``simulate`` member by member, bit for bit (test_step).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from formnav import load_scenario, simulate_batch
from formnav.config import ScenarioConfig
from formnav.results.log import RunLog
from formnav.results.metrics import compute_metrics

#: SPEC C5 second case / §8.1 (c4): from (−3, 2, −30°) relative, vT = 0.75, v0 = 0.
C4_LIKE = [
    "fleet.leader.start.x=-3",
    "fleet.leader.start.y=2",
    "fleet.leader.start.theta_deg=-30",
    "fleet.leader.start.v=0",
    "fleet.leader.target.speed=0.75",
]
#: Member name -> (packaged scenario, overrides) of the default-law batch.
DEFAULT_MEMBERS = {
    "line": ("target-line", []),
    "circle": ("target-circle", []),
    "circle_c4": ("target-circle", C4_LIKE),
    "static": ("target-static", []),
    "line_literal": ("target-line", ["control.eps_s=0"]),
}
MAX_GAMMA_STEP = math.radians(5.0)
#: Long enough for every check (C4 at 40 s, C8 stop before 45 s), shorter than the
#: packaged 60 s to keep the module fast.
DURATION = "time.duration=45"


class Runs:
    """A batch log with its members addressed by name."""

    def __init__(
        self, members: dict[str, tuple[str, list[str]]], extra: list[str], engine: str
    ) -> None:
        self.names = list(members)
        self.configs: list[ScenarioConfig] = [
            load_scenario(name, [*overrides, *extra]) for name, overrides in members.values()
        ]
        self.log: RunLog = simulate_batch(self.configs, engine=engine)

    def b(self, member: str) -> int:
        return self.names.index(member)

    def __call__(self, member: str, field: str) -> np.ndarray:
        """``(T,)`` series of ``field`` for the (only) vehicle of ``member``."""
        return np.asarray(self.log[field][:, self.b(member), 0])

    def at(self, member: str, field: str, t: float) -> float:
        k = round(t / self.log.dt)
        assert math.isclose(self.log.t[k], t, abs_tol=1e-9)
        return float(self(member, field)[k])

    def metrics(self, member: str) -> dict[str, Any]:
        return compute_metrics(self.log, self.b(member))["vehicles"]["L"]

    def config(self, member: str) -> ScenarioConfig:
        return self.configs[self.b(member)]


@pytest.fixture(scope="module")
def default_runs(engine: str) -> Runs:
    return Runs(DEFAULT_MEMBERS, [DURATION], engine=engine)


@pytest.fixture(scope="module")
def variant_runs(engine: str) -> dict[str, Runs]:
    members = {"circle": ("target-circle", []), "circle_c4": ("target-circle", C4_LIKE)}
    return {
        code: Runs(members, [DURATION, f"control.curvature_in_v={code}"], engine=engine)
        for code in ("ideal", "cc_only")
    }


@pytest.fixture(scope="module")
def no_stop_run(engine: str) -> Runs:
    # the minimum distance is reached near 41 s (SPEC §8.1: d = 0.12 m at 40 s)
    return Runs(
        {"static": ("target-static", [])},
        ["time.duration=52", "stop_rule.enabled=false"],
        engine=engine,
    )


def _unsaturated(runs: Runs, member: str) -> np.ndarray:
    """Steps where neither v nor γ is clipped and the acceleration limit is not active."""
    veh = runs.config(member).vehicle
    v_raw, v = runs(member, "v_raw"), runs(member, "v")
    return (
        (v_raw > veh.v_min)
        & (v_raw < veh.v_max)
        & (np.abs(runs(member, "gamma_raw")) < veh.gamma_max)
        & (v == v_raw)
    )


def _gamma_jumps(runs: Runs, member: str) -> int:
    return int(np.count_nonzero(np.abs(np.diff(runs(member, "gamma"))) > MAX_GAMMA_STEP))


# ------------------------------------------------------------------------------ C4


def test_c4_line_target_distance_converges(default_runs: Runs) -> None:
    assert default_runs.at("line", "d", 20.0) <= 0.16
    assert default_runs.at("line", "d", 40.0) <= 0.025
    assert default_runs.metrics("line")["d_at_s"]["40"] <= 0.025


def test_c4_line_target_heading_error_at_40s_below_tenth_degree(default_runs: Runs) -> None:
    assert abs(math.degrees(default_runs.at("line", "etheta", 40.0))) < 0.1


def test_c4_line_target_lyapunov_nonincreasing_at_unsaturated_steps(default_runs: Runs) -> None:
    free = _unsaturated(default_runs, "line")[:-1]
    assert free.mean() > 0.9
    lyap = default_runs("line", "lyapunov")
    increase = lyap[1:] - lyap[:-1]
    assert np.all(increase[free] <= 1e-9)
    assert lyap[-1] < 1e-2 * lyap[0]


def test_c4_line_target_no_steering_jump_above_5_degrees(default_runs: Runs) -> None:
    assert _gamma_jumps(default_runs, "line") == 0


# ------------------------------------------------------------------------------ C5


def test_c5_circle_target_distance_at_40s(default_runs: Runs) -> None:
    assert default_runs.at("circle", "d", 40.0) <= 0.015


def test_c5_circle_from_large_offset_slow_target_distance_at_40s(default_runs: Runs) -> None:
    cfg = default_runs.config("circle_c4")
    assert cfg.fleet.leader.start.v == 0.0
    assert cfg.fleet.leader.target.speed == 0.75
    assert math.isclose(cfg.fleet.leader.start.theta, math.radians(-30.0))
    assert default_runs.at("circle_c4", "d", 40.0) <= 0.02
    assert default_runs("circle_c4", "d")[0] > 3.0  # it really started far off


# ------------------------------------------------------------------------------ C6


@pytest.mark.parametrize("member", ["line", "circle", "circle_c4"])
def test_c6_regularised_law_has_no_steering_jumps(default_runs: Runs, member: str) -> None:
    assert default_runs.config(member).control.eps_s == 0.05
    assert _gamma_jumps(default_runs, member) == 0


def test_c6_literal_law_saturates_steering_most_of_the_time(default_runs: Runs) -> None:
    """Regression flag: with εs = 0 the C4 case saturates γ at more than 90 % of steps."""
    assert default_runs.config("line_literal").control.eps_s == 0.0
    gamma = default_runs("line_literal", "gamma")
    gmax = default_runs.config("line_literal").vehicle.gamma_max
    assert np.mean(np.abs(gamma) >= gmax * (1 - 1e-12)) > 0.9
    assert default_runs.metrics("line_literal")["gamma_saturated_fraction"] > 0.9
    assert _gamma_jumps(default_runs, "line_literal") > 1000  # bang-bang, sign flipping
    assert np.all(np.isfinite(gamma))


# ------------------------------------------------------------------------------ C8


def test_c8_static_target_stops_before_45s_close_and_aligned(default_runs: Runs) -> None:
    t = default_runs.log.t
    v = default_runs("static", "v")
    stopped = np.flatnonzero((v == 0.0) & (t > 0.0))
    assert stopped.size > 0
    k = int(stopped[0])
    assert t[k] < 45.0
    assert default_runs("static", "d")[k] <= 0.25
    assert abs(math.degrees(default_runs("static", "etheta")[k])) < 2.0
    assert abs(default_runs("static", "ey")[k]) < 0.05
    # it stays stopped where it stopped
    assert np.all(v[k:] == 0.0)
    assert np.all(default_runs("static", "x")[k + 1 :] == default_runs("static", "x")[k + 1])
    assert default_runs.metrics("static")["stop_time_s"] == pytest.approx(t[k])


def test_c8_static_target_decelerates_at_a_max_to_stop(default_runs: Runs) -> None:
    v = default_runs("static", "v")
    k = int(np.flatnonzero((v == 0.0) & (default_runs.log.t > 0.0))[0])
    a_max = default_runs.config("static").vehicle.a_max
    dt = default_runs.log.dt
    assert np.all(np.diff(v[: k + 1]) >= -a_max * dt * (1 + 1e-12))
    assert np.all(v >= 0.0)


def test_c8_without_stop_rule_vehicle_passes_target_and_drifts_away(no_stop_run: Runs) -> None:
    assert no_stop_run.config("static").stop_rule.enabled is False
    v = no_stop_run("static", "v")
    d = no_stop_run("static", "d")
    assert np.all(v > 0.0)
    k_min = int(np.argmin(d))
    assert d[k_min] < 0.25  # it does get close...
    assert k_min < d.size - 500
    assert d[-1] > d[k_min] + 0.5  # ... then drifts away at v ≥ vmin
    assert np.all(np.diff(d[k_min + 100 :]) > 0.0)


# ----------------------------------------------------------- §8.1 curvature variants


@pytest.mark.parametrize("code", ["ideal", "cc_only"])
def test_curvature_variant_converges_on_circle_target(
    variant_runs: dict[str, Runs], code: str
) -> None:
    runs = variant_runs[code]
    assert runs.config("circle").control.curvature_in_v == code
    assert runs.at("circle", "d", 40.0) <= 0.015
    assert runs.metrics("circle")["time_to_converge_s"] is not None
    assert runs.at("circle_c4", "d", 40.0) <= 0.025
    assert runs.metrics("circle_c4")["time_to_converge_s"] is not None
    assert _gamma_jumps(runs, "circle") == 0


def test_curvature_ideal_matches_applied_on_circle(
    default_runs: Runs, variant_runs: dict[str, Runs]
) -> None:
    for member in ("circle", "circle_c4"):
        applied = default_runs.metrics(member)["time_to_converge_s"]
        ideal = variant_runs["ideal"].metrics(member)["time_to_converge_s"]
        assert abs(ideal - applied) < 0.5


def test_curvature_cc_only_converges_slower_on_circle(
    default_runs: Runs, variant_runs: dict[str, Runs]
) -> None:
    """SPEC §8.1: "cc only" is slightly worse on curves ((c4): 26.7 s vs 24.3 s)."""
    cc_only = variant_runs["cc_only"]
    for member in ("circle", "circle_c4"):
        applied = default_runs.metrics(member)["time_to_converge_s"]
        slower = cc_only.metrics(member)["time_to_converge_s"]
        assert applied < slower < applied + 5.0
    assert cc_only.at("circle_c4", "d", 40.0) > default_runs.at("circle_c4", "d", 40.0)
