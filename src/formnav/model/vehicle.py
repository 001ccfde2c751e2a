r"""Tricycle (kinematic car) model -- Eq. (1) in [P1] -- with its limits.

Symbol table (code → paper):

============= =========================================
``x, y``      rear-axle reference point [m]
``theta``     heading θ [rad]
``v``         linear speed v [m/s]
``gamma``     front-wheel steering angle γ [rad]
``wheelbase`` lb [m]
============= =========================================

Every function broadcasts over leading axes; per-vehicle arrays are ``(..., N)``.
"""

from __future__ import annotations

import numpy as np

from formnav._kern import asf, kernel, maximum, minimum, sinc, where
from formnav._typing import ArrayOrFloat, BoolArray, FloatArray
from formnav.model.geometry import wrap_to_pi
from formnav.model.params import VehicleLimits


@kernel
def car_rates(
    theta: ArrayOrFloat, v: ArrayOrFloat, gamma: ArrayOrFloat, wheelbase: ArrayOrFloat
) -> tuple[FloatArray, FloatArray, FloatArray]:
    r"""Tricycle state derivative at the rear-axle point -- Eq. (1) in [P1].

    .. math:: \dot x = v\cos\theta,\quad \dot y = v\sin\theta,\quad
              \dot\theta = v\tan(\gamma)/l_b

    Parameters
    ----------
    theta, v, gamma : (...) float arrays
        Heading [rad], speed [m/s], steering angle [rad].
    wheelbase : float or (...) array
        ``lb`` [m].

    Returns
    -------
    tuple of three (...) float arrays
        ``(x_dot, y_dot, theta_dot)``.

    Examples
    --------
    >>> [float(r) for r in car_rates(0.0, 1.0, 0.0, 2.6)]
    [1.0, 0.0, 0.0]
    """
    theta = asf(theta)
    return (
        asf(v * np.cos(theta)),  # xdot = v cos(theta)
        asf(v * np.sin(theta)),  # ydot = v sin(theta)
        asf(v * np.tan(gamma) / wheelbase),  # thdot = v tan(gamma) / lb
    )


@kernel
def integrate_arc(
    x: ArrayOrFloat,
    y: ArrayOrFloat,
    theta: ArrayOrFloat,
    v: ArrayOrFloat,
    gamma: ArrayOrFloat,
    wheelbase: ArrayOrFloat,
    dt: float,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    r"""Exact solution of Eq. (1) over ``dt`` with ``(v, γ)`` held constant (SPEC §3).

    With :math:`w = v\tan\gamma/l_b` and :math:`\theta^+ = \theta + w\,dt`:
    :math:`x^+ = x + (v/w)(\sin\theta^+ - \sin\theta)`,
    :math:`y^+ = y - (v/w)(\cos\theta^+ - \cos\theta)`.  It is evaluated in the
    equivalent chord form :math:`v\,dt\,\mathrm{sinc}(w\,dt/2)` along
    :math:`\theta + w\,dt/2`, exact for every ``w`` (straight lines included) and
    free of the cancellation of the first form at small ``|w|``.  The heading is
    wrapped into ``(-π, π]``.

    Parameters
    ----------
    x, y, theta : (...) float arrays
        Pose at ``t`` [m, m, rad].
    v, gamma : (...) float arrays
        Commands applied over ``[t, t + dt]`` [m/s, rad].
    wheelbase : float or (...) array
        ``lb`` [m].
    dt : float
        Step [s].

    Returns
    -------
    tuple of three (...) float arrays
        Pose at ``t + dt``.

    Examples
    --------
    >>> x, y, th = integrate_arc(0.0, 0.0, 0.0, 1.0, 0.0, 2.6, 0.5)
    >>> float(x), float(y), float(th)
    (0.5, 0.0, 0.0)
    """
    theta = asf(theta)
    w = v * np.tan(gamma) / wheelbase
    half = 0.5 * w * dt
    # Chord of the arc, v·dt·sin(half)/half, along the mid-step heading: the same exact
    # solution as (v/w)(sin θ⁺ − sin θ), without its cancellation at small |w|.
    chord = v * dt * sinc(half / np.pi)
    mid = theta + half
    x_new = x + chord * np.cos(mid)
    y_new = y + chord * np.sin(mid)
    return asf(x_new), asf(y_new), wrap_to_pi(theta + w * dt)


#: An actuator under a first-order lag (``faults.actuator``) takes its command once it is
#: this close [m/s, rad]: an exponential never reaches the command, and a speed that stays
#: a few ulps above 0 would never count as stopped (the followers' stop rule tests the
#: leader's speed for exactly 0).
ACTUATOR_SETTLE = 1e-6


@kernel
def actuator_response(
    previous: ArrayOrFloat, command: ArrayOrFloat, alpha: ArrayOrFloat, lagging: bool
) -> FloatArray:
    r"""The value an actuator reaches over one step -- the fault model ``faults.actuator``.

    First-order lag discretised exactly over ``dt``, with ``alpha = 1 − exp(−dt/τ)``:

    .. math:: u^+ = u + \alpha\,(u_c - u)

    ``lagging`` (the model on): the actuator settles on the command once
    :math:`|u_c - u^+| \le` :data:`ACTUATOR_SETTLE`, so a stop command reaches 0.
    ``lagging`` false: the same formula with ``alpha = 1``, no settling.

    Examples
    --------
    >>> float(actuator_response(1.0, 0.0, 0.5, True))
    0.5
    >>> float(actuator_response(1e-6, 0.0, 0.5, True))
    0.0
    """
    new = previous + alpha * (command - previous)
    return asf(where(lagging & (np.abs(command - new) <= ACTUATOR_SETTLE), command, new))


@kernel
def saturate(
    v_raw: ArrayOrFloat, gamma_raw: ArrayOrFloat, limits: VehicleLimits
) -> tuple[FloatArray, FloatArray]:
    """Clip a law's output to ``v ∈ [v_min, v_max]`` and ``|γ| ≤ γmax`` (constraints of Eq. (1)).

    Parameters
    ----------
    v_raw, gamma_raw : (...) float arrays
        Unconstrained speed [m/s] and steering [rad].
    limits : VehicleLimits

    Returns
    -------
    tuple of two (...) float arrays
        ``(v, gamma)`` inside the limits.

    Examples
    --------
    >>> lim = VehicleLimits(2.6, 0.1, 1.5, np.radians(30), 1.0, np.inf)
    >>> v, g = saturate(3.0, -1.0, lim)
    >>> float(v), round(float(np.degrees(g)), 6)
    (1.5, -30.0)
    """
    v = minimum(maximum(v_raw, limits.v_min), limits.v_max)
    gamma = minimum(maximum(gamma_raw, -limits.gamma_max), limits.gamma_max)
    return asf(v), asf(gamma)


@kernel
def postprocess_speed(
    v_law: ArrayOrFloat,
    v_prev: ArrayOrFloat,
    psi: ArrayOrFloat,
    stop_mask: BoolArray | bool,
    limits: VehicleLimits,
    dt: float,
    limit_first: bool = False,
) -> FloatArray:
    """Final speed command, SPEC §4.6 step 6, in this order.

    1. multiply by the inter-vehicle penalty factor ``ψ ∈ [0, 1]`` (Eq. (23));
       this may take ``v`` below ``v_min``, down to 0;
    2. acceleration limit ``|v − v_prev| ≤ a_max·dt``;
    3. stop rule: where ``stop_mask`` is set, ``v = max(v_prev − a_max·dt, 0)``.

    Rate-limiting *before* the penalty would ratchet the speed to 0
    (SPEC §4.6 warning), hence this order.  ``limit_first`` (``penalty.order:
    limit_first``, an option) swaps steps 1 and 2: ψ then acts at once, so the
    spacing it guards holds, but the applied speed may drop faster than ``a_max``.

    Parameters
    ----------
    v_law : (...) float array
        Saturated speed of the control law [m/s].
    v_prev : (...) float array
        Speed applied over the previous step [m/s].
    psi : (...) float array
        Penalty factor.
    stop_mask : (...) bool array
        Vehicles whose stop rule is active.
    limits : VehicleLimits
    dt : float
        Step [s].
    limit_first : bool
        The acceleration limit on ``v_law``, then the penalty factor.

    Returns
    -------
    (...) float array
        Speed applied over ``[t, t + dt]`` [m/s]; ``≥ 0`` unless the vehicle was
        reversing (``safety.deadlock: back_off``), which this slows by at most ``a_max·dt``.

    Examples
    --------
    >>> lim = VehicleLimits(2.6, 0.1, 1.5, np.radians(30), 1.0, np.inf)
    >>> float(postprocess_speed(1.5, 0.0, 1.0, False, lim, 0.01))
    0.01
    >>> float(postprocess_speed(1.0, 0.005, 1.0, True, lim, 0.01))
    0.0
    >>> float(postprocess_speed(1.0, 1.0, 0.0, False, lim, 0.01, True))  # ψ at once
    0.0
    """
    dv = limits.a_max * dt
    if limit_first:
        v = minimum(maximum(v_law, v_prev - dv), v_prev + dv) * psi
    else:
        v = minimum(maximum(v_law * psi, v_prev - dv), v_prev + dv)
    return asf(where(stop_mask, brake_to_stop(v_prev, dv), v))


@kernel
def brake_to_stop(v_prev: ArrayOrFloat, dv: ArrayOrFloat) -> FloatArray:
    """The speed one step nearer to 0, by at most ``dv = a_max·dt`` (from either side).

    A vehicle reversing (``safety.deadlock: back_off``) stops as one driving forward does.

    Examples
    --------
    >>> [float(brake_to_stop(v, 0.01)) for v in (0.5, 0.005, -0.3)]
    [0.49, 0.0, -0.29]
    """
    return asf(where(v_prev >= 0.0, maximum(v_prev - dv, 0.0), minimum(v_prev + dv, 0.0)))


@kernel
def rate_limit_steering(
    gamma: ArrayOrFloat, gamma_prev: ArrayOrFloat, limits: VehicleLimits, dt: float
) -> FloatArray:
    """Steering after the rate bound ``|γ − γ_prev| ≤ γ̇max·dt`` (``vehicle.gamma_rate_max``).

    An actuator slews at a finite rate; ``γ̇max = inf`` returns ``gamma`` unchanged.

    Examples
    --------
    >>> lim = VehicleLimits(2.6, 0.1, 1.5, np.radians(30), 1.0, 1.0)
    >>> float(rate_limit_steering(0.5, 0.0, lim, 0.01))
    0.01
    """
    step = limits.gamma_rate * dt
    return asf(minimum(maximum(gamma, gamma_prev - step), gamma_prev + step))
