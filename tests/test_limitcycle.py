"""Elliptic limit cycles, Eqs. (6)-(11) (SPEC §6.1, §6.4; checks C10, C11).

Kernels of :mod:`formnav.model.limitcycle`: the coefficients A, B, C of the rotated ellipse,
the field F, its heading θd and the curvature κ of its integral curves, and the two
scalings (literal ``k = μ = 1``; normalised ``k = a·b``, ``μ = μ0``).

Sign convention of :func:`~formnav.model.limitcycle.field_curvature` (checked below): κ > 0
when the integral curve turns left (counter-clockwise), the convention of the vehicle's
``c = tan γ / lb``.  Hence on the cycle of a circle of radius R, κ = −m/R: ``m = +1`` is
clockwise (a right turn, κ < 0).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from formnav.behaviour.rules import avoidance_direction, obstacle_frame
from formnav.model.limitcycle import (
    EllipseCoefficients,
    ellipse_coefficients,
    ellipse_value,
    field_curvature,
    field_heading,
    field_scales,
    limit_cycle_field,
)
from tolerances import ORACLE, SAME_FORMULA

#: Radial gain μ0 of the normalised field in the tests (the scenarios use 1).
MU0_VALUES = (0.25, 1.0, 2.0)
#: Central-difference step along the field for the heading derivative [m].  The
#: truncation error is h²·|θ'''|/6 (|θ'''| ~ κ³, up to ~2e4 /m³ near the centre of small
#: cycles: about 3e-7 /m for h = 1e-5), the rounding error about eps·|p|·|∇θ|/h ≈ 1e-9.
FD_STEP = 1e-5
#: Analytic κ vs central difference of θd along F/|F| (relative and absolute, 1/m).
FD_CURVATURE = 1e-6
#: Analytic κ integrated along an integral curve (solve_ivp, DOP853, rtol = atol = 1e-12)
#: against the heading change over the same curve [rad]; measured about 1e-11.
ARC_HEADING = 1e-8


def _random_ellipses(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Semi-axes in [0.3, 20] m (either may be the larger) and Ω in [−π, π]."""
    a = rng.uniform(0.3, 20.0, n)
    b = rng.uniform(0.3, 20.0, n)
    omega = rng.uniform(-math.pi, math.pi, n)
    return a, b, omega


def _ellipse_points(
    a: np.ndarray, b: np.ndarray, omega: np.ndarray, t: np.ndarray, scale: np.ndarray | float
) -> tuple[np.ndarray, np.ndarray]:
    """Points ``scale·(a cos t, b sin t)`` rotated by Ω (E = scale² there)."""
    ex, ey = scale * a * np.cos(t), scale * b * np.sin(t)
    c, s = np.cos(omega), np.sin(omega)
    return c * ex - s * ey, s * ex + c * ey


def _gradient(xs: np.ndarray, ys: np.ndarray, coef: EllipseCoefficients) -> tuple:
    a_c, b_c, c_c = coef
    return 2.0 * a_c * xs + c_c * ys, 2.0 * b_c * ys + c_c * xs


SCALINGS = ["literal", *(f"normalised-{mu0}" for mu0 in MU0_VALUES)]


def _scales(name: str, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    if name == "literal":
        return field_scales(a, b, 1.0, literal=True)
    return field_scales(a, b, float(name.split("-")[1]), literal=False)


# --------------------------------------------------------------------------- C10


def test_c10_points_of_the_rotated_ellipse_satisfy_e_equal_1(rng: np.random.Generator) -> None:
    a, b, omega = _random_ellipses(rng, 2000)
    t = rng.uniform(-math.pi, math.pi, 2000)
    xs, ys = _ellipse_points(a, b, omega, t, 1.0)
    e = ellipse_value(xs, ys, ellipse_coefficients(a, b, omega))
    np.testing.assert_allclose(e, 1.0, rtol=0.0, atol=SAME_FORMULA)


def test_c10_level_sets_scale_quadratically(rng: np.random.Generator) -> None:
    a, b, omega = _random_ellipses(rng, 500)
    t = rng.uniform(-math.pi, math.pi, 500)
    scale = rng.uniform(0.0, 3.0, 500)
    xs, ys = _ellipse_points(a, b, omega, t, scale)
    e = ellipse_value(xs, ys, ellipse_coefficients(a, b, omega))
    np.testing.assert_allclose(e, scale**2, rtol=SAME_FORMULA, atol=SAME_FORMULA)


@pytest.mark.parametrize(("a", "b"), [(2.0, 1.0), (6.0, 4.5), (1.0, 3.0), (0.7, 0.7)])
def test_c10_axis_aligned_coefficients(a: float, b: float) -> None:
    coef = ellipse_coefficients(a, b, 0.0)
    assert float(coef.a_coef) == pytest.approx(1.0 / a**2, rel=SAME_FORMULA)
    assert float(coef.b_coef) == pytest.approx(1.0 / b**2, rel=SAME_FORMULA)
    assert float(coef.c_coef) == 0.0


def test_c10_quarter_turn_swaps_the_axes() -> None:
    coef = ellipse_coefficients(3.0, 1.5, math.pi / 2)
    assert float(coef.a_coef) == pytest.approx(1.0 / 1.5**2, rel=SAME_FORMULA)
    assert float(coef.b_coef) == pytest.approx(1.0 / 3.0**2, rel=SAME_FORMULA)
    assert abs(float(coef.c_coef)) < SAME_FORMULA


# --------------------------------------------------------------------------- C11


@pytest.mark.parametrize("scaling", SCALINGS)
@pytest.mark.parametrize("m", [1.0, -1.0])
def test_c11_field_is_tangent_on_the_cycle(
    rng: np.random.Generator, scaling: str, m: float
) -> None:
    a, b, omega = _random_ellipses(rng, 1000)
    xs, ys = _ellipse_points(a, b, omega, rng.uniform(-math.pi, math.pi, 1000), 1.0)
    coef = ellipse_coefficients(a, b, omega)
    k, mu = _scales(scaling, a, b)
    fx, fy = limit_cycle_field(xs, ys, coef, m, k, mu)
    gx, gy = _gradient(xs, ys, coef)
    grad = np.hypot(gx, gy)
    # Relative to the size of the two terms of F·∇E (the radial one is μ(1 − E) r·∇E, with
    # 1 − E a rounding residue of a few ulps).  In the literal field |F| itself is tiny on
    # large cycles (k = 1), so cos(F, ∇E) would measure that residue amplified by
    # μ|r|/(k|∇E|/2) ≈ a²: up to 3e-12 observed for a = 20 m.
    size = grad * (0.5 * np.abs(k) * grad + mu * np.hypot(xs, ys))
    np.testing.assert_allclose((fx * gx + fy * gy) / size, 0.0, atol=SAME_FORMULA)


@pytest.mark.parametrize("scaling", SCALINGS)
@pytest.mark.parametrize("m", [1.0, -1.0])
def test_c11_field_points_outward_inside_and_inward_outside(
    rng: np.random.Generator, scaling: str, m: float
) -> None:
    """F·∇E = 2μE(1 − E) (Euler: r·∇E = 2E; the tangential term is ⟂ ∇E)."""
    n = 2000
    a, b, omega = _random_ellipses(rng, n)
    t = rng.uniform(-math.pi, math.pi, n)
    # √E away from 1 by at least 1 % so that the sign is not decided by rounding
    scale = np.where(rng.random(n) < 0.5, rng.uniform(0.05, 0.99, n), rng.uniform(1.01, 5.0, n))
    xs, ys = _ellipse_points(a, b, omega, t, scale)
    coef = ellipse_coefficients(a, b, omega)
    k, mu = _scales(scaling, a, b)
    fx, fy = limit_cycle_field(xs, ys, coef, m, k, mu)
    gx, gy = _gradient(xs, ys, coef)
    dot = fx * gx + fy * gy
    e = ellipse_value(xs, ys, coef)
    assert np.all(dot[e < 1.0] > 0.0)
    assert np.all(dot[e > 1.0] < 0.0)
    scale_ref = np.abs(k) * np.hypot(gx, gy) ** 2 + mu * np.abs(e * (1.0 - e))
    np.testing.assert_allclose((dot - 2.0 * mu * e * (1.0 - e)) / scale_ref, 0.0, atol=1e-12)


def test_c11_field_vanishes_only_at_the_centre() -> None:
    coef = ellipse_coefficients(6.0, 4.5, 0.4)
    fx, fy = limit_cycle_field(0.0, 0.0, coef, 1.0, 27.0, 1.0)
    assert float(fx) == 0.0
    assert float(fy) == 0.0
    assert float(field_curvature(0.0, 0.0, coef, 1.0, 27.0, 1.0)) == 0.0


@pytest.mark.parametrize("scaling", SCALINGS)
@pytest.mark.parametrize("m", [1.0, -1.0])
def test_c11_rotation_sense_on_the_cycle(rng: np.random.Generator, scaling: str, m: float) -> None:
    """(r × F)_z = −m·k·E on the cycle: < 0 for m = +1 (clockwise), > 0 for m = −1."""
    a, b, omega = _random_ellipses(rng, 1000)
    xs, ys = _ellipse_points(a, b, omega, rng.uniform(-math.pi, math.pi, 1000), 1.0)
    coef = ellipse_coefficients(a, b, omega)
    k, mu = _scales(scaling, a, b)
    fx, fy = limit_cycle_field(xs, ys, coef, m, k, mu)
    cross = xs * fy - ys * fx
    assert np.all(np.sign(cross) == -m)
    np.testing.assert_allclose(cross, -m * k, rtol=1e-12)


@pytest.mark.parametrize(
    ("y_prime", "m"),
    [(2.0, 1.0), (1e-300, 1.0), (0.0, 1.0), (-0.0, 1.0), (-1e-300, -1.0), (-2.0, -1.0)],
)
def test_c11_direction_rule(y_prime: float, m: float) -> None:
    """m = +1 when the leader is left of (or on) the obstacle→goal axis, y' ≥ 0."""
    assert float(avoidance_direction(y_prime)) == m


def test_c11_direction_rule_keeps_the_vehicle_on_its_side(rng: np.random.Generator) -> None:
    """With m from the rule, the cycle's flow goes towards the goal (x' grows) on the side
    the vehicle is already on (|y'| grows while behind the obstacle): a circle of radius R
    centred on the obstacle, the goal in a random direction α."""
    n = 1000
    cx, cy = rng.uniform(-50, 50, n), rng.uniform(-50, 50, n)
    alpha = rng.uniform(-math.pi, math.pi, n)
    radius = rng.uniform(1.0, 10.0, n)
    phi = rng.uniform(0.52 * math.pi, 1.48 * math.pi, n)  # behind: x' < 0 on the cycle
    xp, yp = radius * np.cos(phi), radius * np.sin(phi)
    c, s = np.cos(alpha), np.sin(alpha)
    px, py = cx + c * xp - s * yp, cy + s * xp + c * yp
    xp_back, yp_back = obstacle_frame(px, py, cx, cy, alpha)
    np.testing.assert_allclose(xp_back, xp, atol=1e-12)
    m = avoidance_direction(yp_back)
    coef = ellipse_coefficients(radius, radius, 0.0)
    k, mu = field_scales(radius, radius, 1.0, literal=False)
    fx, fy = limit_cycle_field(px - cx, py - cy, coef, m, k, mu)
    fxp, fyp = c * fx + s * fy, -s * fx + c * fy
    assert np.all(fxp > 0.0)  # towards the goal
    assert np.all(np.sign(fyp) == np.sign(yp))  # away from the axis, on its own side


def test_literal_field_dives_radially_outside_metre_sized_cycles() -> None:
    """SPEC §6.1 scaling problem: at 1.4× the a = 6, b = 4.5 ellipse the literal flow
    points almost straight at the centre (measured cos(F, −r) ≥ 0.9987); the normalised
    flow keeps a large tangential part (measured cos(F, −r) in [0.51, 0.81])."""
    a, b, om = 6.0, 4.5, 0.3
    t = np.linspace(-math.pi, math.pi, 73)
    xs, ys = _ellipse_points(np.full_like(t, a), np.full_like(t, b), np.full_like(t, om), t, 1.4)
    coef = ellipse_coefficients(a, b, om)
    cos = {}
    for literal in (True, False):
        k, mu = field_scales(a, b, 1.0, literal=literal)
        fx, fy = limit_cycle_field(xs, ys, coef, 1.0, k, mu)
        cos[literal] = -(fx * xs + fy * ys) / (np.hypot(fx, fy) * np.hypot(xs, ys))
    assert cos[True].min() > 0.998
    assert cos[False].min() > 0.0  # still attracted towards the cycle
    assert cos[False].max() < 0.9


# --------------------------------------------------------------------------- scalings


def test_field_scales() -> None:
    k, mu = field_scales(np.array([6.0, 2.0]), np.array([4.5, 0.5]), 0.5, literal=False)
    np.testing.assert_array_equal(k, [27.0, 1.0])
    np.testing.assert_array_equal(mu, [0.5, 0.5])
    k, mu = field_scales(np.array([6.0, 2.0]), np.array([4.5, 0.5]), 0.5, literal=True)
    np.testing.assert_array_equal(k, [1.0, 1.0])
    np.testing.assert_array_equal(mu, [1.0, 1.0])


@pytest.mark.parametrize("mu0", MU0_VALUES)
@pytest.mark.parametrize("m", [1.0, -1.0])
def test_normalised_field_is_the_canonical_unit_circle_cycle(
    rng: np.random.Generator, mu0: float, m: float
) -> None:
    """In (u, w) = (x'/a, y'/b), (x', y') the ellipse frame, the normalised field is
    u̇ = m w + μ0 u(1 − ρ²), ẇ = −m u + μ0 w(1 − ρ²) — exactly (the chain rule of the
    linear map gives u̇ = ẋ'/a, ẇ = ẏ'/b), so in particular the headings agree."""
    n = 2000
    a, b, omega = _random_ellipses(rng, n)
    xs, ys = rng.uniform(-40, 40, n), rng.uniform(-40, 40, n)
    coef = ellipse_coefficients(a, b, omega)
    k, mu = field_scales(a, b, mu0, literal=False)
    fx, fy = limit_cycle_field(xs, ys, coef, m, k, mu)
    c, s = np.cos(omega), np.sin(omega)
    u, w = (c * xs + s * ys) / a, (-s * xs + c * ys) / b
    u_dot, w_dot = (c * fx + s * fy) / a, (-s * fx + c * fy) / b
    rho2 = u * u + w * w
    u_ref = m * w + mu0 * u * (1.0 - rho2)
    w_ref = -m * u + mu0 * w * (1.0 - rho2)
    size = np.abs(u) + np.abs(w) + mu0 * np.hypot(u, w) * (1.0 + rho2)
    np.testing.assert_allclose((u_dot - u_ref) / size, 0.0, atol=1e-12)
    np.testing.assert_allclose((w_dot - w_ref) / size, 0.0, atol=1e-12)
    # heading: map the canonical vector back to the world frame (ẋ' = a u̇, ẏ' = b ẇ)
    xpd, ypd = a * u_ref, b * w_ref
    heading_ref = np.arctan2(s * xpd + c * ypd, c * xpd - s * ypd)
    diff = np.angle(np.exp(1j * (field_heading(fx, fy) - heading_ref)))
    np.testing.assert_allclose(diff, 0.0, atol=1e-9)


def test_field_heading_uses_atan2() -> None:
    assert float(field_heading(-1.0, 0.0)) == pytest.approx(math.pi)
    assert float(field_heading(-1.0, -1.0)) == pytest.approx(-0.75 * math.pi)
    assert float(field_heading(0.0, 2.0)) == pytest.approx(0.5 * math.pi)


# --------------------------------------------------------------------------- curvature


def _unit_field(coef: EllipseCoefficients, m: float, k: float, mu: float) -> Callable:
    def rhs(_s: float, p: np.ndarray) -> np.ndarray:
        fx, fy = limit_cycle_field(p[0], p[1], coef, m, k, mu)
        norm = math.hypot(float(fx), float(fy))
        kappa = float(field_curvature(p[0], p[1], coef, m, k, mu))
        return np.array([float(fx) / norm, float(fy) / norm, kappa])

    return rhs


@pytest.mark.parametrize("scaling", SCALINGS)
@pytest.mark.parametrize("m", [1.0, -1.0])
def test_curvature_is_the_heading_rate_along_the_field(
    rng: np.random.Generator, scaling: str, m: float
) -> None:
    """κ = dθd/ds along F/|F| (central difference of Eq. (11), step FD_STEP)."""
    n = 400
    a, b, omega = _random_ellipses(rng, n)
    a, b = a * 0.3 + 1.0, b * 0.3 + 1.0  # 1.09-7 m: metre-sized cycles, bounded θ'''
    scale = rng.uniform(0.45, 2.5, n)
    xs, ys = _ellipse_points(a, b, omega, rng.uniform(-math.pi, math.pi, n), scale)
    coef = ellipse_coefficients(a, b, omega)
    k, mu = _scales(scaling, a, b)
    fx, fy = limit_cycle_field(xs, ys, coef, m, k, mu)
    norm = np.hypot(fx, fy)
    ux, uy = fx / norm, fy / norm
    th_p = field_heading(*limit_cycle_field(xs + FD_STEP * ux, ys + FD_STEP * uy, coef, m, k, mu))
    th_m = field_heading(*limit_cycle_field(xs - FD_STEP * ux, ys - FD_STEP * uy, coef, m, k, mu))
    fd = np.angle(np.exp(1j * (th_p - th_m))) / (2.0 * FD_STEP)
    kappa = field_curvature(xs, ys, coef, m, k, mu)
    np.testing.assert_allclose(kappa, fd, rtol=FD_CURVATURE, atol=FD_CURVATURE)


@pytest.mark.parametrize(
    ("a", "b", "omega", "start", "m", "scaling"),
    [
        (6.0, 4.5, math.radians(30.0), (-12.0, -3.0), -1.0, "normalised-1.0"),
        (6.0, 4.5, math.radians(30.0), (-12.0, -3.0), 1.0, "normalised-1.0"),
        (4.0, 2.5, -0.7, (1.0, 0.5), 1.0, "normalised-2.0"),
        (6.0, 4.5, 0.2, (-10.0, 4.0), 1.0, "literal"),
    ],
)
def test_curvature_integrates_to_the_heading_change_of_the_integral_curve(
    a: float, b: float, omega: float, start: tuple[float, float], m: float, scaling: str
) -> None:
    """Integrate (F/|F|, κ) with solve_ivp over 8 m of arc: ∫κ ds = θd(end) − θd(start)."""
    coef = ellipse_coefficients(a, b, omega)
    k, mu = (float(v) for v in _scales(scaling, np.float64(a), np.float64(b)))
    sol = solve_ivp(
        _unit_field(coef, m, k, mu),
        (0.0, 8.0),
        [start[0], start[1], 0.0],
        method="DOP853",
        rtol=1e-12,
        atol=1e-12,
        dense_output=True,
    )
    assert sol.success
    s_grid = np.linspace(0.0, 8.0, 81)
    px, py, turned = sol.sol(s_grid)
    theta = field_heading(*limit_cycle_field(px, py, coef, m, k, mu))
    heading_change = np.unwrap(theta) - theta[0]
    np.testing.assert_allclose(turned, heading_change, atol=ARC_HEADING)
    assert np.ptp(turned) > 0.1  # the curve does turn: the check is not vacuous


@pytest.mark.parametrize("radius", [1.0, 3.0, 7.5])
@pytest.mark.parametrize("m", [1.0, -1.0])
@pytest.mark.parametrize("mu0", MU0_VALUES)
def test_curvature_on_a_circular_cycle_is_minus_m_over_r(
    radius: float, m: float, mu0: float
) -> None:
    """κ > 0 turns left (counter-clockwise), like c = tan γ/lb: clockwise m = +1 gives −1/R."""
    phi = np.linspace(-math.pi, math.pi, 37)
    xs, ys = radius * np.cos(phi), radius * np.sin(phi)
    coef = ellipse_coefficients(radius, radius, 0.3)
    k, mu = field_scales(radius, radius, mu0, literal=False)
    kappa = field_curvature(xs, ys, coef, m, k, mu)
    np.testing.assert_allclose(kappa, -m / radius, rtol=ORACLE)


def test_curvature_is_finite_near_the_centre() -> None:
    coef = ellipse_coefficients(6.0, 4.5, 0.5)
    xs = np.array([0.0, 1e-300, 1e-160, 1e-8, -1e-3])
    ys = np.array([0.0, 0.0, 1e-160, -1e-8, 2e-3])
    kappa = field_curvature(xs, ys, coef, 1.0, 27.0, 1.0)
    assert np.all(np.isfinite(kappa))
