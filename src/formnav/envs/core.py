"""The batch behind every environment: B copies of a scenario on the compiled time loop.

:class:`BatchCore` packs B copies of one scenario once (:func:`formnav.sim.engine.pack`)
and advances all of them by one control period per call, through the same loop every
run goes through (:func:`formnav.sim.loop._member_steps`).  The agents' actions enter
that loop as external commands (:func:`formnav.model.control.external_command`) or as
the gains it reads; observations, rewards and episode ends are read from what the loop
records and from the run monitor's statistics (:mod:`formnav.sim.monitor`), the same
figures a run's outcome is classified from.  The Gymnasium and PettingZoo classes
(:mod:`formnav.envs.gym`, :mod:`formnav.envs.parallel`) are thin views of it.

Members are restarted one by one (the vector environment's autoreset): a restarted
member gets back its initial state and counts its own steps from the batch step at
which it restarted (``LoopParams.k_origin``), so its run is the run it would have
been alone.  Every reset ends with one control period under the paper's controller,
so that each observation, the first included, holds what the controllers computed
at the last step (the target errors are one step ``time.dt`` older than the pose).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from formnav._jit import ready
from formnav._typing import BoolArray, FloatArray, IntArray
from formnav.config import ScenarioConfig
from formnav.envs.settings import EnvSettings
from formnav.model.params import COMMAND_CODES, COMMAND_NONE
from formnav.model.penalty import braking_reach
from formnav.scenario import load_scenario
from formnav.sensing.stage import TrackStoreFull
from formnav.sim import engine as fe
from formnav.sim.run import _first_contact
from formnav.sim.state import build_setup, initial_state, member_streams

#: The law's gains that ``action: gains`` modulates, then the penalty radius.
GAIN_NAMES = ("kd", "kl", "ko", "kx", "ktheta")
#: Features of each neighbour and each perceived ellipse in an observation.
NEIGHBOUR_FEATURES = ("x", "y", "cos_dtheta", "sin_dtheta", "v", "present")
ELLIPSE_FEATURES = ("x", "y", "a", "b", "cos_2omega", "sin_2omega", "present")
#: ``action: gains`` scales ``R_int`` up to this fraction of ``R_ext`` (the penalty's
#: ramp from ``R_int`` to ``R_ext`` needs ``R_int < R_ext``).
R_INT_CAP = 0.95
#: The agent's own features, in order (target errors and target motion from the last step).
OWN_FEATURES = ("ex", "ey", "etheta", "d", "target_v", "target_c", "v", "gamma", "avoiding")


class EnvError(ValueError):
    """A scenario or settings that cannot make an environment (the message says why)."""


class StepResult(NamedTuple):
    """What one control period gives, per member ``(B, …)`` and agent ``A``."""

    observation: FloatArray  # (B, A, D) float32
    reward: FloatArray  # (B, A)
    terminated: BoolArray  # (B,)
    truncated: BoolArray  # (B,)
    outcome: tuple[str | None, ...]  # per member: the outcome that ended it, else None


def _config(scenario: ScenarioConfig | str | Path) -> ScenarioConfig:
    return scenario if isinstance(scenario, ScenarioConfig) else load_scenario(scenario)


class BatchCore:
    """B copies of a scenario stepped together, one control period per :meth:`BatchCore.step`.

    Parameters
    ----------
    scenario : ScenarioConfig, str or Path
        A packaged scenario's name, a scenario file, or a loaded configuration.
    num_envs : int
        Batch size B.
    settings : EnvSettings
    agent_ids : sequence of str, optional
        The vehicles the agents drive (default: from ``settings.agents``).
    engine : {"numba", "numpy"}
        The compiled loop, or its Python source (slow; for debugging).
    """

    def __init__(
        self,
        scenario: ScenarioConfig | str | Path,
        num_envs: int,
        settings: EnvSettings,
        agent_ids: tuple[str, ...] | None = None,
        engine: str = "numba",
    ) -> None:
        cfg = _config(scenario)
        if num_envs < 1:
            raise EnvError(f"num_envs: {num_envs} environments; use 1 or more")
        if engine not in ("numba", "numpy"):
            raise EnvError(f"engine: unknown engine {engine!r}; use numba or numpy")
        if settings.obstacles == "lidar" and cfg.perception.mode != "lidar":
            raise EnvError(
                "obstacles: 'lidar' observations need the scenario's LIDAR perception; set "
                "perception.mode: lidar in the scenario, or use obstacles: ellipses"
            )
        self.cfg, self.settings, self.num_envs = cfg, settings, num_envs
        self.interpret = engine == "numpy"
        self.ids = tuple(cfg.vehicle_ids)
        if agent_ids is None:
            agent_ids = self.ids if settings.agents == "all" else self.ids[1:]
        unknown = [a for a in agent_ids if a not in self.ids]
        if unknown or not agent_ids:
            raise EnvError(
                f"agents: {unknown or 'none'} — choose among the scenario's vehicles "
                f"{list(self.ids)}"
            )
        self.agent_ids = tuple(agent_ids)
        self.agent_index = np.asarray([self.ids.index(a) for a in self.agent_ids])
        self.dt = cfg.time.dt
        self.steps_per_action = max(1, round(settings.control_period / self.dt))
        if abs(self.steps_per_action * self.dt - settings.control_period) > 1e-9 * self.dt:
            raise EnvError(
                f"control_period: {settings.control_period} s is not a whole number of the "
                f"scenario's steps (time.dt = {self.dt} s); use e.g. "
                f"{self.steps_per_action * self.dt:g} s"
            )
        self.period = self.steps_per_action * self.dt
        self.max_steps = cfg.time.steps
        configs = (cfg,) * num_envs
        self.setup = build_setup(configs)
        # member b's noise and fault streams from the scenario's seed + b (member 0 is the
        # scenario's own run), until a reset seeds them
        n_obstacles = max(len(cfg.obstacles), 1)
        state = initial_state(configs, max_tracks=8 * n_obstacles + 16)
        self.n = state.shape[1]
        mode = COMMAND_CODES.get(settings.action, COMMAND_NONE)  # gains: no command
        ready()  # the on-disk compile cache
        if not self.interpret:
            _first_contact(self.setup, state, progress=True)  # says so when it compiles
        self.packed = fe.pack(self.setup, state, command_mode=mode)
        # a period is a few steps: the monitor's smallest clearances wait (:meth:`flush`)
        self.packed["params"] = self.packed["params"]._replace(flush_each_call=False)
        self._resettable = fe.state_arrays(self.packed)
        self._initial = [a.copy() for a, _ in self._resettable]
        ctrl = self.packed["ctrl"]
        self._base_gains = {name: getattr(ctrl, name).copy() for name in GAIN_NAMES}
        self._base_r_int = self.packed["params"].r_int.copy()
        #: ``action: gains`` scales R_int up to this (below R_ext, where Eq. (22) holds)
        self.r_int_cap = R_INT_CAP * float(cfg.penalty.r_ext)
        if settings.action == "gains":  # the braking cap must look as far as R_int may grow
            params = self.packed["params"]
            reach = braking_reach(
                max(float(self._base_r_int.max()) * settings.gain_factor, self.r_int_cap),
                float(np.max(self.packed["lim"].v_max)), float(np.min(self.packed["lim"].a_max)),
                self.dt,
            )  # fmt: skip
            self.packed["params"] = params._replace(braking_reach=max(params.braking_reach, reach))
        # only the last step of each control period is recorded (``every`` = the period):
        # the batch's steps start at 1, so a period [k, k + S) ends on a multiple of S
        self.rec = fe.record_buffers(1, num_envs, self.n)
        self.k = 1
        self.member_steps: IntArray = np.zeros(num_envs, dtype=np.int64)
        self.np_random = _jitter_stream(cfg.seed)
        self.seed_members(np.arange(1, num_envs), [cfg.seed + b for b in range(1, num_envs)])
        self._contacts = np.zeros((num_envs, self.n), dtype=np.int64)
        self.n_shapes = self.setup.shape_nodes.shape[1]
        self.beams = self.setup.lidar.beams.shape[0]
        self.max_range = float(cfg.lidar.max_range)

    @staticmethod
    def config(scenario: ScenarioConfig | str | Path) -> ScenarioConfig:
        """The scenario as a configuration (a packaged name or a file is loaded)."""
        return _config(scenario)

    # ------------------------------------------------------------------ spaces
    @property
    def action_dim(self) -> int:
        """Length of one agent's action (``gains``: five gains and ``R_int``)."""
        return len(GAIN_NAMES) + 1 if self.settings.action == "gains" else 2

    def observation_names(self) -> list[str]:
        """The name of every entry of one agent's observation, in order."""
        s = self.settings
        names = list(OWN_FEATURES)
        for j in range(s.neighbours):
            names += [f"neighbour{j}_{f}" for f in NEIGHBOUR_FEATURES]
        if s.obstacles == "lidar":
            names += [f"range{r}" for r in range(self.beams)]
        else:
            for j in range(s.ellipses):
                names += [f"ellipse{j}_{f}" for f in ELLIPSE_FEATURES]
        names += [f"shape_{name}" for name in self.cfg.formation.shapes]
        return names

    @property
    def observation_dim(self) -> int:
        """Length of one agent's observation."""
        return len(self.observation_names())

    # ------------------------------------------------------------------ episodes
    def seed(self, seed: int) -> None:
        """Reseed the start-jitter generator (its own stream of ``seed``, spawn key 3)."""
        self.np_random = _jitter_stream(seed)

    def seed_run(self, seed: int) -> None:
        """Reseed a batch of one: the start jitter and the run's noise streams from ``seed``."""
        self.seed(seed)
        self.seed_members(np.zeros(1, dtype=np.int64), [seed])

    def seed_members(self, members: IntArray, seeds: list[int | None]) -> None:
        """Reseed members' noise and fault streams as a scenario with ``seed: s`` seeds them."""
        if len(seeds) != len(members):
            raise EnvError(f"seed: {len(seeds)} seeds for {len(members)} environments")
        rngs, fault_rngs = list(self.setup.rngs), list(self.setup.fault_rngs)
        for b, seed in zip(members, seeds, strict=True):
            if seed is not None:
                rngs[b], fault_rngs[b] = member_streams(seed)
        self.setup = replace(self.setup, rngs=tuple(rngs), fault_rngs=tuple(fault_rngs))

    def restore(self, members: IntArray) -> None:
        """Members ``members`` back to their initial state, their runs starting at this step."""
        if members.size == 0:
            return
        if members.size == self.num_envs:
            self.k = 1  # a whole-batch reset (the members' own steps start at 0 all the same)
        for (array, axis), initial in zip(self._resettable, self._initial, strict=True):
            if axis == 0:
                array[members] = initial[members]
            else:
                array[:, members] = initial[:, members]
        params = self.packed["params"]
        params.k_origin[members] = self.k
        params.command[members] = np.nan
        for name in GAIN_NAMES:
            getattr(self.packed["ctrl"], name)[members] = self._base_gains[name][members]
        params.r_int[members] = self._base_r_int[members]
        self.member_steps[members] = 0
        self._contacts[members] = 0
        self._jitter(members)

    def _jitter(self, members: IntArray) -> None:
        s = self.settings
        if s.start_jitter == 0.0 and s.start_jitter_theta == 0.0:
            return
        x, y, th = self.packed["st"][:3]
        shape = (members.size, self.n)
        dx = self.np_random.uniform(-s.start_jitter, s.start_jitter, shape)
        dy = self.np_random.uniform(-s.start_jitter, s.start_jitter, shape)
        dth = self.np_random.uniform(-s.start_jitter_theta, s.start_jitter_theta, shape)
        x[members] += dx
        y[members] += dy
        th[members] = np.angle(np.exp(1j * (th[members] + dth)))
        work, stats = self.packed["work"], self.packed["stats"]
        work[8][members], work[9][members], work[10][members] = (
            x[members], y[members], th[members],
        )  # fmt: skip
        stats.progress_x[members], stats.progress_y[members] = x[members], y[members]

    # ------------------------------------------------------------------ stepping
    def step(self, actions: FloatArray | None, restart: BoolArray | None = None) -> StepResult:
        """One control period of every member.

        ``actions`` ``(B, A, action_dim)`` in ``[−1, 1]`` (clipped; ``None``: the paper's
        controller drives every vehicle).  Members in ``restart`` are restored first and
        run the paper's controller over this period (their reset).
        """
        restart_idx = np.flatnonzero(restart) if restart is not None else np.zeros(0, int)
        self.restore(restart_idx)
        params = self.packed["params"]
        params.command[:] = np.nan
        acting = np.ones(self.num_envs, dtype=bool)
        acting[restart_idx] = False
        a = None
        if actions is not None:
            a = np.clip(np.asarray(actions, dtype=np.float64), -1.0, 1.0)
            expected = (self.num_envs, len(self.agent_ids), self.action_dim)
            if a.shape != expected:
                raise EnvError(f"actions: shape {a.shape}, expected {expected}")
            if np.isnan(a).any():
                raise EnvError("actions: NaN in the actions; every action must be a number")
            self._apply(a, acting)
        k0, k1, every = self.k, self.k + self.steps_per_action, self.steps_per_action
        try:
            fe.advance(
                self.packed, self.setup, k0, k1, every, self.rec, s0=(k1 - 1) // every,
                interpret=self.interpret,
            )  # fmt: skip
        except TrackStoreFull as exc:
            raise EnvError(
                f"a fleet perceived more obstacle tracks than its store holds ({exc.args[0]}); "
                "the environment cannot enlarge it mid-episode: lower lidar.max_range or "
                "simplify the scenario's obstacles"
            ) from None
        self.k = k1
        self.member_steps += self.steps_per_action
        effort = np.zeros((self.num_envs, len(self.agent_ids)))
        if a is not None:
            effort = np.where(acting[:, None], (a * a).sum(axis=-1), 0.0)
        return self._result(effort, restart_idx)

    def _apply(self, a: FloatArray, acting: BoolArray) -> None:
        idx, s = self.agent_index, self.settings
        params, lim = self.packed["params"], self.packed["lim"]
        rows = np.flatnonzero(acting)
        if s.action == "gains":
            factor = s.gain_factor ** a[rows]
            ctrl = self.packed["ctrl"]
            sub = np.ix_(rows, idx)
            for j, name in enumerate(GAIN_NAMES):
                getattr(ctrl, name)[sub] = self._base_gains[name][sub] * factor[..., j]
            r_int = self._base_r_int[sub] * factor[..., len(GAIN_NAMES)]
            params.r_int[sub] = np.minimum(r_int, self.r_int_cap)  # Eq. (22) needs R_int < R_ext
            return
        sub = np.ix_(rows, idx)
        if s.action == "direct":
            u_v = 0.5 * (a[rows, :, 0] + 1.0) * lim.v_max[sub]
            u_g = a[rows, :, 1] * lim.gamma_max[sub]
        else:
            u_v = a[rows, :, 0] * s.residual_v
            u_g = a[rows, :, 1] * s.residual_gamma
        cmd = params.command
        cmd[rows[:, None], idx[None, :], 0] = u_v
        cmd[rows[:, None], idx[None, :], 1] = u_g

    def flush(self) -> None:
        """Look at the monitor's waiting poses for the smallest clearances.

        Before reading the smallest clearances of ``packed["stats"]``; nothing the
        environments report depends on them.
        """
        fe.flush(self.packed, interpret=self.interpret)

    # ------------------------------------------------------------------ reading
    def info(self, res: StepResult, b: int = 0) -> dict[str, Any]:
        """Member ``b``'s info dictionary: its time ``t`` and, where it ended, its ``outcome``."""
        info: dict[str, Any] = {"t": float(self.member_steps[b] * self.dt)}
        if res.outcome[b] is not None:
            info["outcome"] = res.outcome[b]
        return info

    def _last(self, name: str) -> FloatArray:
        """Field ``name`` ``(B, N)`` of the period's last step (the one recorded)."""
        return fe.last_sample(self.rec, name)

    def observe(self) -> FloatArray:
        """Every agent's observation ``(B, A, D)`` (float32; vehicle frame, SI units)."""
        s, idx = self.settings, self.agent_index
        x, y, th, v, gam = (np.asarray(a) for a in self.packed["st"][:5])
        parts = [self._last(name)[:, idx] for name in OWN_FEATURES[:6]]
        parts += [v[:, idx], gam[:, idx]]
        avoiding = self.packed["avoid"].active.astype(np.float64)
        parts.append(np.repeat(avoiding[:, None], idx.size, axis=1))
        own = np.stack(parts, axis=-1)
        c, sn = np.cos(th[:, idx]), np.sin(th[:, idx])
        blocks = [own, self._neighbours(x, y, th, v, c, sn)]
        if s.obstacles == "lidar":
            ranges = self.packed["lid"].ranges[:, idx, :]
            blocks.append(np.minimum(ranges, self.max_range))
        else:
            blocks.append(self._ellipses(x[:, idx], y[:, idx], th[:, idx], c, sn))
        shape = self.packed["fs"].shape
        blocks.append(np.eye(self.n_shapes)[shape][:, None, :].repeat(idx.size, axis=1))
        return np.concatenate(blocks, axis=-1).astype(np.float32)

    def _neighbours(
        self, x: FloatArray, y: FloatArray, th: FloatArray, v: FloatArray, c: FloatArray,
        sn: FloatArray,
    ) -> FloatArray:  # fmt: skip
        k_max, idx = self.settings.neighbours, self.agent_index
        b_size, a_n = x.shape[0], idx.size
        out = np.zeros((b_size, a_n, k_max, len(NEIGHBOUR_FEATURES)))
        if k_max == 0:
            return out.reshape(b_size, a_n, 0)
        dx = x[:, None, :] - x[:, idx, None]  # (B, A, N)
        dy = y[:, None, :] - y[:, idx, None]
        dist = np.hypot(dx, dy)
        dist[:, np.arange(a_n), idx] = np.inf  # not its own neighbour
        order = np.argsort(dist, axis=-1, kind="stable")[..., : min(k_max, self.n - 1)]
        take = np.take_along_axis
        odx, ody = take(dx, order, -1), take(dy, order, -1)
        cc, ss = c[..., None], sn[..., None]
        dth = take(th[:, None, :].repeat(a_n, 1), order, -1) - th[:, idx, None]
        m = order.shape[-1]
        out[..., :m, 0] = cc * odx + ss * ody
        out[..., :m, 1] = -ss * odx + cc * ody
        out[..., :m, 2], out[..., :m, 3] = np.cos(dth), np.sin(dth)
        out[..., :m, 4] = take(v[:, None, :].repeat(a_n, 1), order, -1)
        out[..., :m, 5] = 1.0
        return out.reshape(b_size, a_n, -1)

    def _perceived(self) -> tuple[FloatArray, IntArray]:
        """The ellipses the controllers see ``(B, K, 5)`` and their counts ``(B,)``."""
        if self.cfg.perception.mode == "lidar":
            sto = self.packed["sto"]
            return sto.ellipses, sto.meta[:, 0]
        return self.packed["obstacles"], self.packed["params"].n_obstacles

    def _ellipses(
        self, x: FloatArray, y: FloatArray, th: FloatArray, c: FloatArray, sn: FloatArray
    ) -> FloatArray:  # fmt: skip
        m_max = self.settings.ellipses
        b_size, a_n = x.shape
        out = np.zeros((b_size, a_n, m_max, len(ELLIPSE_FEATURES)))
        ell, count = self._perceived()
        if m_max == 0 or ell.shape[1] == 0:
            return out.reshape(b_size, a_n, -1)
        ex, ey = ell[:, None, :, 0] - x[..., None], ell[:, None, :, 1] - y[..., None]
        # nearest first by the centre distance less the larger semi-axis
        rank = np.hypot(ex, ey) - ell[:, None, :, 2]
        valid = np.arange(ell.shape[1])[None, :] < count[:, None]
        rank = np.where(valid[:, None, :], rank, np.inf)
        order = np.argsort(rank, axis=-1, kind="stable")[..., :m_max]
        take = np.take_along_axis
        m = order.shape[-1]
        ox, oy = take(ex, order, -1), take(ey, order, -1)
        cc, ss = c[..., None], sn[..., None]
        present = np.isfinite(take(rank, order, -1))
        sel = np.take_along_axis(ell[:, None, :, :].repeat(a_n, 1), order[..., None], 2)
        dom = 2.0 * (sel[..., 4] - th[..., None])
        feats = np.stack(
            (cc * ox + ss * oy, -ss * ox + cc * oy, sel[..., 2], sel[..., 3], np.cos(dom),
             np.sin(dom), np.ones_like(ox)), axis=-1,
        )  # fmt: skip
        out[..., :m, :] = np.where(present[..., None], feats, 0.0)
        return out.reshape(b_size, a_n, -1)

    def state(self) -> FloatArray:
        """The global state ``(B, S)`` for centralised training.

        Every vehicle's position, heading (cos, sin), speed, steering and distance to its
        node or goal, in the world frame, then the shape in force (one-hot).
        """
        x, y, th, v, gam = (np.asarray(a) for a in self.packed["st"][:5])
        goal = self.packed["stats"].goal_d
        fleet = np.stack((x, y, np.cos(th), np.sin(th), v, gam, goal), axis=-1)
        shape = np.eye(self.n_shapes)[self.packed["fs"].shape]
        return np.concatenate((fleet.reshape(self.num_envs, -1), shape), axis=-1).astype(np.float32)

    @property
    def state_dim(self) -> int:
        """Length of :meth:`state`."""
        return int(7 * self.n + self.n_shapes)

    def _result(self, effort: FloatArray, restarted: IntArray) -> StepResult:
        s, w, idx = self.settings, self.settings.reward, self.agent_index
        st = self.packed["stats"]
        x, y = self.packed["st"][0], self.packed["st"][1]
        # a contact at the period's last step, or one that began during the period
        episodes = st.obstacle_contacts + (
            st.pair_contacts + st.pair_contacts.transpose(0, 2, 1)
        ).sum(-1)
        touching = st.touching | (st.pair_touching | st.pair_touching.transpose(0, 2, 1)).any(-1)
        touching = touching | (episodes > self._contacts)
        self._contacts = episodes
        dist = np.hypot(x[:, None, :] - x[:, :, None], y[:, None, :] - y[:, :, None])
        r_int = self._base_r_int  # the scenario's radii (gains actions cannot shrink the breach)
        radius = np.minimum(r_int[:, None, :], r_int[:, :, None])
        np.einsum("bii->bi", dist)[...] = np.inf
        breach = (dist < radius).any(-1)
        ended = {
            "non_finite": np.isfinite(st.t_non_finite),
            "collision": np.isfinite(st.t_collision),
            "deadlock": np.isfinite(st.t_deadlock),
            "success": st.settled.all(axis=1),
        }
        terminated = np.zeros(self.num_envs, dtype=bool)
        outcome: list[str | None] = [None] * self.num_envs
        for name in ("non_finite", "collision", "deadlock", "success"):
            if name in s.terminate_on:
                new = ended[name] & ~terminated
                for b in np.flatnonzero(new):
                    outcome[b] = name
                terminated |= new
        truncated = ~terminated & (self.member_steps >= self.max_steps)
        for b in np.flatnonzero(truncated):
            outcome[b] = "timeout"
        period = self.period
        etheta = np.abs(self._last("etheta")[:, idx])
        reward = (
            -w.distance * st.goal_d[:, idx] * period
            - w.heading * etheta * period
            - w.effort * effort
            - w.collision * touching[:, idx]
            - w.breach * breach[:, idx] * period
            + w.success * (np.asarray([o == "success" for o in outcome])[:, None])
        )
        reward = np.where(np.isfinite(reward), reward, -w.collision)
        reward[restarted] = 0.0
        terminated[restarted] = False
        truncated[restarted] = False
        for b in restarted:
            outcome[b] = None
        return StepResult(self.observe(), reward, terminated, truncated, tuple(outcome))


def _jitter_stream(seed: int) -> np.random.Generator:
    """The start-jitter generator of ``seed``: a stream of its own (not a run's noise stream)."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(3,)))
