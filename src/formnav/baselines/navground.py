"""navground's ORCA, HL and HRVO behaviours driving formnav's vehicles.

`navground <https://idsia-robotics.github.io/navground/>`_ (its Python package, the
``baselines`` extra) supplies the behaviours; formnav supplies the vehicles, the
obstacles, the formation's virtual targets and the time loop.  Each vehicle of each
batch member gets one behaviour with navground's bicycle kinematics (the vehicle's
wheelbase, speed and steering limits, no reverse) and sees:

* itself as a disc at its footprint's centre, of the radius that holds the footprint;
* the fleet's other vehicles as discs with their velocities (``Neighbor``);
* the scenario's obstacles: circles as discs, rectangles and polygons as their edges,
  ellipses as the edges of a circumscribed polygon (``ellipse_sides`` sides);
* its target: the leader its goal or reference motion, a follower its virtual target
  (the node the formation block computed, eqs. (15)–(19)), as the velocity
  ``v_T e_T + k (p_T − p)``, or as a point to reach when the target does not move
  (approached no faster than the speed from which the vehicle can brake before it).

The behaviour returns a speed and a yaw rate ``(v, ω)``; the vehicle is commanded
``(v, atan(ω L / v))`` and formnav's limits and integration act on it as on the paper's
law's output.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from formnav._typing import FloatArray
from formnav.baselines.cbf import barrier_point, disc_geometry
from formnav.baselines.settings import NAVGROUND_TYPES, NavgroundSettings


def _navground() -> Any:
    try:
        import navground.core as core
    except ModuleNotFoundError:
        raise ModuleNotFoundError(
            "the navground controllers need navground: pip install 'formnav[baselines]'"
        ) from None
    return core


def obstacle_primitives(
    spec: Any, sides: int
) -> tuple[list[tuple[float, float, float]], list[tuple[float, ...]]]:
    """One scenario obstacle as navground discs ``(x, y, r)`` and segments ``(x1, y1, x2, y2)``.

    An ellipse becomes the polygon of ``sides`` sides whose edges touch it from outside
    (its vertices at ``1/cos(π/sides)`` times the ellipse's radius), so the polygon holds it.

    >>> from types import SimpleNamespace as S
    >>> discs, segs = obstacle_primitives(S(kind="circle", center=(1.0, 2.0), radius=0.5), 8)
    >>> discs, segs
    ([(1.0, 2.0, 0.5)], [])
    """
    from formnav.sensing.world import rectangle_vertices

    kind = spec.kind
    if kind == "circle":
        return [(float(spec.center[0]), float(spec.center[1]), float(spec.radius))], []
    if kind == "ellipse":
        grow = 1.0 / math.cos(math.pi / sides)
        t = np.linspace(0.0, 2.0 * math.pi, sides, endpoint=False) + math.pi / sides
        c, s = math.cos(spec.omega), math.sin(spec.omega)
        ex, ey = grow * spec.a * np.cos(t), grow * spec.b * np.sin(t)
        verts = np.column_stack(
            (spec.center[0] + c * ex - s * ey, spec.center[1] + s * ex + c * ey)
        )
    elif kind == "rectangle":
        verts = rectangle_vertices(
            spec.center[0], spec.center[1], spec.length, spec.width, spec.omega
        )
    else:
        verts = np.asarray(spec.vertices, dtype=np.float64)
    nxt = np.roll(verts, -1, axis=0)
    return [], [
        (float(a), float(b), float(c2), float(d))
        for (a, b), (c2, d) in zip(verts, nxt, strict=True)
    ]


class NavgroundFleets:
    """One navground behaviour per vehicle of every batch member.

    Parameters
    ----------
    kind : {"orca", "hl", "hrvo"}
    configs : sequence of ScenarioConfig
        The batch members (their vehicles, limits and obstacles).
    settings : NavgroundSettings
    """

    def __init__(self, kind: str, configs: Any, settings: NavgroundSettings) -> None:
        core = _navground()
        from navground.core import kinematics

        self.core, self.settings = core, settings
        self.behaviors: list[list[Any]] = []
        self.a_max = np.array([float(c.vehicle.a_max) for c in configs])
        self.ahead, self.radius = disc_geometry(configs)
        for b, cfg in enumerate(configs):
            veh = cfg.vehicle
            discs: list[Any] = []
            lines: list[Any] = []
            for spec in cfg.obstacles:
                d, s = obstacle_primitives(spec, settings.ellipse_sides)
                discs += [core.Disc((x, y), r) for x, y, r in d]
                lines += [core.LineSegment((x1, y1), (x2, y2)) for x1, y1, x2, y2 in s]
            row = []
            for i in range(len(cfg.vehicle_ids)):
                v_max = cfg.effective_v_max(i)
                # use_velocity_norm: a car whose desired velocity points behind it drives
                # forward at that speed while turning (the projection would be 0: it would
                # stop for good, since it cannot reverse)
                kin = kinematics.BicycleKinematics(
                    max_speed=v_max, max_backward_speed=0.0, axis=float(veh.wheelbase),
                    max_steering_angle=float(veh.gamma_max), use_velocity_norm=True,
                )  # fmt: skip
                beh = core.Behavior.make_type(NAVGROUND_TYPES[kind])
                beh.kinematics = kin
                beh.radius = float(self.radius[b])
                beh.optimal_speed = v_max
                beh.horizon = settings.horizon
                beh.safety_margin = settings.safety_margin
                if beh.has("time_horizon"):
                    beh.set("time_horizon", settings.time_horizon)
                env = beh.environment_state
                env.static_obstacles = discs
                env.line_obstacles = lines
                row.append(beh)
            self.behaviors.append(row)

    def commands(
        self,
        members: Any,
        pose: tuple[FloatArray, FloatArray, FloatArray, FloatArray],
        target: tuple[FloatArray, FloatArray, FloatArray, FloatArray],
        period: float,
        wheelbase: FloatArray,
        gamma_max: FloatArray,
    ) -> tuple[FloatArray, FloatArray]:
        """Speed and steering ``(B, N)`` of every vehicle of ``members`` (NaN elsewhere).

        ``pose`` = ``(x, y, θ, v)`` of the rear axles, ``target`` = ``(x_T, y_T, θ_T, v_T)``.
        """
        core, s = self.core, self.settings
        x, y, th, v = pose
        tx, ty, tth, tv = target
        cx, cy = barrier_point(x, y, th, self.ahead[:, None])  # the discs' centres
        vx, vy = v * np.cos(th), v * np.sin(th)
        # desired velocity of each vehicle: feed-forward of its target plus the position error
        wx = tv * np.cos(tth) + s.tracking_gain * (tx - x)
        wy = tv * np.sin(tth) + s.tracking_gain * (ty - y)
        still = np.abs(tv) < 1e-6
        out_v = np.full(x.shape, np.nan)
        out_g = np.full(x.shape, np.nan)
        relative = core.Frame.relative
        for b in members:
            row = self.behaviors[b]
            n = len(row)
            discs = [
                core.Neighbor((float(cx[b, j]), float(cy[b, j])), float(self.radius[b]),
                              (float(vx[b, j]), float(vy[b, j])), j)
                for j in range(n)
            ]  # fmt: skip
            for i, beh in enumerate(row):
                beh.pose = core.Pose2((float(cx[b, i]), float(cy[b, i])), float(th[b, i]))
                beh.twist = core.Twist2(
                    (float(vx[b, i]), float(vy[b, i])), 0.0, frame=core.Frame.absolute
                )
                beh.environment_state.neighbors = discs[:i] + discs[i + 1 :]
                if still[b, i]:  # a point, approached at the speed it can still brake from
                    gx = float(tx[b, i] + self.ahead[b] * np.cos(tth[b, i]))
                    gy = float(ty[b, i] + self.ahead[b] * np.sin(tth[b, i]))
                    gap = math.hypot(gx - cx[b, i], gy - cy[b, i])
                    speed = math.sqrt(2.0 * self.a_max[b] * max(gap - s.arrival_tolerance, 0.0))
                    beh.target = core.Target(
                        position=(gx, gy), speed=min(speed, beh.optimal_speed),
                        position_tolerance=s.arrival_tolerance,
                    )  # fmt: skip
                else:
                    speed = max(math.hypot(wx[b, i], wy[b, i]), 1e-9)
                    beh.target = core.Target(
                        direction=(float(wx[b, i] / speed), float(wy[b, i] / speed)),
                        speed=float(speed),
                    )
                cmd = beh.compute_cmd(period, frame=relative)
                speed_cmd, omega = float(cmd.velocity[0]), float(cmd.angular_speed)
                out_v[b, i] = max(speed_cmd, 0.0)
                moving = speed_cmd > 1e-6  # a car that does not move does not turn
                gam = math.atan(omega * wheelbase[b, i] / speed_cmd) if moving else 0.0
                out_g[b, i] = min(max(gam, -gamma_max[b, i]), gamma_max[b, i])
        return out_v, out_g
