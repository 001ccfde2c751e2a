"""Formation nodes, Eqs. (15)-(19) (SPEC §5, check C12), and the formation shapes.

The fast curvature-form kernels of :mod:`formnav.model.formation` are checked three ways:
against finite differences of node trajectories of an integrated leader (C12),
against the scalar radius-form reference :mod:`formnav.reference.formation`, and by
rigid-motion equivariance (hypothesis).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from formnav.model.formation import (
    node_beta,
    node_beta_rate,
    node_curvature,
    node_position,
    node_speed,
    virtual_targets,
)
from formnav.model.geometry import wrap_to_pi
from formnav.model.shapes import abreast, diamond, line, optimal_assignment, triangle, v_shape
from formnav.model.vehicle import integrate_arc
from formnav.reference import formation as ref
from tolerances import ORACLE, SAME_FORMULA

LB = 2.6
V_L = 0.75
F = ((-4.0, -2.0), (-4.0, 2.0))
FN = ((-6.0, 0.0), (-3.0, 0.0))
NODES = F + FN  # the four nodes of SPEC C12

#: C12 finite-difference tolerance (SPEC: "to within 1e-6").  With dt = 1e-4 the
#: central differences are accurate to O(dt²) ~ 1e-10; rounding of positions divided
#: by 2 dt (twice for the yaw rate) gives a few 1e-8 rad/s at most.
C12_TOL = 1e-6
#: Integration step of the C12 leader [s] and its duration [s].
C12_DT = 1e-4
C12_T = 3.0


def _angle_err(a: np.ndarray | float, b: np.ndarray | float) -> np.ndarray:
    return np.abs(wrap_to_pi(np.asarray(a) - np.asarray(b)))


# ------------------------------------------------------------------ C12 trajectories


def _c_varying(sign: float) -> tuple[Callable[[np.ndarray], np.ndarray], Callable[..., np.ndarray]]:
    def c(t: np.ndarray) -> np.ndarray:
        return sign * (0.08 + 0.04 * np.sin(0.3 * t))

    def c_rate(t: np.ndarray) -> np.ndarray:
        return sign * 0.04 * 0.3 * np.cos(0.3 * t)

    return c, c_rate


def _c_const(value: float) -> tuple[Callable[..., np.ndarray], Callable[..., np.ndarray]]:
    return (lambda t: np.full_like(t, value)), (lambda t: np.zeros_like(t))


#: Leader curvature laws c(t), ċ(t): the SPEC's time-varying one, mirrored (right
#: turns), constant left / right, and straight.
CASES = {
    "varying-left": _c_varying(1.0),
    "varying-right": _c_varying(-1.0),
    "const-left": _c_const(0.1),
    "const-right": _c_const(-0.1),
    "straight": _c_const(0.0),
}


class Trajectories:
    """Integrated leaders of every case (columns) and their sample times."""

    def __init__(self) -> None:
        names = list(CASES)
        steps = round(C12_T / C12_DT)
        t = np.arange(steps + 1) * C12_DT
        # curvature held over [t_k, t_k + dt]: sampled at the midpoint, so that the
        # central differences at t_k see c(t_k) to O(dt²)
        c_mid = np.stack([CASES[n][0](t[:-1] + 0.5 * C12_DT) for n in names], axis=1)
        gamma = np.arctan(LB * c_mid)
        x = np.empty((steps + 1, len(names)))
        y, theta = np.empty_like(x), np.empty_like(x)
        x[0], y[0], theta[0] = 1.5, -2.0, 0.3
        for k in range(steps):
            x[k + 1], y[k + 1], theta[k + 1] = integrate_arc(
                x[k], y[k], theta[k], V_L, gamma[k], LB, C12_DT
            )
        self.names = names
        self.t, self.x, self.y, self.theta = t, x, y, theta

    def column(self, name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        j = self.names.index(name)
        return self.x[:, j], self.y[:, j], self.theta[:, j]


@pytest.fixture(scope="module")
def traj() -> Trajectories:
    return Trajectories()


def _finite_differences(
    xn: np.ndarray, yn: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Speed and heading at samples 1..K-1, yaw rate at samples 2..K-2 (central)."""
    vx = (xn[2:] - xn[:-2]) / (2.0 * C12_DT)
    vy = (yn[2:] - yn[:-2]) / (2.0 * C12_DT)
    heading = np.unwrap(np.arctan2(vy, vx))
    yaw_rate = (heading[2:] - heading[:-2]) / (2.0 * C12_DT)
    return np.hypot(vx, vy), heading, yaw_rate


@pytest.mark.parametrize("case", ["varying-left", "varying-right"])
@pytest.mark.parametrize(("h", "l"), NODES)
def test_c12_node_trajectory_matches_eqs_17_to_19(
    traj: Trajectories, case: str, h: float, l: float
) -> None:
    c_of_t, c_rate_of_t = CASES[case]
    x, y, theta = traj.column(case)
    xn, yn = node_position(x, y, theta, h, l)
    speed, heading, yaw_rate = _finite_differences(xn, yn)
    t = traj.t
    c, c_rate = c_of_t(t), c_rate_of_t(t)
    inner = slice(1, -1)  # samples where speed and heading exist
    core = slice(2, -2)  # samples where the yaw rate exists
    # (17)
    v_expected = node_speed(V_L, h, l, c[inner])
    np.testing.assert_allclose(speed, v_expected, rtol=0, atol=C12_TOL)
    # heading θL + β, Eq. (16)
    beta = node_beta(h, l, c[inner])
    assert _angle_err(heading, theta[inner] + beta).max() < C12_TOL
    # (18)-(19): ωT = ωL + β̇, and cT · vT is the same thing
    omega_t = V_L * c[core] + node_beta_rate(h, l, c[core], c_rate[core])
    np.testing.assert_allclose(yaw_rate, omega_t, rtol=0, atol=C12_TOL)
    c_t = node_curvature(V_L, h, l, c[core], c_rate[core])
    np.testing.assert_allclose(yaw_rate, c_t * node_speed(V_L, h, l, c[core]), rtol=0, atol=C12_TOL)
    # β̇ of Eq. (19) is the time derivative of β(cL(t)) of Eq. (16), and not negligible
    beta_all = node_beta(h, l, c)
    beta_fd = (beta_all[2:] - beta_all[:-2]) / (2.0 * C12_DT)
    np.testing.assert_allclose(
        beta_fd, node_beta_rate(h, l, c[inner], c_rate[inner]), rtol=0, atol=C12_TOL
    )
    assert np.abs(node_beta_rate(h, l, c, c_rate)).min() > 1e-2
    # the time-varying case actually varies the node curvature
    assert np.ptp(c_t) > 1e-4


@pytest.mark.parametrize("case", ["const-left", "const-right"])
@pytest.mark.parametrize(("h", "l"), NODES)
def test_c12_constant_curvature_node_turns_about_leader_centre(
    traj: Trajectories, case: str, h: float, l: float
) -> None:
    c_l = float(CASES[case][0](np.zeros(1))[0])
    x, y, theta = traj.column(case)
    xn, yn = node_position(x, y, theta, h, l)
    speed, _, yaw_rate = _finite_differences(xn, yn)
    omega_l = V_L * c_l
    np.testing.assert_allclose(yaw_rate, omega_l, rtol=0, atol=C12_TOL)  # ωT = ωL
    rc = 1.0 / c_l
    np.testing.assert_allclose(speed / abs(omega_l), math.hypot(rc - l, h), rtol=0, atol=C12_TOL)
    # the kernels say the same: β̇ = 0 and 1/|cT| is the distance from IccL
    assert float(node_beta_rate(h, l, c_l, 0.0)) == 0.0
    assert 1.0 / abs(float(node_curvature(V_L, h, l, c_l, 0.0))) == pytest.approx(
        math.hypot(rc - l, h), rel=SAME_FORMULA
    )
    # and the node's curvature has the sign of the turn
    assert math.copysign(1.0, float(node_curvature(V_L, h, l, c_l, 0.0))) == math.copysign(1.0, c_l)


@pytest.mark.parametrize(("h", "l"), NODES)
def test_c12_straight_leader_nodes_at_fixed_offsets(traj: Trajectories, h: float, l: float) -> None:
    x, y, theta = traj.column("straight")
    assert np.ptp(theta) <= SAME_FORMULA  # wrap_to_pi may move the last bit
    xn, yn = node_position(x, y, theta, h, l)
    # offsets in the leader frame stay (h, l)
    c, s = np.cos(theta), np.sin(theta)
    dx, dy = xn - x, yn - y
    np.testing.assert_allclose(c * dx + s * dy, h, rtol=0, atol=SAME_FORMULA * 10)
    np.testing.assert_allclose(-s * dx + c * dy, l, rtol=0, atol=SAME_FORMULA * 10)
    speed, heading, yaw_rate = _finite_differences(xn, yn)
    np.testing.assert_allclose(speed, V_L, rtol=0, atol=C12_TOL)
    assert _angle_err(heading, theta[1:-1]).max() < C12_TOL
    np.testing.assert_allclose(yaw_rate, 0.0, rtol=0, atol=C12_TOL)
    nodes = virtual_targets(x[0], y[0], theta[0], V_L, 0.0, 0.0, h, l)
    assert float(node_beta(h, l, 0.0)) == 0.0
    assert float(nodes.v) == V_L
    assert float(nodes.c) == 0.0
    assert float(_angle_err(nodes.theta, theta[0])) <= SAME_FORMULA


# ------------------------------------------------------------ singular / edge inputs


@pytest.mark.parametrize("v_l", [0.0, 1e-12, 1e-4, 9.99e-4, 1e-3, 2e-3])
@pytest.mark.parametrize("c_l", [0.0, 0.15, -0.15])
def test_stopping_leader_gives_finite_targets(v_l: float, c_l: float) -> None:
    h = np.array([n[0] for n in NODES])
    l = np.array([n[1] for n in NODES])
    nodes = virtual_targets(0.0, 0.0, 0.4, v_l, c_l, 0.05, h, l)
    for name in ("x", "y", "theta", "v", "c"):
        assert np.isfinite(getattr(nodes, name)).all(), name
    assert (np.asarray(nodes.v) >= 0.0).all()
    if v_l < 1e-3:  # SPEC §5: the β̇/vL term is dropped, cT = cL / sqrt(den)
        den = (1.0 - l * c_l) ** 2 + (h * c_l) ** 2
        np.testing.assert_allclose(nodes.c, c_l / np.sqrt(den), rtol=0, atol=SAME_FORMULA)
    for k in range(len(h)):
        expected = ref.node_target(0.0, 0.0, 0.4, v_l, c_l, 0.05, h[k], l[k])
        np.testing.assert_allclose(
            [nodes.x[k], nodes.y[k], nodes.v[k], nodes.c[k]],
            [expected[0], expected[1], expected[3], expected[4]],
            rtol=ORACLE,
            atol=ORACLE,
        )


@pytest.mark.parametrize(
    ("l", "c_l", "feasible"),
    [
        (2.0, 0.222, True),  # the paper's envelope (SPEC §5): 1 − 0.444 > 0
        (-2.0, -0.222, True),
        (2.0, -0.222, True),
        (4.0, 0.25, False),  # 1 − l cL = 0: the node sits on the line through IccL
        (-4.0, -0.25, False),
        (5.0, 0.25, False),  # beyond IccL
        (-8.0, -0.5, False),
        (3.0, 0.3, True),
    ],
)
def test_feasibility_flag_is_one_minus_l_c_positive(l: float, c_l: float, feasible: bool) -> None:
    nodes = virtual_targets(0.0, 0.0, 0.0, 1.0, c_l, 0.0, -4.0, l)
    assert bool(nodes.feasible) is feasible
    assert (1.0 - l * c_l > 0.0) is feasible


def test_paper_envelope_is_always_feasible() -> None:
    c_max = math.tan(math.radians(30.0)) / LB
    c = np.linspace(-c_max, c_max, 201)[:, None]
    h = np.array([n[0] for n in NODES])[None, :]
    l = np.array([n[1] for n in NODES])[None, :]
    assert virtual_targets(0.0, 0.0, 0.0, 0.75, c, 0.0, h, l).feasible.all()
    # SPEC §5: follower speed demand vT ≤ 1.70 vL for F at maximum curvature
    assert float(node_speed(1.0, h[:, :2], l[:, :2], c).max()) <= 1.70


# -------------------------------------------------------------- fast vs reference


def _random_inputs(
    rng: np.random.Generator, n: int, c_abs: tuple[float, float]
) -> dict[str, np.ndarray]:
    sign = rng.choice([-1.0, 1.0], n)
    v_l = rng.uniform(0.0, 2.0, n)
    v_l[: n // 10] = rng.uniform(0.0, 1e-3, n // 10)  # the stopped branch
    return {
        "x_l": rng.uniform(-50.0, 50.0, n),
        "y_l": rng.uniform(-50.0, 50.0, n),
        "theta_l": rng.uniform(-math.pi, math.pi, n),
        "v_l": v_l,
        "c_l": sign * rng.uniform(*c_abs, n),
        "c_l_rate": rng.uniform(-0.5, 0.5, n),
        "h": rng.uniform(-12.0, 4.0, n),
        "l": rng.uniform(-4.0, 4.0, n),
    }


def _compare_with_reference(inp: dict[str, np.ndarray], mask: np.ndarray | None = None) -> None:
    nodes = virtual_targets(**inp)
    n = len(inp["h"])
    idx = range(n) if mask is None else np.flatnonzero(mask)
    checked = 0
    for k in idx:
        x_t, y_t, th_t, v_t, c_t = ref.node_target(*(float(inp[name][k]) for name in inp))
        assert abs(nodes.x[k] - x_t) <= ORACLE * (1.0 + abs(x_t))
        assert abs(nodes.y[k] - y_t) <= ORACLE * (1.0 + abs(y_t))
        assert float(_angle_err(nodes.theta[k], th_t)) <= ORACLE
        assert abs(nodes.v[k] - v_t) <= ORACLE * (1.0 + abs(v_t))
        assert abs(nodes.c[k] - c_t) <= ORACLE * (1.0 + abs(c_t)), (k, nodes.c[k], c_t)
        checked += 1
    assert checked > 0


def test_fast_kernels_match_radius_form_reference_on_random_turns(
    rng: np.random.Generator,
) -> None:
    inp = _random_inputs(rng, 3000, (1e-3, 0.3))  # away from cL = 0
    feasible = 1.0 - inp["l"] * inp["c_l"] > 0.05
    assert feasible.mean() > 0.8
    _compare_with_reference(inp, feasible)


def test_fast_kernels_match_reference_for_infeasible_nodes_too(
    rng: np.random.Generator,
) -> None:
    """Beyond IccL the node moves backwards: both pick β in the far half-plane."""
    inp = _random_inputs(rng, 4000, (0.3, 1.0))
    infeasible = 1.0 - inp["l"] * inp["c_l"] < -0.05
    assert infeasible.sum() > 200
    _compare_with_reference(inp, infeasible)
    assert (np.abs(node_beta(inp["h"], inp["l"], inp["c_l"]))[infeasible] > 0.5 * math.pi).all()


@pytest.mark.parametrize("zero", [0.0, -0.0])
def test_fast_kernels_match_reference_on_straight_lines(
    rng: np.random.Generator, zero: float
) -> None:
    inp = _random_inputs(rng, 500, (0.0, 0.0))
    inp["c_l"] = np.full(500, zero)
    _compare_with_reference(inp)
    nodes = virtual_targets(**inp)
    np.testing.assert_array_equal(nodes.v, inp["v_l"])  # vT = vL exactly
    moving = inp["v_l"] >= 1e-3
    np.testing.assert_allclose(
        nodes.c[moving],
        (inp["h"] * inp["c_l_rate"] / inp["v_l"])[moving],
        rtol=SAME_FORMULA,
        atol=SAME_FORMULA,
    )


@pytest.mark.parametrize(("h", "l"), NODES)
@pytest.mark.parametrize("c_l", [0.1, -0.1, 0.222, -0.222])
def test_right_turns_mirror_left_turns(h: float, l: float, c_l: float) -> None:
    """Mirroring the leader's turn mirrors the node: (l, cL, ċL) → (−l, −cL, −ċL)."""
    a = virtual_targets(0.0, 0.0, 0.0, 0.8, c_l, 0.01, h, l)
    b = virtual_targets(0.0, 0.0, 0.0, 0.8, -c_l, -0.01, h, -l)
    assert float(b.y) == pytest.approx(-float(a.y), abs=SAME_FORMULA)
    assert float(b.theta) == pytest.approx(-float(a.theta), abs=SAME_FORMULA)
    assert float(b.v) == pytest.approx(float(a.v), rel=SAME_FORMULA)
    assert float(b.c) == pytest.approx(-float(a.c), rel=SAME_FORMULA)
    # behind a right-turning leader the node heading lags: β > 0 (and < 0 for left)
    assert math.copysign(1.0, float(node_beta(h, l, c_l))) == -math.copysign(1.0, c_l)


# ------------------------------------------------------------ SE(2) equivariance

coord = st.floats(-100.0, 100.0, allow_nan=False)
angle = st.floats(-math.pi, math.pi, allow_nan=False)


@given(
    leader=st.tuples(coord, coord, angle),
    motion=st.tuples(coord, coord, angle),
    node=st.tuples(st.floats(-10.0, 5.0), st.floats(-3.0, 3.0)),
    v_l=st.floats(0.0, 2.0),
    c_l=st.floats(-0.3, 0.3),
    c_l_rate=st.floats(-0.5, 0.5),
)
def test_node_poses_are_se2_equivariant(
    leader: tuple[float, float, float],
    motion: tuple[float, float, float],
    node: tuple[float, float],
    v_l: float,
    c_l: float,
    c_l_rate: float,
) -> None:
    x, y, th = leader
    a, b, phi = motion
    cp, sp = math.cos(phi), math.sin(phi)
    moved = (cp * x - sp * y + a, sp * x + cp * y + b, th + phi)
    h, l = node
    n0 = virtual_targets(x, y, th, v_l, c_l, c_l_rate, h, l)
    n1 = virtual_targets(*moved, v_l, c_l, c_l_rate, h, l)
    x0, y0 = float(n0.x), float(n0.y)
    scale = 1e-12 * (1.0 + abs(x) + abs(y) + abs(a) + abs(b) + abs(h) + abs(l))
    assert abs(float(n1.x) - (cp * x0 - sp * y0 + a)) <= 10 * scale
    assert abs(float(n1.y) - (sp * x0 + cp * y0 + b)) <= 10 * scale
    assert float(_angle_err(n1.theta, float(n0.theta) + phi)) <= 1e-12
    # speed, curvature and feasibility do not depend on the pose at all
    assert float(n1.v) == float(n0.v)
    assert float(n1.c) == float(n0.c)
    assert bool(n1.feasible) == bool(n0.feasible)


# ----------------------------------------------------------------------- shapes

SHAPES: dict[str, tuple[Callable[[int], np.ndarray], float]] = {
    # name: (n -> nodes, the smallest spacing used)
    "triangle": (lambda n: triangle(n, 4.0, 2.0), 2.0),
    "triangle-tight": (lambda n: triangle(n, 1.5, 3.0), 1.5),
    "v": (lambda n: v_shape(n, 2.0, 1.5), 1.5),
    "line": (lambda n: line(n, 3.0), 3.0),
    "abreast": (lambda n: abreast(n, 3.0), 3.0),
    "diamond": (lambda n: diamond(n, 3.0, 2.0), 2.0),
    "diamond-flat": (lambda n: diamond(n, 1.0, 4.0), 1.0),
}


def test_paper_f_is_triangle_2_4_2() -> None:
    np.testing.assert_array_equal(triangle(2, 4.0, 2.0), np.array(F))


@pytest.mark.parametrize("name", list(SHAPES))
def test_builtin_shapes_give_n_distinct_nodes_behind_or_beside(name: str) -> None:
    make, spacing = SHAPES[name]
    for n in range(1, 51):
        nodes = make(n)
        assert nodes.shape == (n, 2)
        assert nodes.dtype == np.float64
        assert np.isfinite(nodes).all()
        assert (nodes[:, 0] <= 0.0).all(), f"{name}({n}) has a node ahead of the leader"
        # away from the leader and from each other, by at least the smallest spacing
        assert (np.hypot(nodes[:, 0], nodes[:, 1]) >= spacing - SAME_FORMULA).all()
        if n > 1:
            diff = nodes[:, None, :] - nodes[None, :, :]
            dist = np.hypot(diff[..., 0], diff[..., 1])[np.triu_indices(n, 1)]
            assert dist.min() >= spacing - SAME_FORMULA, f"{name}({n})"
        # the first n - 1 nodes are the nodes of the (n - 1)-shape: adding followers
        # does not move the others
        if n > 1:
            np.testing.assert_array_equal(nodes[:-1], make(n - 1))


def _brute_force_cost(positions: np.ndarray, nodes: np.ndarray) -> float:
    n = len(positions)
    return min(
        float(((positions - nodes[list(p)]) ** 2).sum()) for p in itertools.permutations(range(n))
    )


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 6])
def test_optimal_assignment_minimises_total_squared_distance(
    rng: np.random.Generator, n: int
) -> None:
    for _ in range(20):
        positions = rng.uniform(-8.0, 8.0, (n, 2))
        nodes = rng.uniform(-8.0, 8.0, (n, 2))
        perm = optimal_assignment(positions, nodes)
        assert sorted(perm.tolist()) == list(range(n))
        cost = float(((positions - nodes[perm]) ** 2).sum())
        assert cost == pytest.approx(_brute_force_cost(positions, nodes), rel=SAME_FORMULA)


def test_optimal_assignment_keeps_followers_on_their_side_for_mirrored_f() -> None:
    positions = np.array(F) + np.array([[0.3, 0.1], [-0.2, -0.1]])
    mirrored = np.array(F)[::-1].copy()
    perm = optimal_assignment(positions, mirrored)
    np.testing.assert_array_equal(mirrored[perm], np.array(F))
