r"""Reference (slow, scalar) formation block: nodes, SFR and the inter-vehicle penalty.

Written from the paper's equations and SPEC §5, §7.2 and §7.3, one node or one
vehicle pair at a time, with plain Python floats and the :mod:`math` module only.
It deliberately uses the paper's **radius** form where the leader turns
(``rcL = 1/cL``), not the curvature form of the vectorised kernels, so that the
two agree only if the algebra of SPEC §5 is right.  On a straight line
(``cL == 0``) the radius is infinite and the straight-line limits are used.

Symbols (code → paper): ``h, l`` → ``h_i, l_i`` (ahead, to the left of the
leader); ``c_l`` → ``cL``; ``c_l_rate`` → ``ċL``; ``k_r`` → ``kr``;
``r_int, r_ext`` → ``R_int,i, R_ext``.
"""

from __future__ import annotations

import math

__all__ = ["node_target", "penalty", "penalty_factor", "sfr_h", "wrap"]

#: Leader speed below which the node curvature drops the ``β̇/vL`` term [m/s] (SPEC §5).
V_LEADER_STOPPED = 1e-3


def wrap(a: float) -> float:
    """Wrap an angle into (−π, π] (SPEC §2).

    Parameters
    ----------
    a : float
        Angle [rad].

    Returns
    -------
    float
        The angle congruent to `a` modulo 2π in (−π, π].

    Examples
    --------
    >>> wrap(-math.pi) == math.pi
    True
    """
    r = math.remainder(a, 2.0 * math.pi)
    if r <= -math.pi:
        r += 2.0 * math.pi
    return r


def _beta_radius(h: float, l: float, rc: float) -> float:
    """Node heading offset β from the radius form of Eq. (16), ``β = atan(h/(rcL − l))``.

    Branch: the node moves with the leader frame, so its velocity in that frame
    is ``vL (1 − l cL, h cL) = vL cL (rcL − l, h)``.  β is the direction of that
    vector.  When the node is feasible (``1 − l cL > 0``, SPEC §5), ``rcL − l`` has
    the sign of ``cL`` for left *and* right turns, so ``h/(rcL − l)`` equals
    ``(h cL)/(1 − l cL)`` with a positive denominator and the principal branch of
    ``atan`` (in (−π/2, π/2)) is the right one.  For an infeasible node
    (``1 − l cL < 0``) the node moves backwards and β lies outside (−π/2, π/2): we
    add ``π`` with the sign of ``h cL`` (the side the velocity points to).  On the
    boundary ``rcL = l`` the node moves sideways, ``β = ±π/2`` with the sign of
    ``h cL`` (0 if ``h = 0``: the node sits on the centre of curvature).
    """
    c_l = 1.0 / rc
    den = rc - l
    side = h * c_l  # sign of the lateral component of the node velocity
    if den == 0.0:
        return 0.0 if h == 0.0 else math.copysign(0.5 * math.pi, side)
    beta = math.atan(h / den)
    if den * c_l < 0.0:  # 1 − l cL < 0: the node lies beyond the centre of curvature
        beta += math.copysign(math.pi, side) if side != 0.0 else math.pi
    return beta


def node_target(
    x_l: float,
    y_l: float,
    theta_l: float,
    v_l: float,
    c_l: float,
    c_l_rate: float,
    h: float,
    l: float,
) -> tuple[float, float, float, float, float]:
    r"""Virtual target of the node ``(h, l)`` of a leader -- Eqs. (15)-(19) in [P1].

    Position, Eq. (15):
    ``xT = xL + h cos θL − l sin θL``, ``yT = yL + h sin θL + l cos θL``.

    Turning leader (``cL ≠ 0``), radius form with ``rcL = 1/cL`` and ``ωL = vL cL``:

    * (16) ``β = atan(h/(rcL − l))`` (branch: see ``_beta_radius``), ``θT = θL + β``;
    * (17) ``vT = sqrt((vL − l ωL)² + (h ωL)²)``;
    * (19) ``β̇ = −h ṙcL/((rcL − l)² + h²)`` with ``ṙcL = −ċL/cL²``;
    * (18) ``ωT = ωL + β̇``, and ``cT = ωT/vT``.

    Straight leader (``cL == 0``, the limit ``rcL → ∞``): ``β = 0``, ``vT = vL``,
    ``β̇ = h ċL``, ``ωT = β̇`` and ``cT = h ċL/vL``.

    Stopped leader (``vL < 10⁻³`` m/s, SPEC §5): ``cT`` keeps only the geometric
    part, the curvature of the circle about the leader's centre of curvature,
    ``cT = sign(cL)/sqrt((rcL − l)² + h²)`` (0 on a straight line).

    Parameters
    ----------
    x_l, y_l, theta_l : float
        Leader pose [m, m, rad].
    v_l : float
        Leader (final) speed ``vL ≥ 0`` [m/s].
    c_l : float
        Leader curvature ``cL`` [1/m].
    c_l_rate : float
        ``ċL`` [1/(m s)].
    h, l : float
        Formation coordinates of the node [m].

    Returns
    -------
    tuple of float
        ``(xT, yT, θT, vT, cT)``, ``θT`` wrapped into (−π, π].

    Examples
    --------
    Constant curvature: the node turns about the leader's centre (SPEC §5 remark).

    >>> _, _, _, v, c = node_target(0.0, 0.0, 0.0, 1.0, 0.1, 0.0, -4.0, 2.0)
    >>> round(1.0 / c, 9) == round(math.hypot(10.0 - 2.0, -4.0), 9)
    True
    >>> node_target(0.0, 0.0, 0.0, 1.0, 0.0, 0.0, -4.0, 2.0)[:4]
    (-4.0, 2.0, 0.0, 1.0)
    """
    cos_l, sin_l = math.cos(theta_l), math.sin(theta_l)
    x_t = x_l + h * cos_l - l * sin_l
    y_t = y_l + h * sin_l + l * cos_l
    if c_l == 0.0:
        beta = 0.0
        v_t = v_l
        beta_rate = h * c_l_rate
        omega_t = beta_rate  # ωL = 0
        c_t = omega_t / v_l if v_l >= V_LEADER_STOPPED else 0.0
        return x_t, y_t, wrap(theta_l + beta), v_t, c_t
    rc = 1.0 / c_l
    omega_l = v_l * c_l
    beta = _beta_radius(h, l, rc)
    v_t = math.sqrt((v_l - l * omega_l) ** 2 + (h * omega_l) ** 2)
    rc_rate = -c_l_rate / (c_l * c_l)
    dist_sq = (rc - l) ** 2 + h * h  # squared distance from the leader's centre of curvature
    beta_rate = -h * rc_rate / dist_sq
    omega_t = omega_l + beta_rate
    stopped = v_l < V_LEADER_STOPPED
    c_t = math.copysign(1.0, c_l) / math.sqrt(dist_sq) if stopped else omega_t / v_t
    return x_t, y_t, wrap(theta_l + beta), v_t, c_t


def sfr_h(h_new: float, e_h: float, k_r: float, elapsed: float) -> tuple[float, float]:
    r"""Longitudinal node coordinate during a reconfiguration -- Eqs. (20)-(21) in [P1].

    With ``e_h = h^n − h^f`` (new minus former coordinate at the switch time
    ``t_r``) and ``elapsed = t − t_r``:

    * ``e_h < 0`` (the new node lies behind): ``h = h^n − e_h e^{−kr (t − t_r)}`` and
      ``ḣ = kr e_h e^{−kr (t − t_r)}``, so ``h(t_r) = h^f`` (continuous);
    * ``e_h ≥ 0``: ``h = h^n`` at once and ``ḣ = 0``.

    Negative ``elapsed`` (before the switch) is treated as 0.

    Parameters
    ----------
    h_new : float
        ``h^n_i`` [m].
    e_h : float
        ``e_hi`` of Eq. (20) [m].
    k_r : float
        SFR rate ``kr`` [1/s].
    elapsed : float
        ``t − t_r`` [s].

    Returns
    -------
    tuple of float
        ``(h, ḣ)`` [m, m/s].

    Examples
    --------
    >>> sfr_h(-6.0, -2.0, 0.2, 0.0)
    (-4.0, -0.4)
    >>> sfr_h(-3.0, 1.0, 0.2, 5.0)
    (-3.0, 0.0)
    """
    if e_h < 0.0:
        decay = math.exp(-k_r * max(elapsed, 0.0))
        return h_new - e_h * decay, k_r * e_h * decay
    return h_new, 0.0


def penalty_factor(d: float, r_int: float, r_ext: float) -> float:
    r"""Penalty of vehicle i with respect to vehicle j -- Eq. (22) in [P1].

    ``ψ = 1`` if ``d ≥ R_ext``; ``ψ = (d − R_int)/(R_ext − R_int)`` if
    ``R_int < d < R_ext``; ``ψ = 0`` if ``d ≤ R_int``, with vehicle i's own
    ``R_int`` (SPEC §7.3).

    Parameters
    ----------
    d : float
        Distance ``d_ij`` between the reference points [m].
    r_int : float
        ``R_int,i`` [m].
    r_ext : float
        ``R_ext > R_int,i`` [m].

    Returns
    -------
    float
        ``ψ_i^j ∈ [0, 1]``.

    Examples
    --------
    >>> [penalty_factor(d, 2.0, 2.7) for d in (1.0, 2.0, 2.7, 3.0)]
    [0.0, 0.0, 1.0, 1.0]
    """
    if d >= r_ext:
        return 1.0
    if d <= r_int:
        return 0.0
    return (d - r_int) / (r_ext - r_int)


def penalty(
    positions: list[tuple[float, float, float]],
    r_int: list[float],
    r_ext: float,
    combine: str = "min",
    scope: str = "all",
) -> list[float]:
    r"""Penalty factor of every vehicle -- Eq. (23) in [P1], by a plain double loop.

    ``ψ_i = min_{j≠i} ψ_i^j`` (``combine="min"``, the default) or the product
    ``∏_{j≠i} ψ_i^j`` (``combine="product"``).  With ``scope="front"`` only the
    vehicles ahead of i count: ``(p_j − p_i)·(cos θ_i, sin θ_i) > 0``.  O(N²).

    Parameters
    ----------
    positions : list of (x, y, θ)
        Poses of the N vehicles [m, m, rad].
    r_int : list of float
        ``R_int,i`` of each vehicle [m].
    r_ext : float
        ``R_ext`` [m].
    combine : {"min", "product"}
    scope : {"all", "front"}

    Returns
    -------
    list of float
        ``ψ_i`` of each vehicle (1 for a lone vehicle).

    Examples
    --------
    Two vehicles 2.1 m apart with R_int 2.2 and 2.0 (SPEC C14): only the first stops.

    >>> [round(p, 6) for p in penalty([(0.0, 0.0, 0.0), (2.1, 0.0, 0.0)], [2.2, 2.0], 2.7)]
    [0.0, 0.142857]
    """
    if combine not in ("min", "product"):
        raise ValueError(f"combine must be 'min' or 'product', not {combine!r}")
    if scope not in ("all", "front"):
        raise ValueError(f"scope must be 'all' or 'front', not {scope!r}")
    out = []
    for i, (x_i, y_i, theta_i) in enumerate(positions):
        psi = 1.0
        for j, (x_j, y_j, _) in enumerate(positions):
            if j == i:
                continue
            dx, dy = x_j - x_i, y_j - y_i
            if scope == "front" and dx * math.cos(theta_i) + dy * math.sin(theta_i) <= 0.0:
                continue
            f = penalty_factor(math.hypot(dx, dy), r_int[i], r_ext)
            psi = min(psi, f) if combine == "min" else psi * f
        out.append(psi)
    return out
