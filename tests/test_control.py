"""Target-reaching law, Eqs. (2)-(5) and (12)-(14): SPEC checks C1, C2, C3, C7, C9.

The analytic V̇ used below comes from the error kinematics of SPEC §4.2, with the target
moving as a unicycle of speed ``vT`` and curvature ``cT`` and the vehicle applying the
speed ``v`` and the curvature ``c = tan γ / lb`` returned by the law:

    V̇ = Kd (vT δ − v ex) + Kl ℓ (vT cT δ − v sin eθ) + Ko sin eθ (vT cT − v c).
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from tests import strategies
from tests.tolerances import ORACLE, SAME_FORMULA

from formnav.config import ControlConfig, VehicleConfig, control_params, vehicle_limits
from formnav.model.control import (
    TrackingErrors,
    clamped_cos,
    feedback_curvature,
    lyapunov,
    stop_triggered,
    target_reaching_law,
    tracking_errors,
)
from formnav.model.params import (
    CURVATURE_APPLIED,
    CURVATURE_CC_ONLY,
    CURVATURE_IDEAL,
    ControlParams,
)
from formnav.model.vehicle import integrate_arc, postprocess_speed

#: Paper gains, εs = cmin = 0.05, ξ = 1e-3, applied curvature (the schema defaults).
PARAMS = control_params(ControlConfig())
#: lb = 2.6 m, v ∈ [0.1, 1.5] m/s, |γ| ≤ 30°, amax = 1 m/s² (the schema defaults).
LIMITS = vehicle_limits(VehicleConfig())
#: Limits that never bind: |atan| < π/2 < 10 rad and |v| far below 1e9.
WIDE = LIMITS._replace(v_min=-1e9, v_max=1e9, gamma_max=10.0)
CODES = {"applied": CURVATURE_APPLIED, "ideal": CURVATURE_IDEAL, "cc_only": CURVATURE_CC_ONLY}
DT = 0.01
SEED = 20240607


def _errors(s: strategies.States, xi: float = PARAMS.xi) -> TrackingErrors:
    return tracking_errors(s.x, s.y, s.theta, s.x_t, s.y_t, s.theta_t, xi)


def _regular(s: strategies.States) -> np.ndarray:
    """|sin eθ| > 0.05, |cos eθ| > 0.05 (so the clamp is off) and d > 0.01 (C1 domain)."""
    e = _errors(s)
    return (np.abs(np.sin(e.etheta)) > 0.05) & (np.abs(np.cos(e.etheta)) > 0.05) & (e.d > 0.01)


def _cos_clear(s: strategies.States) -> np.ndarray:
    """|cos eθ| clearly above c_min (clamp off) and d > 0.01; any sin eθ."""
    e = _errors(s)
    return (np.abs(np.cos(e.etheta)) > 0.06) & (e.d > 0.01)


def _vdot(
    e: TrackingErrors, v_t: np.ndarray, c_t: np.ndarray, v: np.ndarray, c: np.ndarray
) -> np.ndarray:
    """V̇ from the error kinematics of SPEC §4.2 for the vehicle command (v, c)."""
    p = PARAMS
    s = np.sin(e.etheta)
    d_half_d2 = v_t * e.delta - v * e.ex
    d_ell = v_t * c_t * e.delta - v * s
    d_etheta = v_t * c_t - v * c
    return p.kd * d_half_d2 + p.kl * e.ell * d_ell + p.ko * s * d_etheta


def _sink(e: TrackingErrors, v_t: np.ndarray, p: ControlParams = PARAMS) -> np.ndarray:
    """``vT Ko (Kθ sin² eθ + KRT sin² eRT)``."""
    s = np.sin(e.etheta)
    return v_t * p.ko * (p.ktheta * s**2 + p.krt * e.sin_ert**2)


# ------------------------------------------------------------------ error kinematics


def test_error_kinematics_analytic_vdot_matches_finite_difference() -> None:
    """The §4.2 kinematics (used by C1, C2, C7) equal a central difference of V."""
    rng = np.random.default_rng(SEED)
    s = strategies.sample_states(rng, (20, 25), keep=_regular)
    e = _errors(s)
    p = PARAMS._replace(eps_s=0.0)
    law = target_reaching_law(e, s.v_t, s.c_t, p, WIDE)
    gamma_t = np.arctan(WIDE.wheelbase * s.c_t)  # the target is a car of curvature cT
    h = 1e-5
    values = []
    for step in (h, -h):
        veh = integrate_arc(s.x, s.y, s.theta, law.v, law.gamma, WIDE.wheelbase, step)
        tgt = integrate_arc(s.x_t, s.y_t, s.theta_t, s.v_t, gamma_t, WIDE.wheelbase, step)
        values.append(lyapunov(tracking_errors(*veh, *tgt, p.xi), p))
    numeric = (values[0] - values[1]) / (2.0 * h)
    analytic = _vdot(e, s.v_t, s.c_t, law.v, law.c_app)
    np.testing.assert_allclose(numeric, analytic, rtol=1e-5, atol=1e-5)


# ------------------------------------------------------------------------------ C1


def test_law_c1_lyapunov_identity_residual_below_1e9() -> None:
    """C1: V̇ + Kx X² + vT Ko (Kθ sin²eθ + KRT sin²eRT) = 0 with the total curvature."""
    rng = np.random.default_rng(SEED + 1)
    s = strategies.sample_states(rng, (40, 25), keep=_regular)
    e = _errors(s)
    p = PARAMS._replace(eps_s=0.0)
    law = target_reaching_law(e, s.v_t, s.c_t, p, WIDE)
    np.testing.assert_array_equal(law.v, law.v_raw)  # nothing saturates
    np.testing.assert_array_equal(law.gamma, law.gamma_raw)
    residual = _vdot(e, s.v_t, s.c_t, law.v, law.c_app) + p.kx * law.x_term**2 + _sink(e, s.v_t)
    assert np.max(np.abs(residual)) < ORACLE
    assert np.max(np.abs(law.x_term)) > 1.0  # the identity is not trivially 0 = 0


# ------------------------------------------------------------------------------ C2


def test_law_c2_cc_only_residual_equals_cross_term() -> None:
    """C2: with cc only in (12), the residual is −Kx Ko cT tan eθ · X_cc."""
    rng = np.random.default_rng(SEED + 2)
    s = strategies.sample_states(rng, (40, 25), keep=_regular)
    e = _errors(s)
    p = PARAMS._replace(eps_s=0.0, curvature_in_v=CURVATURE_CC_ONLY)
    law = target_reaching_law(e, s.v_t, s.c_t, p, WIDE)
    x_cc = law.x_term
    residual = _vdot(e, s.v_t, s.c_t, law.v, law.c_app) + p.kx * x_cc**2 + _sink(e, s.v_t)
    cross = -p.kx * p.ko * s.c_t * np.tan(e.etheta) * x_cc
    np.testing.assert_allclose(residual, cross, rtol=0, atol=ORACLE)
    assert np.max(np.abs(cross)) > 0.1  # the cross term is really there


def test_law_cc_only_straight_target_equals_applied() -> None:
    """SPEC §4.4: the two readings coincide when cT = 0."""
    rng = np.random.default_rng(SEED + 3)
    s = strategies.sample_states(rng, (10, 30), keep=_regular)
    e = _errors(s)
    zero = np.zeros_like(s.c_t)
    applied = target_reaching_law(e, s.v_t, zero, PARAMS, WIDE)
    cc_only = target_reaching_law(
        e, s.v_t, zero, PARAMS._replace(curvature_in_v=CURVATURE_CC_ONLY), WIDE
    )
    np.testing.assert_allclose(cc_only.v_raw, applied.v_raw, rtol=0, atol=SAME_FORMULA)
    np.testing.assert_array_equal(cc_only.gamma_raw, applied.gamma_raw)


# ------------------------------------------------------------------------------ C3


def test_law_c3_x_total_equals_regular_form() -> None:
    """C3: X(c_total) = [Kd δ + Kl cT ℓ δ + Ko cT s + Ko Kθ s² + Ko KRT sin²eRT] / cos eθ."""
    rng = np.random.default_rng(SEED + 4)
    s = strategies.sample_states(rng, (40, 25), keep=_regular)
    e = _errors(s)
    p = PARAMS._replace(eps_s=0.0)
    sin_e, cos_e = np.sin(e.etheta), np.cos(e.etheta)
    regular = (
        p.kd * e.delta
        + p.kl * s.c_t * e.ell * e.delta
        + p.ko * s.c_t * sin_e
        + p.ko * p.ktheta * sin_e**2
        + p.ko * p.krt * e.sin_ert**2
    ) / cos_e
    for code in (CURVATURE_APPLIED, CURVATURE_IDEAL):
        law = target_reaching_law(e, s.v_t, s.c_t, p._replace(curvature_in_v=code), WIDE)
        np.testing.assert_allclose(law.x_term, regular, rtol=0, atol=ORACLE)


# ------------------------------------------------------------------------------ C7


def test_law_c7_regularised_vdot_obeys_bound_on_curved_targets() -> None:
    """C7: V̇ ≤ vT Kl |cT ℓ δ| εs²/(sin²eθ + εs²) + 1e-9, εs = 0.05, no saturation."""
    rng = np.random.default_rng(SEED + 5)
    s = strategies.sample_states(rng, (40, 25), c_t_max=0.3, keep=_cos_clear)
    e = _errors(s)
    p = PARAMS  # εs = 0.05
    law = target_reaching_law(e, s.v_t, s.c_t, p, WIDE)
    vdot = _vdot(e, s.v_t, s.c_t, law.v, law.c_app)
    s2 = np.sin(e.etheta) ** 2
    weight = p.eps_s**2 / (s2 + p.eps_s**2)
    bound = s.v_t * p.kl * np.abs(s.c_t * e.ell * e.delta) * weight
    assert np.all(vdot <= bound + 1e-9)
    # The regularised V̇ of SPEC §4.6, term by term.
    exact = (
        -p.kx * law.x_term**2
        - s.v_t * p.ko * p.ktheta * s2
        - s.v_t * p.ko * p.krt * e.sin_ert**2 * s2 / (s2 + p.eps_s**2)
        + s.v_t * p.kl * s.c_t * e.ell * e.delta * weight
    )
    np.testing.assert_allclose(vdot, exact, rtol=0, atol=ORACLE)
    assert np.any(vdot > 1e-6)  # the perturbation term does make V̇ positive somewhere


def test_law_c7_paper_limits_unsaturated_states_obey_bound() -> None:
    """C7 at the paper's limits: the bound holds at every state where nothing saturates."""
    rng = np.random.default_rng(SEED + 6)
    s = strategies.sample_states(rng, (40, 50), d_max=1.5, keep=_cos_clear)
    e = _errors(s)
    law = target_reaching_law(e, s.v_t, s.c_t, PARAMS, LIMITS)
    free = (
        (law.v_raw > LIMITS.v_min)
        & (law.v_raw < LIMITS.v_max)
        & (np.abs(law.gamma_raw) < LIMITS.gamma_max)
    )
    assert free.sum() > 100
    vdot = _vdot(e, s.v_t, s.c_t, law.v, law.c_app)
    weight = PARAMS.eps_s**2 / (np.sin(e.etheta) ** 2 + PARAMS.eps_s**2)
    bound = s.v_t * PARAMS.kl * np.abs(s.c_t * e.ell * e.delta) * weight
    assert np.all(vdot[free] <= bound[free] + 1e-9)


def test_law_c7_straight_or_static_target_vdot_nonpositive() -> None:
    """C7: for cT = 0, V̇ ≤ 1e-9 (regularised law, εs = 0.05, no saturation)."""
    rng = np.random.default_rng(SEED + 7)
    s = strategies.sample_states(rng, (40, 25), keep=_cos_clear)
    e = _errors(s)
    zero = np.zeros_like(s.c_t)
    for v_t in (s.v_t, zero):
        law = target_reaching_law(e, v_t, zero, PARAMS, WIDE)
        assert np.max(_vdot(e, v_t, zero, law.v, law.c_app)) <= 1e-9


# ------------------------------------------------------------------------------ C9


def _singular_grid() -> tuple[TrackingErrors, np.ndarray, np.ndarray]:
    """Errors for d ∈ {0, ξ/2, ξ, 1}, singular eθ and cT ∈ {0, ±0.2}, vT ∈ {0, 1}."""
    e_thetas = (
        0.0,
        -0.0,
        1e-12,
        0.5 * math.pi,
        -0.5 * math.pi,
        math.nextafter(0.5 * math.pi, 4.0),
        math.pi,
        -math.pi,
        0.3,
    )
    offsets = ((0.0, 0.0), (5e-4, 0.0), (1e-3, 0.0), (1.0, 0.0), (0.0, 1.0), (-2.0, 0.7))
    rows = list(itertools.product(e_thetas, offsets, (0.0, 1.0), (0.0, 0.2, -0.2)))
    e_theta = np.array([r[0] for r in rows])
    dx = np.array([r[1][0] for r in rows])
    dy = np.array([r[1][1] for r in rows])
    theta_t = 0.3
    # target at the origin with heading 0.3; vehicle offset by (−dx, −dy)
    err = tracking_errors(-dx, -dy, theta_t - e_theta, 0.0, 0.0, theta_t, PARAMS.xi)
    return err, np.array([r[2] for r in rows]), np.array([r[3] for r in rows])


@pytest.mark.parametrize("eps_s", [0.05, 0.0], ids=["regularised", "literal"])
@pytest.mark.parametrize("code", CODES.values(), ids=CODES.keys())
def test_law_c9_singular_inputs_outputs_finite_and_within_limits(eps_s: float, code: int) -> None:
    """C9: d = 0, eθ ∈ {0, ±π/2, ±π}, cT = 0, vT = 0 give finite, bounded commands."""
    err, v_t, c_t = _singular_grid()
    p = PARAMS._replace(eps_s=eps_s, curvature_in_v=code)
    out = target_reaching_law(err, v_t, c_t, p, LIMITS)
    for name, value in out._asdict().items():
        assert np.all(np.isfinite(value)), name
    assert np.all(np.abs(out.gamma) <= LIMITS.gamma_max)
    assert np.all((out.v >= LIMITS.v_min) & (out.v <= LIMITS.v_max))


@pytest.mark.parametrize("c_t", [0.0, 0.05, -0.08])
def test_law_c9_orientation_only_target_curvature_is_feedforward_plus_heading(c_t: float) -> None:
    """C9 / SPEC §6.4: d ≡ 0 gives c = cT/cos eθ + Kθ tan eθ (and v = vT cos eθ + Kx Ko s c)."""
    e_theta = np.array([0.0, 0.05, -0.1, 0.15, -0.2, 0.3, 0.7, -1.2])
    err = tracking_errors(1.0, 2.0, 0.3 - e_theta, 1.0, 2.0, 0.3, PARAMS.xi)
    assert np.all(err.d == 0.0)
    v_t = 0.75
    out = target_reaching_law(err, v_t, c_t, PARAMS, LIMITS)
    expected = c_t / np.cos(e_theta) + PARAMS.ktheta * np.tan(e_theta)
    free = np.abs(out.gamma_raw) < LIMITS.gamma_max
    assert 5 <= free.sum() < free.size  # the saturated ones are excluded
    c_ideal = np.tan(out.gamma_raw) / LIMITS.wheelbase
    np.testing.assert_allclose(c_ideal[free], expected[free], rtol=1e-12, atol=SAME_FORMULA)
    v_expected = v_t * np.cos(e_theta) + PARAMS.kx * PARAMS.ko * np.sin(e_theta) * out.c_app
    np.testing.assert_allclose(out.v_raw, v_expected, rtol=0, atol=SAME_FORMULA)


# ------------------------------------------------------------------- hand-made cases


def test_law_on_straight_target_zero_error_keeps_course() -> None:
    err = tracking_errors(3.0, -1.0, 0.4, 3.0, -1.0, 0.4, PARAMS.xi)
    out = target_reaching_law(err, 0.8, 0.0, PARAMS, LIMITS)
    assert float(out.v) == 0.8
    assert float(out.gamma) == 0.0


def test_law_on_circle_target_zero_error_steers_feedforward() -> None:
    """On a circle of curvature cT at zero error: γ = atan(lb cT), v = vT."""
    err = tracking_errors(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, PARAMS.xi)
    out = target_reaching_law(err, 1.0, -0.1, PARAMS, LIMITS)
    assert math.isclose(float(out.gamma), math.atan(-0.1 * LIMITS.wheelbase), rel_tol=1e-15)
    assert float(out.v) == 1.0


def test_law_target_to_the_left_steers_left_target_ahead_speeds_up() -> None:
    err = tracking_errors(0.0, 0.0, 0.0, 2.0, 0.5, 0.0, PARAMS.xi)
    out = target_reaching_law(err, 1.0, 0.0, PARAMS, LIMITS)
    assert float(out.gamma) > 0.0
    assert float(out.v) > 1.0
    mirrored = target_reaching_law(
        tracking_errors(0.0, 0.0, 0.0, 2.0, -0.5, 0.0, PARAMS.xi), 1.0, 0.0, PARAMS, LIMITS
    )
    assert float(mirrored.gamma) == -float(out.gamma)


def test_tracking_errors_hand_case_matches_geometry() -> None:
    # vehicle at (1, 1) heading 90°, target at (4, 5) heading 0
    e = tracking_errors(1.0, 1.0, 0.5 * math.pi, 4.0, 5.0, 0.0, PARAMS.xi)
    assert math.isclose(float(e.ex), 4.0, abs_tol=1e-15)
    assert math.isclose(float(e.ey), -3.0, abs_tol=1e-15)
    assert math.isclose(float(e.etheta), -0.5 * math.pi)
    assert float(e.d) == 5.0
    assert (float(e.ell), float(e.delta)) == (-4.0, 3.0)
    assert math.isclose(float(e.sin_ert), -0.8, rel_tol=1e-15)
    assert math.isclose(float(e.cos_ert), 0.6, rel_tol=1e-15)


def test_tracking_errors_within_xi_sets_ert_zero() -> None:
    """Eq. (4) tie rule: d ≤ ξ gives θRT = θT, i.e. sin eRT = 0 and cos eRT = 1."""
    e = tracking_errors(0.0, 0.0, 0.0, np.array([0.0, 5e-4, 1e-3, 1.1e-3]), 0.0, 2.0, 1e-3)
    np.testing.assert_array_equal(e.sin_ert[:3], 0.0)
    np.testing.assert_array_equal(e.cos_ert[:3], 1.0)
    assert e.sin_ert[3] != 0.0


def test_lyapunov_zero_only_at_zero_error() -> None:
    zero = tracking_errors(1.0, 2.0, 0.3, 1.0, 2.0, 0.3 + 2 * math.pi, PARAMS.xi)
    assert float(lyapunov(zero, PARAMS)) == pytest.approx(0.0, abs=1e-15)
    near = tracking_errors(1.0, 2.0, 0.3, 1.0, 2.01, 0.3, PARAMS.xi)
    assert float(lyapunov(near, PARAMS)) > 0.0


def test_clamped_cos_at_quarter_turn_is_positive_c_min() -> None:
    """sign(0) := +1: at eθ = ±π/2 the clamped cosine is +c_min, past it −c_min."""
    values = clamped_cos(np.array([0.5 * math.pi, -0.5 * math.pi, 2.0, 0.0, math.pi]), 0.05)
    np.testing.assert_array_equal(values, [0.05, 0.05, np.cos(2.0), 1.0, -1.0])


def test_feedback_curvature_literal_law_zero_sin_is_finite() -> None:
    """εs = 0 and sin eθ = 0: the singular terms are dropped, not divided by zero."""
    err = tracking_errors(0.0, 0.0, 0.0, 1.0, 0.5, 0.0, PARAMS.xi)
    cc = feedback_curvature(err, 0.2, PARAMS._replace(eps_s=0.0))
    expected = (PARAMS.kd * 0.5 - PARAMS.kl * float(err.ell)) / PARAMS.ko
    assert math.isclose(float(cc), expected, rel_tol=1e-15)


def test_stop_triggered_ties_are_strict() -> None:
    """Strict inequalities: d == d_stop does not stop; δ == 0 is not 'passed'."""
    d = np.array([0.25, np.nextafter(0.25, 0.0), 0.5, 0.5, 1.0, 0.5])
    delta = np.array([0.1, 0.1, 0.0, -1e-12, -0.5, 0.3])
    zeros = np.zeros_like(d)
    err = TrackingErrors(zeros, zeros, zeros, d, zeros, delta, zeros, zeros + 1.0)
    got = stop_triggered(err, 0.25, 1.0)
    np.testing.assert_array_equal(got, [False, True, False, True, False, False])


# ------------------------------------------------------------------- property tests


@settings(
    max_examples=300,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(
    situation=strategies.tracking_situations(),
    eps_s=st.sampled_from((0.05, 0.0, 0.2)),
    code=st.sampled_from(tuple(CODES.values())),
    v_prev=st.one_of(st.floats(0.0, LIMITS.v_max), st.sampled_from((0.0, 0.005, 1e6))),
    psi=st.one_of(st.floats(0.0, 1.0), st.sampled_from((0.0, 1.0))),
    stop=st.booleans(),
)
def test_law_any_finite_situation_commands_finite_and_bounded(
    situation: tuple[tuple[float, float, float], strategies.Target],
    eps_s: float,
    code: int,
    v_prev: float,
    psi: float,
    stop: bool,
) -> None:
    """Any finite pose/target (huge coordinates, eθ near ±π, d near 0, −0.0): bounded output."""
    (x, y, theta), tgt = situation
    p = PARAMS._replace(eps_s=eps_s, curvature_in_v=code)
    err = tracking_errors(x, y, theta, tgt.x, tgt.y, tgt.theta, p.xi)
    out = target_reaching_law(err, tgt.v, tgt.c, p, LIMITS)
    v, gamma = float(out.v), float(out.gamma)
    assert math.isfinite(v)
    assert math.isfinite(gamma)
    assert LIMITS.v_min <= v <= LIMITS.v_max
    assert abs(gamma) <= LIMITS.gamma_max
    v_new = float(postprocess_speed(v, v_prev, psi, stop, LIMITS, DT))
    assert math.isfinite(v_new)
    assert v_new >= 0.0
    assert abs(v_new - v_prev) <= LIMITS.a_max * DT * (1.0 + 1e-9) + 4 * math.ulp(v_prev)


@pytest.mark.xfail(
    strict=True,
    reason=(
        "outside the supported domain (scenario positions are bounded to |x|, |y| <= 1e7 m): "
        "for vehicle-target distances above ~1e154 m, d² and N = Kl·cT·ℓ·δ overflow "
        "(RuntimeWarning 'overflow'); kept to document the limit"
    ),
)
@pytest.mark.parametrize("scale", [1e160, 1e200])
def test_law_astronomic_distance_commands_finite_and_bounded(scale: float) -> None:
    err = tracking_errors(scale, 0.0, 0.3, -scale, scale, 0.3, PARAMS.xi)
    out = target_reaching_law(err, 1.0, 0.2, PARAMS, LIMITS)
    assert math.isfinite(float(out.v))
    assert math.isfinite(float(out.gamma))
    assert abs(float(out.gamma)) <= LIMITS.gamma_max


def test_law_broadcasts_over_batch_and_fleet_axes() -> None:
    rng = np.random.default_rng(SEED + 8)
    s = strategies.sample_states(rng, (3, 4))
    out = target_reaching_law(_errors(s), s.v_t, s.c_t, PARAMS, LIMITS)
    assert out.v.shape == (3, 4)
    assert out.gamma.shape == (3, 4)
    single = target_reaching_law(
        tracking_errors(
            s.x[1, 2], s.y[1, 2], s.theta[1, 2], s.x_t[1, 2], s.y_t[1, 2], s.theta_t[1, 2], 1e-3
        ),
        s.v_t[1, 2],
        s.c_t[1, 2],
        PARAMS,
        LIMITS,
    )
    assert float(single.v) == out.v[1, 2]
    assert float(single.gamma) == out.gamma[1, 2]


def test_params_fixture_is_the_paper_law() -> None:
    """Guard for the numbers above: the schema defaults are the paper's (SPEC §4.3, §9)."""
    assert tuple(PARAMS)[:6] == (1.0, 2.2, 8.0, 0.1, 0.01, 0.6)
    assert (PARAMS.eps_s, PARAMS.c_min, PARAMS.xi) == (0.05, 0.05, 1e-3)
    assert PARAMS.curvature_in_v == CURVATURE_APPLIED
    assert tuple(LIMITS) == (2.6, 0.1, 1.5, math.radians(30.0), 1.0, math.inf)
