"""Tricycle model, Eq. (1), its exact-arc integration (SPEC §3) and the actuation limits."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp
from tests import strategies
from tests.tolerances import INTEGRATOR, SAME_FORMULA

from formnav.config import VehicleConfig, vehicle_limits
from formnav.model.geometry import wrap_to_pi
from formnav.model.vehicle import (
    car_rates,
    integrate_arc,
    postprocess_speed,
    saturate,
)

LIMITS = vehicle_limits(VehicleConfig())  # lb 2.6 m, v ∈ [0.1, 1.5], γmax 30°, amax 1
LB = float(LIMITS.wheelbase)
DT = 0.01
SEED = 31337


def _angle_diff(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.abs(wrap_to_pi(np.asarray(a) - np.asarray(b)))


def _rhs(_t: float, s: np.ndarray, v: float, gamma: float) -> list[float]:
    return [v * math.cos(s[2]), v * math.sin(s[2]), v * math.tan(gamma) / LB]


def _oracle(state: np.ndarray, v: float, gamma: float, duration: float) -> np.ndarray:
    sol = solve_ivp(
        _rhs, (0.0, duration), state, args=(v, gamma), method="DOP853", rtol=1e-12, atol=1e-12
    )
    assert sol.success
    return np.asarray(sol.y[:, -1])


# ------------------------------------------------------------------------ car_rates


def test_car_rates_straight_heading_east_moves_along_x() -> None:
    assert [float(r) for r in car_rates(0.0, 1.2, 0.0, LB)] == [1.2, 0.0, 0.0]


def test_car_rates_heading_north_moves_along_y() -> None:
    xd, yd, thd = car_rates(0.5 * math.pi, 2.0, 0.0, LB)
    assert abs(float(xd)) < 1e-15
    assert float(yd) == 2.0
    assert float(thd) == 0.0


def test_car_rates_positive_steer_turns_left_at_v_tan_over_lb() -> None:
    _, _, thd = car_rates(0.3, 1.5, math.atan(0.5), 2.0)
    assert math.isclose(float(thd), 1.5 * 0.5 / 2.0, rel_tol=1e-15)
    _, _, thd_right = car_rates(0.3, 1.5, -math.atan(0.5), 2.0)
    assert float(thd_right) == -float(thd)


def test_car_rates_broadcasts_over_batch_and_fleet() -> None:
    theta = np.linspace(-3.0, 3.0, 12).reshape(3, 4)
    rates = car_rates(theta, 1.0, np.full((3, 4), 0.1), LB)
    assert all(r.shape == (3, 4) for r in rates)
    np.testing.assert_allclose(np.hypot(rates[0], rates[1]), 1.0, rtol=0, atol=SAME_FORMULA)


# --------------------------------------------------------------------- integrate_arc


def test_integrate_arc_zero_steer_drives_straight_keeping_heading() -> None:
    theta = np.array([0.0, 0.5, -2.0, math.pi])
    x, y, th = integrate_arc(1.0, -2.0, theta, 1.3, 0.0, LB, 0.25)
    np.testing.assert_array_equal(th, theta)
    np.testing.assert_allclose(x, 1.0 + 1.3 * 0.25 * np.cos(theta), rtol=0, atol=SAME_FORMULA)
    np.testing.assert_allclose(y, -2.0 + 1.3 * 0.25 * np.sin(theta), rtol=0, atol=SAME_FORMULA)


def test_integrate_arc_zero_speed_stays_put() -> None:
    x, y, th = integrate_arc(1.0, 2.0, 0.7, 0.0, 0.4, LB, DT)
    assert (float(x), float(y)) == (1.0, 2.0)
    # wrap_to_pi is not the identity on (-π, π] to the last bit: 0.7 -> 0.7000000000000002
    assert float(th) == pytest.approx(0.7, abs=SAME_FORMULA)


@pytest.mark.parametrize("gamma_deg", [20.0, -30.0, 3.0])
def test_integrate_arc_constant_steer_traces_circle_of_radius_lb_over_tan(
    gamma_deg: float,
) -> None:
    gamma = math.radians(gamma_deg)
    v = 1.3
    radius = LB / math.tan(gamma)  # signed: > 0 turns left
    x0, y0, theta0 = 1.0, -2.0, 0.4
    cx, cy = x0 - radius * math.sin(theta0), y0 + radius * math.cos(theta0)
    n = 800
    dt = 2.0 * math.pi * abs(radius) / v / n
    x, y, theta = x0, y0, theta0
    dist = []
    for _ in range(n):
        x, y, theta = integrate_arc(x, y, theta, v, gamma, LB, dt)
        dist.append(math.hypot(float(x) - cx, float(y) - cy))
    np.testing.assert_allclose(dist, abs(radius), rtol=1e-12)
    # one full turn: back at the start
    assert math.hypot(float(x) - x0, float(y) - y0) < 1e-9
    assert float(_angle_diff(theta, theta0)) < 1e-9


def test_integrate_arc_one_step_matches_solve_ivp() -> None:
    rng = np.random.default_rng(SEED)
    n = 40
    x, y = rng.uniform(-50, 50, n), rng.uniform(-50, 50, n)
    theta = rng.uniform(-np.pi, np.pi, n)
    v = rng.uniform(0.0, 1.5, n)
    gamma = rng.uniform(-LIMITS.gamma_max, LIMITS.gamma_max, n)
    gamma[:3] = [0.0, 1e-12, -1e-10]  # straight and below-threshold steps
    for dt in (DT, 0.5):
        got = np.stack(integrate_arc(x, y, theta, v, gamma, LB, dt))
        for j in range(n):
            ref = _oracle(np.array([x[j], y[j], theta[j]]), v[j], gamma[j], dt)
            np.testing.assert_allclose(got[:2, j], ref[:2], rtol=0, atol=INTEGRATOR)
            assert float(_angle_diff(got[2, j], ref[2])) < INTEGRATOR


def test_integrate_arc_many_steps_piecewise_commands_match_solve_ivp() -> None:
    """2000 steps of random (v, γ) held over dt: the exact arc follows the oracle."""
    rng = np.random.default_rng(SEED + 1)
    n = 2000
    vs = rng.uniform(0.1, 1.5, n)
    gammas = rng.uniform(-LIMITS.gamma_max, LIMITS.gamma_max, n)
    gammas[::97] = 0.0
    pose = np.array([1.0, -2.0, 0.3])
    ref = pose.copy()
    worst = 0.0
    for k in range(n):
        pose = np.array(integrate_arc(*pose, vs[k], gammas[k], LB, DT))
        ref = _oracle(ref, vs[k], gammas[k], DT)
        err = max(abs(pose[0] - ref[0]), abs(pose[1] - ref[1]), float(_angle_diff(pose[2], ref[2])))
        worst = max(worst, err)
    assert worst < INTEGRATOR
    assert math.hypot(pose[0] - 1.0, pose[1] + 2.0) > 1.0  # it did go somewhere


@pytest.mark.parametrize("w", [0.0, 5e-10, 1.01e-9, 1e-8, 1e-7, 1e-5])
def test_integrate_arc_small_yaw_rate_step_matches_solve_ivp(w: float) -> None:
    """Regression: the (v/w)(sin θ+ − sin θ) form lost ~v·eps/|w| per step at small |w|;
    the chord form v·dt·sinc(w·dt/2) along θ + w·dt/2 is exact at every yaw rate."""
    rng = np.random.default_rng(SEED + 2)
    theta = rng.uniform(-np.pi, np.pi, 30)
    v = 1.0
    gamma = math.atan(w * LB / v)
    got = np.stack(integrate_arc(0.0, 0.0, theta, v, gamma, LB, DT))
    for j in range(theta.size):
        ref = _oracle(np.array([0.0, 0.0, theta[j]]), v, gamma, DT)
        np.testing.assert_allclose(got[:2, j], ref[:2], rtol=0, atol=INTEGRATOR)


def test_integrate_arc_heading_is_wrapped() -> None:
    _, _, th = integrate_arc(0.0, 0.0, math.pi - 0.001, 1.5, LIMITS.gamma_max, LB, 0.1)
    assert -math.pi < float(th) < 0.0


@settings(max_examples=200, deadline=None, database=None)
@given(
    pose=strategies.poses(max_coord=1e6),
    v=st.floats(0.0, 1.5),
    gamma=st.one_of(st.just(0.0), st.floats(-LIMITS.gamma_max, LIMITS.gamma_max)),
)
def test_integrate_arc_any_step_chord_at_most_arc_length(
    pose: tuple[float, float, float], v: float, gamma: float
) -> None:
    x, y, theta = pose
    xn, yn, thn = (float(a) for a in integrate_arc(x, y, theta, v, gamma, LB, DT))
    assert all(math.isfinite(a) for a in (xn, yn, thn))
    assert -math.pi < thn <= math.pi
    chord = math.hypot(xn - x, yn - y)
    assert chord <= v * DT * (1.0 + 1e-9) + 4.0 * math.ulp(max(abs(x), abs(y), 1.0))


@pytest.fixture(scope="module")
def wrap_compiled():  # compiled code's wrap (the engine's scalar form)
    from formnav._jit import jit

    return jit(lambda a: wrap_to_pi(a))


#: Just above π (one and a few ulps), where ``π − mod(π − a, 2π)`` rounds to −π.
JUST_ABOVE_PI = [math.nextafter(math.pi, 4.0), math.pi + 4e-16, math.pi + 1e-15, 3 * math.pi]


@pytest.mark.parametrize("angle", [*JUST_ABOVE_PI, -math.pi, math.pi, -3 * math.pi, 0.7, 1e6])
def test_wrap_stays_in_the_half_open_interval_on_every_path(angle: float, wrap_compiled) -> None:
    """Scalar, array and compiled forms give one value in ``(-π, π]``, the same angle."""
    scalar = float(wrap_to_pi(angle))
    array = float(wrap_to_pi(np.array([angle]))[0])
    compiled = float(wrap_compiled(angle))
    assert scalar == array == compiled
    assert -math.pi < scalar <= math.pi
    assert abs(math.remainder(scalar - angle, 2 * math.pi)) <= 1e-15 * max(1.0, abs(angle))


@settings(max_examples=300, deadline=None)
@given(angle=st.floats(-1e6, 1e6))
def test_wrap_any_angle_lands_in_the_half_open_interval(angle: float) -> None:
    wrapped = float(wrap_to_pi(angle))
    assert -math.pi < wrapped <= math.pi
    assert abs(math.remainder(wrapped - angle, 2 * math.pi)) <= 1e-15 * max(1.0, abs(angle))


# -------------------------------------------------------------------------- saturate


def test_saturate_clips_to_bounds_and_keeps_inside_values() -> None:
    v, g = saturate(
        np.array([-3.0, 0.05, 0.1, 0.7, 1.5, 9.0]),
        np.array([-2.0, -0.6, 0.0, 0.3, 0.5235, 2.0]),
        LIMITS,
    )
    np.testing.assert_array_equal(v, [0.1, 0.1, 0.1, 0.7, 1.5, 1.5])
    gm = LIMITS.gamma_max
    np.testing.assert_array_equal(g, [-gm, -gm, 0.0, 0.3, 0.5235, gm])


@settings(max_examples=200, deadline=None, database=None)
@given(v_raw=strategies.finite_floats(), gamma_raw=strategies.finite_floats())
def test_saturate_any_input_inside_limits(v_raw: float, gamma_raw: float) -> None:
    v, g = (float(a) for a in saturate(v_raw, gamma_raw, LIMITS))
    assert LIMITS.v_min <= v <= LIMITS.v_max
    assert abs(g) <= LIMITS.gamma_max
    if LIMITS.v_min <= v_raw <= LIMITS.v_max:
        assert v == v_raw
    if abs(gamma_raw) <= LIMITS.gamma_max:
        assert g == gamma_raw


# ----------------------------------------------------------------- postprocess_speed


def test_postprocess_speed_hand_cases_penalty_then_rate_limit() -> None:
    # ψ = 0.5 on 1.0 from v_prev = 0.8: penalty first gives 0.5, rate-limited to 0.79
    assert math.isclose(float(postprocess_speed(1.0, 0.8, 0.5, False, LIMITS, DT)), 0.79)
    assert math.isclose(float(postprocess_speed(1.0, 0.8, 1.0, False, LIMITS, DT)), 0.81)
    assert float(postprocess_speed(0.8, 0.8, 1.0, False, LIMITS, DT)) == 0.8
    # the penalty may take v below v_min, down to 0
    assert float(postprocess_speed(0.1, 0.0, 0.0, False, LIMITS, DT)) == 0.0
    assert math.isclose(float(postprocess_speed(0.1, 0.02, 0.3, False, LIMITS, DT)), 0.03)


def _wrong_order(v_law: float, v_prev: float, psi: float, dt: float) -> float:
    """Rate limit inside the law, then multiply by ψ: the order SPEC §4.6 warns against."""
    dv = LIMITS.a_max * dt
    return psi * min(max(v_law, v_prev - dv), v_prev + dv)


@pytest.mark.parametrize("psi", [0.5, 0.8])
def test_postprocess_speed_held_penalty_settles_at_psi_v_not_ratchet_fixed_point(
    psi: float,
) -> None:
    """ψ held with v_law = 1: the right order settles at ψ·v_law; the wrong one at 0.01ψ/(1−ψ)."""
    v_right = v_wrong = 1.0
    for _ in range(1000):
        v_right = float(postprocess_speed(1.0, v_right, psi, False, LIMITS, DT))
        v_wrong = _wrong_order(1.0, v_wrong, psi, DT)
    assert v_right == pytest.approx(psi, abs=1e-12)
    ratchet = LIMITS.a_max * DT * psi / (1.0 - psi)
    assert v_wrong == pytest.approx(ratchet, rel=1e-9)
    assert v_right > 10 * v_wrong


def test_postprocess_speed_penalty_from_rest_climbs_at_a_max() -> None:
    v = 0.0
    history = []
    for _ in range(100):
        v = float(postprocess_speed(1.5, v, 0.5, False, LIMITS, DT))
        history.append(v)
    np.testing.assert_allclose(np.diff(history[:70]), LIMITS.a_max * DT, rtol=1e-9)
    assert history[-1] == pytest.approx(0.75, abs=1e-12)


def test_postprocess_speed_stop_mask_decelerates_to_exactly_zero() -> None:
    v = 0.537
    history = []
    for _ in range(80):
        v = float(postprocess_speed(1.2, v, 1.0, True, LIMITS, DT))
        history.append(v)
    steps = np.diff([0.537, *history])
    moving = np.array(history) > 0.0
    np.testing.assert_allclose(steps[: int(moving.sum())], -LIMITS.a_max * DT, rtol=1e-9)
    assert min(history) == 0.0  # never negative
    assert all(h == 0.0 for h in history[int(moving.sum()) :])
    assert int(moving.sum()) == math.ceil(0.537 / (LIMITS.a_max * DT)) - 1


def test_postprocess_speed_mask_applies_per_vehicle() -> None:
    v_prev = np.array([[0.5, 0.5, 0.005]])
    stop = np.array([[False, True, True]])
    got = postprocess_speed(np.array([[1.0, 1.0, 1.0]]), v_prev, 1.0, stop, LIMITS, DT)
    np.testing.assert_allclose(got, [[0.51, 0.49, 0.0]], rtol=0, atol=SAME_FORMULA)
    assert got.shape == (1, 3)


# ------------------------------------------------------- the kernels' scalar spellings


def _same(u: float, w: float) -> bool:
    """The same float: both NaN, or equal with the same sign (±0 told apart)."""
    if math.isnan(u) or math.isnan(w):
        return math.isnan(u) and math.isnan(w)
    return u == w and math.copysign(1.0, u) == math.copysign(1.0, w)


@pytest.fixture(scope="module")
def compiled_spellings():  # the compiled forms of the _kern spellings
    from formnav._jit import jit
    from formnav._kern import arctan2, maximum, minimum, sinc

    return {
        "maximum": jit(lambda a, b: maximum(a, b)),
        "minimum": jit(lambda a, b: minimum(a, b)),
        "arctan2": jit(lambda a, b: arctan2(a, b)),
        "sinc": jit(lambda a, b: sinc(a)),
    }


_any_float = st.floats(allow_nan=True, allow_infinity=True) | st.sampled_from([0.0, -0.0])


@settings(max_examples=300, deadline=None)
@given(a=_any_float, b=_any_float)
@example(a=3.853216230143792e16, b=7.0158249805072056e16)  # numpy's arctan2 loop: 1 ulp off
def test_kernel_spellings_on_scalars_equal_compiled_code_and_numpy(
    compiled_spellings, a: float, b: float
) -> None:
    """``_kern.maximum/minimum/arctan2/sinc`` on scalars: compiled code's value, numpy's value."""
    from formnav import _kern

    with np.errstate(all="ignore"):
        for name, fn in compiled_spellings.items():
            args = (a,) if name == "sinc" else (a, b)
            scalar = getattr(_kern, name)(*(np.float64(v) for v in args))
            array = getattr(_kern, name)(*(np.array([v]) for v in args))[0]
            assert type(scalar) is np.float64, name
            assert _same(float(scalar), float(fn(a, b))), (name, a, b)
            if name in ("maximum", "minimum") and a == b == 0.0:
                continue  # the sign of max(+0, −0): numpy's vector loop may pick either
            if name == "arctan2" and np.isfinite(array) and np.isfinite(scalar):
                # numpy's vector loop for arctan2 (SIMD) is not correctly rounded: found
                # 1 ulp away from the C library's atan2, which compiled code calls
                assert abs(float(scalar) - float(array)) <= np.spacing(abs(float(array))), (a, b)
                continue
            assert _same(float(scalar), float(array)), (name, a, b)
