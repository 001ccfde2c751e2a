r"""Elliptic limit cycles for obstacle avoidance -- Eqs. (6)-(11) in [P1] (SPEC §6).

The cycle is the ellipse ``E(xs, ys) = A xs² + B ys² + C xs ys = 1`` with
semi-axes ``(a_lc, b_lc)`` rotated by ``Ω`` (Eqs. (8)-(10)), where
``(xs, ys)`` is the position relative to the ellipse centre in world-aligned
axes.  The field (Eqs. (6)-(7)) is

.. math::
    \dot x_s = m\,k\,(B y_s + \tfrac12 C x_s) + \mu\,x_s (1 - E),\qquad
    \dot y_s = -m\,k\,(A x_s + \tfrac12 C y_s) + \mu\,y_s (1 - E)

with ``m = +1`` clockwise, ``m = −1`` counter-clockwise.  The paper prints
``k = μ = 1`` (``field: literal``); the default ``normalised`` field uses
``k = a_lc·b_lc`` and ``μ = μ0`` — in normalised coordinates this is the
canonical unit-circle cycle, whose approach does not degenerate into a radial
dive for metre-sized ellipses (SPEC §6.1, check C16).

Symbol table: ``xs, ys`` → (x_s, y_s); ``m`` → m; ``k_tan`` → tangential scale;
``mu`` → μ; ``a, b, omega`` → a_lc, b_lc, Ω.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from formnav._kern import arctan2, asf, kernel, maximum, minimum, where
from formnav._typing import ArrayOrFloat, FloatArray
from formnav.model.geometry import norm


class EllipseCoefficients(NamedTuple):
    """``A, B, C`` of Eqs. (8)-(10)."""

    a_coef: FloatArray
    b_coef: FloatArray
    c_coef: FloatArray


@kernel
def ellipse_coefficients(
    a: ArrayOrFloat, b: ArrayOrFloat, omega: ArrayOrFloat
) -> EllipseCoefficients:
    r"""Coefficients of the rotated ellipse -- Eqs. (8)-(10) in [P1].

    .. math::
        A = (\sin\Omega/b)^2 + (\cos\Omega/a)^2,\quad
        B = (\cos\Omega/b)^2 + (\sin\Omega/a)^2,\quad
        C = (1/a^2 - 1/b^2)\sin 2\Omega

    Examples
    --------
    >>> [abs(float(v)) for v in ellipse_coefficients(2.0, 1.0, 0.0)]
    [0.25, 1.0, 0.0]
    """
    s, c = np.sin(omega), np.cos(omega)
    return EllipseCoefficients(
        asf((s / b) ** 2 + (c / a) ** 2),
        asf((c / b) ** 2 + (s / a) ** 2),
        asf((1.0 / a**2 - 1.0 / b**2) * np.sin(2.0 * omega)),
    )


@kernel
def ellipse_value(xs: ArrayOrFloat, ys: ArrayOrFloat, coef: EllipseCoefficients) -> FloatArray:
    """``E = A xs² + B ys² + C xs ys`` (1 on the cycle, < 1 inside)."""
    return asf(coef.a_coef * xs * xs + coef.b_coef * ys * ys + coef.c_coef * xs * ys)


@kernel
def limit_cycle_field(
    xs: ArrayOrFloat,
    ys: ArrayOrFloat,
    coef: EllipseCoefficients,
    m: ArrayOrFloat,
    k_tan: ArrayOrFloat,
    mu: ArrayOrFloat,
) -> tuple[FloatArray, FloatArray]:
    """Limit-cycle vector field -- Eqs. (6)-(7) in [P1].

    Parameters
    ----------
    xs, ys : (...) float arrays
        Position relative to the ellipse centre (world-aligned axes) [m].
    coef : EllipseCoefficients
    m : (...) float array
        ``+1`` clockwise, ``−1`` counter-clockwise.
    k_tan, mu : float or (...) arrays
        Tangential scale and radial gain (``1, 1`` literal; ``a·b, μ0`` normalised).

    Returns
    -------
    tuple of (...) float arrays
        ``(xs_dot, ys_dot)``.
    """
    e = ellipse_value(xs, ys, coef)
    radial = mu * (1.0 - e)
    xd = m * k_tan * (coef.b_coef * ys + 0.5 * coef.c_coef * xs) + radial * xs
    yd = -m * k_tan * (coef.a_coef * xs + 0.5 * coef.c_coef * ys) + radial * ys
    return asf(xd), asf(yd)


@kernel
def field_heading(xd: ArrayOrFloat, yd: ArrayOrFloat) -> FloatArray:
    """Desired heading ``θd = atan2(ẏs, ẋs)`` -- Eq. (11) in [P1] (atan2, not atan)."""
    return asf(arctan2(yd, xd))


@kernel
def field_curvature(
    xs: ArrayOrFloat,
    ys: ArrayOrFloat,
    coef: EllipseCoefficients,
    m: ArrayOrFloat,
    k_tan: ArrayOrFloat,
    mu: ArrayOrFloat,
) -> FloatArray:
    r"""Signed curvature of the field's integral curve through ``(xs, ys)`` (SPEC §6.4).

    .. math:: \kappa = \frac{F_x (JF)_y - F_y (JF)_x}{|F|^3}

    with ``J = ∂F/∂(xs, ys)``.  Used as the target curvature ``cT`` of the
    orientation-only target; 0 where the field vanishes (the ellipse centre).
    """
    a_c, b_c, c_c = coef
    e = ellipse_value(xs, ys, coef)
    ex = 2.0 * a_c * xs + c_c * ys
    ey = 2.0 * b_c * ys + c_c * xs
    fx, fy = limit_cycle_field(xs, ys, coef, m, k_tan, mu)
    j11 = m * k_tan * 0.5 * c_c + mu * (1.0 - e) - mu * xs * ex
    j12 = m * k_tan * b_c - mu * xs * ey
    j21 = -m * k_tan * a_c - mu * ys * ex
    j22 = -m * k_tan * 0.5 * c_c + mu * (1.0 - e) - mu * ys * ey
    jfx = j11 * fx + j12 * fy
    jfy = j21 * fx + j22 * fy
    norm3 = norm(fx, fy) ** 3
    safe = norm3 > 1e-300
    return asf(where(safe, (fx * jfy - fy * jfx) / where(safe, norm3, 1.0), 0.0))


@kernel
def field_scales(
    a: ArrayOrFloat, b: ArrayOrFloat, mu0: float, literal: bool
) -> tuple[FloatArray, FloatArray]:
    """Tangential scale ``k`` and radial gain ``μ`` of the field (SPEC §6.1).

    Examples
    --------
    >>> [float(v) for v in field_scales(6.0, 4.5, 1.0, literal=False)]
    [27.0, 1.0]
    >>> [float(v) for v in field_scales(6.0, 4.5, 1.0, literal=True)]
    [1.0, 1.0]
    """
    one = asf(a) * 0.0 + 1.0
    if literal:
        return one, one
    return asf(asf(a) * b), one * mu0


@kernel
def cycle_target(
    x: ArrayOrFloat,
    y: ArrayOrFloat,
    cx: ArrayOrFloat,
    cy: ArrayOrFloat,
    a: ArrayOrFloat,
    b: ArrayOrFloat,
    omega: ArrayOrFloat,
    m: ArrayOrFloat,
    mu0: float,
    literal: bool,
    curvature_feedforward: bool,
) -> tuple[FloatArray, FloatArray]:
    """Orientation-only target on a limit cycle at the vehicle's position (SPEC §6.4).

    Composes Eqs. (6)-(11): the field of the cycle ``(cx, cy, a, b, Ω)`` with direction
    ``m`` at ``(x, y)`` gives the heading ``θd``; ``cT`` is the field's curvature
    (0 without ``curvature_feedforward``).  The set-point of both engines.

    Examples
    --------
    >>> th, c = cycle_target(5.0, 0.0, 0.0, 0.0, 5.0, 5.0, 0.0, 1.0, 1.0, False, True)
    >>> round(float(th), 6), round(float(c), 6)
    (-1.570796, -0.2)
    """
    coef = ellipse_coefficients(a, b, omega)
    k_tan, mu = field_scales(a, b, mu0, literal)
    xs, ys = x - cx, y - cy
    fx, fy = limit_cycle_field(xs, ys, coef, m, k_tan, mu)
    theta_d = field_heading(fx, fy)
    c_t = field_curvature(xs, ys, coef, m, k_tan, mu) if curvature_feedforward else asf(xs) * 0.0
    return theta_d, c_t


@kernel
def drivable_growth(a: ArrayOrFloat, b: ArrayOrFloat, r_turn: ArrayOrFloat) -> FloatArray:
    r"""Growth ``g ≥ 0`` of both semi-axes that makes an ellipse drivable.

    ``safety.drivable_cycles``.

    The tightest bend of an ellipse with semi-axes ``A ≥ B`` is at the ends of its
    major axis, of radius :math:`B^2/A`.  A car turning no tighter than
    ``r_turn = l_b / tan γmax`` follows the cycle once
    :math:`(B + g)^2 \ge r_{turn}(A + g)`, whose smallest root is

    .. math:: g = \max\Bigl(0,\ \tfrac12\bigl(r - 2B + \sqrt{r(r + 4(A - B))}\bigr)\Bigr)

    Examples
    --------
    >>> r = 2.6 / np.tan(np.radians(30.0))
    >>> g = float(drivable_growth(6.0, 2.0, r))
    >>> round(float((2.0 + g) ** 2 / (6.0 + g) - r), 9)  # the bend is the turning radius
    0.0
    >>> float(drivable_growth(6.0, 6.0, r))  # a circle of 6 m is drivable already
    0.0
    """
    big = maximum(a, b)
    small = minimum(a, b)
    root = 0.5 * (r_turn - 2.0 * small + np.sqrt(r_turn * (r_turn + 4.0 * (big - small))))
    return asf(maximum(root, 0.0))
