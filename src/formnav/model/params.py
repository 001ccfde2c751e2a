"""Numeric parameter bundles handed to the kernels.

These are plain :class:`typing.NamedTuple` records of floats (or arrays that
broadcast against ``(B, N)``), built from the validated scenario by
:mod:`formnav.config`.  They carry **no defaults**: every default lives in the
scenario schema (:mod:`formnav.config`), the only home of defaults.  Named
tuples are used because they are immutable, cheap, and can be passed into
compiled (numba) kernels unchanged.
"""

from __future__ import annotations

from typing import NamedTuple

from formnav._typing import ArrayOrFloat

#: Codes of ``ControlParams.curvature_in_v`` (SPEC §10 item 1).
CURVATURE_APPLIED = 0
CURVATURE_IDEAL = 1
CURVATURE_CC_ONLY = 2
CURVATURE_CODES = {
    "applied": CURVATURE_APPLIED,
    "ideal": CURVATURE_IDEAL,
    "cc_only": CURVATURE_CC_ONLY,
}


class VehicleLimits(NamedTuple):
    """Tricycle geometry and actuation limits -- Eq. (1) and its constraints.

    Attributes
    ----------
    wheelbase : float [m]
        ``lb``.
    v_min, v_max : float [m/s]
        Speed range of the control law (forward only).
    gamma_max : float [rad]
        Steering bound ``|γ| ≤ γmax``.
    a_max : float [m/s²]
        Acceleration bound ``|v̇| ≤ amax``.
    gamma_rate : float [rad/s]
        Steering-rate bound ``|γ̇| ≤ γ̇max`` (``inf``: none).
    """

    wheelbase: ArrayOrFloat
    v_min: ArrayOrFloat
    v_max: ArrayOrFloat
    gamma_max: ArrayOrFloat
    a_max: ArrayOrFloat
    gamma_rate: ArrayOrFloat


class ControlParams(NamedTuple):
    """Gains and numerical safeguards of the target-reaching law, Eqs. (12)-(14).

    Attributes
    ----------
    kd, kl, ko, kx, krt, ktheta : float
        ``K = (Kd, Kl, Ko, Kx, KRT, Kθ)``.
    eps_s : float [rad]
        Regularisation of ``1/sin eθ`` (SPEC §4.6); 0 is the literal law.
    c_min : float
        Clamp of ``|cos eθ|`` away from 0 (SPEC §4.6).
    xi : float [m]
        Distance below which ``θRT := θT`` (Eq. (4)).
    curvature_in_v : int
        Which curvature enters Eq. (12): ``CURVATURE_APPLIED``, ``CURVATURE_IDEAL``
        or ``CURVATURE_CC_ONLY`` (SPEC §4.4, §10 item 1).
    """

    kd: ArrayOrFloat
    kl: ArrayOrFloat
    ko: ArrayOrFloat
    kx: ArrayOrFloat
    krt: ArrayOrFloat
    ktheta: ArrayOrFloat
    eps_s: ArrayOrFloat
    c_min: ArrayOrFloat
    xi: ArrayOrFloat
    curvature_in_v: int


class StopRule(NamedTuple):
    """Stop rule for static targets (SPEC §4.5 item 4).

    The vehicle is commanded to ``v = 0`` (decelerating at ``a_max``) once
    ``d < d_stop``, or once ``d < d_pass`` and the target lies behind it along
    the target heading (``δ < 0``).  Once triggered it stays stopped.

    Attributes
    ----------
    enabled : bool
    d_stop, d_pass : float [m]
    """

    enabled: bool
    d_stop: ArrayOrFloat
    d_pass: ArrayOrFloat


#: Codes of ``SafetyParams.deadlock``.
DEADLOCK_NONE = 0
DEADLOCK_YIELD = 1
DEADLOCK_SIDE_STEP = 2  # yield, and followers turn out of a mutual wait
DEADLOCK_BACK_OFF = 3  # side_step, and a follower held by a stopped vehicle backs off
DEADLOCK_CODES = {
    "none": DEADLOCK_NONE,
    "yield": DEADLOCK_YIELD,
    "side_step": DEADLOCK_SIDE_STEP,
    "back_off": DEADLOCK_BACK_OFF,
}

#: Codes of ``LoopParams.command_mode``: how an external command (an agent's action, a
#: safety filter's or another controller's output) enters a vehicle's law
#: (:func:`formnav.model.control.external_command`).
COMMAND_NONE = 0
COMMAND_DIRECT = 1
COMMAND_RESIDUAL = 2
COMMAND_CODES = {"none": COMMAND_NONE, "direct": COMMAND_DIRECT, "residual": COMMAND_RESIDUAL}


class SafetyParams(NamedTuple):
    """The safety options beyond the paper (scenario section ``safety``).

    Attributes
    ----------
    reverse_turn : bool
        When the law asks to reverse and the target cannot catch up, turn towards it
        (:func:`formnav.model.control.forward_steering`) instead of keeping the law's
        steering.
    braking : bool
        Cap each speed by the stopping distance left before ``R_int``
        (:func:`formnav.model.penalty.braking_cap`).
    deadlock : int
        ``DEADLOCK_NONE``; ``DEADLOCK_YIELD`` (:func:`formnav.model.penalty.fleet_ahead_into`);
        ``DEADLOCK_SIDE_STEP`` (the yield rule, and followers that form a mutual wait
        turn away from each other: :func:`formnav.model.penalty.fleet_side_steps_into`);
        or ``DEADLOCK_BACK_OFF`` (the side-step, and a follower held by a stopped vehicle
        reverses out of its way: :func:`formnav.model.penalty.fleet_back_offs_into`).
    follower_avoidance : bool
        Followers run their own limit cycle around an obstacle their path to the node
        would cross.
    drivable_cycles : bool
        Limit cycles enlarged to the vehicle's turning radius.
    follower_lookahead : float [m]
        How far ahead of its node, along the node's heading, a follower looks for
        obstacles.
    stable_side : bool
        The leader judges its side again on a perceived ellipse as it grows, with
        hysteresis (:func:`formnav.behaviour.selection.settle_side`).
    side_band : float [m]
        That hysteresis.
    back_off_speed : float [m/s]
        The reverse speed of a follower backing off (``DEADLOCK_BACK_OFF``).
    spacing_margin : float [m]
        Added to ``R_int`` and ``R_ext`` in the spacing rules (the penalty, the yield
        rule, the side-step and the braking cap), which act on estimated positions:
        ``safety.pose_margin`` standard deviations of a pair's estimated distance
        under ``faults.localization``; the run monitor keeps the true ``R_int``.
    reverse_back : bool
        ``safety.reverse: back``: a follower whose node lies just behind it (within its
        turning diameter) reverses onto it on the law's own steering, at most
        ``back_off_speed``, when nothing is behind it; otherwise as ``reverse_turn``.
    swap_nodes : bool
        Two followers trade nodes when one stands behind the other at rest on its node
        and the trade brings both nearer their nodes
        (:func:`formnav.behaviour.switching.swap_pair`).
    """

    reverse_turn: bool
    braking: bool
    deadlock: int
    follower_avoidance: bool
    drivable_cycles: bool
    follower_lookahead: float
    stable_side: bool
    side_band: float
    back_off_speed: float
    spacing_margin: float
    reverse_back: bool
    swap_nodes: bool


class FaultParams(NamedTuple):
    """Fault models of a batch (scenario section ``faults``), all off at their defaults.

    Attributes
    ----------
    localization : bool
        Each vehicle's controllers see its pose plus ``bias`` plus noise, drawn every step.
    sigma_xy, sigma_theta : float [m, rad]
        Standard deviations of the noise on x and y, and on θ.
    loc_a : float
        ``exp(−dt/τ)`` of the noise's first-order Gauss–Markov process (0: white).
    bias_x, bias_y, bias_theta : float [m, m, rad]
        Constant offsets of every pose estimate.
    link : bool
        The followers receive the leader's state over a link with delay and loss.
    delay_steps : int
        Steps between the leader's state and its arrival at the followers.
    loss : float
        Probability that a step's message is lost.
    max_age : float [s]
        Followers stop safely once their newest leader state is older than this.
    lag_v, lag_gamma : float
        ``1 − exp(−dt/τ)`` of the first-order actuator lags (1: none).
    """

    localization: bool
    sigma_xy: float
    sigma_theta: float
    loc_a: float
    bias_x: float
    bias_y: float
    bias_theta: float
    link: bool
    delay_steps: int
    loss: float
    max_age: float
    lag_v: float
    lag_gamma: float
