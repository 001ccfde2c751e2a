r"""Lyapunov dynamic target-reaching law -- Eqs. (2)-(5) and (12)-(14) in [P1].

The law is reconstructed in SPEC §4; this module is its fast, vectorised form.
Every function is pure and broadcasts over leading axes (one vehicle, a fleet
``(N,)`` or a batch of fleets ``(B, N)``).  Branches are written with masks and
``where`` only (:mod:`formnav._kern`), so that the same code runs on scalars inside a compiled loop.

Symbol table (code → paper):

=============== ==================================================
``ex, ey``      errors in the vehicle frame, Eq. (2)
``etheta``      ``eθ = wrap(θT − θ)``, Eq. (2)
``d``           target distance, Eq. (3)
``ell, delta``  ``ℓ = d sin eRT``, ``δ = d cos eRT`` (SPEC §4.1)
``sin_ert``     ``sin eRT``, Eqs. (4)-(5)
``v_t, c_t``    target speed ``vT`` and signed curvature ``cT = 1/rcT``
``c_ideal``     total curvature ``cT/cos eθ + cc`` (Eq. (13))
``c_app``       applied curvature ``tan(γ)/lb`` after saturation
``kd … ktheta`` ``K = (Kd, Kl, Ko, Kx, KRT, Kθ)``
=============== ==================================================
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from formnav._kern import asf, kernel, maximum, minimum, where
from formnav._typing import ArrayOrFloat, BoolArray, FloatArray
from formnav.model.geometry import HALF_PI, norm, wrap_to_pi
from formnav.model.params import (
    COMMAND_DIRECT,
    COMMAND_NONE,
    CURVATURE_CC_ONLY,
    CURVATURE_IDEAL,
    ControlParams,
    VehicleLimits,
)


class TrackingErrors(NamedTuple):
    """Errors of a vehicle w.r.t. its target, Eqs. (2)-(5), all ``(...)`` arrays."""

    ex: FloatArray
    ey: FloatArray
    etheta: FloatArray
    d: FloatArray
    ell: FloatArray
    delta: FloatArray
    sin_ert: FloatArray
    cos_ert: FloatArray


class LawOutput(NamedTuple):
    """Output of :func:`target_reaching_law`, all ``(...)`` arrays.

    ``v``/``gamma`` are saturated; ``v_raw``/``gamma_raw`` are not; ``c_app`` is
    the applied curvature ``tan(γ)/lb``; ``x_term`` is ``X`` of SPEC §4.3.
    """

    v: FloatArray
    gamma: FloatArray
    v_raw: FloatArray
    gamma_raw: FloatArray
    c_app: FloatArray
    x_term: FloatArray


@kernel
def tracking_errors(
    x: ArrayOrFloat,
    y: ArrayOrFloat,
    theta: ArrayOrFloat,
    x_t: ArrayOrFloat,
    y_t: ArrayOrFloat,
    theta_t: ArrayOrFloat,
    xi: ArrayOrFloat,
) -> TrackingErrors:
    r"""Pose errors of a vehicle w.r.t. its target -- Eqs. (2)-(5) in [P1].

    .. math::
        e_x = \cos\theta\,\Delta x + \sin\theta\,\Delta y,\quad
        e_y = -\sin\theta\,\Delta x + \cos\theta\,\Delta y,\quad
        e_\theta = \mathrm{wrap}(\theta_T - \theta),\quad d = \|\Delta\|

    ``eRT`` is carried by the smooth pair of SPEC §4.1,
    :math:`\ell = d\sin e_{RT} = \sin\theta_T\Delta x - \cos\theta_T\Delta y` and
    :math:`\delta = d\cos e_{RT} = \cos\theta_T\Delta x + \sin\theta_T\Delta y`.
    Tie rule of Eq. (4): for ``d ≤ ξ``, ``θRT := θT`` so ``sin eRT = 0``, ``cos eRT = 1``.

    Parameters
    ----------
    x, y, theta : (...) float arrays
        Vehicle pose [m, m, rad].
    x_t, y_t, theta_t : (...) float arrays
        Target pose [m, m, rad].
    xi : float
        ``ξ`` [m].

    Returns
    -------
    TrackingErrors

    Examples
    --------
    >>> e = tracking_errors(0.0, 0.0, 0.0, 3.0, 4.0, 0.0, 1e-3)
    >>> float(e.ex), float(e.ey), float(e.d), float(e.sin_ert)
    (3.0, 4.0, 5.0, -0.8)
    """
    dx = asf(x_t) - x
    dy = asf(y_t) - y
    c, s = np.cos(theta), np.sin(theta)
    ct, st = np.cos(theta_t), np.sin(theta_t)
    ex = c * dx + s * dy
    ey = -s * dx + c * dy
    etheta = wrap_to_pi(asf(theta_t) - theta)
    d = norm(dx, dy)
    ell = st * dx - ct * dy  # d sin(eRT)
    delta = ct * dx + st * dy  # d cos(eRT)
    far = where(d > xi, 1.0, 0.0)  # as a float: a Python float times a numpy bool is slow
    inv_d = far / maximum(d, xi)
    sin_ert = ell * inv_d
    cos_ert = delta * inv_d + (1.0 - far)
    return TrackingErrors(ex, ey, etheta, d, ell, delta, sin_ert, cos_ert)


@kernel
def lyapunov(errors: TrackingErrors, params: ControlParams) -> FloatArray:
    r"""Lyapunov function of the law (SPEC §4.3).

    .. math:: V = \tfrac12 K_d d^2 + \tfrac12 K_l (d\sin e_{RT})^2 + K_o(1-\cos e_\theta)

    Parameters
    ----------
    errors : TrackingErrors
    params : ControlParams

    Returns
    -------
    (...) float array
        ``V ≥ 0``.
    """
    ell = errors.d * errors.sin_ert
    v = 0.5 * params.kd * errors.d**2 + 0.5 * params.kl * ell**2
    return asf(v + params.ko * (1.0 - np.cos(errors.etheta)))


@kernel
def clamped_cos(etheta: ArrayOrFloat, c_min: ArrayOrFloat) -> FloatArray:
    r"""``ĉ = sign(cos eθ)·max(|cos eθ|, c_min)``, with ``sign(0) := +1`` (SPEC §4.6).

    Examples
    --------
    >>> float(clamped_cos(np.pi / 2, 0.05)), float(clamped_cos(np.pi, 0.05))
    (0.05, -1.0)
    """
    cos_e = np.cos(etheta)
    sign = where(cos_e >= 0.0, 1.0, -1.0)
    return asf(sign * maximum(np.abs(cos_e), c_min))


@kernel
def feedback_curvature(
    errors: TrackingErrors, c_t: ArrayOrFloat, params: ControlParams
) -> FloatArray:
    r"""Feedback curvature ``cc`` -- Eq. (14) in [P1], regularised as SPEC §4.6.

    .. math::
        c_c = \frac{K_d e_y - K_l \ell \hat c}{K_o \hat c}
            + K_\theta\frac{s}{\hat c}
            + \frac{N}{K_o\hat c}\,\frac{s}{s^2+\varepsilon_s^2},\qquad
        N = K_l c_T \ell\delta + K_o K_{RT}\sin^2 e_{RT}

    with :math:`s = \sin e_\theta` and :math:`\hat c` the clamped
    :math:`\cos e_\theta`.  The factor :math:`s/(s^2+\varepsilon_s^2)` replaces
    :math:`1/\sin e_\theta`; :math:`\varepsilon_s = 0` is the literal law.

    Parameters
    ----------
    errors : TrackingErrors
    c_t : (...) float array
        Target curvature [1/m].
    params : ControlParams

    Returns
    -------
    (...) float array
        ``cc`` [1/m].
    """
    s = np.sin(errors.etheta)
    c_hat = clamped_cos(errors.etheta, params.c_min)
    ell = errors.ell * (errors.d > params.xi)
    s2 = s * s
    # inv_s = s/(s^2 + eps^2); 0 where s = 0 and eps = 0 (both singular numerators vanish there).
    denom = s2 + params.eps_s * params.eps_s
    inv_s = s / where(denom > 0.0, denom, 1.0)
    n_sing = params.kl * c_t * ell * errors.delta + params.ko * params.krt * errors.sin_ert**2
    cc = (params.kd * errors.ey - params.kl * ell * c_hat) / (params.ko * c_hat)
    # inv_s = 0 exactly where sin eθ = 0: the singular term vanishes there, even if N overflows.
    n_term = where(inv_s == 0.0, 0.0, n_sing * inv_s)
    cc = cc + params.ktheta * s / c_hat + n_term / (params.ko * c_hat)
    return asf(cc)


@kernel
def target_reaching_law(
    errors: TrackingErrors,
    v_t: ArrayOrFloat,
    c_t: ArrayOrFloat,
    params: ControlParams,
    limits: VehicleLimits,
) -> LawOutput:
    r"""Speed and steering of the dynamic target-reaching law -- Eqs. (12)-(13) in [P1].

    SPEC §4.6 steps 2-5:

    .. math::
        c = \frac{c_T}{\hat c} + c_c,\qquad \gamma = \mathrm{sat}(\arctan(l_b c)),\qquad
        v = \mathrm{sat}\bigl(v_T\cos e_\theta + K_x X\bigr),\qquad
        X = K_d e_x + K_l \ell \sin e_\theta + K_o \sin e_\theta\, c_X

    where :math:`c_X` is the applied curvature :math:`\tan\gamma/l_b` (default),
    the unsaturated total curvature, or :math:`c_c` alone (``curvature_in_v``).

    Parameters
    ----------
    errors : TrackingErrors
        From :func:`tracking_errors`.
    v_t, c_t : (...) float arrays
        Target speed [m/s] (``≥ 0``) and signed curvature [1/m].
    params : ControlParams
    limits : VehicleLimits

    Returns
    -------
    LawOutput

    Examples
    --------
    A vehicle exactly on a straight target moving at 1 m/s keeps going straight at 1 m/s:

    >>> from formnav.model.params import ControlParams, VehicleLimits
    >>> p = ControlParams(1, 2.2, 8, 0.1, 0.01, 0.6, 0.05, 0.05, 1e-3, 0)
    >>> lim = VehicleLimits(2.6, 0.1, 1.5, np.radians(30), 1.0, np.inf)
    >>> out = target_reaching_law(tracking_errors(0, 0, 0, 0, 0, 0, 1e-3), 1.0, 0.0, p, lim)
    >>> float(out.v), float(out.gamma)
    (1.0, 0.0)
    """
    s = np.sin(errors.etheta)
    c_hat = clamped_cos(errors.etheta, params.c_min)
    cc = feedback_curvature(errors, c_t, params)
    c_ideal = c_t / c_hat + cc
    gamma_raw = np.arctan(limits.wheelbase * c_ideal)
    gamma = minimum(maximum(gamma_raw, -limits.gamma_max), limits.gamma_max)
    c_app = np.tan(gamma) / limits.wheelbase
    if params.curvature_in_v == CURVATURE_IDEAL:
        c_x = c_ideal
    elif params.curvature_in_v == CURVATURE_CC_ONLY:
        c_x = cc
    else:
        c_x = c_app
    ell = errors.ell * (errors.d > params.xi)
    x_term = params.kd * errors.ex + params.kl * ell * s + params.ko * s * c_x
    v_raw = v_t * np.cos(errors.etheta) + params.kx * x_term
    v = minimum(maximum(v_raw, limits.v_min), limits.v_max)
    return LawOutput(
        asf(v),
        asf(gamma),
        asf(v_raw),
        asf(gamma_raw),
        asf(c_app),
        asf(x_term),
    )


@kernel
def external_command(
    law: LawOutput,
    u_v: ArrayOrFloat,
    u_gamma: ArrayOrFloat,
    mode: int,
    limits: VehicleLimits,
) -> LawOutput:
    """The law's output with an external command ``(u_v, u_gamma)`` in its place or added to it.

    Not in the paper: the way an agent (:mod:`formnav.envs`) or another controller drives
    a vehicle through the same pipeline.  ``mode`` is a ``COMMAND_*`` code of
    :mod:`formnav.model.params`:

    * ``COMMAND_DIRECT`` — the command replaces the law's raw speed and steering; the
      speed saturates to ``[0, v_max]`` (an agent may stop: ``v_min`` is the law's own
      floor) and the steering to ``±γ_max``;
    * ``COMMAND_RESIDUAL`` — the command is added to the law's raw outputs, which then
      saturate as the law's do (``[v_min, v_max]``, ``±γ_max``).

    Where the command is NaN, or ``mode`` is ``COMMAND_NONE``, the law's output is
    returned unchanged.  The stages after the law (penalty, acceleration and steering-rate
    limits, integration) apply to the result as to the law's own output.

    Examples
    --------
    >>> from formnav.model.params import COMMAND_DIRECT, VehicleLimits
    >>> lim = VehicleLimits(2.6, 0.1, 1.5, np.radians(30), 1.0, np.inf)
    >>> law = LawOutput(*(np.float64(x) for x in (1.0, 0.0, 1.0, 0.0, 0.0, 0.0)))
    >>> out = external_command(law, 3.0, -1.0, COMMAND_DIRECT, lim)
    >>> float(out.v), round(float(out.gamma), 4)
    (1.5, -0.5236)
    """
    none = np.isnan(u_v) | np.isnan(u_gamma) | (mode == COMMAND_NONE)
    direct = mode == COMMAND_DIRECT
    v_raw = where(direct, u_v, law.v_raw + u_v)
    gamma_raw = where(direct, u_gamma, law.gamma_raw + u_gamma)
    floor = where(direct, 0.0, limits.v_min)
    v = minimum(maximum(v_raw, floor), limits.v_max)
    gamma = minimum(maximum(gamma_raw, -limits.gamma_max), limits.gamma_max)
    return LawOutput(
        asf(where(none, law.v, v)),
        asf(where(none, law.gamma, gamma)),
        asf(where(none, law.v_raw, v_raw)),
        asf(where(none, law.gamma_raw, gamma_raw)),
        asf(where(none, law.c_app, np.tan(gamma) / limits.wheelbase)),
        asf(law.x_term),
    )


@kernel
def stop_triggered(errors: TrackingErrors, d_stop: ArrayOrFloat, d_pass: ArrayOrFloat) -> BoolArray:
    """Stop-rule trigger for static targets (SPEC §4.5 item 4).

    True where ``d < d_stop``, or ``d < d_pass`` and the target is behind the
    vehicle along the target heading (``δ < 0``).  Strict inequalities: a
    vehicle exactly at ``d_stop`` keeps driving.

    Returns
    -------
    (...) bool array
    """
    passed = np.logical_and(errors.d < d_pass, errors.delta < 0.0)
    return np.logical_or(errors.d < d_stop, passed)


@kernel
def stop_latch(
    enabled: bool,
    target_static: BoolArray,
    was_stopped: BoolArray,
    errors: TrackingErrors,
    d_stop: ArrayOrFloat,
    d_pass: ArrayOrFloat,
) -> BoolArray:
    """The stop rule, latched while the target stays static (SPEC §4.5 item 4).

    A vehicle stops when its target is static and it was stopped already or
    :func:`stop_triggered` fires; the rule off (``enabled`` false) never stops.

    Examples
    --------
    >>> e = TrackingErrors(*(np.array([v]) for v in (0.0, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0, 1.0)))
    >>> bool(stop_latch(True, np.array([True]), np.array([False]), e, 0.25, 1.0)[0])
    True
    """
    if not enabled:
        return np.logical_and(target_static, False)
    fired = np.logical_or(was_stopped, stop_triggered(errors, d_stop, d_pass))
    return np.logical_and(target_static, fired)


@kernel
def forward_steering(
    gamma: ArrayOrFloat,
    v_raw: ArrayOrFloat,
    errors: TrackingErrors,
    v_t: ArrayOrFloat,
    limits: VehicleLimits,
    turning: BoolArray | bool,
    d_near: ArrayOrFloat,
) -> tuple[FloatArray, BoolArray]:
    r"""Steering of a forward-only vehicle whose target is out of its reach (``safety.reverse``).

    A law's speed ``v_raw < v_min`` with the target behind asks for a motion the
    vehicle cannot make (a reversal, or a crawl while the target drifts away); the
    speed limit turns it into ``v_min`` forward, and the law's steering, computed for
    that motion, can take the vehicle away for good.  The vehicle *turns* instead
    when ``v_raw < v_min``, the target is behind its rear axle (``e_x < 0``) and the
    target cannot catch up (its speed along the heading ``v_T cos eθ ≤ v_min``); it
    keeps turning (``turning``, latched) until the target is ahead or can catch up.
    Turning is full lock towards the target's side (``sign e_y``, left when straight
    behind), or straight ahead while the target is inside the turning circle on
    that side (radius ``l_b / tan γmax``), which full lock could never reach.  A
    target closer than ``d_near`` (the stop rule's ``d_pass``: a target just passed)
    is left to the law and the stop rule.

    A heading-only target (at the vehicle itself, ``d = 0``: the limit cycle's) more
    than 90° off the heading makes the law ask for a reversal too, and its steering,
    computed for driving backwards, turns the forward-driving vehicle away from that
    heading.  The vehicle then turns at full lock towards it (``sign eθ``) while
    ``v_raw < v_min``; this needs no latch.

    Parameters
    ----------
    gamma, v_raw : (...) float arrays
        The law's saturated steering [rad] and unsaturated speed [m/s].
    errors : TrackingErrors
        Of the vehicle w.r.t. its target.
    v_t : (...) float array
        The target's speed [m/s].
    limits : VehicleLimits
    turning : (...) bool array
        Whether the vehicle was turning at the previous step.
    d_near : float or (...) array
        Distance below which the rule never acts [m].

    Returns
    -------
    tuple
        ``(gamma, turning)``: the steering to apply [rad] and the new latch.

    Examples
    --------
    A static target straight behind: full lock to the left.

    >>> lim = VehicleLimits(2.6, 0.1, 1.5, np.radians(30), 1.0, np.inf)
    >>> e = tracking_errors(0.0, 0.0, 0.0, -20.0, 0.0, np.pi, 1e-3)
    >>> g, on = forward_steering(-0.2, -2.0, e, 0.0, lim, False, 1.0)
    >>> round(float(np.degrees(g)), 6), bool(on)
    (30.0, True)
    """
    r_min = limits.wheelbase / np.tan(limits.gamma_max)
    side = where(errors.ey < 0.0, -1.0, 1.0)
    inside = np.hypot(errors.ex, errors.ey - side * r_min) < r_min
    turn = where(inside, 0.0, side * limits.gamma_max)
    out_of_reach = np.logical_and(
        np.logical_and(errors.ex < 0.0, errors.d >= d_near),
        v_t * np.cos(errors.etheta) <= limits.v_min,
    )
    on = np.logical_and(out_of_reach, np.logical_or(turning, v_raw < limits.v_min))
    spin = np.logical_and(
        np.logical_and(errors.d <= 0.0, np.abs(errors.etheta) > HALF_PI), v_raw < limits.v_min
    )
    towards = where(errors.etheta < 0.0, -limits.gamma_max, limits.gamma_max)
    return asf(where(on, turn, where(spin, towards, gamma))), on
