r"""Leader-follower virtual targets and formation shapes -- Eqs. (15)-(21) in [P1].

A formation is a list of nodes ``(h_i, l_i)`` in the leader frame: ``h`` ahead
of the leader, ``l`` to its left (SPEC §2).  Each follower tracks the virtual
target attached to its node (Eqs. (15)-(19), curvature form of SPEC §5), and a
switch between shapes moves the nodes smoothly (SFR, Eqs. (20)-(21), SPEC §7.2).

Symbol table (code → paper):

=============  ===========================================
``h, l``       ``h_i, l_i`` formation coordinates [m]
``c_l``        leader curvature ``cL = tan(γL)/lb``
``c_l_rate``   ``ċL`` [1/(m s)]
``beta``       ``β_i``, Eq. (16)
``beta_rate``  ``β̇_i``, Eq. (19)
``k_r``        SFR rate ``kr`` [1/s], Eq. (21)
=============  ===========================================

All kernels broadcast over leading axes ``(..., N)``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from formnav._kern import arctan2, asf, kernel, maximum, where
from formnav._typing import ArrayOrFloat, BoolArray, FloatArray
from formnav.model.geometry import norm, wrap_to_pi

#: Leader speed below which node curvature drops the ``β̇/vL`` term [m/s] (SPEC §5).
V_LEADER_STOPPED = 1e-3


class NodeState(NamedTuple):
    """Virtual target of each follower: pose, speed ``vT``, curvature ``cT``, feasibility."""

    x: FloatArray
    y: FloatArray
    theta: FloatArray
    v: FloatArray
    c: FloatArray
    feasible: BoolArray


@kernel
def node_position(
    x_l: ArrayOrFloat, y_l: ArrayOrFloat, theta_l: ArrayOrFloat, h: ArrayOrFloat, l: ArrayOrFloat
) -> tuple[FloatArray, FloatArray]:
    r"""Node position in the world frame -- Eq. (15) in [P1].

    .. math:: x_{Ti} = x_L + h_i\cos\theta_L - l_i\sin\theta_L,\quad
              y_{Ti} = y_L + h_i\sin\theta_L + l_i\cos\theta_L

    Examples
    --------
    >>> [round(float(v), 12) for v in node_position(0.0, 0.0, np.pi / 2, -4.0, 2.0)]
    [-2.0, -4.0]
    """
    c, s = np.cos(theta_l), np.sin(theta_l)
    return asf(x_l + h * c - l * s), asf(y_l + h * s + l * c)


@kernel
def node_beta(h: ArrayOrFloat, l: ArrayOrFloat, c_l: ArrayOrFloat) -> FloatArray:
    r"""Heading offset of a node -- Eq. (16), curvature form: ``β = atan2(h cL, 1 − l cL)``.

    Finite on straight lines (``cL = 0`` gives ``β = 0``) and correct for right turns.

    Examples
    --------
    >>> abs(float(node_beta(-4.0, 2.0, 0.0)))
    0.0
    """
    return asf(arctan2(h * c_l, 1.0 - l * c_l))


@kernel
def node_speed(
    v_l: ArrayOrFloat, h: ArrayOrFloat, l: ArrayOrFloat, c_l: ArrayOrFloat
) -> FloatArray:
    r"""Node speed -- Eq. (17): :math:`v_{Ti} = v_L\sqrt{(1 - l_i c_L)^2 + (h_i c_L)^2}`.

    Examples
    --------
    >>> float(node_speed(1.0, -4.0, -2.0, 0.0))
    1.0
    """
    return asf(v_l * norm(1.0 - l * c_l, h * c_l))


@kernel
def node_speed_sfr(
    v_l: ArrayOrFloat, h: ArrayOrFloat, l: ArrayOrFloat, c_l: ArrayOrFloat, h_dot: ArrayOrFloat
) -> FloatArray:
    r"""Node speed with the SFR drift ``ḣ_i`` (option ``formation.sfr.h_dot_in_speed``).

    .. math:: v_{Ti} = \sqrt{(v_L(1 - l_i c_L) + \dot h_i)^2 + (v_L h_i c_L)^2}

    Eq. (17) with the node's own longitudinal motion during a reconfiguration
    (Eq. (20)) added along the leader's heading (SPEC §10.5).

    Examples
    --------
    >>> float(node_speed_sfr(1.0, -4.0, -2.0, 0.0, 0.5))
    1.5
    """
    return asf(norm(v_l * (1.0 - l * c_l) + h_dot, v_l * h * c_l))


@kernel
def node_beta_rate(
    h: ArrayOrFloat, l: ArrayOrFloat, c_l: ArrayOrFloat, c_l_rate: ArrayOrFloat
) -> FloatArray:
    r"""Rate of the node heading offset -- Eq. (19), curvature form.

    .. math:: \dot\beta_i = \frac{h_i\,\dot c_L}{(1 - l_i c_L)^2 + (h_i c_L)^2}
    """
    den = (1.0 - l * c_l) ** 2 + (h * c_l) ** 2
    return asf(h * c_l_rate / den)


@kernel
def node_curvature(
    v_l: ArrayOrFloat,
    h: ArrayOrFloat,
    l: ArrayOrFloat,
    c_l: ArrayOrFloat,
    c_l_rate: ArrayOrFloat,
) -> FloatArray:
    r"""Node curvature ``cT = ωT / vT`` -- Eqs. (18)-(19) in [P1] (SPEC §5).

    .. math:: c_{Ti} = \frac{c_L + \dot\beta_i / v_L}{\sqrt{(1 - l_i c_L)^2 + (h_i c_L)^2}}

    For ``vL < 10⁻³ m/s`` (leader stopping) the ``β̇/vL`` term is dropped.

    Examples
    --------
    With constant leader curvature the node turns about the same centre (SPEC C12):

    >>> c = float(node_curvature(1.0, -4.0, 2.0, 0.1, 0.0))
    >>> round(1 / c, 9) == round(float(np.hypot(10 - 2.0, -4.0)), 9)
    True
    """
    den = (1.0 - l * c_l) ** 2 + (h * c_l) ** 2
    moving = np.abs(v_l) >= V_LEADER_STOPPED
    v_safe = where(moving, v_l, 1.0)
    beta_rate_over_v = moving * node_beta_rate(h, l, c_l, c_l_rate) / v_safe
    return asf((c_l + beta_rate_over_v) / np.sqrt(den))


@kernel
def virtual_targets(
    x_l: ArrayOrFloat,
    y_l: ArrayOrFloat,
    theta_l: ArrayOrFloat,
    v_l: ArrayOrFloat,
    c_l: ArrayOrFloat,
    c_l_rate: ArrayOrFloat,
    h: ArrayOrFloat,
    l: ArrayOrFloat,
) -> NodeState:
    r"""Virtual dynamic target of each node -- Eqs. (15)-(19) in [P1].

    Pose ``(x_Ti, y_Ti, θL + β_i)``, speed ``v_Ti`` and curvature ``c_Ti`` of the
    nodes ``(h, l)`` (shape ``(..., N)``) of a leader with pose, final speed
    ``v_l``, curvature ``c_l`` and curvature rate ``c_l_rate`` (shape ``(..., 1)``
    or broadcastable).  ``feasible`` is ``1 − l cL > 0`` (a node must not lie
    beyond the leader's centre of curvature).
    """
    x, y = node_position(x_l, y_l, theta_l, h, l)
    theta = asf(theta_l + node_beta(h, l, c_l))
    theta = wrap_to_pi(theta)
    return NodeState(
        x=x,
        y=y,
        theta=theta,
        v=node_speed(v_l, h, l, c_l),
        c=node_curvature(v_l, h, l, c_l, c_l_rate),
        feasible=(1.0 - l * c_l) > 0.0,  # type: ignore[arg-type]
    )


@kernel
def sfr_longitudinal(
    h_new: ArrayOrFloat, e_h: ArrayOrFloat, k_r: ArrayOrFloat, elapsed: ArrayOrFloat
) -> tuple[FloatArray, FloatArray]:
    r"""Longitudinal node coordinate during a reconfiguration -- Eqs. (20)-(21) in [P1].

    With ``e_h = h_new − h_former`` at the switch time ``t_r`` and
    ``elapsed = t − t_r``:

    .. math::
        h_i(t) = h^n_i - e_{h_i} e^{-k_r (t - t_r)},\quad
        \dot h_i = k_r e_{h_i} e^{-k_r (t - t_r)}\qquad (e_{h_i} < 0)

    and ``h_i = h^n_i`` at once when ``e_h ≥ 0`` (the new node lies ahead of the
    vehicle, which then catches up).  The lateral coordinate switches as a step
    (SPEC §7.2) and is not handled here.

    Returns
    -------
    tuple of (...) float arrays
        ``(h, h_dot)``.

    Examples
    --------
    >>> h, hd = sfr_longitudinal(-6.0, -2.0, 0.2, 0.0)
    >>> float(h), float(hd)
    (-4.0, -0.4)
    >>> [float(v) for v in sfr_longitudinal(-3.0, 1.0, 0.2, 0.0)]
    [-3.0, 0.0]
    """
    backwards = asf(e_h) < 0.0
    decay = np.exp(-k_r * maximum(elapsed, 0.0))
    h = where(backwards, h_new - e_h * decay, h_new)
    h_dot = where(backwards, k_r * e_h * decay, 0.0)
    return asf(h), asf(h_dot)


@kernel
def sfr_lateral(
    l_new: ArrayOrFloat, e_l: ArrayOrFloat, k_r: ArrayOrFloat, elapsed: ArrayOrFloat
) -> tuple[FloatArray, FloatArray]:
    r"""Lateral node coordinate with a smoothed switch -- an extension of Eq. (21), not [P1].

    In the paper (and by default) the lateral coordinate steps to ``l^n`` at a switch,
    which makes a follower's steering jump.  With ``formation.sfr.smooth_l`` it
    follows the same exponential as a longitudinal coordinate that moves back, in both
    directions: with ``e_l = l^n − l(t_r)``,

    .. math::
        l_i(t) = l^n_i - e_{l_i} e^{-k_r (t - t_r)},\quad
        \dot l_i = k_r e_{l_i} e^{-k_r (t - t_r)},

    so ``l`` is continuous at ``t_r``.  ``e_l = 0`` (the option off) gives the step.

    Returns
    -------
    tuple of (...) float arrays
        ``(l, l_dot)``.

    Examples
    --------
    >>> [float(v) for v in sfr_lateral(0.0, 2.0, 0.2, 0.0)]
    [-2.0, 0.4]
    >>> [float(v) for v in sfr_lateral(0.0, 0.0, 0.2, 0.0)]
    [0.0, 0.0]
    """
    decay = np.exp(-k_r * maximum(elapsed, 0.0))
    return asf(l_new - e_l * decay), asf(k_r * e_l * decay)
