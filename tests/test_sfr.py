"""Strategy for Formation Reconfiguration, Eqs. (20)-(21) (SPEC §7.2, check C13).

The kernel :func:`formnav.model.formation.sfr_longitudinal` is compared with the scalar
reference; then the ``formation-switch`` scenario (F → Fn at 20 s, Fn → F at 60 s) is
run and its logged ``h``, ``l`` and ``shape`` are checked against Eq. (21).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import formnav
from formnav.model.formation import sfr_longitudinal
from formnav.reference import formation as ref
from formnav.results.log import RunLog
from tolerances import SAME_FORMULA

K_R = 0.2
F = np.array([[-4.0, -2.0], [-4.0, 2.0]])
FN = np.array([[-6.0, 0.0], [-3.0, 0.0]])
FM = F[::-1].copy()  # F mirrored: follower 1's node is on the left
FM_OVERRIDE = "formation.shapes.Fm={kind: explicit, nodes: [[-4.0, 2.0], [-4.0, -2.0]]}"
FOLLOWERS = slice(1, None)
T_F_FN, T_FN_F = 20.0, 60.0
DT_RUN = 0.01


# -------------------------------------------------------------------- the kernel


@given(
    h_new=st.floats(-20.0, 5.0),
    e_h=st.one_of(st.sampled_from([0.0, -0.0, -2.0, 1.0, -1.0, 2.0]), st.floats(-10.0, 10.0)),
    k_r=st.floats(0.01, 2.0),
    elapsed=st.floats(-5.0, 100.0),
)
def test_kernel_matches_reference(h_new: float, e_h: float, k_r: float, elapsed: float) -> None:
    h, h_dot = sfr_longitudinal(h_new, e_h, k_r, elapsed)
    h_ref, h_dot_ref = ref.sfr_h(h_new, e_h, k_r, elapsed)
    assert float(h) == pytest.approx(h_ref, abs=SAME_FORMULA)
    assert float(h_dot) == pytest.approx(h_dot_ref, abs=SAME_FORMULA)


def test_backward_branch_decays_exponentially_from_the_former_coordinate() -> None:
    elapsed = np.linspace(0.0, 40.0, 4001)
    for h_new, h_former in ((-6.0, -4.0), (-4.0, -3.0), (-10.0, 0.0)):
        e_h = h_new - h_former  # < 0: the new node lies behind
        h, h_dot = sfr_longitudinal(h_new, e_h, K_R, elapsed)
        assert float(h[0]) == h_former  # continuous at t_r
        np.testing.assert_allclose(
            np.abs(h - h_new), abs(e_h) * np.exp(-K_R * elapsed), rtol=SAME_FORMULA
        )
        # ḣ is the derivative of h (central differences), and moves h towards h_new
        fd = np.gradient(h, elapsed)[1:-1]
        np.testing.assert_allclose(fd, h_dot[1:-1], rtol=0, atol=1e-5)
        assert (h_dot < 0.0).all()
        assert float(h_dot[0]) == K_R * e_h


@pytest.mark.parametrize("e_h", [0.0, -0.0, 1.0, 2.0, 1e-300])
def test_forward_branch_jumps_at_once(e_h: float) -> None:
    elapsed = np.array([0.0, 1e-9, 0.5, 10.0])
    h, h_dot = sfr_longitudinal(-3.0, e_h, K_R, elapsed)
    np.testing.assert_array_equal(h, -3.0)
    np.testing.assert_array_equal(h_dot, 0.0)


def test_kernel_broadcasts_over_batch_and_fleet() -> None:
    h_new = np.array([[0.0, -6.0, -3.0], [0.0, -4.0, -4.0]])
    e_h = np.array([[0.0, -2.0, 1.0], [0.0, 2.0, -1.0]])
    h, h_dot = sfr_longitudinal(h_new, e_h, np.array([[0.2], [0.5]]), np.array([[1.0], [2.0]]))
    assert h.shape == h_dot.shape == (2, 3)
    np.testing.assert_allclose(h[0], [0.0, -6.0 + 2.0 * math.exp(-0.2), -3.0], rtol=SAME_FORMULA)
    np.testing.assert_allclose(h[1], [0.0, -4.0, -4.0 + math.exp(-1.0)], rtol=SAME_FORMULA)


# ------------------------------------------------------------- formation-switch


@pytest.fixture(scope="module")
def runs(engine: str) -> RunLog:
    """Batch of three variants of formation-switch, 66 s (6 s after the second switch).

    [0] the packaged schedule; [1] F → mirrored F at 20 s; [2] F → Fn at 20 s, then
    at 22 s (before the adaptation has finished) to G = {(−7, −2), (−2, 2)}.
    """
    base = ["time.duration=66"]
    load = formnav.load_scenario
    switch = load("formation-switch", overrides=base)
    mirrored = load(
        "formation-switch",
        overrides=[*base, FM_OVERRIDE, "formation.switches=[{at_s: 20, to: Fm}]"],
    )
    quick = load(
        "formation-switch",
        overrides=[
            *base,
            "formation.shapes.G={kind: explicit, nodes: [[-7.0, -2.0], [-2.0, 2.0]]}",
            "formation.switches=[{at_s: 20, to: Fn}, {at_s: 22, to: G}]",
        ],
    )
    return formnav.simulate_batch([switch, mirrored, quick], engine=engine)


@pytest.fixture(scope="module")
def optimal_mirrored(engine: str) -> RunLog:
    """F → mirrored F at 20 s with ``formation.assignment=optimal``."""
    cfg = formnav.load_scenario(
        "formation-switch",
        overrides=[
            "time.duration=26",
            FM_OVERRIDE,
            "formation.switches=[{at_s: 20, to: Fm}]",
            "formation.assignment=optimal",
        ],
    )
    return formnav.simulate(cfg, engine=engine)


def _switch_index(log: RunLog, b: int, at: float) -> int:
    """First sample whose shape differs from the previous one at or after ``at``."""
    shape = log["shape"][:, b, 0]
    changes = np.flatnonzero(np.diff(shape) != 0) + 1
    k = int(changes[log.t[changes] >= at - 1e-9][0])
    return k


def test_switch_times_count_and_shapes(runs: RunLog) -> None:
    t = runs.t
    shape = runs["shape"][:, 0, :]
    assert (shape == shape[:, :1]).all()  # one shape for the whole fleet
    k1, k2 = _switch_index(runs, 0, T_F_FN), _switch_index(runs, 0, T_FN_F)
    assert t[k1] == pytest.approx(T_F_FN, abs=1e-9)
    assert t[k2] == pytest.approx(T_FN_F, abs=1e-9)
    # shape indices follow the order of formation.shapes: F = 0, Fn = 1
    assert (shape[:k1, 0] == 0).all()
    assert (shape[k1:k2, 0] == 1).all()
    assert (shape[k2:, 0] == 0).all()
    assert runs.final.formation.switches.tolist() == [2, 1, 2]


def test_leader_column_has_zero_coordinates(runs: RunLog) -> None:
    assert (runs["h"][:, :, 0] == 0.0).all()
    assert (runs["l"][:, :, 0] == 0.0).all()


def test_c13_f_to_fn_follower_1_decays_follower_2_jumps(runs: RunLog) -> None:
    t = runs.t
    h, l = runs["h"][:, 0, :], runs["l"][:, 0, :]
    k1, k2 = _switch_index(runs, 0, T_F_FN), _switch_index(runs, 0, T_FN_F)
    # before the switch: the nominal F
    np.testing.assert_array_equal(h[:k1, FOLLOWERS], np.broadcast_to(F[:, 0], (k1, 2)))
    np.testing.assert_array_equal(l[:k1, FOLLOWERS], np.broadcast_to(F[:, 1], (k1, 2)))
    # l steps at t_r: F's lateral coordinates, then Fn's (0)
    np.testing.assert_array_equal(l[k1 - 1, FOLLOWERS], F[:, 1])
    np.testing.assert_array_equal(l[k1:k2, FOLLOWERS], 0.0)
    # follower 1: e_h1 = −6 − (−4) = −2 < 0, exponential branch, h continuous at t_r
    e_h1 = FN[0, 0] - F[0, 0]
    assert e_h1 == -2.0
    assert h[k1, 1] == h[k1 - 1, 1] == -4.0
    window = slice(k1, k2)
    np.testing.assert_allclose(
        np.abs(h[window, 1] - FN[0, 0]),
        abs(e_h1) * np.exp(-K_R * (t[window] - t[k1])),
        rtol=1e-12,
        atol=SAME_FORMULA,
    )
    # follower 2: e_h2 = −3 − (−4) = +1 ≥ 0, the node jumps 1 m ahead at once
    assert FN[1, 0] - F[1, 0] == 1.0
    assert h[k1 - 1, 2] == -4.0
    np.testing.assert_array_equal(h[window, 2], FN[1, 0])


def test_c13_fn_to_f_follower_1_jumps_follower_2_decays(runs: RunLog) -> None:
    t = runs.t
    h, l = runs["h"][:, 0, :], runs["l"][:, 0, :]
    k1, k2 = _switch_index(runs, 0, T_F_FN), _switch_index(runs, 0, T_FN_F)
    # former coordinates are the *current* ones (SPEC §7.2): h1 has not quite reached −6
    h1_former = FN[0, 0] + 2.0 * math.exp(-K_R * (t[k2] - t[k1]))
    assert h[k2 - 1, 1] == pytest.approx(
        FN[0, 0] + 2.0 * math.exp(-K_R * (t[k2 - 1] - t[k1])), abs=SAME_FORMULA
    )
    assert h1_former > FN[0, 0]
    # e_h1 = −4 − h1_former ≈ +2 ≥ 0: jump; e_h2 = −4 − (−3) = −1 < 0: exponential
    np.testing.assert_array_equal(h[k2:, 1], F[0, 0])
    assert h[k2, 2] == h[k2 - 1, 2] == FN[1, 0]  # continuous at t_r
    np.testing.assert_allclose(
        np.abs(h[k2:, 2] - F[1, 0]),
        1.0 * np.exp(-K_R * (t[k2:] - t[k2])),
        rtol=1e-12,
        atol=SAME_FORMULA,
    )
    # l steps back to F
    np.testing.assert_array_equal(l[k2 - 1, FOLLOWERS], 0.0)
    np.testing.assert_array_equal(l[k2:, FOLLOWERS], np.broadcast_to(F[:, 1], (len(t) - k2, 2)))


def test_former_coordinates_are_the_current_ones(runs: RunLog) -> None:
    """SPEC §7.2: at a switch during an adaptation, f^f = f(t_r), not the nominal shape."""
    t = runs.t
    h = runs["h"][:, 2, :]
    k1, k2 = _switch_index(runs, 2, T_F_FN), _switch_index(runs, 2, 22.0)
    assert t[k2] == pytest.approx(22.0, abs=1e-9)
    h1_former = FN[0, 0] + 2.0 * math.exp(-K_R * (t[k2] - t[k1]))  # ≈ −4.66, not −6
    e_h1 = -7.0 - h1_former  # ≈ −2.34 < 0: exponential again, from where it was
    assert h[k2, 1] == pytest.approx(h1_former, abs=SAME_FORMULA)
    assert abs(h[k2, 1] - h[k2 - 1, 1]) < 2.0 * K_R * DT_RUN  # continuous at the 2nd t_r
    np.testing.assert_allclose(
        h[k2:, 1], -7.0 - e_h1 * np.exp(-K_R * (t[k2:] - t[k2])), rtol=0, atol=1e-12
    )
    # follower 2: former −3 (it had jumped), new −2: e_h2 = +1, jumps again
    assert h[k2 - 1, 2] == -3.0
    np.testing.assert_array_equal(h[k2:, 2], -2.0)
    np.testing.assert_array_equal(
        runs["l"][k2:, 2, 1:], np.broadcast_to([-2.0, 2.0], (len(t) - k2, 2))
    )


def test_sfr_h_dot_is_not_fed_into_the_node_speed_by_default(runs: RunLog) -> None:
    """SPEC §5: (17) ignores ḣ; the node speed is vL·sqrt(...) only."""
    c_l = np.tan(runs["gamma"][:, 0, 0]) / 2.6
    v_l = runs["v"][:, 0, 0]
    h, l = runs["h"][:, 0, 1:], runs["l"][:, 0, 1:]
    expected = v_l[:, None] * np.hypot(1.0 - l * c_l[:, None], h * c_l[:, None])
    np.testing.assert_allclose(runs["target_v"][:, 0, 1:], expected, rtol=1e-12, atol=1e-12)


def _lateral(log: RunLog, b: int) -> np.ndarray:
    """Followers' actual lateral coordinate in the leader frame, (T, N-1)."""
    x, y, th = log["x"][:, b], log["y"][:, b], log["theta"][:, b]
    dx, dy = x[:, 1:] - x[:, :1], y[:, 1:] - y[:, :1]
    return np.asarray(-np.sin(th[:, :1]) * dx + np.cos(th[:, :1]) * dy)


def test_keep_assignment_never_swaps_labels(runs: RunLog) -> None:
    """With ``assignment: keep`` follower i always tracks node i of the shape in force."""
    for b in (0, 1):
        shape = runs["shape"][:, b, 0]  # indices into formation.shapes: F, Fn, Fm
        nodes = np.stack((F, FN, FM))[shape]  # (T, 2, 2) node of each follower
        l = runs["l"][:, b, 1:]
        np.testing.assert_array_equal(l, nodes[:, :, 1])
        # follower 1's l sign pattern follows its own node only
        k1 = _switch_index(runs, b, T_F_FN)
        assert (l[:k1, 0] < 0).all()
        assert (l[:k1, 1] > 0).all()
    # F → Fn → F: follower 1 is on the right before and after, follower 2 on the left
    lat = _lateral(runs, 0)
    assert lat[-1, 0] < -1.0
    assert lat[-1, 1] > 1.0
    # F → mirrored F with keep: the labels are kept, so the followers are sent across
    l_m = runs["l"][:, 1, 1:]
    k = _switch_index(runs, 1, T_F_FN)
    assert (l_m[k:, 0] == 2.0).all()
    assert (l_m[k:, 1] == -2.0).all()


def test_keep_assignment_mirrored_switch_stalls_both_followers(runs: RunLog) -> None:
    """Characterisation (not a code bug): crossing under the symmetric penalty deadlocks.

    With keep, F → mirrored F sends follower 1 (R_int 2.2) and follower 2 (R_int 2.0)
    across each other.  They meet: d12 < 2.2 stops follower 1 (ψ1 = 0); follower 2 keeps
    ψ2 = (d12 − 2.0)/0.7 > 0 (SPEC C14 "never both zero") but approaches follower 1
    asymptotically, so ψ2 → 0 and both stay stalled while the leader drives away.
    This is what ``formation.assignment: optimal`` avoids.
    """
    k = _switch_index(runs, 1, T_F_FN)
    x, y = runs["x"][:, 1], runs["y"][:, 1]
    d12 = np.hypot(x[:, 1] - x[:, 2], y[:, 1] - y[:, 2])
    psi, v, d = runs["psi"][:, 1], runs["v"][:, 1], runs["d"][:, 1]
    assert d12[k:].min() >= 2.0  # no collision: ψ2 = 0 only at d12 ≤ R_int,2
    late = runs.t >= T_F_FN + 20.0
    assert (psi[late, 1] == 0.0).all()
    assert (psi[late, 2] > 0.0).all()
    assert psi[late, 2].max() < 0.01
    assert v[late, 1:].max() < 0.01
    assert (d[-1, 1:] > 20.0).all()  # left behind by the leader


def test_optimal_assignment_avoids_the_side_swap(optimal_mirrored: RunLog) -> None:
    log = optimal_mirrored
    k = _switch_index(log, 0, T_F_FN)
    assert log.final.formation.switches.tolist() == [1]
    assert log["shape"][-1, 0, 0] == 2  # Fm is the third shape
    l = log["l"][:, 0, 1:]
    # follower 1 keeps a node on the right (Fm's second node), follower 2 on the left
    np.testing.assert_array_equal(l[:, 0], -2.0)
    np.testing.assert_array_equal(l[:, 1], 2.0)
    np.testing.assert_array_equal(log["h"][k:, 0, 1:], -4.0)  # same h: e_h = 0, no SFR
    lat = _lateral(log, 0)
    assert (lat[:, 0] < 0).all()
    assert (lat[:, 1] > 0).all()
    # nothing happens at the switch: the followers stay close to their nodes
    assert log["d"][k:, 0, 1:].max() < log["d"][k - 1, 0, 1:].max() + 0.05


# ------------------------------------------------------------------ smoothed l (extension)


@pytest.fixture(scope="module")
def smooth_runs(engine: str) -> RunLog:
    """formation-switch to 66 s: [0] the paper's step in l, [1] ``formation.sfr.smooth_l``."""
    base = ["time.duration=66"]
    step = formnav.load_scenario("formation-switch", overrides=base)
    smooth = formnav.load_scenario(
        "formation-switch", overrides=[*base, "formation.sfr.smooth_l=true"]
    )
    a = formnav.simulate(step, engine=engine)  # (smooth_l is batch-wide: two runs)
    b = formnav.simulate(smooth, engine=engine)
    return dataclasses.replace(a, data={k: np.concatenate([a[k], b[k]], axis=1) for k in a.data})


def test_smooth_l_kernel_is_continuous_and_decays() -> None:
    from formnav.model.formation import sfr_lateral

    l0, l_new = 2.0, 0.0
    e_l = l_new - l0
    elapsed = np.array([0.0, 1.0, 5.0, 50.0])
    l, l_dot = sfr_lateral(l_new, e_l, K_R, elapsed)
    np.testing.assert_allclose(l, l_new - e_l * np.exp(-K_R * elapsed), atol=SAME_FORMULA)
    assert float(l[0]) == l0  # continuous at the switch
    np.testing.assert_allclose(l_dot, K_R * e_l * np.exp(-K_R * elapsed), atol=SAME_FORMULA)
    assert abs(float(l[-1]) - l_new) < 1e-3
    step, _ = sfr_lateral(l_new, 0.0, K_R, elapsed)
    np.testing.assert_array_equal(step, l_new)  # e_l = 0: the paper's step


def test_smooth_l_moves_the_lateral_coordinate_without_a_step(smooth_runs: RunLog) -> None:
    l = smooth_runs["l"][:, :, FOLLOWERS]
    jump_step = np.abs(np.diff(l[:, 0], axis=0)).max()
    jump_smooth = np.abs(np.diff(l[:, 1], axis=0)).max()
    assert jump_step == pytest.approx(2.0)  # F (±2) → Fn (0): the paper's step
    assert jump_smooth < K_R * 2.0 * DT_RUN * 1.01  # at most kr·|e_l|·dt per step
    k = _switch_index(smooth_runs, 1, T_F_FN)
    t = smooth_runs.t[k:] - T_F_FN
    expected = 0.0 - (0.0 - F[:, 1]) * np.exp(-K_R * t[:, None])  # l(t) = l^n − e_l e^{−kr t}
    upto = int(np.searchsorted(smooth_runs.t, T_FN_F - 1e-9))
    np.testing.assert_allclose(
        l[k:upto, 1], expected[: upto - k], atol=K_R * 2.0 * DT_RUN * 1.01
    )  # sampled at the step's start: within one step of the closed form
    # the switch no longer steps the followers' steering: F1's largest change of γ in
    # the step after F → Fn
    g = np.degrees(smooth_runs["gamma"][:, :, FOLLOWERS])
    around = slice(k - 1, k + 2)
    dg_step = np.abs(np.diff(g[around, 0], axis=0)).max()
    dg_smooth = np.abs(np.diff(g[around, 1], axis=0)).max()
    assert dg_step > 10.0
    assert dg_smooth < dg_step / 3.0
