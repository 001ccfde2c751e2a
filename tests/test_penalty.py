"""Inter-vehicle penalty, Eqs. (22)-(23) (SPEC §7.3, check C14), and whole formation runs.

Kernels: :func:`formnav.model.penalty.penalty_factor` and
:func:`formnav.model.penalty.inter_vehicle_penalty` (dense and k-d tree paths) against the
O(N²) scalar reference.  Runs: ``formation-switch`` (and a variant that holds Fn),
``formation-straight``, a lone vehicle and a 100-vehicle fleet.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import formnav
from formnav.config import VehicleConfig, vehicle_limits
from formnav.model import penalty
from formnav.model.penalty import (
    COMBINE_MIN,
    COMBINE_PRODUCT,
    SCOPE_ALL,
    SCOPE_FRONT,
    inter_vehicle_penalty,
    penalty_factor,
)
from formnav.model.vehicle import postprocess_speed
from formnav.reference import formation as ref
from formnav.reference import penalty as ref_penalty
from formnav.results.log import RunLog
from tolerances import SAME_FORMULA

R_EXT = 2.7
R_INT = (1.8, 2.2, 2.0)  # L, F1, F2 (SPEC §9)
LIMITS = vehicle_limits(VehicleConfig())
DT = 0.01
#: A follower is back at its node once d < SETTLED for good (task: 0.1 m).
SETTLED = 0.1

COMBINE = {"min": COMBINE_MIN, "product": COMBINE_PRODUCT}
SCOPE = {"all": SCOPE_ALL, "front": SCOPE_FRONT}


# ------------------------------------------------------------------ Eq. (22)


@given(
    d=st.floats(0.0, 10.0),
    r_int=st.floats(0.1, 2.6),
)
def test_psi_in_unit_interval_and_matches_reference(d: float, r_int: float) -> None:
    psi = float(penalty_factor(d, r_int, R_EXT))
    assert 0.0 <= psi <= 1.0
    assert psi == pytest.approx(ref.penalty_factor(d, r_int, R_EXT), abs=SAME_FORMULA)
    if d >= R_EXT:
        assert psi == 1.0
    if d <= r_int:
        assert psi == 0.0


@pytest.mark.parametrize("r_int", R_INT)
def test_psi_is_continuous_piecewise_linear(r_int: float) -> None:
    d = np.linspace(0.0, 4.0, 40001)  # step 1e-4
    psi = penalty_factor(d, r_int, R_EXT)
    slope = 1.0 / (R_EXT - r_int)
    # continuous: no jump larger than the slope times the grid step
    assert np.abs(np.diff(psi)).max() <= slope * 1e-4 * (1 + 1e-9)
    # monotone, 0 up to R_int, 1 from R_ext, linear in between
    assert (np.diff(psi) >= 0.0).all()
    np.testing.assert_array_equal(psi[d <= r_int], 0.0)
    np.testing.assert_array_equal(psi[d >= R_EXT], 1.0)
    mid = (d > r_int) & (d < R_EXT)
    np.testing.assert_allclose(psi[mid], (d[mid] - r_int) * slope, rtol=0, atol=SAME_FORMULA)
    # piecewise linear: second differences vanish except next to the two kinks
    second = np.abs(np.diff(psi, 2))
    kinks = (np.abs(d[1:-1] - r_int) < 2e-4) | (np.abs(d[1:-1] - R_EXT) < 2e-4)
    assert second[~kinks].max() < 1e-12
    assert second[kinks].max() > 1e-6


def test_unequal_radii_never_stop_both() -> None:
    """d12 ∈ (2.0, 2.2]: follower 1 (R_int 2.2) stops, follower 2 (R_int 2.0) does not."""
    z = np.zeros((1, 2))
    r = np.array([[R_INT[1], R_INT[2]]])
    for d in np.linspace(2.0, 2.2, 201)[1:]:
        psi, nearest = inter_vehicle_penalty(np.array([[0.0, d]]), z, z, r, R_EXT)
        assert psi[0, 0] == 0.0
        assert psi[0, 1] > 0.0
        assert psi[0, 1] == pytest.approx((d - 2.0) / 0.7, abs=SAME_FORMULA)
        np.testing.assert_array_equal(nearest, d)
    # anywhere above min(R_int) at least one of them moves; at or below it both stop
    for d in np.linspace(0.0, 3.0, 301):
        psi, _ = inter_vehicle_penalty(np.array([[0.0, d]]), z, z, r, R_EXT)
        assert (psi.max() > 0.0) == (d > 2.0)


def test_equal_radii_stop_both() -> None:
    """The paper's argument for unequal radii: with equal R_int both stop together."""
    z = np.zeros((1, 2))
    psi, _ = inter_vehicle_penalty(np.array([[0.0, 2.1]]), z, z, np.full((1, 2), 2.2), R_EXT)
    np.testing.assert_array_equal(psi, 0.0)


# ------------------------------------------------------- ψ before the limiter


def test_penalty_is_applied_before_the_acceleration_limit() -> None:
    v = float(postprocess_speed(1.0, 0.8, 0.5, False, LIMITS, DT))
    assert v == pytest.approx(0.79, abs=SAME_FORMULA)  # clip(ψ·v, v_prev ± a dt)
    wrong = 0.5 * float(postprocess_speed(1.0, 0.8, 1.0, False, LIMITS, DT))
    assert wrong == pytest.approx(0.405)  # ψ after the limit breaks |v̇| ≤ amax
    # ψ = 0 brings the vehicle to rest at amax, never below 0
    assert float(postprocess_speed(1.0, 0.005, 0.0, False, LIMITS, DT)) == 0.0


@pytest.mark.parametrize("psi", [0.5, 0.9])
def test_wrong_order_ratchets_the_speed_to_about_zero(psi: float) -> None:
    """SPEC §4.6 warning: rate limit, then ψ, has the fixed point v = a dt ψ/(1 − ψ)."""
    right = wrong = 0.0
    for _ in range(3000):
        right = float(postprocess_speed(1.0, right, psi, False, LIMITS, DT))
        wrong = psi * float(postprocess_speed(1.0, wrong, 1.0, False, LIMITS, DT))
    assert right == pytest.approx(psi * 1.0, abs=SAME_FORMULA)
    fixed_point = float(LIMITS.a_max) * DT * psi / (1.0 - psi)
    assert wrong == pytest.approx(fixed_point, rel=1e-9)
    assert wrong < 0.1 * right


# ------------------------------------------------------------ Eq. (23) fleets


def _fleet(rng: np.random.Generator, n: int, b: int) -> tuple[np.ndarray, ...]:
    side = 2.0 * math.sqrt(n) + 1.0  # dense enough that many pairs are within R_ext
    x = rng.uniform(0.0, side, (b, n))
    y = rng.uniform(0.0, side, (b, n))
    theta = rng.uniform(-math.pi, math.pi, (b, n))
    r_int = rng.uniform(1.5, 2.6, (b, n))
    if n >= 2:  # an exactly coincident pair and a pair exactly R_ext apart
        x[0, 1], y[0, 1] = x[0, 0], y[0, 0]
        if n >= 3:
            x[0, 2], y[0, 2] = x[0, 0] + R_EXT, y[0, 0]
    return x, y, theta, r_int


def _reference(
    x: np.ndarray, y: np.ndarray, theta: np.ndarray, r_int: np.ndarray, combine: str, scope: str
) -> tuple[np.ndarray, np.ndarray]:
    psi = np.empty_like(x)
    nearest = np.full_like(x, np.inf)
    for b in range(x.shape[0]):
        poses = [(float(x[b, i]), float(y[b, i]), float(theta[b, i])) for i in range(x.shape[1])]
        psi[b] = ref.penalty(poses, [float(r) for r in r_int[b]], R_EXT, combine, scope)
        for i, (xi, yi, _) in enumerate(poses):
            d = [math.hypot(xj - xi, yj - yi) for j, (xj, yj, _) in enumerate(poses) if j != i]
            close = [v for v in d if v < R_EXT]
            nearest[b, i] = min(close) if close else math.inf
    return psi, nearest


@pytest.mark.parametrize("n", [2, 5, 30, 100, 300])
@pytest.mark.parametrize("combine", ["min", "product"])
@pytest.mark.parametrize("scope", ["all", "front"])
def test_fleet_penalty_matches_double_loop(
    rng: np.random.Generator, n: int, combine: str, scope: str
) -> None:
    b = 1 if n > 100 else 2
    x, y, theta, r_int = _fleet(rng, n, b)
    psi, nearest = inter_vehicle_penalty(x, y, theta, r_int, R_EXT, COMBINE[combine], SCOPE[scope])
    psi_ref, nearest_ref = _reference(x, y, theta, r_int, combine, scope)
    assert (n > penalty.DENSE_MAX_N) == (n >= 100)  # both paths are exercised
    np.testing.assert_allclose(psi, psi_ref, rtol=0, atol=SAME_FORMULA)
    np.testing.assert_allclose(nearest, nearest_ref, rtol=0, atol=SAME_FORMULA)
    assert ((psi >= 0.0) & (psi <= 1.0)).all()
    # the fleets are dense enough to be a real test
    assert (psi < 1.0).mean() > 0.2
    if n >= 30:
        assert ((psi > 0.0) & (psi < 1.0)).any()


@pytest.mark.parametrize("n", [30, 100])
@pytest.mark.parametrize("combine", ["min", "product"])
@pytest.mark.parametrize("scope", ["all", "front"])
def test_dense_and_tree_paths_agree(
    rng: np.random.Generator, monkeypatch: pytest.MonkeyPatch, n: int, combine: str, scope: str
) -> None:
    x, y, theta, r_int = _fleet(rng, n, 3)
    args = (x, y, theta, r_int, R_EXT, COMBINE[combine], SCOPE[scope])
    monkeypatch.setattr(ref_penalty, "DENSE_MAX_N", 10**9)
    dense = ref_penalty.inter_vehicle_penalty(*args)
    monkeypatch.setattr(ref_penalty, "DENSE_MAX_N", 0)
    tree = ref_penalty.inter_vehicle_penalty(*args)
    np.testing.assert_allclose(inter_vehicle_penalty(*args)[0], dense[0], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(dense[1], tree[1])
    if combine == "min":
        np.testing.assert_array_equal(dense[0], tree[0])
    else:  # the same factors, possibly multiplied in another order
        np.testing.assert_allclose(dense[0], tree[0], rtol=SAME_FORMULA, atol=0)


def test_sparse_fleet_has_no_penalty_on_either_path(monkeypatch: pytest.MonkeyPatch) -> None:
    x = np.arange(120, dtype=np.float64)[None, :] * 10.0
    z = np.zeros_like(x)
    for dense_max in (0, 10**9):
        monkeypatch.setattr(penalty, "DENSE_MAX_N", dense_max)
        psi, nearest = inter_vehicle_penalty(x, z, z, np.full_like(x, 2.0), R_EXT)
        np.testing.assert_array_equal(psi, 1.0)
        assert np.isinf(nearest).all()


def test_lone_vehicle_is_never_penalised() -> None:
    one = np.zeros((3, 1))
    psi, nearest = inter_vehicle_penalty(one, one, one, np.full((3, 1), 2.0), R_EXT)
    np.testing.assert_array_equal(psi, 1.0)
    assert np.isinf(nearest).all()
    assert ref.penalty([(0.0, 0.0, 0.0)], [2.0], R_EXT) == [1.0]


def test_front_scope_ignores_vehicles_behind() -> None:
    x = np.array([[0.0, 2.1]])
    z = np.zeros((1, 2))
    r = np.array([[2.2, 2.0]])
    psi, _ = inter_vehicle_penalty(x, z, z, r, R_EXT, COMBINE_MIN, SCOPE_FRONT)
    assert psi[0, 0] == 0.0  # vehicle 1 is ahead of vehicle 0
    assert psi[0, 1] == 1.0  # vehicle 0 is behind vehicle 1


# -------------------------------------------------------------- whole runs


def _pair_distances(log: RunLog, b: int) -> dict[tuple[int, int], np.ndarray]:
    x, y = log["x"][:, b], log["y"][:, b]
    n = x.shape[1]
    return {
        (i, j): np.hypot(x[:, i] - x[:, j], y[:, i] - y[:, j])
        for i in range(n)
        for j in range(i + 1, n)
    }


def _settling_time(t: np.ndarray, d: np.ndarray, start: float, stop: float) -> float | None:
    """First time in [start, stop) after which d < SETTLED until stop; None if never."""
    window = (t >= start - 1e-9) & (t < stop - 1e-9)
    bad = np.flatnonzero(window & (d >= SETTLED))
    if len(bad) == 0:
        return start
    k = bad[-1] + 1
    if k >= len(t) or t[k] >= stop - 1e-9:
        return None
    return float(t[k])


def _longest_run(mask: np.ndarray) -> int:
    best = cur = 0
    for m in mask:
        cur = cur + 1 if m else 0
        best = max(best, cur)
    return best


@pytest.fixture(scope="module")
def runs(engine: str) -> RunLog:
    """One batch, 110 s: [0] formation-switch, [1] it with Fn held, [2] formation-straight."""
    load = formnav.load_scenario
    return formnav.simulate_batch(
        [
            load("formation-switch"),
            load("formation-switch", overrides=["formation.switches=[{at_s: 20, to: Fn}]"]),
            load("formation-straight"),
        ],
        engine=engine,
    )


def _all_finite(log: RunLog) -> None:
    """Every float field finite, except where the log documents otherwise.

    ``nearest`` is +inf when nobody is within R_ext (never NaN); ``cycle`` ``(T, B, 5)``
    is NaN until the leader's first avoidance and finite from then on; ``m`` is ``(T, B)``.
    """
    t_size, b_size, n = log.shape
    ever_avoided = np.maximum.accumulate(log["mode"][:, :, 0] == 1, axis=0)  # (T, B)
    for name, arr in log.data.items():
        if name == "cycle":
            assert arr.shape == (t_size, b_size, 5), name
            assert np.isnan(arr[~ever_avoided]).all(), name
            assert np.isfinite(arr[ever_avoided]).all(), name
            continue
        if name == "m":
            assert arr.shape == (t_size, b_size), name
        else:
            assert arr.shape == (t_size, b_size, n), name
        if name == "nearest":  # inf means "nobody within R_ext"
            assert not np.isnan(arr).any(), name
            assert (np.isfinite(arr) | (arr == np.inf)).all(), name
        elif np.issubdtype(arr.dtype, np.floating):
            assert np.isfinite(arr).all(), name


def test_runs_have_no_nan_or_inf(runs: RunLog) -> None:
    _all_finite(runs)


@pytest.mark.parametrize("b", [0, 1, 2])
def test_no_pair_closer_than_the_smaller_inner_radius(runs: RunLog, b: int) -> None:
    """SPEC §10 item 7: d_ij ≥ min(R_int,i, R_int,j) for every pair, all the run long."""
    dist = _pair_distances(runs, b)
    for (i, j), d in dist.items():
        assert d.min() >= min(R_INT[i], R_INT[j]), ((i, j), float(d.min()))
    # the logged nearest distance is the true one (when within R_ext)
    near = runs["nearest"][:, b]
    for i in range(3):
        others = np.stack([d for pair, d in dist.items() if i in pair], axis=1).min(axis=1)
        expected = np.where(others < R_EXT, others, np.inf)
        np.testing.assert_allclose(near[:, i], expected, rtol=0, atol=SAME_FORMULA)


def test_follower_1_waits_during_f_to_fn(runs: RunLog) -> None:
    """The paper's "follower 1 waits": ψ1 = 0 for a non-zero interval, ψ2 never 0."""
    t = runs.t
    psi = runs["psi"][:, 0]
    during = (t >= 20.0) & (t < 60.0)
    zero1 = during & (psi[:, 1] == 0.0)
    assert _longest_run(zero1) * DT > 1.0  # more than one second in a row
    assert not (psi[:, 1] == 0.0)[~during].any()
    assert (psi[:, 2] > 0.0).all()
    assert (psi[:, 0] == 1.0).all()  # the leader is never slowed here
    # while ψ1 = 0 follower 1 actually stands still (after braking at amax)
    first = int(np.flatnonzero(zero1)[0])
    brake = math.ceil(runs["v"][first - 1, 0, 1] / (float(LIMITS.a_max) * DT)) + 1
    stopped = zero1.copy()
    stopped[first : first + brake] = False
    assert (runs["v"][stopped, 0, 1] == 0.0).all()


@pytest.mark.parametrize("b", [0, 1])
def test_penalty_multiplies_the_law_speed_before_the_limiter(runs: RunLog, b: int) -> None:
    """In the runs: where the limiter is inactive, v = ψ · clip(v_raw, vmin, vmax)."""
    v, psi, v_raw = runs["v"][:, b], runs["psi"][:, b], runs["v_raw"][:, b]
    v_law = np.clip(v_raw, float(LIMITS.v_min), float(LIMITS.v_max))
    dv = np.abs(np.diff(v, axis=0))
    assert dv.max() <= float(LIMITS.a_max) * DT + 1e-12
    free = dv < float(LIMITS.a_max) * DT - 1e-9
    np.testing.assert_allclose(v[1:][free], (psi * v_law)[1:][free], rtol=0, atol=1e-12)
    assert ((psi < 1.0)[1:] & free).sum() > 100  # ψ really acted at unlimited steps


def test_followers_settle_after_each_switch(runs: RunLog) -> None:
    """Back within 0.1 m of the node for good after each switch.

    The packaged schedule holds Fn for 40 s only, which is too short for d < 0.1 m
    (≈ 0.3 m at 58 s); F → Fn is therefore timed in member 1, which holds Fn.
    """
    t = runs.t
    d_sw, d_hold = runs["d"][:, 0], runs["d"][:, 1]
    settle = {}
    for i in (1, 2):
        settle[("F->Fn", i)] = _settling_time(t, d_hold[:, i], 20.0, math.inf)
        settle[("Fn->F", i)] = _settling_time(t, d_sw[:, i], 60.0, math.inf)
    # generous bounds around the observed 67.5 / 68.9 s and 91.0 / 84.1 s
    bounds = {"F->Fn": 20.0 + 60.0, "Fn->F": 60.0 + 45.0}
    for (switch, i), when in settle.items():
        assert when is not None, (switch, i)
        assert when < bounds[switch], (switch, i, when)
    # the identical first 60 s of members 0 and 1
    np.testing.assert_array_equal(runs["x"][t < 60.0, 0], runs["x"][t < 60.0, 1])
    # final errors of both members
    assert runs["d"][-1, 0, 1:].max() < 0.05
    assert runs["d"][-1, 1, 1:].max() < 0.05
    assert runs.final.formation.switches.tolist() == [2, 1, 0]


def test_formation_straight_converges_without_collision(runs: RunLog) -> None:
    d = runs["d"][:, 2]
    assert d[-1, 1:].max() < 0.05
    dist = _pair_distances(runs, 2)
    assert min(float(v.min()) for v in dist.values()) > R_EXT  # the penalty never acts
    np.testing.assert_array_equal(runs["psi"][:, 2], 1.0)
    assert runs["stopped"][-1, 2, 0]  # the leader reached its goal and stopped


def test_lone_vehicle_run_is_finite(engine: str) -> None:
    log = formnav.simulate(
        formnav.load_scenario("target-line", overrides=["time.duration=5"]), engine=engine
    )
    assert log.shape == (500, 1, 1)
    _all_finite(log)
    np.testing.assert_array_equal(log["psi"], 1.0)
    assert np.isinf(log["nearest"]).all()


def test_hundred_vehicle_fleet_runs_finite() -> None:
    # optimal assignment (scipy) runs on the numpy engine only: "auto" picks it
    n_f = 99
    r_int = np.linspace(1.8, 2.5, n_f).round(4).tolist()
    cfg = formnav.load_scenario(
        "formation-straight",
        overrides=[
            "time.duration=3",
            "fleet.followers.vehicles=[]",
            f"fleet.followers.count={n_f}",
            f"fleet.followers.r_int={r_int}",
            "formation.shapes={V: {kind: v, dh: 3.0, dl: 3.0}, L: {kind: line, dh: 3.0}}",
            "formation.initial=V",
            "formation.switches=[{at_s: 1.5, to: L}]",
            "formation.assignment=optimal",
        ],
    )
    assert cfg.n_vehicles == 100
    assert n_f + 1 > penalty.DENSE_MAX_N  # the k-d tree path
    log = formnav.simulate(cfg)
    assert log.shape == (300, 1, 100)
    _all_finite(log)
    assert log.final.formation.switches.tolist() == [1]
    # the nodes are > R_ext apart and the fleet starts on them: nobody is penalised at t = 0
    np.testing.assert_array_equal(log["psi"][0], 1.0)
    # after the switch to a column the optimal assignment gives every follower a node
    l_after = log["l"][-1, 0, 1:]
    np.testing.assert_array_equal(l_after, 0.0)
    h_new = log.final.formation.h_new[0, 1:]
    assert sorted(h_new.tolist()) == sorted((-3.0 * np.arange(1, n_f + 1)).tolist())


# ------------------------------------------------ penalty.order: limit_first (an option)


def test_limit_first_applies_psi_at_once() -> None:
    v = float(postprocess_speed(1.0, 0.8, 0.5, False, LIMITS, DT, True))
    assert v == pytest.approx(0.405, abs=SAME_FORMULA)  # ψ · clip(v_law, v_prev ± a dt)
    assert float(postprocess_speed(1.0, 0.8, 0.0, False, LIMITS, DT, True)) == 0.0
    assert float(postprocess_speed(1.0, 0.8, 1.0, False, LIMITS, DT, True)) == pytest.approx(
        float(postprocess_speed(1.0, 0.8, 1.0, False, LIMITS, DT))
    )  # ψ = 1: the two orders agree


def test_limit_first_run_applies_psi_after_the_limit(engine: str) -> None:
    """formation-switch to 45 s: v = ψ·clip(v_law, v_prev ± a dt); |v̇| then exceeds a_max."""
    base = ["time.duration=45"]
    runs = {
        order: formnav.simulate(
            formnav.load_scenario("formation-switch", [*base, f"penalty.order={order}"]),
            engine=engine,
        )
        for order in ("psi_first", "limit_first")
    }
    a_dt = float(LIMITS.a_max) * DT
    for order, log in runs.items():
        v, psi = log["v"][:, 0, 1:], log["psi"][:, 0, 1:]
        v_law = np.clip(log["v_raw"][:, 0, 1:], float(LIMITS.v_min), float(LIMITS.v_max))
        moving = ~log["stopped"][1:, 0, 1:]
        predicted = psi[1:] * np.clip(v_law[1:], v[:-1] - a_dt, v[:-1] + a_dt)
        err = np.abs(predicted - v[1:])[moving]
        step = np.abs(np.diff(v, axis=0)).max()
        assert (psi < 1.0).sum() > 1000, order  # the penalty acts in both runs
        if order == "limit_first":
            np.testing.assert_allclose(err, 0.0, atol=1e-12)
            assert step > 2.0 * a_dt  # ψ at once: faster than the acceleration limit
        else:
            assert err.max() > 0.1  # the other order
            assert step <= a_dt + 1e-12
