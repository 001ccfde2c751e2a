"""The contract between the fast kernels and the independent scalar reference (STYLE §3.6).

For every kernel ``f``: ``f(stack(xs))[b, i] == reference.f(xs[b][i])`` to tolerance,
for every batch member ``b`` and vehicle ``i``.  Random states are drawn away from the
switching thresholds (STYLE §3.6 point 7); each documented tie rule has its own test.
Tolerances: ``SAME_FORMULA`` where both sides evaluate the same formula, ``ORACLE`` for
``sin/cos eRT`` (the reference goes through ``atan2`` and ``wrap``) and everything
downstream of them, and for whole closed-loop runs.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from tests import strategies
from tests.tolerances import ARC_CANCELLATION_RUN, ORACLE, SAME_FORMULA

import formnav
from formnav.config import (
    CircleTarget,
    ControlConfig,
    LineTarget,
    StaticTarget,
    VehicleConfig,
    control_params,
    stop_rule,
    vehicle_limits,
)
from formnav.model.control import (
    TrackingErrors,
    lyapunov,
    stop_triggered,
    target_reaching_law,
    tracking_errors,
)
from formnav.model.geometry import wrap_to_pi
from formnav.model.params import CURVATURE_CODES, StopRule
from formnav.model.targets import target_state
from formnav.model.vehicle import integrate_arc, postprocess_speed, saturate
from formnav.reference import control as ref
from formnav.reference import vehicle as ref_vehicle
from formnav.sim.state import track_from_configs

#: Yaw rate below which the reference integrates a straight segment [rad/s].
STRAIGHT_YAW_RATE = 1e-9

PARAMS = control_params(ControlConfig())
LIMITS = vehicle_limits(VehicleConfig())
XI = float(PARAMS.xi)
DT = 0.01
SHAPE = (6, 7)  # (B, N)
SEED = 4242
#: Rejection margins around the switching thresholds.
MARGIN_D = 1e-6  # |d − ξ|
MARGIN_COS = 1e-6  # ||cos eθ| − c_min| and |cos eθ| (sign of ĉ)
MARGIN_GAMMA = 1e-6  # ||γ_raw| − γmax|
MARGIN_SIN_LITERAL = 1e-3  # |sin eθ| when εs = 0 (1/sin eθ amplifies rounding)


def _angle_close(a: Any, b: Any, atol: float) -> None:
    diff = np.abs(wrap_to_pi(np.asarray(a, dtype=float) - np.asarray(b, dtype=float)))
    assert np.max(diff) <= atol, f"max angle difference {np.max(diff):.3e} > {atol:g}"


def _fast_errors(s: strategies.States) -> TrackingErrors:
    return tracking_errors(s.x, s.y, s.theta, s.x_t, s.y_t, s.theta_t, XI)


def _ref_errors(s: strategies.States) -> np.ndarray:
    """Reference ``(ex, ey, eθ, d, sin eRT, cos eRT)`` element by element, shape (6, B, N)."""
    out = np.empty((6, *s.x.shape))
    for idx in np.ndindex(s.x.shape):
        out[(slice(None), *idx)] = ref.errors(
            s.x[idx], s.y[idx], s.theta[idx], s.x_t[idx], s.y_t[idx], s.theta_t[idx], XI
        )
    return out


def _away_from_thresholds(eps_s: float) -> Any:
    def keep(s: strategies.States) -> np.ndarray:
        e = _fast_errors(s)
        cos_e = np.abs(np.cos(e.etheta))
        law = target_reaching_law(e, s.v_t, s.c_t, PARAMS._replace(eps_s=eps_s), LIMITS)
        ok = (np.abs(e.d - XI) > MARGIN_D) & (cos_e > MARGIN_COS)
        ok &= np.abs(cos_e - PARAMS.c_min) > MARGIN_COS
        ok &= np.abs(np.abs(law.gamma_raw) - LIMITS.gamma_max) > MARGIN_GAMMA
        if eps_s == 0.0:
            ok &= np.abs(np.sin(e.etheta)) > MARGIN_SIN_LITERAL
        return ok

    return keep


# ---------------------------------------------------------------------------- errors


def test_tracking_errors_random_states_match_reference_elementwise() -> None:
    rng = np.random.default_rng(SEED)
    s = strategies.sample_states(rng, SHAPE, p_close=0.15, keep=_away_from_thresholds(0.05))
    fast = _fast_errors(s)
    ex, ey, etheta, d, sin_ert, cos_ert = _ref_errors(s)
    np.testing.assert_allclose(fast.ex, ex, rtol=0, atol=SAME_FORMULA)
    np.testing.assert_allclose(fast.ey, ey, rtol=0, atol=SAME_FORMULA)
    _angle_close(fast.etheta, etheta, SAME_FORMULA)
    np.testing.assert_allclose(fast.d, d, rtol=0, atol=SAME_FORMULA)
    np.testing.assert_allclose(fast.sin_ert, sin_ert, rtol=0, atol=ORACLE)
    np.testing.assert_allclose(fast.cos_ert, cos_ert, rtol=0, atol=ORACLE)
    near = d <= XI
    np.testing.assert_allclose(fast.ell[~near], (d * sin_ert)[~near], rtol=0, atol=ORACLE)
    np.testing.assert_allclose(fast.delta[~near], (d * cos_ert)[~near], rtol=0, atol=ORACLE)
    assert near.any()  # the d ≤ ξ branch is exercised too
    assert np.all((fast.etheta > -math.pi) & (fast.etheta <= math.pi))


def test_lyapunov_random_states_matches_reference() -> None:
    rng = np.random.default_rng(SEED + 1)
    s = strategies.sample_states(rng, SHAPE, p_close=0.15, keep=_away_from_thresholds(0.05))
    fast = lyapunov(_fast_errors(s), PARAMS)
    _, _, etheta, d, sin_ert, _ = _ref_errors(s)
    expected = np.vectorize(lambda a, b, c: ref.lyapunov(a, b, c, PARAMS))(d, sin_ert, etheta)
    np.testing.assert_allclose(fast, expected, rtol=0, atol=ORACLE)


# ------------------------------------------------------------------------------- law


@pytest.mark.parametrize("eps_s", [0.05, 0.0], ids=["regularised", "literal"])
@pytest.mark.parametrize("code_name", list(CURVATURE_CODES))
def test_target_reaching_law_random_states_match_reference(code_name: str, eps_s: float) -> None:
    rng = np.random.default_rng(SEED + 2)
    s = strategies.sample_states(rng, SHAPE, p_close=0.1, keep=_away_from_thresholds(eps_s))
    p = PARAMS._replace(eps_s=eps_s, curvature_in_v=CURVATURE_CODES[code_name])
    fast = target_reaching_law(_fast_errors(s), s.v_t, s.c_t, p, LIMITS)
    expected = np.empty((4, *SHAPE))
    for idx in np.ndindex(SHAPE):
        expected[(slice(None), *idx)] = ref.target_reaching_law(
            s.x[idx],
            s.y[idx],
            s.theta[idx],
            s.x_t[idx],
            s.y_t[idx],
            s.theta_t[idx],
            s.v_t[idx],
            s.c_t[idx],
            p,
            LIMITS,
        )
    for name, got, want in zip(("v", "gamma", "v_raw", "gamma_raw"), fast, expected, strict=False):
        np.testing.assert_allclose(got, want, rtol=0, atol=ORACLE, err_msg=name)
    # the sample covers both saturated and free commands
    assert np.any(np.abs(fast.gamma_raw) > LIMITS.gamma_max)
    assert np.any(np.abs(fast.gamma_raw) < LIMITS.gamma_max)


# -------------------------------------------------------------------------- tie rules


def _both_laws(x: float, y: float, theta: float, x_t: float, y_t: float, theta_t: float) -> tuple:
    fast = target_reaching_law(
        tracking_errors(x, y, theta, x_t, y_t, theta_t, XI), 1.0, 0.1, PARAMS, LIMITS
    )
    slow = ref.target_reaching_law(x, y, theta, x_t, y_t, theta_t, 1.0, 0.1, PARAMS, LIMITS)
    return tuple(float(a) for a in fast[:4]), slow


@pytest.mark.parametrize(
    "d",
    [0.0, 5e-4, XI, math.nextafter(XI, 1.0)],
    ids=["zero", "inside", "at_xi", "just_outside"],
)
def test_tracking_errors_tie_d_equal_xi_matches_reference(d: float) -> None:
    """Eq. (4): θRT := θT for d ≤ ξ (ties included), in both implementations."""
    fast = tracking_errors(0.0, 0.0, 0.2, d, 0.0, 1.1, XI)
    slow = ref.errors(0.0, 0.0, 0.2, d, 0.0, 1.1, XI)
    assert float(fast.d) == slow[3] == d
    if d <= XI:
        assert (float(fast.sin_ert), float(fast.cos_ert)) == (0.0, 1.0) == slow[4:]
    else:
        assert math.isclose(float(fast.sin_ert), slow[4], abs_tol=SAME_FORMULA)
        assert math.isclose(float(fast.cos_ert), slow[5], abs_tol=SAME_FORMULA)
    got, want = _both_laws(0.0, 0.0, 0.2, d, 0.0, 1.1)
    np.testing.assert_allclose(got, want, rtol=0, atol=SAME_FORMULA)


@pytest.mark.parametrize("e_theta", [math.pi, -math.pi, 0.5 * math.pi, -0.5 * math.pi])
def test_law_tie_heading_error_at_wrap_and_quarter_turn_matches_reference(e_theta: float) -> None:
    """eθ = ±π wraps to +π; at eθ = ±π/2 the clamped cosine is +c_min (sign(0) := +1)."""
    fast_err = tracking_errors(0.0, 0.0, 0.3, 1.0, 0.5, 0.3 + e_theta, XI)
    slow_err = ref.errors(0.0, 0.0, 0.3, 1.0, 0.5, 0.3 + e_theta, XI)
    _angle_close(fast_err.etheta, slow_err[2], SAME_FORMULA)
    assert -math.pi < float(fast_err.etheta) <= math.pi
    assert ref._clamped_cos(0.0, 0.05) == ref._clamped_cos(-0.0, 0.05) == 0.05
    got, want = _both_laws(0.0, 0.0, 0.3, 1.0, 0.5, 0.3 + e_theta)
    np.testing.assert_allclose(got, want, rtol=0, atol=ORACLE)


def test_stop_rule_ties_match_reference() -> None:
    """Strict inequalities at d = d_stop, d = d_pass and δ = 0, in both implementations."""
    rule = StopRule(True, 0.25, 1.0)
    cases = [(0.25, 0.1), (0.2499, 0.1), (0.5, 0.0), (0.5, -0.0), (0.5, -1e-12), (1.0, -0.5)]
    d = np.array([c[0] for c in cases])
    delta = np.array([c[1] for c in cases])
    zeros = np.zeros_like(d)
    errors = TrackingErrors(zeros, zeros, zeros, d, zeros, delta, zeros, zeros + 1.0)
    fast = stop_triggered(errors, 0.25, 1.0)
    slow = [ref.stop_triggered(a, b, rule) for a, b in cases]
    np.testing.assert_array_equal(fast, slow)
    assert slow == [False, True, False, False, True, False]


def test_saturate_ties_match_reference() -> None:
    gm = float(LIMITS.gamma_max)
    cases = [(0.1, gm), (1.5, -gm), (0.1 - 1e-17, gm + 1e-17), (-0.0, -0.0)]
    for v_raw, g_raw in cases:
        fast = tuple(float(a) for a in saturate(v_raw, g_raw, LIMITS))
        assert fast == ref_vehicle.saturate(v_raw, g_raw, LIMITS)


def test_integrate_arc_straight_threshold_vs_reference_differs_only_in_heading() -> None:
    """Below |w| = 1e-9 the reference drives a straight segment and keeps θ; the kernel's
    exact chord form advances θ by w·dt: a documented difference of at most 1e-9·dt."""
    for factor in (0.0, 0.5, 1.0, 1.5, 10.0):
        gamma = math.atan(factor * STRAIGHT_YAW_RATE * LIMITS.wheelbase / 1.0)
        fast = [float(a) for a in integrate_arc(2.0, -1.0, 0.4, 1.0, gamma, LIMITS.wheelbase, DT)]
        slow = ref_vehicle.integrate_arc(2.0, -1.0, 0.4, 1.0, gamma, LIMITS.wheelbase, DT)
        np.testing.assert_allclose(fast[:2], slow[:2], rtol=0, atol=SAME_FORMULA)
        _angle_close(fast[2], slow[2], STRAIGHT_YAW_RATE * DT * 1.01 + SAME_FORMULA)


# ------------------------------------------------------------------ vehicle kernels


def test_integrate_arc_random_steps_match_reference() -> None:
    rng = np.random.default_rng(SEED + 3)
    x, y = rng.uniform(-50, 50, SHAPE), rng.uniform(-50, 50, SHAPE)
    theta = rng.uniform(-np.pi, np.pi, SHAPE)
    v = rng.uniform(0.0, 1.5, SHAPE)
    gamma = rng.uniform(-LIMITS.gamma_max, LIMITS.gamma_max, SHAPE)
    gamma[0] = 0.0
    fast = integrate_arc(x, y, theta, v, gamma, LIMITS.wheelbase, DT)
    for idx in np.ndindex(SHAPE):
        slow = ref_vehicle.integrate_arc(
            x[idx], y[idx], theta[idx], v[idx], gamma[idx], LIMITS.wheelbase, DT
        )
        assert math.isclose(fast[0][idx], slow[0], abs_tol=SAME_FORMULA)
        assert math.isclose(fast[1][idx], slow[1], abs_tol=SAME_FORMULA)
        _angle_close(fast[2][idx], slow[2], SAME_FORMULA)


def test_postprocess_speed_random_inputs_match_reference() -> None:
    rng = np.random.default_rng(SEED + 4)
    v_law = rng.uniform(0.1, 1.5, SHAPE)
    v_prev = rng.uniform(0.0, 1.5, SHAPE)
    psi = np.where(rng.random(SHAPE) < 0.3, 1.0, rng.uniform(0.0, 1.0, SHAPE))
    stop = rng.random(SHAPE) < 0.3
    fast = postprocess_speed(v_law, v_prev, psi, stop, LIMITS, DT)
    for idx in np.ndindex(SHAPE):
        slow = ref_vehicle.postprocess(
            v_law[idx], v_prev[idx], psi[idx], bool(stop[idx]), LIMITS, DT
        )
        assert math.isclose(fast[idx], slow, abs_tol=SAME_FORMULA)


# ------------------------------------------------------------------- target motions


def test_target_state_mixed_kinds_match_reference() -> None:
    rng = np.random.default_rng(SEED + 5)
    rows = []
    for b in range(4):
        row = []
        for i in range(5):
            kind = (b + i) % 3
            speed = float(rng.uniform(0.1, 2.0))
            if kind == 0:
                row.append(StaticTarget(x=rng.uniform(-9, 9), y=rng.uniform(-9, 9), theta=1.0))
            elif kind == 1:
                row.append(
                    LineTarget(
                        x=rng.uniform(-9, 9),
                        y=rng.uniform(-9, 9),
                        theta=float(rng.uniform(-4.0, 4.0)),
                        speed=speed,
                    )
                )
            else:
                row.append(
                    CircleTarget(
                        center=(float(rng.uniform(-9, 9)), float(rng.uniform(-9, 9))),
                        radius=float(rng.uniform(2.0, 20.0)),
                        speed=speed,
                        direction="left" if rng.random() < 0.5 else "right",
                        phase=float(rng.uniform(-3.0, 3.0)),
                    )
                )
        rows.append(row)
    track = track_from_configs(rows)
    for t in (0.0, 0.01, 7.3, 123.45):
        fast = target_state(track, t)
        for b, row in enumerate(rows):
            for i, tgt in enumerate(row):
                if isinstance(tgt, LineTarget):
                    want = ref.target_on_line(tgt.x, tgt.y, tgt.theta, tgt.speed, t)
                elif isinstance(tgt, CircleTarget):
                    cx, cy = tgt.center
                    left = tgt.direction == "left"
                    want = ref.target_on_circle(cx, cy, tgt.radius, tgt.speed, tgt.phase, left, t)
                else:
                    want = (tgt.x, tgt.y, tgt.theta, 0.0, 0.0)
                got = [float(f[b, i]) for f in fast]
                assert math.isclose(got[0], want[0], abs_tol=SAME_FORMULA)
                assert math.isclose(got[1], want[1], abs_tol=SAME_FORMULA)
                _angle_close(got[2], want[2], SAME_FORMULA)
                assert got[3] == want[3]
                assert got[4] == want[4]


# ---------------------------------------------------------------- whole closed loop


def _reference_target(cfg: formnav.ScenarioConfig) -> tuple[ref.TargetFn, bool]:
    """The packaged scenario's target, rebuilt from its numbers (checked against the YAML)."""
    tgt = cfg.fleet.leader.target
    if cfg.name == "target-line":
        assert (tgt.kind, tgt.x, tgt.y, tgt.theta, tgt.speed) == ("line", 0.0, 0.0, 0.0, 1.0)
        return (lambda t: ref.target_on_line(0.0, 0.0, 0.0, 1.0, t)), False
    if cfg.name == "target-circle":
        assert (tgt.kind, tgt.center, tgt.radius, tgt.speed) == ("circle", (0.0, 10.0), 10.0, 1.0)
        assert tgt.direction == "left"
        assert math.isclose(tgt.phase, -0.5 * math.pi, rel_tol=1e-15)
        return (lambda t: ref.target_on_circle(0.0, 10.0, 10.0, 1.0, tgt.phase, True, t)), False
    assert cfg.name == "target-static"
    assert (tgt.kind, tgt.x, tgt.y, tgt.theta) == ("static", 20.0, 5.0, 0.0)
    return (lambda t: (20.0, 5.0, 0.0, 0.0, 0.0)), True


SCENARIOS = ["target-line", "target-circle", "target-static"]
#: scenario -> (kernel run, reference run), each a dict of (T,) arrays
Runs = dict[str, tuple[dict[str, np.ndarray], dict[str, np.ndarray]]]


@pytest.fixture(scope="module")
def runs(engine: str) -> Runs:
    """Each packaged scenario through the kernels and through the reference closed loop.

    The three scenarios run as one batch (a run costs as much as a batch of three);
    ``simulate_batch`` equals ``simulate`` member by member, bit for bit (test_step).
    """
    configs = [formnav.load_scenario(name) for name in SCENARIOS]
    batch = formnav.simulate_batch(configs, engine=engine)
    out = {}
    for b, (name, cfg) in enumerate(zip(SCENARIOS, configs, strict=True)):
        per_vehicle = {k: v for k, v in batch.data.items() if v.shape == batch["x"].shape}
        assert set(batch.data) - set(per_vehicle) == {"cycle", "m"}
        assert np.isnan(batch["cycle"][:, b]).all()  # no obstacles: the limit cycle never runs
        fast = {key: value[:, b, 0] for key, value in per_vehicle.items()}
        fast["t"] = batch.t
        target_fn, static = _reference_target(cfg)
        start = cfg.fleet.leader.start
        records = ref.simulate_single(
            start.x,
            start.y,
            start.theta,
            start.v,
            target_fn,
            cfg.time.duration,
            cfg.time.dt,
            control_params(cfg.control),
            vehicle_limits(cfg.vehicle),
            stop_rule(cfg.stop_rule),
            static,
        )
        columns = {key: np.array([r[key] for r in records]) for key in records[0]}
        out[name] = (fast, columns)
    return out


def _assert_runs_agree(
    fast: dict[str, np.ndarray], slow: dict[str, np.ndarray], atol: float
) -> None:
    assert fast["t"].size == slow["t"].size
    np.testing.assert_allclose(fast["t"], slow["t"], rtol=0, atol=SAME_FORMULA)
    for key in ("x", "y", "v", "gamma", "d", "ex", "ey"):
        np.testing.assert_allclose(fast[key], slow[key], rtol=0, atol=atol, err_msg=key)
    _angle_close(fast["theta"], slow["theta"], atol)
    _angle_close(fast["etheta"], slow["etheta"], atol)
    np.testing.assert_allclose(fast["lyapunov"], slow["V"], rtol=0, atol=atol)


@pytest.mark.parametrize("name", ["target-line", "target-circle", "target-static"])
def test_simulate_packaged_scenario_matches_reference_closed_loop(runs: Runs, name: str) -> None:
    fast, slow = runs[name]
    _assert_runs_agree(fast, slow, ORACLE)


def test_simulate_line_scenario_matches_reference_within_arc_cancellation(
    runs: Runs,
) -> None:
    """The target-line run bounded by the documented arc-formula drift (tolerances.py)."""
    fast, slow = runs["target-line"]
    _assert_runs_agree(fast, slow, ARC_CANCELLATION_RUN)
    # until the steering first crosses zero (t < 18 s) they agree at ORACLE level
    early = fast["t"] < 18.0
    np.testing.assert_allclose(fast["y"][early], slow["y"][early], rtol=0, atol=ORACLE)


def test_simulate_static_scenario_stops_at_the_same_step_as_reference(
    runs: Runs,
) -> None:
    fast, slow = runs["target-static"]
    fast_stop = np.flatnonzero((fast["v"] == 0.0) & (fast["t"] > 0))
    slow_stop = np.flatnonzero((slow["v"] == 0.0) & (slow["t"] > 0))
    assert fast_stop.size > 0
    np.testing.assert_array_equal(fast_stop, slow_stop)
