"""Self-checks of the scalar reference implementation against the SPEC numbers.

These tests exercise ``formnav.reference`` alone (no vectorised code), with the
paper's gains K = (1, 2.2, 8, 0.1, 0.01, 0.6), εs = cmin = 0.05, ξ = 1e-3,
the applied curvature in Eq. (12), lb = 2.6 m, v ∈ [0.1, 1.5] m/s, γmax = 30°,
amax = 1 m/s² and dt = 0.01 s.
"""

from __future__ import annotations

import itertools
import math
import random

from formnav.model.params import (
    CURVATURE_APPLIED,
    CURVATURE_CC_ONLY,
    CURVATURE_IDEAL,
    ControlParams,
    StopRule,
    VehicleLimits,
)
from formnav.reference import control, vehicle

DT = 0.01
LB = 2.6
GAMMA_MAX = math.radians(30.0)
V_MIN, V_MAX = 0.1, 1.5
KD, KL, KO, KX, KRT, KTHETA = 1.0, 2.2, 8.0, 0.1, 0.01, 0.6
XI = 1e-3
PARAMS = ControlParams(
    kd=KD,
    kl=KL,
    ko=KO,
    kx=KX,
    krt=KRT,
    ktheta=KTHETA,
    eps_s=0.05,
    c_min=0.05,
    xi=XI,
    curvature_in_v=CURVATURE_APPLIED,
)
LIMITS = VehicleLimits(
    wheelbase=LB, v_min=V_MIN, v_max=V_MAX, gamma_max=GAMMA_MAX, a_max=1.0, gamma_rate=math.inf
)
#: Limits that never bind: |atan| < π/2 < 10 rad, and speeds far inside ±1e9.
WIDE_LIMITS = VehicleLimits(
    wheelbase=LB, v_min=-1e9, v_max=1e9, gamma_max=10.0, a_max=1.0, gamma_rate=math.inf
)
STOP_RULE = StopRule(enabled=True, d_stop=0.25, d_pass=1.0)


def _at(records: list[dict[str, float]], t: float) -> dict[str, float]:
    """The record of time ``t`` (records are at t = k·dt)."""
    rec = records[round(t / DT)]
    assert math.isclose(rec["t"], t, abs_tol=1e-9)
    return rec


def _random_state(
    rng: random.Random,
) -> tuple[float, float, float, float, float, float, float, float]:
    """A random (vehicle pose, target pose, vT, cT) with |sin eθ|, |cos eθ| > 0.05, d > 0.01."""
    while True:
        x, y, theta = rng.uniform(-20, 20), rng.uniform(-20, 20), rng.uniform(-math.pi, math.pi)
        dist, bearing = rng.uniform(0.01, 5.0), rng.uniform(-math.pi, math.pi)
        x_t, y_t = x + dist * math.cos(bearing), y + dist * math.sin(bearing)
        theta_t = rng.uniform(-math.pi, math.pi)
        v_t, c_t = rng.uniform(0.0, 2.0), rng.uniform(-0.3, 0.3)
        _, _, e_theta, d, _, _ = control.errors(x, y, theta, x_t, y_t, theta_t, XI)
        if abs(math.sin(e_theta)) > 0.05 and abs(math.cos(e_theta)) > 0.05 and d > 0.01:
            return x, y, theta, x_t, y_t, theta_t, v_t, c_t


def _analytic_vdot(
    state: tuple[float, float, float, float, float, float, float, float],
    v: float,
    c: float,
) -> float:
    """dV/dt from the error kinematics of SPEC §4.2 for vehicle command (v, c)."""
    x, y, theta, x_t, y_t, theta_t, v_t, c_t = state
    ex, _, e_theta, d, sin_ert, cos_ert = control.errors(x, y, theta, x_t, y_t, theta_t, XI)
    s = math.sin(e_theta)
    ell, delta = d * sin_ert, d * cos_ert
    d_half_d2 = v_t * delta - v * ex  # d(d²/2)/dt
    d_ell = v_t * c_t * delta - v * s  # dℓ/dt
    d_etheta = v_t * c_t - v * c  # deθ/dt
    return KD * d_half_d2 + KL * ell * d_ell + KO * s * d_etheta


# ------------------------------------------------------------------------------ C1


def test_c1_lyapunov_identity() -> None:
    params = PARAMS._replace(eps_s=0.0)
    rng = random.Random(20240613)
    for _ in range(200):
        state = _random_state(rng)
        x, y, theta, x_t, y_t, theta_t, v_t, c_t = state
        v, gamma, v_raw, gamma_raw = control.target_reaching_law(
            x, y, theta, x_t, y_t, theta_t, v_t, c_t, params, WIDE_LIMITS
        )
        assert v == v_raw
        assert gamma == gamma_raw  # nothing clipped
        c = math.tan(gamma) / LB  # total (applied) curvature
        ex, _, e_theta, d, sin_ert, _ = control.errors(x, y, theta, x_t, y_t, theta_t, XI)
        s = math.sin(e_theta)
        big_x = KD * ex + KL * d * sin_ert * s + KO * s * c
        expected = -KX * big_x**2 - v_t * KO * (KTHETA * s * s + KRT * sin_ert * sin_ert)
        assert abs(_analytic_vdot(state, v, c) - expected) < 1e-9


def test_c1_error_kinematics_match_finite_difference() -> None:
    """The analytic V̇ of SPEC §4.2 equals a central difference of V along both motions."""
    params = PARAMS._replace(eps_s=0.0)
    rng = random.Random(7)
    h = 1e-5
    for _ in range(200):
        state = _random_state(rng)
        x, y, theta, x_t, y_t, theta_t, v_t, c_t = state
        v, gamma, _, _ = control.target_reaching_law(
            x, y, theta, x_t, y_t, theta_t, v_t, c_t, params, WIDE_LIMITS
        )
        gamma_t = math.atan(LB * c_t)  # the target is a unicycle with curvature cT
        values = []
        for step in (h, -h):
            p = vehicle.integrate_arc(x, y, theta, v, gamma, LB, step)
            q = vehicle.integrate_arc(x_t, y_t, theta_t, v_t, gamma_t, LB, step)
            _, _, e_theta, d, sin_ert, _ = control.errors(*p, *q, XI)
            values.append(control.lyapunov(d, sin_ert, e_theta, params))
        numeric = (values[0] - values[1]) / (2.0 * h)
        analytic = _analytic_vdot(state, v, math.tan(gamma) / LB)
        assert abs(numeric - analytic) <= 1e-5 * (1.0 + abs(analytic))


# ------------------------------------------------------------------------------ C4


def _line_run() -> list[dict[str, float]]:
    return control.simulate_single(
        -1.0,
        -0.5,
        0.0,
        1.0,
        lambda t: control.target_on_line(0.0, 0.0, 0.0, 1.0, t),
        40.0 + DT,  # so that the record of t = 40 s exists
        DT,
        PARAMS,
        LIMITS,
        None,
        False,
    )


def test_c4_straight_line_target() -> None:
    records = _line_run()
    assert _at(records, 20.0)["d"] <= 0.16
    assert _at(records, 40.0)["d"] <= 0.025
    assert abs(math.degrees(_at(records, 40.0)["etheta"])) < 0.1


def test_c4_lyapunov_decreases_and_no_steering_jumps() -> None:
    records = _line_run()
    for prev, rec in itertools.pairwise(records):
        assert abs(rec["gamma"] - prev["gamma"]) <= math.radians(5.0)
    unsaturated = 0
    for k in range(1, len(records) - 1):
        rec = records[k]
        x_t, y_t, theta_t, v_t, c_t = control.target_on_line(0.0, 0.0, 0.0, 1.0, rec["t"])
        _, _, v_raw, gamma_raw = control.target_reaching_law(
            rec["x"], rec["y"], rec["theta"], x_t, y_t, theta_t, v_t, c_t, PARAMS, LIMITS
        )
        clipped = not (V_MIN <= v_raw <= V_MAX) or abs(gamma_raw) > GAMMA_MAX
        rate_limited = rec["v"] != v_raw
        if clipped or rate_limited:
            continue
        unsaturated += 1
        assert records[k + 1]["V"] <= rec["V"] + 1e-9
    assert unsaturated > 0.9 * len(records)


def test_c6_literal_law_chatters() -> None:
    """Regression flag of SPEC C6: with εs = 0 the C4 case saturates γ at > 90 % of steps."""
    records = control.simulate_single(
        -1.0,
        -0.5,
        0.0,
        1.0,
        lambda t: control.target_on_line(0.0, 0.0, 0.0, 1.0, t),
        40.0,
        DT,
        PARAMS._replace(eps_s=0.0),
        LIMITS,
        None,
        False,
    )
    saturated = sum(abs(rec["gamma"]) >= GAMMA_MAX - 1e-12 for rec in records)
    assert saturated > 0.9 * len(records)
    assert all(math.isfinite(rec["gamma"]) and math.isfinite(rec["v"]) for rec in records)


# ------------------------------------------------------------------------------ C5


def test_c5_circular_target() -> None:
    # Circle of radius 10 centred at (0, 10), run counter-clockwise from the origin with
    # heading 0, so the global offsets below are also offsets in the target frame.
    def run(dx: float, dy: float, dtheta: float, v_t: float, v0: float) -> float:
        records = control.simulate_single(
            dx,
            dy,
            dtheta,
            v0,
            lambda t: control.target_on_circle(0.0, 10.0, 10.0, v_t, -0.5 * math.pi, True, t),
            40.0 + DT,
            DT,
            PARAMS,
            LIMITS,
            None,
            False,
        )
        return _at(records, 40.0)["d"]

    assert run(-1.0, -0.5, 0.0, 1.0, 1.0) <= 0.015
    assert run(-3.0, 2.0, math.radians(-30.0), 0.75, 0.0) <= 0.02


# ------------------------------------------------------------------------------ C8


def test_c8_static_target_with_stop_rule() -> None:
    records = control.simulate_single(
        0.0,
        0.0,
        0.0,
        0.0,
        lambda t: (20.0, 5.0, 0.0, 0.0, 0.0),
        50.0,
        DT,
        PARAMS,
        LIMITS,
        STOP_RULE,
        True,
    )
    stopped = next(rec for rec in records if rec["t"] > 0.0 and rec["v"] == 0.0)
    assert stopped["t"] < 45.0
    assert stopped["d"] <= 0.25
    assert abs(math.degrees(stopped["etheta"])) < 2.0
    assert abs(stopped["ey"]) < 0.05
    final = records[-1]  # it stays stopped
    assert final["v"] == 0.0
    assert (final["x"], final["y"]) == (stopped["x"], stopped["y"])


def test_c8_without_stop_rule_does_not_stop() -> None:
    records = control.simulate_single(
        0.0,
        0.0,
        0.0,
        0.0,
        lambda t: (20.0, 5.0, 0.0, 0.0, 0.0),
        120.0,
        DT,
        PARAMS,
        LIMITS,
        None,
        True,
    )
    assert min(rec["v"] for rec in records[100:]) >= V_MIN - 1e-12
    # v ≥ vmin > 0: it passes the target and drifts away (SPEC §8.1: d = 7.9 m at 120 s)
    assert min(rec["d"] for rec in records) < 0.25
    assert records[-1]["d"] > 5.0


# ------------------------------------------------------------------------------ C9


def test_c9_singular_inputs() -> None:
    headings = (0.0, 0.5 * math.pi, -0.5 * math.pi, math.pi, -math.pi, 1e-12)
    positions = ((0.0, 0.0), (5e-4, 0.0), (1.0, 0.0), (0.0, 1.0), (-2.0, 0.7))
    for mode in (CURVATURE_APPLIED, CURVATURE_IDEAL, CURVATURE_CC_ONLY):
        params = PARAMS._replace(curvature_in_v=mode)
        for e_theta in headings:
            for dx, dy in positions:
                for v_t in (0.0, 1.0):
                    for c_t in (0.0, 0.2, -0.2):
                        # target at the origin with heading θT = 0.3; vehicle offset by (dx, dy)
                        out = control.target_reaching_law(
                            -dx, -dy, 0.3 - e_theta, 0.0, 0.0, 0.3, v_t, c_t, params, LIMITS
                        )
                        assert all(math.isfinite(value) for value in out)
                        v, gamma, _, _ = out
                        assert abs(gamma) <= GAMMA_MAX
                        assert V_MIN <= v <= V_MAX


def test_c9_orientation_only_target() -> None:
    """With d = 0 the law reduces to c = cT/cos eθ + Kθ tan eθ (SPEC C9)."""
    for e_theta in (0.0, 0.1, -0.2, 0.4):
        for c_t in (0.0, 0.05, -0.05):
            _, _, _, gamma_raw = control.target_reaching_law(
                1.0, 2.0, 0.3 - e_theta, 1.0, 2.0, 0.3, 1.0, c_t, PARAMS, LIMITS
            )
            expected = c_t / math.cos(e_theta) + KTHETA * math.tan(e_theta)
            assert math.isclose(math.tan(gamma_raw) / LB, expected, rel_tol=1e-12, abs_tol=1e-15)


# ------------------------------------------------------------------ errors and model


def test_errors_literal_ert_matches_lateral_and_along_offsets() -> None:
    """sin/cos eRT from atan2 agree with ℓ = d sin eRT, δ = d cos eRT of SPEC §4.1."""
    rng = random.Random(3)
    for _ in range(200):
        x, y, theta = rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-4, 4)
        x_t, y_t, theta_t = rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-4, 4)
        ex, ey, e_theta, d, sin_ert, cos_ert = control.errors(x, y, theta, x_t, y_t, theta_t, 1e-3)
        assert -math.pi < e_theta <= math.pi
        ell = math.sin(theta_t) * (x_t - x) - math.cos(theta_t) * (y_t - y)
        delta = math.cos(theta_t) * (x_t - x) + math.sin(theta_t) * (y_t - y)
        assert math.isclose(d * sin_ert, ell, abs_tol=1e-12)
        assert math.isclose(d * cos_ert, delta, abs_tol=1e-12)
        assert math.isclose(ex * math.sin(e_theta) - ey * math.cos(e_theta), ell, abs_tol=1e-12)
    assert control.errors(1.0, 1.0, 0.0, 1.0, 1.0005, 2.0, 1e-3)[4:] == (0.0, 1.0)


def test_wrap_range() -> None:
    assert vehicle.wrap(math.pi) == math.pi
    assert vehicle.wrap(-math.pi) == math.pi
    assert vehicle.wrap(3.0 * math.pi) == math.pi
    for k in range(-50, 51):
        a = 0.37 * k
        w = vehicle.wrap(a)
        assert -math.pi < w <= math.pi
        assert math.isclose(math.sin(w), math.sin(a), abs_tol=1e-12)
        assert math.isclose(math.cos(w), math.cos(a), abs_tol=1e-12)


def test_integrate_arc_circle_and_straight() -> None:
    for gamma in (math.radians(20.0), math.radians(-30.0), 0.05):
        v = 1.3
        radius = LB / math.tan(gamma)  # signed: > 0 turns left
        x0, y0, theta0 = 1.0, -2.0, 0.4
        cx, cy = x0 - radius * math.sin(theta0), y0 + radius * math.cos(theta0)
        n = 1000
        dt = 2.0 * math.pi * abs(radius) / v / n
        x, y, theta = x0, y0, theta0
        for _ in range(n):
            x, y, theta = vehicle.integrate_arc(x, y, theta, v, gamma, LB, dt)
            assert math.isclose(math.hypot(x - cx, y - cy), abs(radius), rel_tol=1e-12)
        assert abs(x - x0) < 1e-9
        assert abs(y - y0) < 1e-9
        assert abs(vehicle.wrap(theta - theta0)) < 1e-9
    x, y, theta = vehicle.integrate_arc(1.0, 2.0, 0.5, 2.0, 0.0, LB, 0.25)
    assert math.isclose(x, 1.0 + 0.5 * math.cos(0.5), abs_tol=1e-15)
    assert math.isclose(y, 2.0 + 0.5 * math.sin(0.5), abs_tol=1e-15)
    assert theta == 0.5


def test_integrate_arc_matches_euler() -> None:
    exact = (0.0, 0.0, 0.0)
    euler = (0.0, 0.0, 0.0)
    gamma, v, dt_fine = 0.2, 1.0, 1e-5
    for _ in range(100):
        exact = vehicle.integrate_arc(*exact, v, gamma, LB, 0.01)
    for _ in range(100_000):
        x, y, theta = euler
        euler = (
            x + v * math.cos(theta) * dt_fine,
            y + v * math.sin(theta) * dt_fine,
            theta + v * math.tan(gamma) / LB * dt_fine,
        )
    assert all(abs(a - b) < 1e-4 for a, b in zip(exact, euler, strict=True))


def test_saturate_and_postprocess() -> None:
    assert vehicle.saturate(2.0, -1.0, LIMITS) == (1.5, -GAMMA_MAX)
    assert vehicle.saturate(0.05, 0.1, LIMITS) == (0.1, 0.1)
    # penalty before rate limit: ψ = 0.5 on 1.0 from v_prev = 0.8 gives 0.79, not 0.405
    assert math.isclose(vehicle.postprocess(1.0, 0.8, 0.5, False, LIMITS, DT), 0.79)
    assert math.isclose(vehicle.postprocess(1.0, 0.8, 1.0, False, LIMITS, DT), 0.81)
    assert math.isclose(vehicle.postprocess(0.9, 0.8, 0.0, True, LIMITS, DT), 0.79)
    assert vehicle.postprocess(0.9, 0.004, 1.0, True, LIMITS, DT) == 0.0


def test_targets() -> None:
    x_t, y_t, theta_t, v_t, c_t = control.target_on_circle(1.0, 2.0, 5.0, 1.0, 0.0, True, 0.0)
    assert (x_t, y_t, v_t, c_t) == (6.0, 2.0, 1.0, 0.2)
    assert math.isclose(theta_t, 0.5 * math.pi)
    quarter = 0.5 * math.pi * 5.0
    x_t, y_t, theta_t, _, c_t = control.target_on_circle(1.0, 2.0, 5.0, 1.0, 0.0, False, quarter)
    assert math.isclose(x_t, 1.0, abs_tol=1e-12)
    assert math.isclose(y_t, -3.0)
    assert math.isclose(theta_t, math.pi)
    assert c_t == -0.2
    assert control.target_on_line(1.0, 1.0, 0.5 * math.pi, 2.0, 1.5)[1] == 4.0


def test_cos_clamp_sign_of_zero_is_positive() -> None:
    assert control._clamped_cos(0.0, 0.05) == 0.05
    assert control._clamped_cos(-0.0, 0.05) == 0.05
    assert control._clamped_cos(-0.01, 0.05) == -0.05
    assert control._clamped_cos(0.7, 0.05) == 0.7
