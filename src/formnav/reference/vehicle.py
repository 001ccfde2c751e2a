"""Reference (slow, scalar) tricycle model of Eq. (1) and its actuation post-processing.

Everything here works on one vehicle at a time, with plain Python floats and the
:mod:`math` module only.  It is written from the paper and SPEC §3 / §4.6 step 6,
independently of the vectorised kernels, so that it can serve as an oracle for them.
"""

from __future__ import annotations

import math

from formnav.model.params import VehicleLimits

__all__ = ["integrate_arc", "postprocess", "saturate", "wrap"]

#: Yaw rate [rad/s] below which a step is integrated as a straight segment (SPEC §3).
_STRAIGHT_YAW_RATE = 1e-9


def wrap(a: float) -> float:
    """Wrap an angle into the half-open interval (−π, π] (SPEC §2).

    Parameters
    ----------
    a : float
        Angle [rad], any value.

    Returns
    -------
    float
        The angle congruent to `a` modulo 2π that lies in (−π, π].

    Examples
    --------
    >>> wrap(-math.pi) == math.pi
    True
    >>> round(wrap(3.0 * math.pi / 2.0), 12) == round(-math.pi / 2.0, 12)
    True
    """
    r = math.remainder(a, 2.0 * math.pi)  # exact, lies in [−π, π]
    if r <= -math.pi:
        r += 2.0 * math.pi
    return r


def integrate_arc(
    x: float,
    y: float,
    theta: float,
    v: float,
    gamma: float,
    wheelbase: float,
    dt: float,
) -> tuple[float, float, float]:
    """Integrate the tricycle model (1) exactly over one step with (v, γ) held constant.

    Eq. (1): ``ẋ = v cos θ``, ``ẏ = v sin θ``, ``θ̇ = v tan(γ)/lb``.  With (v, γ)
    constant the yaw rate ``w = v tan(γ)/lb`` is constant and the path is a circular
    arc (SPEC §3):

    * if ``|w| > 1e-9``: ``θ⁺ = θ + w dt``, ``x⁺ = x + (v/w)(sin θ⁺ − sin θ)``,
      ``y⁺ = y − (v/w)(cos θ⁺ − cos θ)``;
    * otherwise a straight segment ``x⁺ = x + v dt cos θ``, ``y⁺ = y + v dt sin θ``.

    Parameters
    ----------
    x, y : float
        Position of the rear-axle midpoint [m].
    theta : float
        Heading θ [rad].
    v : float
        Linear speed [m/s], held over the step.
    gamma : float
        Steering angle γ [rad], held over the step (γ > 0 turns left).
    wheelbase : float
        ``lb`` [m].
    dt : float
        Step length [s].

    Returns
    -------
    tuple of float
        ``(x⁺, y⁺, θ⁺)`` with ``θ⁺`` wrapped into (−π, π].

    Examples
    --------
    >>> integrate_arc(0.0, 0.0, 0.0, 1.0, 0.0, 2.6, 0.5)
    (0.5, 0.0, 0.0)
    """
    w = v * math.tan(gamma) / wheelbase
    if abs(w) > _STRAIGHT_YAW_RATE:
        theta_next = theta + w * dt
        # (v/w)(sin θ⁺ − sin θ) = 2(v/w) sin(w dt/2) cos(θ + w dt/2): same arc, no cancellation
        chord = 2.0 * (v / w) * math.sin(0.5 * w * dt)
        x_next = x + chord * math.cos(theta + 0.5 * w * dt)
        y_next = y + chord * math.sin(theta + 0.5 * w * dt)
    else:
        theta_next = theta
        x_next = x + v * dt * math.cos(theta)
        y_next = y + v * dt * math.sin(theta)
    return x_next, y_next, wrap(theta_next)


def _clip(value: float, low: float, high: float) -> float:
    """Clip `value` into the closed interval [`low`, `high`]."""
    return min(max(value, low), high)


def saturate(v_raw: float, gamma_raw: float, limits: VehicleLimits) -> tuple[float, float]:
    """Apply the actuator bounds of Eq. (1): ``vmin ≤ v ≤ vmax`` and ``|γ| ≤ γmax``.

    Parameters
    ----------
    v_raw : float
        Unbounded speed command [m/s].
    gamma_raw : float
        Unbounded steering command [rad].
    limits : VehicleLimits
        Vehicle limits; only ``v_min``, ``v_max`` and ``gamma_max`` are used.

    Returns
    -------
    tuple of float
        ``(v, γ)`` clipped to ``[v_min, v_max]`` and ``[−γmax, γmax]``.

    Examples
    --------
    >>> lim = VehicleLimits(2.6, 0.1, 1.5, math.radians(30.0), 1.0, math.inf)
    >>> saturate(-1.0, 1.0, lim) == (0.1, math.radians(30.0))
    True
    """
    gamma_max = float(limits.gamma_max)
    v = _clip(v_raw, float(limits.v_min), float(limits.v_max))
    gamma = _clip(gamma_raw, -gamma_max, gamma_max)
    return v, gamma


def postprocess(
    v_law: float,
    v_prev: float,
    psi: float,
    stop_active: bool,
    limits: VehicleLimits,
    dt: float,
) -> float:
    """Turn the speed of the law into the applied speed (SPEC §4.6 step 6, in this order).

    1. Penalty (Eq. (23)): ``v₁ = ψ · v_law`` (may fall below ``vmin``, down to 0).
    2. Acceleration limit ``|v̇| ≤ amax`` of Eq. (1):
       ``v₂ = clip(v₁, v_prev − amax dt, v_prev + amax dt)``.
    3. Stop rule (SPEC §4.5 item 4): if active, ``v = max(v_prev − amax dt, 0)``,
       i.e. decelerate at ``amax`` down to zero, never below.

    Parameters
    ----------
    v_law : float
        Speed commanded by the control law, already clipped to [vmin, vmax] [m/s].
    v_prev : float
        Speed applied at the previous step [m/s].
    psi : float
        Penalty factor ψ ∈ [0, 1] (1 = no penalty).
    stop_active : bool
        Whether the stop rule has been triggered.
    limits : VehicleLimits
        Vehicle limits; only ``a_max`` is used.
    dt : float
        Step length [s].

    Returns
    -------
    float
        Applied speed [m/s].

    Examples
    --------
    >>> lim = VehicleLimits(2.6, 0.1, 1.5, 0.5, 1.0, math.inf)
    >>> round(postprocess(1.5, 0.0, 1.0, False, lim, 0.01), 12)
    0.01
    >>> postprocess(1.5, 0.005, 1.0, True, lim, 0.01)
    0.0
    """
    dv_max = float(limits.a_max) * dt
    v = psi * v_law
    v = _clip(v, v_prev - dv_max, v_prev + dv_max)
    if stop_active:
        v = max(v_prev - dv_max, 0.0)
    return v
