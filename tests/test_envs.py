"""The learning environments: the official checkers, and that they run the one loop faithfully."""

from __future__ import annotations

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium", reason="the envs extra (gymnasium) is not installed")
pettingzoo = pytest.importorskip(
    "pettingzoo", reason="the envs extra (pettingzoo) is not installed"
)

from gymnasium.utils.env_checker import check_env  # noqa: E402
from pettingzoo.test import parallel_api_test, parallel_seed_test  # noqa: E402

from formnav import load_scenario, simulate  # noqa: E402
from formnav.envs import (  # noqa: E402
    EnvSettings,
    EnvSettingsError,
    FormationEnv,
    FormationParallelEnv,
    FormationVectorEnv,
)
from formnav.envs.core import BatchCore, EnvError  # noqa: E402
from formnav.envs.settings import env_settings  # noqa: E402

#: A short scenario with an obstacle and a reconfiguration (every stage runs).
SHORT = ["time.duration=30"]


def _short(name: str = "avoid-formation", extra: tuple[str, ...] = ()) -> object:
    return load_scenario(name, [*SHORT, *extra])


# ------------------------------------------------------------------ official checkers
@pytest.mark.filterwarnings("ignore:.*Box observation space:UserWarning")
@pytest.mark.parametrize("action", ["residual", "direct", "gains"])
def test_gymnasium_check_env(action: str) -> None:
    check_env(FormationEnv(_short(), action=action, start_jitter=0.3), skip_render_check=True)


def test_pettingzoo_parallel_api_test() -> None:
    parallel_api_test(FormationParallelEnv(_short(), start_jitter=0.3), num_cycles=400)


def test_pettingzoo_parallel_seed_test() -> None:
    parallel_seed_test(lambda: FormationParallelEnv(_short(), start_jitter=0.3))


def test_pettingzoo_api_with_the_leader_as_an_agent() -> None:
    env = FormationParallelEnv(_short(), agents="all")
    assert env.possible_agents == ["L", "F1", "F2"]
    parallel_api_test(env, num_cycles=50)


# ------------------------------------------------------------------ faithful to the loop
def test_zero_residuals_reproduce_the_run_bit_for_bit() -> None:
    """The environment steps the same loop: zero residuals are the paper's run, exactly."""
    cfg = load_scenario("avoid-formation", ["time.duration=60"])
    core = BatchCore(cfg, 2, env_settings(terminate_on=()))
    core.step(None, restart=np.ones(2, dtype=bool))
    steps = 1
    while True:
        res = core.step(np.zeros((2, 2, 2)))
        steps += 1
        if res.truncated.all():
            break
    assert steps * core.steps_per_action == cfg.time.steps
    log = simulate(cfg)
    for name, ours in zip(("x", "y", "theta", "v", "gamma"), core.packed["st"], strict=False):
        theirs = getattr(log.final, name)[0]
        np.testing.assert_array_equal(ours[0], theirs, err_msg=name)
        np.testing.assert_array_equal(ours[1], theirs, err_msg=name)
    core.flush()  # the clearances' pending steps, evaluated as a run evaluates them
    ours_st, theirs_st = core.packed["stats"], log.final.stats
    for name in ("min_pair", "min_clearance", "min_fp"):
        ours, theirs = getattr(ours_st, name), getattr(theirs_st, name)
        np.testing.assert_array_equal(ours[1], theirs[0], err_msg=name)
    for name in ("max_gamma_step", "path"):  # per-vehicle records
        ours, theirs = ours_st.vehicle[name], theirs_st.vehicle[name]
        np.testing.assert_array_equal(ours[1], theirs[0], err_msg=name)
    assert res.outcome == ("timeout", "timeout")


def test_a_restarted_member_runs_as_if_it_were_alone() -> None:
    """Autoreset restarts one member mid-batch: its episode equals a fresh environment's."""
    vec = FormationVectorEnv(_short(), num_envs=3, action="direct")
    rng = np.random.default_rng(4)
    vec.reset(seed=0)
    for _ in range(25):  # members 0 and 2 run on; member 1 is restarted below
        vec.step(rng.uniform(-1, 1, (3, 2)))
    vec._ended[1] = True  # as if its episode had ended at the last step
    actions = rng.uniform(-1, 1, (40, 3, 2))
    obs_vec = [vec.step(actions[0])[0][1]]
    for a in actions[1:]:
        obs_vec.append(vec.step(a)[0][1])
    alone = FormationEnv(_short(), action="direct")
    obs_alone = [alone.reset(seed=1)[0]]
    for a in actions[1:]:
        obs_alone.append(alone.step(a[1])[0])
    np.testing.assert_array_equal(np.asarray(obs_vec), np.asarray(obs_alone))


def test_direct_commands_drive_the_vehicle_within_its_limits() -> None:
    cfg = _short()
    env = FormationEnv(cfg, agent="F1", action="direct")
    env.reset(seed=0)
    v_max, g_max = cfg.vehicle.v_max, cfg.vehicle.gamma_max
    for _ in range(60):  # full speed, full left lock
        env.step(np.array([1.0, 1.0]))
    v, gamma = (float(a[0, 1]) for a in env.core.packed["st"][3:5])
    assert v == pytest.approx(v_max)
    assert gamma == pytest.approx(g_max)
    for _ in range(60):  # stop: the acceleration limit brings it to 0, not below v_min
        env.step(np.array([-1.0, 0.0]))
    assert float(env.core.packed["st"][3][0, 1]) == 0.0


def test_gains_actions_scale_the_gains_and_r_int_within_the_factor() -> None:
    env = FormationEnv(_short(), agent="F2", action="gains", gain_factor=2.0)
    env.reset(seed=0)
    base = env.core._base_gains["kd"][0, 2], env.core._base_r_int[0, 2]
    env.step(np.array([1.0, 0, 0, 0, 0, -1.0]))
    assert env.core.packed["ctrl"].kd[0, 2] == pytest.approx(2.0 * base[0])
    assert env.core.packed["params"].r_int[0, 2] == pytest.approx(0.5 * base[1])
    assert env.core.packed["ctrl"].kd[0, 1] == pytest.approx(env.core._base_gains["kd"][0, 1])
    env.step(np.array([0, 0, 0, 0, 0, 1.0]))  # 2 × R_int would pass R_ext: held below it
    r_ext = env.core.cfg.penalty.r_ext
    assert env.core.packed["params"].r_int[0, 2] == pytest.approx(0.95 * r_ext)
    assert 2.0 * base[1] > r_ext


def test_an_unseeded_reset_draws_new_starts_and_a_seeded_one_repeats() -> None:
    env = FormationEnv(_short(), start_jitter=0.5, start_jitter_theta=0.2)
    first = env.reset(seed=5)[0]
    second = env.reset()[0]
    again = env.reset(seed=5)[0]
    np.testing.assert_array_equal(first, again)
    assert not np.array_equal(first, second)


def test_members_draw_their_own_noise_by_default() -> None:
    lidar = ("perception.mode=lidar", "lidar.noise_sigma=0.05")
    core = BatchCore(_short(extra=lidar), 2, env_settings(obstacles="lidar"))
    core.step(None, restart=np.ones(2, dtype=bool))
    for _ in range(3):
        core.step(None)
    ranges = core.packed["lid"].ranges
    assert not np.array_equal(ranges[0], ranges[1])


def test_stepping_after_the_end_is_a_clear_error() -> None:
    env = FormationParallelEnv(_short(extra=("time.duration=0.3",)))
    env.reset(seed=0)
    while env.agents:
        env.step({a: np.zeros(2) for a in env.agents})
    with pytest.raises(EnvError, match="reset"):
        env.step({})


def test_a_collision_terminates_with_the_penalty() -> None:
    """F1 steered at full speed into the stopped leader: the episode ends as a collision."""
    env = FormationParallelEnv(_short(), action="direct", agents="all")
    obs, _ = env.reset(seed=0)
    names = env.observation_names
    bx, by = names.index("neighbour0_x"), names.index("neighbour0_y")
    ended = None
    for _ in range(300):
        o = obs["F1"]  # steer at the nearest vehicle
        steer = float(np.clip(2.0 * np.arctan2(o[by], o[bx]), -1.0, 1.0))
        stop = np.array([-1.0, 0.0])
        obs, rewards, term, trunc, infos = env.step(
            {"L": stop, "F1": np.array([1.0, steer]), "F2": stop}
        )
        if any(term.values()) or any(trunc.values()):
            ended = infos["F1"]["outcome"], rewards
            break
    assert ended is not None, "the episode never ended"
    assert ended[0] == "collision", ended
    assert ended[1]["F1"] < -50.0
    assert env.agents == []


def test_success_terminates_with_the_bonus() -> None:
    env = FormationEnv(load_scenario("avoid-formation"))
    env.reset(seed=0)
    for _ in range(2000):
        _, reward, term, trunc, info = env.step(np.zeros(2))
        if term or trunc:
            break
    assert info["outcome"] == "success"
    assert reward > 50.0


def test_observation_names_match_the_vector_and_the_frame() -> None:
    env = FormationEnv(_short(), agent="F1", neighbours=2, ellipses=2)
    obs, _ = env.reset(seed=0)
    names = env.observation_names
    assert len(names) == obs.shape[0] == env.observation_space.shape[0]
    value = dict(zip(names, obs.tolist(), strict=True))
    # F1 starts behind-left of the leader ((-4, 2) in the leader's frame, heading 0)
    assert value["neighbour0_present"] == 1.0
    x, y, th = (env.core.packed["st"][j][0] for j in range(3))
    near = int(np.argsort(np.hypot(x - x[1], y - y[1]))[1])
    dx, dy = x[near] - x[1], y[near] - y[1]
    assert value["neighbour0_x"] == pytest.approx(np.cos(th[1]) * dx + np.sin(th[1]) * dy, abs=1e-5)
    assert value["ellipse0_present"] == 1.0
    # the scenario's one obstacle, an ellipse of semi-axes 3 and 1.5 m, as the oracle sees it
    assert (value["ellipse0_a"], value["ellipse0_b"]) == pytest.approx((3.0, 1.5), abs=1e-6)
    assert value["ellipse1_present"] == 0.0


def test_numpy_engine_gives_the_same_episode() -> None:
    actions = np.random.default_rng(2).uniform(-1, 1, (15, 2))
    runs = []
    for engine in ("numba", "numpy"):
        env = FormationEnv(_short(), engine=engine)
        obs = [env.reset(seed=3)[0]]
        obs += [env.step(a)[0] for a in actions]
        runs.append(np.asarray(obs))
    np.testing.assert_allclose(runs[0], runs[1], rtol=1e-6, atol=1e-6)


# ------------------------------------------------------------------ bad input
def test_unknown_setting_names_the_key() -> None:
    with pytest.raises(EnvSettingsError, match="actoin"):
        FormationEnv(_short(), actoin="direct")


def test_impossible_values_name_the_key() -> None:
    with pytest.raises(EnvSettingsError, match="control_period"):
        env_settings(control_period=-1.0)
    with pytest.raises(EnvSettingsError, match="terminate_on"):
        env_settings(terminate_on=("crash",))
    assert EnvSettings().action == "residual"


def test_lidar_observations_need_lidar_perception() -> None:
    with pytest.raises(EnvError, match=r"perception\.mode: lidar"):
        FormationEnv(_short(), obstacles="lidar")


def test_unknown_agent_lists_the_vehicles() -> None:
    with pytest.raises(EnvError, match="F1"):
        FormationEnv(_short(), agent="F9")


def test_a_control_period_off_the_step_grid_is_refused() -> None:
    with pytest.raises(EnvError, match="control_period"):
        FormationEnv(_short(), control_period=0.105)


def test_wrong_action_shape_is_an_error() -> None:
    env = FormationEnv(_short())
    env.reset(seed=0)
    with pytest.raises(EnvError, match="shape"):
        env.core.step(np.zeros((1, 1, 3)))
    with pytest.raises(EnvError, match="shape"):
        env.step(np.zeros(3))
    vec = FormationVectorEnv(_short(), num_envs=2)
    vec.reset(seed=0)
    with pytest.raises(EnvError, match="shape"):
        vec.step(np.zeros(4))
