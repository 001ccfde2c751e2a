"""Reference (slow, scalar) dynamic target-reaching law, Eqs. (2)-(5) and (12)-(14).

This module is the independent oracle for the vectorised kernels.  It handles one
vehicle at a time with plain floats and :mod:`math`, and it deliberately follows the
paper literally where the fast code takes shortcuts:

* ``eRT`` is obtained from the angle ``θRT = atan2(yT − y, xT − x)`` of Eqs. (4)-(5)
  and then its sine and cosine are taken (the fast code uses ``ℓ = d sin eRT`` and
  ``δ = d cos eRT`` of SPEC §4.1 directly);
* the curvature ``cc`` of Eq. (14) is assembled term by term as printed, with the
  safeguards of SPEC §4.6 (``1/sin eθ → sin eθ/(sin² eθ + εs²)`` and
  ``cos eθ → ĉ = sign(cos eθ) max(|cos eθ|, cmin)`` in denominators).
"""

from __future__ import annotations

import math
from collections.abc import Callable

from formnav.model.params import (
    CURVATURE_APPLIED,
    CURVATURE_CC_ONLY,
    CURVATURE_IDEAL,
    ControlParams,
    StopRule,
    VehicleLimits,
)
from formnav.reference.vehicle import integrate_arc, postprocess, saturate, wrap

__all__ = [
    "TargetFn",
    "errors",
    "lyapunov",
    "simulate_single",
    "stop_triggered",
    "target_on_circle",
    "target_on_line",
    "target_reaching_law",
]

#: A target trajectory: time [s] -> ``(xT, yT, θT, vT, cT)``.
TargetFn = Callable[[float], tuple[float, float, float, float, float]]


# --------------------------------------------------------------------------- errors


def errors(
    x: float,
    y: float,
    theta: float,
    x_t: float,
    y_t: float,
    theta_t: float,
    xi: float,
) -> tuple[float, float, float, float, float, float]:
    """Compute the pose errors of Eqs. (2)-(5) between a vehicle and its target.

    Eq. (2): ``ex = cos θ (xT − x) + sin θ (yT − y)``,
    ``ey = −sin θ (xT − x) + cos θ (yT − y)``, ``eθ = wrap(θT − θ)``.
    Eq. (3): ``d = sqrt((xT − x)² + (yT − y)²)``.
    Eq. (4): ``θRT = atan2(yT − y, xT − x)`` if ``d > ξ``, else ``θRT = θT``.
    Eq. (5): ``eRT = wrap(θT − θRT)``.

    Parameters
    ----------
    x, y, theta : float
        Vehicle pose [m, m, rad].
    x_t, y_t, theta_t : float
        Target pose [m, m, rad].
    xi : float
        Threshold ξ of Eq. (4) [m].

    Returns
    -------
    tuple of float
        ``(ex, ey, eθ, d, sin eRT, cos eRT)``.  For ``d ≤ ξ``, ``eRT = 0`` so
        ``sin eRT = 0`` and ``cos eRT = 1``.

    Examples
    --------
    >>> errors(0.0, 0.0, 0.0, 3.0, 4.0, 0.0, 1e-3)[:4]
    (3.0, 4.0, 0.0, 5.0)
    """
    dx = x_t - x
    dy = y_t - y
    ex = math.cos(theta) * dx + math.sin(theta) * dy
    ey = -math.sin(theta) * dx + math.cos(theta) * dy
    e_theta = wrap(theta_t - theta)
    d = math.hypot(dx, dy)
    theta_rt = math.atan2(dy, dx) if d > xi else theta_t
    e_rt = wrap(theta_t - theta_rt)
    return ex, ey, e_theta, d, math.sin(e_rt), math.cos(e_rt)


def lyapunov(d: float, sin_eRT: float, e_theta: float, params: ControlParams) -> float:
    """Evaluate the Lyapunov function of the target-reaching law (SPEC §4.3).

    ``V = ½ Kd d² + ½ Kl (d sin eRT)² + Ko (1 − cos eθ)``.

    Parameters
    ----------
    d : float
        Distance to the target, Eq. (3) [m].
    sin_eRT : float
        ``sin eRT`` of Eq. (5).
    e_theta : float
        Heading error ``eθ`` of Eq. (2) [rad].
    params : ControlParams
        Gains; ``kd``, ``kl`` and ``ko`` are used.

    Returns
    -------
    float
        ``V ≥ 0``.

    Examples
    --------
    >>> p = ControlParams(1.0, 2.2, 8.0, 0.1, 0.01, 0.6, 0.05, 0.05, 1e-3, 0)
    >>> round(lyapunov(2.0, 0.0, 0.0, p), 12)
    2.0
    """
    kd = float(params.kd)
    kl = float(params.kl)
    ko = float(params.ko)
    lateral = d * sin_eRT
    return 0.5 * kd * d * d + 0.5 * kl * lateral * lateral + ko * (1.0 - math.cos(e_theta))


# ------------------------------------------------------------------------------ law


def _clamped_cos(cos_e_theta: float, c_min: float) -> float:
    """Return ``ĉ = sign(cos eθ) · max(|cos eθ|, cmin)`` with ``sign(0) := +1`` (SPEC §4.6)."""
    sign = 1.0 if cos_e_theta >= 0.0 else -1.0
    return sign * max(abs(cos_e_theta), c_min)


def _inverse_sin(sin_e_theta: float, eps_s: float) -> float:
    """Return the regularised ``1/sin eθ ≈ sin eθ/(sin² eθ + εs²)`` (SPEC §4.6).

    With ``εs = 0`` this is the literal ``1/sin eθ``.  At exactly ``sin eθ = 0`` with
    ``εs = 0`` the literal value is undefined; 0 is returned, the value of the
    regularised expression at ``sin eθ = 0`` for every ``εs > 0`` (hence its limit
    as ``εs → 0``), which keeps the output finite.
    """
    denominator = sin_e_theta * sin_e_theta + eps_s * eps_s
    if denominator == 0.0:
        return 0.0
    return sin_e_theta / denominator


def target_reaching_law(
    x: float,
    y: float,
    theta: float,
    x_t: float,
    y_t: float,
    theta_t: float,
    v_t: float,
    c_t: float,
    params: ControlParams,
    limits: VehicleLimits,
) -> tuple[float, float, float, float]:
    """Compute the speed and steering commands of Eqs. (12)-(14) (SPEC §4.6 steps 1-5).

    Curvature of Eq. (14), term by term as printed, with ``ĉ`` (clamped ``cos eθ``)
    in every denominator and ``inv_s`` (regularised ``1/sin eθ``)::

        cc = (Kd ey − Kl d sin eRT ĉ) / (Ko ĉ)
           + Kl cT d² sin eRT cos eRT inv_s / (Ko ĉ)  # d²Kl sin eRT cos eRT/(rcT Ko sin eθ cos eθ)
           + Kθ sin eθ / ĉ                           # Kθ tan eθ
           + KRT sin² eRT inv_s / ĉ                  # KRT sin² eRT/(sin eθ cos eθ)

    Eq. (13): ``c_ideal = cT/ĉ + cc``, ``γ_raw = arctan(lb c_ideal)``, ``γ = clip(γ_raw)``.

    Eq. (12): ``v_raw = vT cos eθ + Kx X`` with
    ``X = Kd ex + Kl d sin eRT sin eθ + Ko sin eθ · c`` (true ``cos eθ`` and
    ``sin eθ`` here), where ``c`` is selected by ``params.curvature_in_v``
    (SPEC §4.4): the applied curvature ``tan(γ)/lb`` (``CURVATURE_APPLIED``), the
    unsaturated ``c_ideal`` (``CURVATURE_IDEAL``) or ``cc`` alone
    (``CURVATURE_CC_ONLY``, the literal reading).  Finally ``v = clip(v_raw)``.

    Parameters
    ----------
    x, y, theta : float
        Vehicle pose [m, m, rad].
    x_t, y_t, theta_t : float
        Target pose [m, m, rad].
    v_t : float
        Target speed ``vT ≥ 0`` [m/s].
    c_t : float
        Signed target curvature ``cT = 1/rcT`` [1/m] (0 for straight or static targets).
    params : ControlParams
        Gains and safeguards.
    limits : VehicleLimits
        Wheelbase and actuator bounds.

    Returns
    -------
    tuple of float
        ``(v, γ, v_raw, γ_raw)``: the bounded commands and the unbounded ones.

    Raises
    ------
    ValueError
        If ``params.curvature_in_v`` is not one of the three codes.
    """
    kd = float(params.kd)
    kl = float(params.kl)
    ko = float(params.ko)
    kx = float(params.kx)
    krt = float(params.krt)
    ktheta = float(params.ktheta)
    lb = float(limits.wheelbase)

    # Step 1: errors, Eqs. (2)-(5).
    ex, ey, e_theta, d, sin_ert, cos_ert = errors(x, y, theta, x_t, y_t, theta_t, float(params.xi))
    sin_e = math.sin(e_theta)
    cos_e = math.cos(e_theta)

    # Step 2: safeguards of SPEC §4.6.
    c_hat = _clamped_cos(cos_e, float(params.c_min))
    inv_s = _inverse_sin(sin_e, float(params.eps_s))

    # Step 3: Eq. (14), one term at a time.
    term_pose = (kd * ey - kl * d * sin_ert * c_hat) / (ko * c_hat)
    term_target_curvature = kl * c_t * d * d * sin_ert * cos_ert * inv_s / (ko * c_hat)
    term_heading = ktheta * sin_e / c_hat
    term_rt = krt * sin_ert * sin_ert * inv_s / c_hat
    cc = term_pose + term_target_curvature + term_heading + term_rt

    # Step 4: Eq. (13), feed-forward plus feedback, then steering saturation.
    c_ideal = c_t / c_hat + cc
    gamma_raw = math.atan(lb * c_ideal)

    # Step 5: Eq. (12) with the selected curvature.
    mode = params.curvature_in_v
    _, gamma = saturate(0.0, gamma_raw, limits)
    if mode == CURVATURE_APPLIED:
        c_in_v = math.tan(gamma) / lb
    elif mode == CURVATURE_IDEAL:
        c_in_v = c_ideal
    elif mode == CURVATURE_CC_ONLY:
        c_in_v = cc
    else:
        raise ValueError(f"unknown curvature_in_v code {mode!r}")
    big_x = kd * ex + kl * d * sin_ert * sin_e + ko * sin_e * c_in_v
    v_raw = v_t * cos_e + kx * big_x
    v, gamma = saturate(v_raw, gamma_raw, limits)
    return v, gamma, v_raw, gamma_raw


def stop_triggered(d: float, delta: float, rule: StopRule) -> bool:
    """Decide whether the stop rule for a static target fires (SPEC §4.5 item 4).

    Parameters
    ----------
    d : float
        Distance to the target [m].
    delta : float
        Along-heading distance ``δ = d cos eRT`` [m]; ``δ < 0`` means the target
        has been passed.
    rule : StopRule
        The rule's switch and thresholds.

    Returns
    -------
    bool
        ``rule.enabled and (d < d_stop or (d < d_pass and δ < 0))``.

    Examples
    --------
    >>> r = StopRule(True, 0.25, 1.0)
    >>> stop_triggered(0.2, 0.2, r), stop_triggered(0.5, -0.1, r), stop_triggered(0.5, 0.1, r)
    (True, True, False)
    """
    if not rule.enabled:
        return False
    return d < float(rule.d_stop) or (d < float(rule.d_pass) and delta < 0.0)


# -------------------------------------------------------------------------- targets


def target_on_line(
    x0: float, y0: float, theta0: float, speed: float, t: float
) -> tuple[float, float, float, float, float]:
    """Give the state of a target moving at constant speed on a straight line.

    Parameters
    ----------
    x0, y0 : float
        Position at ``t = 0`` [m].
    theta0 : float
        Constant heading [rad].
    speed : float
        Constant speed ``vT`` [m/s].
    t : float
        Time [s].

    Returns
    -------
    tuple of float
        ``(xT, yT, θT, vT, cT)`` with ``cT = 0``.

    Examples
    --------
    >>> target_on_line(0.0, 0.0, 0.0, 1.0, 2.0)
    (2.0, 0.0, 0.0, 1.0, 0.0)
    """
    s = speed * t
    return x0 + s * math.cos(theta0), y0 + s * math.sin(theta0), wrap(theta0), speed, 0.0


def target_on_circle(
    cx: float, cy: float, radius: float, speed: float, phase: float, left: bool, t: float
) -> tuple[float, float, float, float, float]:
    """Give the state of a target moving at constant speed on a circle.

    The target starts at polar angle `phase` seen from the centre and runs
    counter-clockwise if `left` (heading = angle + π/2, ``cT = +1/R``), clockwise
    otherwise (heading = angle − π/2, ``cT = −1/R``).

    Parameters
    ----------
    cx, cy : float
        Centre [m].
    radius : float
        Radius ``R > 0`` [m].
    speed : float
        Constant speed ``vT`` [m/s].
    phase : float
        Polar angle of the start point [rad].
    left : bool
        Counter-clockwise (left turn) if true.
    t : float
        Time [s].

    Returns
    -------
    tuple of float
        ``(xT, yT, θT, vT, cT)``.
    """
    turn = 1.0 if left else -1.0
    angle = phase + turn * speed * t / radius
    x_t = cx + radius * math.cos(angle)
    y_t = cy + radius * math.sin(angle)
    theta_t = wrap(angle + turn * 0.5 * math.pi)
    return x_t, y_t, theta_t, speed, turn / radius


# ----------------------------------------------------------------------- closed loop


def simulate_single(
    x: float,
    y: float,
    theta: float,
    v0: float,
    target_fn: TargetFn,
    duration: float,
    dt: float,
    params: ControlParams,
    limits: VehicleLimits,
    rule: StopRule | None,
    static_target: bool,
) -> list[dict[str, float]]:
    """Simulate one vehicle chasing one target in closed loop, step by step.

    At step ``k`` (``t = k dt``): evaluate the target, the errors (2)-(5), the law
    (12)-(14); for a static target with a stop rule, latch the stop flag once
    :func:`stop_triggered` fires; post-process the speed (SPEC §4.6 step 6, no
    penalty, ψ = 1); record the pose at ``t`` with the command applied over
    ``[t, t + dt]``; then integrate Eq. (1) exactly over the step.

    Parameters
    ----------
    x, y, theta : float
        Initial pose [m, m, rad].
    v0 : float
        Initial (previous) speed for the acceleration limit [m/s].
    target_fn : TargetFn
        Time [s] -> ``(xT, yT, θT, vT, cT)``.
    duration : float
        Simulated time [s]; ``round(duration/dt)`` steps are taken.
    dt : float
        Step length [s].
    params : ControlParams
        Gains and safeguards.
    limits : VehicleLimits
        Vehicle geometry and limits.
    rule : StopRule or None
        Stop rule, used only if `static_target`.
    static_target : bool
        Whether the target is static (enables the stop rule).

    Returns
    -------
    list of dict
        One record per step with keys ``t, x, y, theta, v, gamma, ex, ey, etheta,
        d, V``.
    """
    n_steps = round(duration / dt)
    lb = float(limits.wheelbase)
    xi = float(params.xi)
    v_prev = v0
    stopped = False
    records: list[dict[str, float]] = []
    for k in range(n_steps):
        t = k * dt
        x_t, y_t, theta_t, v_t, c_t = target_fn(t)
        ex, ey, e_theta, d, sin_ert, cos_ert = errors(x, y, theta, x_t, y_t, theta_t, xi)
        v_law, gamma, _, _ = target_reaching_law(
            x, y, theta, x_t, y_t, theta_t, v_t, c_t, params, limits
        )
        if static_target and rule is not None and stop_triggered(d, d * cos_ert, rule):
            stopped = True
        v = postprocess(v_law, v_prev, 1.0, stopped, limits, dt)
        records.append(
            {
                "t": t,
                "x": x,
                "y": y,
                "theta": theta,
                "v": v,
                "gamma": gamma,
                "ex": ex,
                "ey": ey,
                "etheta": e_theta,
                "d": d,
                "V": lyapunov(d, sin_ert, e_theta, params),
            }
        )
        x, y, theta = integrate_arc(x, y, theta, v, gamma, lb, dt)
        v_prev = v
    return records
