"""Closed-loop obstacle avoidance: ``avoid-single`` and ``avoid-formation`` (SPEC §8.2,
checks C15, C16), in both perception modes.

Every run is simulated once per module.  Runs of equal structure share a batch (its
cost is per step, hardly per member): each oracle scenario runs together with a mirrored
or offset variant.  Oracle and LIDAR runs differ in ``perception.mode`` and the literal
field in ``avoidance.field``, settings that are per batch, so they are separate runs.

LIDAR runs scan at 10 Hz (``lidar.scan_every=10``, one scan every 10 control steps of
0.01 s) instead of the 100 Hz default to keep the module's run time reasonable.

Measured (oracle ``avoid-formation``): activation at 27.81 s with the boundary 9.996 m
away (m = −1), F → Fn at the same sample; deactivation at 46.18 s, Fn → F at 61.56 s;
min d_L1 / d_L2 / d_12 = 3.35 / 3.39 / 2.087 m; min clearance of a reference point to the
enclosing ellipse 1.55 m (leader 3.00 m); ψ1 = 0 for 7.27 s (31.89-39.15 s); leader
|γ| ≤ 23.3° on the cycle; final follower d ≤ 0.018 m, |eθ| ≤ 0.007°.  Offset variant:
3.35 → 4.09 / 3.39 / 2.086 m, clearance 1.54 m, ψ1 = 0 for 7.3 s.
Literal field (C16): clearance −0.80 m by 75 s, −1.42 m at 85.8 s (the leader's
reference point inside the obstacle's enclosing ellipse).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely

from formnav import load_scenario, simulate_batch
from formnav.config import ScenarioConfig
from formnav.model.geometry import ellipse_signed_distance
from formnav.results.log import RunLog
from formnav.sensing.world import build_world, footprint_polygons, point_clearance_to_ellipses
from formnav.sim.state import build_setup

LIDAR_10HZ = ["perception.mode=lidar", "lidar.scan_every=10"]
#: The single-vehicle scenario mirrored about the x axis: the obstacle on the other side
#: of the path, hence the other direction m.
MIRROR_SINGLE = [
    "obstacles=[{kind: ellipse, center: [30.0, -0.5], a: 3.0, b: 1.5, omega_deg: -30}]"
]
#: SPEC §8.2 variant: followers start at their nodes + (−1, −0.5) instead of (1, 0.5).
OFFSET_FORMATION = ["fleet.followers.offset=[-1.0, -0.5]"]
#: The literal field only needs to penetrate the enclosing ellipse (first at 65.8 s;
#: −0.80 m by 75 s; the deepest, −1.42 m, at 85.8 s): 75 s instead of 130 s.
#: The field as printed, with the vehicle as printed too: at v_min, the law's steering
#: even where it was computed for a reversal (safety.reverse=clip).
LITERAL = ["avoidance.field=literal", "safety.reverse=clip", "time.duration=75"]
#: Shorter runs where nothing happens at the end (run time): the lone leader stops at
#: 83.5 s (oracle) / 85.3 s (lidar), the lidar formation's leader at 116.4 s.  The oracle
#: formation keeps its full 130 s for the final follower errors of C15.
SINGLE_DURATION = "time.duration=90"
FORMATION_LIDAR_DURATION = "time.duration=120"

MV = 1.0  # vehicle margin Mv of the scenarios [m]
D_MAX = 10.0
GAMMA_MAX = math.radians(30.0)
#: SPEC §6.2: adding δ to both semi-axes gives a clearance slightly below δ at
#: intermediate angles — for the 3 × 1.5 m obstacle and δ = Mv = 1 m the enlarged
#: ellipse is 0.961 m from the obstacle at its closest.  A lone vehicle on its cycle
#: therefore has a clearance of about 0.96 Mv, not Mv.
SINGLE_CLEARANCE = 0.9 * MV


class Runs:
    """One batch log; members addressed by name."""

    def __init__(self, scenario: str, members: dict[str, list[str]], engine: str) -> None:
        self.names = list(members)
        self.configs: list[ScenarioConfig] = [
            load_scenario(scenario, ov) for ov in members.values()
        ]
        self.log: RunLog = simulate_batch(self.configs, engine=engine)

    def b(self, name: str) -> int:
        return self.names.index(name)

    def __call__(self, name: str, field: str) -> np.ndarray:
        """``(T, N)`` (or ``(T, ...)``) series of member ``name``."""
        return np.asarray(self.log[field][:, self.b(name)])

    def config(self, name: str) -> ScenarioConfig:
        return self.configs[self.b(name)]


@pytest.fixture(scope="module")
def single_oracle(engine: str) -> Runs:
    return Runs(
        "avoid-single",
        {"nominal": [SINGLE_DURATION], "mirror": [SINGLE_DURATION, *MIRROR_SINGLE]},
        engine=engine,
    )


@pytest.fixture(scope="module")
def single_lidar(engine: str) -> Runs:
    return Runs("avoid-single", {"nominal": [SINGLE_DURATION, *LIDAR_10HZ]}, engine=engine)


@pytest.fixture(scope="module")
def formation_oracle(engine: str) -> Runs:
    return Runs("avoid-formation", {"nominal": [], "offset": OFFSET_FORMATION}, engine=engine)


@pytest.fixture(scope="module")
def formation_lidar(engine: str) -> Runs:
    return Runs(
        "avoid-formation", {"nominal": [FORMATION_LIDAR_DURATION, *LIDAR_10HZ]}, engine=engine
    )


@pytest.fixture(scope="module")
def formation_literal(engine: str) -> Runs:
    return Runs("avoid-formation", {"nominal": LITERAL}, engine=engine)


RUNS = {
    "single-oracle": ("single_oracle", ["nominal", "mirror"]),
    "single-lidar": ("single_lidar", ["nominal"]),
    "formation-oracle": ("formation_oracle", ["nominal", "offset"]),
    "formation-lidar": ("formation_lidar", ["nominal"]),
}
RUN_PARAMS = [
    pytest.param(fixture, member, id=f"{name}-{member}")
    for name, (fixture, members) in RUNS.items()
    for member in members
]


def _clearance(runs: Runs, member: str) -> np.ndarray:
    """``(T, N)`` signed distance of every reference point to the enclosing ellipses."""
    world = build_world(runs.config(member).obstacles)
    return point_clearance_to_ellipses(runs(member, "x"), runs(member, "y"), world.enclosing)


def _boundary(runs: Runs, member: str, k: int) -> float:
    world = build_world(runs.config(member).obstacles)
    x, y = runs(member, "x")[k, 0], runs(member, "y")[k, 0]
    return float(ellipse_signed_distance(x, y, world.enclosing).min())


def _avoid_interval(runs: Runs, member: str) -> tuple[int, int]:
    """First and last sample of the leader in avoidance mode (one contiguous interval)."""
    on = np.flatnonzero(runs(member, "mode")[:, 0] == 1)
    assert on.size > 0, "avoidance never activated"
    assert np.all(np.diff(on) == 1), "avoidance switched on more than once"
    return int(on[0]), int(on[-1])


# --------------------------------------------------------------------------- collisions


@pytest.mark.parametrize(("fixture", "member"), RUN_PARAMS)
def test_zero_collisions(
    request: pytest.FixtureRequest, engine: str, fixture: str, member: str
) -> None:
    """No footprint meets an obstacle, no two footprints meet, at every logged step."""
    runs: Runs = request.getfixturevalue(fixture)
    cfg = runs.config(member)
    poly = footprint_polygons(
        runs(member, "x"), runs(member, "y"), runs(member, "theta"), cfg.vehicle
    )  # (T, N)
    obstacles = build_world(cfg.obstacles).union
    shapely.prepare(obstacles)
    hit = shapely.intersects(obstacles, poly)
    assert not hit.any(), f"{int(hit.sum())} footprint-obstacle contacts"
    n = poly.shape[1]
    for i in range(n):
        for j in range(i + 1, n):
            contact = shapely.intersects(poly[:, i], poly[:, j])
            assert not contact.any(), f"vehicles {i} and {j} touch at {int(contact.sum())} steps"
    assert np.isfinite(runs(member, "x")).all()


@pytest.mark.parametrize(("fixture", "member"), RUN_PARAMS)
def test_avoidance_activates_passes_and_reaches_the_goal(
    request: pytest.FixtureRequest, engine: str, fixture: str, member: str
) -> None:
    runs: Runs = request.getfixturevalue(fixture)
    k_on, k_off = _avoid_interval(runs, member)
    assert 0.0 < _boundary(runs, member, k_on) <= D_MAX
    assert k_off < len(runs.log.t) - 1  # deactivated before the end
    goal = runs.config(member).fleet.leader.target
    end_x, end_y = runs.log.final.x[runs.b(member), 0], runs.log.final.y[runs.b(member), 0]
    assert math.hypot(end_x - goal.x, end_y - goal.y) < 0.6  # d_stop = 0.5 m, then coasts
    assert runs.log.final.stopped[runs.b(member), 0]


def test_single_mirror_goes_round_the_other_way(single_oracle: Runs) -> None:
    """Obstacle centre above the path (y = 0.5): the leader starts right of the obstacle→goal
    axis, m = −1 (counter-clockwise, south); mirrored: m = +1, north."""
    m = {name: single_oracle(name, "m")[_avoid_interval(single_oracle, name)[0]] for name in
         ("nominal", "mirror")}  # fmt: skip
    assert m == {"nominal": -1.0, "mirror": 1.0}
    k_on, k_off = _avoid_interval(single_oracle, "nominal")
    y_nom = single_oracle("nominal", "y")[k_on : k_off + 1, 0]
    y_mir = single_oracle("mirror", "y")[k_on : k_off + 1, 0]
    assert y_nom.min() < -2.0  # measured −2.61
    assert y_mir.max() > 2.0


@pytest.mark.parametrize(("fixture", "member"), RUN_PARAMS[:3])
def test_single_clearance(
    request: pytest.FixtureRequest, engine: str, fixture: str, member: str
) -> None:
    """Lone vehicle: the reference point stays outside the enclosing ellipse by ≈ Mv
    (measured 1.11 m oracle, 1.79 m lidar; see SINGLE_CLEARANCE for the bound)."""
    runs: Runs = request.getfixturevalue(fixture)
    assert _clearance(runs, member).min() >= SINGLE_CLEARANCE


# --------------------------------------------------------------------------- C15


@pytest.fixture(scope="module")
def c15(formation_oracle: Runs) -> dict[str, float]:
    """The C15 quantities of the oracle ``avoid-formation`` run (and its offset variant)."""
    out: dict[str, float] = {}
    for member in formation_oracle.names:
        r, t = formation_oracle, formation_oracle.log.t
        x, y = r(member, "x"), r(member, "y")
        k_on, k_off = _avoid_interval(r, member)
        shape = r(member, "shape")[:, 0]
        back = np.flatnonzero((np.arange(len(t)) > k_on) & (shape == 0))
        k_back = int(back[0]) if back.size else -1
        psi1_zero = r(member, "psi")[:, 1] == 0.0
        during = (np.arange(len(t)) >= k_on) & (np.arange(len(t)) < k_back)
        on_cycle = r(member, "mode")[:, 0] == 1
        pre = f"{member}."
        out |= {
            pre + "t_on": float(t[k_on]),
            pre + "t_off": float(t[k_off]),
            pre + "t_back": float(t[k_back]) if k_back >= 0 else math.inf,
            pre + "boundary_on": _boundary(r, member, k_on),
            pre + "shape_before": float(shape[k_on - 1]),
            pre + "shape_on": float(shape[k_on]),
            pre + "m": float(r(member, "m")[k_on]),
            pre + "d_L1": float(np.hypot(x[:, 0] - x[:, 1], y[:, 0] - y[:, 1]).min()),
            pre + "d_L2": float(np.hypot(x[:, 0] - x[:, 2], y[:, 0] - y[:, 2]).min()),
            pre + "d_12": float(np.hypot(x[:, 1] - x[:, 2], y[:, 1] - y[:, 2]).min()),
            pre + "clearance": float(_clearance(r, member).min()),
            pre + "clearance_L": float(_clearance(r, member)[:, 0].min()),
            pre + "psi1_zero_s": float(np.count_nonzero(psi1_zero & during) * r.log.dt),
            pre + "psi1_zero_outside_s": float(np.count_nonzero(psi1_zero & ~during) * r.log.dt),
            pre + "gamma_L_cycle_deg": math.degrees(
                float(np.abs(r(member, "gamma")[on_cycle, 0]).max())
            ),
            pre + "final_d_max": float(r(member, "d")[-1, 1:].max()),
            pre + "final_etheta_deg": math.degrees(
                float(np.abs(r(member, "etheta")[-1, 1:]).max())
            ),
        }
    return out


MEMBERS = ["nominal", "offset"]


@pytest.mark.parametrize("member", MEMBERS)
def test_c15_activation_within_detection_range_with_f_to_fn(
    c15: dict[str, float], member: str
) -> None:
    assert 0.0 < c15[f"{member}.boundary_on"] <= D_MAX
    assert c15[f"{member}.shape_before"] == 0  # F
    assert c15[f"{member}.shape_on"] == 1  # Fn, at the same sample
    assert c15[f"{member}.m"] == -1.0  # passes south of the obstacle (SPEC §8.2)
    assert 20.0 < c15[f"{member}.t_on"] < 35.0  # SPEC §8.2: 27.81 s


@pytest.mark.parametrize("member", MEMBERS)
def test_c15_fn_to_f_after_deactivation(c15: dict[str, float], member: str) -> None:
    assert c15[f"{member}.t_off"] < c15[f"{member}.t_back"] < math.inf


def test_c15_shape_switches_exactly_twice(formation_oracle: Runs) -> None:
    for member in MEMBERS:
        shape = formation_oracle(member, "shape")[:, 0]
        assert np.count_nonzero(np.diff(shape)) == 2
        assert shape[0] == 0
        assert shape[-1] == 0
        assert formation_oracle.log.final.formation.switches[formation_oracle.b(member)] == 2


@pytest.mark.parametrize("member", MEMBERS)
def test_c15_inter_vehicle_distances(c15: dict[str, float], member: str) -> None:
    assert c15[f"{member}.d_L1"] >= 1.8
    assert c15[f"{member}.d_L2"] >= 1.8
    assert c15[f"{member}.d_12"] >= 2.0


@pytest.mark.parametrize("member", MEMBERS)
def test_c15_clearance_to_the_enclosing_ellipse(c15: dict[str, float], member: str) -> None:
    assert c15[f"{member}.clearance"] >= MV
    # the leader runs on the cycle enlarged by Mv + R_f = 3 m (SPEC §8.2: 3.00 m)
    assert c15[f"{member}.clearance_L"] >= 0.9 * (MV + 2.0)


@pytest.mark.parametrize("member", MEMBERS)
def test_c15_follower_1_waits(c15: dict[str, float], member: str) -> None:
    """ψ1 = 0 for a non-zero interval during F → Fn (SPEC §8.2: 7.8 s)."""
    assert c15[f"{member}.psi1_zero_s"] > 1.0


@pytest.mark.parametrize("member", MEMBERS)
def test_c15_leader_steering_unsaturated_on_the_cycle(c15: dict[str, float], member: str) -> None:
    assert c15[f"{member}.gamma_L_cycle_deg"] < math.degrees(GAMMA_MAX) - 1e-6


@pytest.mark.parametrize("member", MEMBERS)
def test_c15_final_follower_errors(c15: dict[str, float], member: str) -> None:
    assert c15[f"{member}.final_d_max"] < 0.05
    assert c15[f"{member}.final_etheta_deg"] < 0.5


def test_c15_no_nan_or_inf(formation_oracle: Runs) -> None:
    """Every logged quantity is finite; ``nearest`` is +inf when nobody is within R_ext, and
    the cycle is NaN only before the first activation."""
    log = formation_oracle.log
    for name, arr in log.data.items():
        arr = np.asarray(arr)
        if not np.issubdtype(arr.dtype, np.floating):
            continue
        if name == "nearest":
            assert not np.isnan(arr).any()
            assert not np.isneginf(arr).any()
        elif name == "cycle":
            for member in MEMBERS:
                k_on, _ = _avoid_interval(formation_oracle, member)
                cyc = arr[:, formation_oracle.b(member)]
                assert np.isnan(cyc[:k_on]).all()
                assert np.isfinite(cyc[k_on:]).all()
        else:
            assert np.isfinite(arr).all(), name
    for name in ("x", "y", "theta", "v", "gamma"):
        assert np.isfinite(getattr(log.final, name)).all(), name


def test_c15_matches_the_spec_numbers(c15: dict[str, float]) -> None:
    """SPEC §8.2 reports 27.81 / 46.19 / 61.37 s and 3.35 / 3.44 / 2.08 m; the run
    reproduces these within generous bounds (the exact numbers depend on the integrator
    and the SFR switching detail)."""
    assert c15["nominal.t_on"] == pytest.approx(27.81, abs=0.5)
    assert c15["nominal.t_off"] == pytest.approx(46.19, abs=1.0)
    assert c15["nominal.t_back"] == pytest.approx(61.37, abs=2.0)
    assert c15["nominal.d_L1"] == pytest.approx(3.35, abs=0.2)
    assert c15["nominal.d_L2"] == pytest.approx(3.44, abs=0.2)
    assert c15["nominal.d_12"] == pytest.approx(2.08, abs=0.05)


# --------------------------------------------------------------------------- lidar


def test_lidar_formation_clearance_and_events(formation_lidar: Runs) -> None:
    assert _clearance(formation_lidar, "nominal").min() >= MV
    shape = formation_lidar("nominal", "shape")[:, 0]
    k_on, k_off = _avoid_interval(formation_lidar, "nominal")
    assert shape[k_on - 1] == 0
    assert shape[k_on] == 1
    back = np.flatnonzero((np.arange(len(shape)) > k_on) & (shape == 0))
    assert back.size
    assert back[0] > k_off


# --------------------------------------------------------------------------- C16


def test_c16_literal_field_is_unsafe(formation_literal: Runs) -> None:
    """The paper's field as printed (k = μ = 1) dives at the centre of the 6 × 4.5 m cycle:
    a vehicle reference point ends up inside the obstacle's enclosing ellipse (SPEC §8.2:
    −1.42 m).  Pinned so that nobody switches the default back to ``literal``."""
    clearance = _clearance(formation_literal, "nominal")
    assert clearance.min() < 0.0
    assert clearance[:, 0].min() < -0.5  # the leader itself (measured −0.80 m by 75 s)
    k_on, _ = _avoid_interval(formation_literal, "nominal")
    assert formation_literal("nominal", "m")[k_on] == -1.0
    # with safety.reverse=turn (both presets) the leader, on the field's heading far off
    # its own, turns towards it instead: measured +0.18 m, every vehicle outside
    turned = Runs("avoid-formation", {"turn": [LITERAL[0], LITERAL[2]]}, engine="numba")
    assert _clearance(turned, "turn").min() > 0.0


# --------------------------------------------------------------------------- batching


@pytest.mark.parametrize(
    ("override", "attribute"),
    [
        ("avoidance.field=literal", lambda s: s.avoid.literal),
        ("avoidance.mu0=2", lambda s: s.avoid.mu0),
        ("perception.mode=lidar", lambda s: s.perception_lidar),
        ("lidar.max_range=5", lambda s: s.avoid.detect_range),
    ],
    ids=["field", "mu0", "perception", "detect-range"],
)
def test_batch_does_not_silently_drop_member_settings(override: str, attribute: object) -> None:
    """Either the batch is refused (ValueError), or member 1 gets its own setting.

    Regression: build_setup used member 0's perception, lidar and avoidance settings for
    the whole batch; batch_shape now refuses members that differ in them.
    """
    base = load_scenario("avoid-formation")
    variant = load_scenario("avoid-formation", [override])
    try:
        mixed = build_setup([base, variant])
    except ValueError:
        return
    alone = build_setup([variant])
    get = attribute  # type: ignore[assignment]
    assert np.atleast_1d(get(mixed))[-1] == np.atleast_1d(get(alone))[-1]  # type: ignore[operator]
