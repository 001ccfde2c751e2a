"""Scenario schema: the one home of every default.

A scenario file (YAML) is validated into the frozen :class:`ScenarioConfig`.
Inside, everything is SI and radians; angle keys may be written in degrees at
this boundary only, with the ``_deg`` suffix (``gamma_max_deg: 30``), and are
converted on load.  Unknown keys, wrong types, NaN/Inf and out-of-range values
are rejected; :mod:`formnav.scenario` turns the errors into messages that name
the key path and the fix.

The kernels never see these models: :func:`vehicle_limits`,
:func:`control_params` and :func:`stop_rule` turn them into the small numeric
records of :mod:`formnav.model.params`.
"""

from __future__ import annotations

import difflib
import math
import types as types_mod
import typing
from typing import Annotated, Any, ClassVar, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator
from pydantic_core import PydanticCustomError

from formnav.model.params import (
    CURVATURE_CODES,
    DEADLOCK_CODES,
    ControlParams,
    FaultParams,
    SafetyParams,
    StopRule,
    VehicleLimits,
)

__all__ = [
    "PRESETS",
    "ActuatorFault",
    "AvoidanceConfig",
    "CircleObstacle",
    "CircleTarget",
    "ControlConfig",
    "CorridorConfig",
    "EllipseObstacle",
    "FaultsConfig",
    "FleetConfig",
    "FollowerSpec",
    "FollowersConfig",
    "FormationConfig",
    "GainsConfig",
    "LeaderLinkFault",
    "LidarConfig",
    "LineTarget",
    "LocalizationFault",
    "PathTarget",
    "PenaltyConfig",
    "PerceptionConfig",
    "PolygonObstacle",
    "RectangleObstacle",
    "SafetyConfig",
    "ScenarioConfig",
    "SfrConfig",
    "ShapeConfig",
    "SineTarget",
    "StartState",
    "StaticTarget",
    "StopRuleConfig",
    "SwitchConfig",
    "TimeConfig",
    "VehicleConfig",
    "VehicleSpec",
    "control_params",
    "fault_params",
    "safety_params",
    "stop_rule",
    "vehicle_limits",
]

#: Largest number of steps a single run may have (protects against dt typos).
MAX_STEPS = 50_000_000


def _did_you_mean(word: str, choices: list[str]) -> str:
    close = difflib.get_close_matches(word, choices, n=1, cutoff=0.5)
    if close:
        return f"; did you mean '{close[0]}'?"
    return f"; allowed keys: {', '.join(sorted(choices))}"


def field_error(path: str, message: str) -> PydanticCustomError:
    """Build a validation error that points at ``path`` below the current model."""
    return PydanticCustomError("formnav_field", "{message}", {"path": path, "message": message})


def _check_degree_bounds(model: type[BaseModel], name: str, key: str, value: float) -> None:
    """Range-check an angle given in degrees against its field's bounds, in degrees."""
    checks = {"gt": (float.__gt__, ">"), "ge": (float.__ge__, "≥"),
              "lt": (float.__lt__, "<"), "le": (float.__le__, "≤")}  # fmt: skip
    for meta in model.model_fields[name].metadata:
        for attr, (ok, sym) in checks.items():
            bound = getattr(meta, attr, None)
            if bound is None:
                continue
            limit = math.degrees(float(bound))
            if not ok(value, limit):
                raise field_error(key, f"must be {sym} {limit:g}° (got {value:g})")


class _Model(BaseModel):
    """Base of every schema model: strict keys, finite numbers, ``*_deg`` angles."""

    model_config = ConfigDict(
        extra="forbid", frozen=True, allow_inf_nan=False, validate_default=True
    )
    #: Field names holding angles [rad]; each may also be given as ``<name>_deg``.
    angle_fields: ClassVar[tuple[str, ...]] = ()

    @model_validator(mode="before")
    @classmethod
    def _boundary(cls, data: Any) -> Any:
        if not isinstance(data, dict):
            return data
        data = dict(data)
        for name in cls.angle_fields:
            key = f"{name}_deg"
            if key not in data:
                continue
            if name in data:
                raise field_error(key, f"give either '{name}' [rad] or '{key}' [deg], not both")
            value = data.pop(key)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise field_error(key, f"expected a number of degrees, got {value!r}")
            if not math.isfinite(value):
                raise field_error(key, f"expected a finite number of degrees, got {value!r}")
            _check_degree_bounds(cls, name, key, float(value))
            data[name] = math.radians(value)
        allowed = list(cls.model_fields) + [f"{n}_deg" for n in cls.angle_fields]
        for key, value in data.items():
            if key not in cls.model_fields:
                raise field_error(str(key), "unknown key" + _did_you_mean(str(key), allowed))
            if isinstance(value, bool) and _numeric_only(cls.model_fields[key].annotation):
                raise field_error(
                    str(key), f"expected a number, got {str(value).lower()}; write the number"
                )
        return data


def _numeric_only(annotation: Any) -> bool:
    """Whether a field takes numbers but not booleans (YAML's true/false must not become 1/0)."""
    types: set[Any] = set()
    todo = [annotation]
    while todo:
        ann = todo.pop()
        args = typing.get_args(ann)
        if typing.get_origin(ann) is Annotated:
            todo.append(args[0])
        elif args and typing.get_origin(ann) in (typing.Union, types_mod.UnionType):
            todo.extend(args)
        else:
            types.add(ann)
    return bool(types & {int, float}) and bool not in types


Angle = Annotated[float, Field(ge=-4 * math.pi, le=4 * math.pi)]
#: World coordinates are bounded so that every squared distance stays far from overflow.
MAX_COORD_M = 1e7
Coord = Annotated[float, Field(ge=-MAX_COORD_M, le=MAX_COORD_M)]


class VehicleConfig(_Model):
    """Tricycle geometry and limits (Eq. (1) and its constraints; SPEC §3).

    The default footprint (1.4 m × 0.8 m, 0.5 m behind the reference point) lies
    within 0.99 m of the rear-axle point: the vehicle size that the paper's
    vehicle margin Mv = 1 m and radii R_int ≈ 2 m imply (SPEC §6.2, §7.3).
    """

    angle_fields: ClassVar[tuple[str, ...]] = ("gamma_max", "gamma_rate_max")

    wheelbase: float = Field(2.6, gt=0.0, le=20.0, description="wheelbase lb [m] (assumption)")
    v_min: float = Field(0.1, ge=0.0, description="minimum speed of the law [m/s]")
    v_max: float = Field(1.5, gt=0.0, le=50.0, description="maximum speed [m/s]")
    gamma_max: float = Field(
        math.radians(30.0), gt=0.0, lt=math.pi / 2, description="steering bound γmax [rad]"
    )
    a_max: float = Field(1.0, gt=0.0, description="acceleration bound |v̇| ≤ amax [m/s²]")
    gamma_rate_max: float | None = Field(
        None,
        gt=0.0,
        le=100.0,
        description="steering-rate bound |γ̇| ≤ γ̇max [rad/s] (an actuator's slew rate); "
        "none = the steering may jump from one step to the next",
    )
    length: float = Field(
        1.4, gt=0.0, le=30.0, description="footprint length [m] (collisions, LIDAR)"
    )
    width: float = Field(0.8, gt=0.0, le=10.0, description="footprint width [m]")
    rear_overhang: float = Field(
        0.5, ge=0.0, description="footprint behind the rear-axle reference point [m]"
    )

    @model_validator(mode="after")
    def _speed_range(self) -> VehicleConfig:
        if self.rear_overhang >= self.length:
            raise field_error(
                "rear_overhang", f"rear_overhang ({self.rear_overhang}) must be below length"
            )
        if self.v_min >= self.v_max:
            raise field_error(
                "v_min", f"v_min ({self.v_min}) must be below v_max ({self.v_max}) [m/s]"
            )
        return self


class GainsConfig(_Model):
    """Gains ``K = (Kd, Kl, Ko, Kx, KRT, Kθ)`` of Eqs. (12)-(14); the paper's by default."""

    kd: float = Field(1.0, gt=0.0, description="Kd, distance gain")
    kl: float = Field(2.2, gt=0.0, description="Kl, lateral gain")
    ko: float = Field(8.0, gt=0.0, description="Ko, orientation gain")
    kx: float = Field(0.1, gt=0.0, description="Kx, speed-loop gain")
    krt: float = Field(0.01, gt=0.0, description="KRT, eRT gain")
    ktheta: float = Field(0.6, gt=0.0, description="Kθ, heading gain")


class ControlConfig(_Model):
    """Target-reaching law settings (SPEC §4.4, §4.6, §10 items 1-2)."""

    gains: GainsConfig = Field(default_factory=GainsConfig, description="control gains K")
    eps_s: float = Field(
        0.05, ge=0.0, le=1.0, description="regularisation εs of 1/sin eθ; 0 = literal law"
    )
    c_min: float = Field(0.05, gt=0.0, le=1.0, description="clamp of |cos eθ| (SPEC §4.6)")
    xi: float = Field(1e-3, gt=0.0, le=1.0, description="ξ of Eq. (4) [m]")
    curvature_in_v: Literal["applied", "ideal", "cc_only"] = Field(
        "applied", description="curvature used in the v law (12)"
    )


class StopRuleConfig(_Model):
    """Stop rule for static targets (SPEC §4.5 item 4)."""

    enabled: bool = Field(True, description="stop at a static target (vmin > 0 cannot)")
    d_stop: float = Field(0.25, gt=0.0, description="stop once d < d_stop [m]")
    d_pass: float = Field(
        1.0, ge=0.0, description="…or once d < d_pass with the target behind (δ < 0) [m]"
    )


class TimeConfig(_Model):
    """Time base of a run."""

    dt: float = Field(0.01, gt=0.0, le=1.0, description="control and integration step [s]")
    duration: float = Field(60.0, gt=0.0, description="simulated time [s]")
    log_every: int = Field(1, ge=1, description="record every k-th step in the run log")

    @property
    def steps(self) -> int:
        """Number of control steps."""
        return round(self.duration / self.dt)

    @model_validator(mode="after")
    def _step_count(self) -> TimeConfig:
        ratio = self.duration / self.dt
        if not math.isfinite(ratio) or ratio > MAX_STEPS:
            raise field_error(
                "duration",
                f"duration/dt = {ratio:.3g} steps is more than {MAX_STEPS:,}; shorten the run "
                "or raise dt",
            )
        if self.steps < 1:
            raise field_error("duration", "duration must be at least one step dt")
        if self.steps > MAX_STEPS:
            raise field_error(
                "dt", f"duration/dt gives {self.steps} steps (more than {MAX_STEPS}); raise dt"
            )
        return self


class StartState(_Model):
    """Initial state of a vehicle (world frame)."""

    angle_fields: ClassVar[tuple[str, ...]] = ("theta",)

    x: Coord = Field(description="x of the rear-axle point [m]")
    y: Coord = Field(description="y of the rear-axle point [m]")
    theta: Angle = Field(0.0, description="heading [rad]")
    v: float = Field(0.0, ge=0.0, description="initial speed [m/s]")


class StaticTarget(_Model):
    """A fixed target pose (SPEC check C8)."""

    angle_fields: ClassVar[tuple[str, ...]] = ("theta",)

    kind: Literal["static"] = Field("static", description="target kind")
    x: Coord = Field(description="[m]")
    y: Coord = Field(description="[m]")
    theta: Angle = Field(0.0, description="desired heading at the target [rad]")


class LineTarget(_Model):
    """A target moving at constant speed on a straight line (SPEC check C4)."""

    angle_fields: ClassVar[tuple[str, ...]] = ("theta",)

    kind: Literal["line"] = Field("line", description="target kind")
    x: Coord = Field(description="position at t = 0 [m]")
    y: Coord = Field(description="position at t = 0 [m]")
    theta: Angle = Field(0.0, description="direction of travel [rad]")
    speed: float = Field(gt=0.0, description="vT [m/s]")


class CircleTarget(_Model):
    """A target moving at constant speed on a circle (SPEC check C5)."""

    angle_fields: ClassVar[tuple[str, ...]] = ("phase",)

    kind: Literal["circle"] = Field("circle", description="target kind")
    center: tuple[Coord, Coord] = Field(description="centre [m, m]")
    radius: float = Field(gt=0.0, description="radius R [m]; curvature cT = ±1/R")
    speed: float = Field(gt=0.0, description="vT [m/s]")
    direction: Literal["left", "right"] = Field(
        "left", description="left = counter-clockwise (cT > 0), right = clockwise"
    )
    phase: Angle = Field(
        -math.pi / 2, description="polar angle of the start point seen from the centre [rad]"
    )


class SineTarget(_Model):
    """A target weaving along a sinusoid at constant forward speed (a gentle S-curve).

    The path is ``y' = amplitude·sin(2π s / wavelength)`` in the frame of the
    start pose ``(x, y, theta)``, with ``s = speed·t`` along that axis.
    """

    angle_fields: ClassVar[tuple[str, ...]] = ("theta",)

    kind: Literal["sine"] = Field("sine", description="target kind")
    x: Coord = Field(description="start of the axis at t = 0 [m]")
    y: Coord = Field(description="start of the axis at t = 0 [m]")
    theta: Angle = Field(0.0, description="direction of the axis [rad]")
    speed: float = Field(gt=0.0, description="forward speed along the axis [m/s]")
    amplitude: float = Field(gt=0.0, description="lateral amplitude [m]")
    wavelength: float = Field(gt=0.0, description="wavelength along the axis [m]")


class PathTarget(_Model):
    """A target moving at constant speed along waypoints, corners rounded by arcs.

    It stops at the last waypoint (then it is a static target: the stop rule applies).
    """

    kind: Literal["path"] = Field("path", description="target kind")
    waypoints: list[tuple[Coord, Coord]] = Field(
        min_length=2, description="route [[x, y], …], the first is the start [m]"
    )
    speed: float = Field(gt=0.0, description="vT along the path [m/s]")
    turn_radius: float = Field(8.0, gt=0.0, description="radius of the arcs at corners [m]")

    @model_validator(mode="after")
    def _feasible(self) -> PathTarget:
        from formnav.model.paths import PathError, fillet_path

        try:
            fillet_path(self.waypoints, self.turn_radius)
        except PathError as exc:
            raise field_error("waypoints", str(exc)) from None
        return self


Target = Annotated[
    StaticTarget | LineTarget | CircleTarget | SineTarget | PathTarget,
    Field(discriminator="kind"),
]


class VehicleSpec(_Model):
    """The leader: identity, start, what it tracks, and its penalty radius."""

    id: str = Field("L", min_length=1, max_length=32, description="label used in outputs")
    start: StartState = Field(description="initial state")
    target: Target = Field(
        description="goal or reference motion (kind: static|line|circle|sine|path)"
    )
    r_int: float = Field(1.8, gt=0.0, description="R_int of the penalty (22) [m]")
    v_cap: float | None = Field(
        None, gt=0.0, description="speed cap below vehicle.v_max [m/s]; none = v_max"
    )


class FollowerSpec(_Model):
    """One follower given explicitly."""

    id: str = Field(min_length=1, max_length=32, description="label used in outputs")
    r_int: float | None = Field(None, gt=0.0, description="R_int [m]; none = followers.r_int")
    offset: tuple[Coord, Coord] | None = Field(
        None, description="initial position minus node, world frame [m]; none = followers.offset"
    )


class FollowersConfig(_Model):
    """The followers: a count with common settings, or an explicit list."""

    count: int | None = Field(
        None, ge=0, le=10_000, description="number of followers (ids F1, F2, …)"
    )
    vehicles: list[FollowerSpec] = Field(
        default_factory=list, description="explicit followers (id, r_int, offset)"
    )
    r_int: float | list[float] = Field(
        2.0, description="R_int [m], one value for all or one per follower"
    )
    offset: tuple[Coord, Coord] = Field(
        (1.0, 0.5), description="initial position minus node, world frame [m] (paper: (1, 0.5))"
    )

    @model_validator(mode="after")
    def _count(self) -> FollowersConfig:
        if self.count is not None and self.vehicles and self.count != len(self.vehicles):
            raise field_error(
                "count", f"count = {self.count} but {len(self.vehicles)} vehicles are listed"
            )
        n = self.n
        if isinstance(self.r_int, list):
            if len(self.r_int) != n:
                raise field_error(
                    "r_int",
                    f"{len(self.r_int)} values given for {n} followers; "
                    "give one R_int per follower, or a single number for all",
                )
            if any((not math.isfinite(r)) or r <= 0 for r in self.r_int):
                raise field_error("r_int", "every R_int must be a positive finite number")
        elif self.r_int <= 0:
            raise field_error("r_int", "R_int must be positive [m]")
        return self

    @property
    def n(self) -> int:
        """Number of followers."""
        return len(self.vehicles) if self.vehicles else (self.count or 0)

    def resolved(self) -> list[tuple[str, float, tuple[float, float]]]:
        """``(id, r_int, offset)`` of each follower, in node order."""
        out = []
        for k in range(self.n):
            r = self.r_int[k] if isinstance(self.r_int, list) else self.r_int
            fid, off = f"F{k + 1}", self.offset
            if self.vehicles:
                spec = self.vehicles[k]
                fid = spec.id
                r = spec.r_int if spec.r_int is not None else r
                off = spec.offset if spec.offset is not None else off
            out.append((fid, float(r), off))
        return out


class FleetConfig(_Model):
    """The fleet: one leader and its followers."""

    leader: VehicleSpec = Field(description="the leader (the only vehicle of single runs)")
    followers: FollowersConfig = Field(
        default_factory=FollowersConfig, description="the followers (none by default)"
    )


class ShapeConfig(_Model):
    """A formation shape: nodes ``(h, l)`` in the leader frame (h ahead, l to the left)."""

    kind: Literal["triangle", "wedge", "v", "line", "abreast", "diamond", "explicit"] = Field(
        description="built-in shape for any follower count, or an explicit node list"
    )
    dh: float = Field(4.0, gt=0.0, le=1000.0, description="longitudinal spacing [m]")
    dl: float = Field(2.0, gt=0.0, le=1000.0, description="lateral spacing [m]")
    nodes: list[tuple[Coord, Coord]] | None = Field(
        None, description="explicit nodes [[h, l], …] [m], one per follower (kind: explicit)"
    )

    @model_validator(mode="after")
    def _nodes(self) -> ShapeConfig:
        if self.kind == "explicit" and self.nodes is None:
            raise field_error("nodes", "kind 'explicit' needs nodes: [[h, l], ...] in metres")
        if self.kind != "explicit" and self.nodes is not None:
            raise field_error("nodes", f"nodes are only for kind 'explicit', not '{self.kind}'")
        return self


def _paper_shapes() -> dict[str, ShapeConfig]:
    return {
        "F": ShapeConfig(kind="explicit", nodes=[(-4.0, -2.0), (-4.0, 2.0)]),
        "Fn": ShapeConfig(kind="explicit", nodes=[(-6.0, 0.0), (-3.0, 0.0)]),
    }


class SwitchConfig(_Model):
    """A scheduled reconfiguration."""

    at_s: float = Field(ge=0.0, description="switch time t_r [s]")
    to: str = Field(description="name of the new shape (a key of formation.shapes)")


class SfrConfig(_Model):
    """Strategy for Formation Reconfiguration, Eqs. (20)-(21) (SPEC §7.2)."""

    k_r: float = Field(0.2, gt=0.0, description="rate of the exponential branch [1/s]")
    h_dot_in_speed: bool = Field(
        False, description="add ḣ to the node speed (SPEC §10 item 5; off = paper)"
    )
    smooth_l: bool = Field(
        False,
        description="move the lateral node coordinate l at a switch with the same exponential "
        "as h instead of a step (an extension; off = paper)",
    )


class FormationConfig(_Model):
    """Formation shapes, the initial one, and scheduled switches."""

    shapes: dict[str, ShapeConfig] = Field(
        default_factory=_paper_shapes, description="named shapes (default: the paper's F and Fn)"
    )
    initial: str = Field("F", description="shape at t = 0")
    switches: list[SwitchConfig] = Field(
        default_factory=list, description="scheduled switches, in time order"
    )
    sfr: SfrConfig = Field(default_factory=SfrConfig, description="reconfiguration dynamics")
    assignment: Literal["keep", "optimal"] = Field(
        "keep", description="node labels at a switch: keep (paper) or optimal (min Σd²)"
    )
    beta_rate: bool = Field(
        True, description="use ċL (backward difference) in β̇, Eq. (19); false: β̇ = 0"
    )

    @model_validator(mode="after")
    def _names(self) -> FormationConfig:
        names = list(self.shapes)
        if self.initial not in self.shapes:
            raise field_error(
                "initial", f"unknown shape '{self.initial}'" + _did_you_mean(self.initial, names)
            )
        last = -1.0
        for k, sw in enumerate(self.switches):
            if sw.to not in self.shapes:
                raise field_error(
                    f"switches.{k}.to", f"unknown shape '{sw.to}'" + _did_you_mean(sw.to, names)
                )
            if sw.at_s < last:
                raise field_error(f"switches.{k}.at_s", "switches must be in time order")
            last = sw.at_s
        return self


class PenaltyConfig(_Model):
    """Inter-vehicle penalty on velocities, Eqs. (22)-(23) (SPEC §7.3)."""

    enabled: bool = Field(True, description="apply the penalty")
    r_ext: float = Field(2.7, gt=0.0, description="R_ext, common to all vehicles [m]")
    combine: Literal["min", "product"] = Field("min", description="ψ_i over j: min or product")
    scope: Literal["all", "front"] = Field(
        "all", description="count every vehicle, or only those ahead"
    )
    order: Literal["psi_first", "limit_first"] = Field(
        "psi_first",
        description="psi_first: v·ψ, then the acceleration limit (default); limit_first: the "
        "limit on the law's v, then ·ψ (ψ acts at once, |v̇| may exceed a_max)",
    )


class CircleObstacle(_Model):
    """A circular obstacle."""

    kind: Literal["circle"] = Field("circle", description="obstacle kind")
    center: tuple[Coord, Coord] = Field(description="centre [m, m]")
    radius: float = Field(gt=0.0, description="radius [m]")


class EllipseObstacle(_Model):
    """An elliptic obstacle (semi-axes a ≥ b or any order, rotated by omega)."""

    angle_fields: ClassVar[tuple[str, ...]] = ("omega",)

    kind: Literal["ellipse"] = Field("ellipse", description="obstacle kind")
    center: tuple[Coord, Coord] = Field(description="centre [m, m]")
    a: float = Field(gt=0.0, description="semi-axis along omega [m]")
    b: float = Field(gt=0.0, description="other semi-axis [m]")
    omega: Angle = Field(0.0, description="orientation of the a axis [rad]")


class RectangleObstacle(_Model):
    """A rectangular obstacle (any orientation)."""

    angle_fields: ClassVar[tuple[str, ...]] = ("omega",)

    kind: Literal["rectangle"] = Field("rectangle", description="obstacle kind")
    center: tuple[Coord, Coord] = Field(description="centre [m, m]")
    length: float = Field(gt=0.0, description="side along omega [m]")
    width: float = Field(gt=0.0, description="other side [m]")
    omega: Angle = Field(0.0, description="orientation of the length side [rad]")


class PolygonObstacle(_Model):
    """A simple polygon given by its vertices."""

    kind: Literal["polygon"] = Field("polygon", description="obstacle kind")
    vertices: list[tuple[Coord, Coord]] = Field(
        min_length=3, description="vertices [[x, y], …] in order [m]"
    )

    @model_validator(mode="after")
    def _simple(self) -> PolygonObstacle:
        import shapely

        poly = shapely.Polygon(self.vertices)
        if not poly.is_valid or poly.area <= 0.0:
            raise field_error(
                "vertices", "the vertices must form a simple polygon of non-zero area"
            )
        return self


Obstacle = Annotated[
    CircleObstacle | EllipseObstacle | RectangleObstacle | PolygonObstacle,
    Field(discriminator="kind"),
]


class LidarConfig(_Model):
    """Simulated 2-D LIDAR of every vehicle (SPEC §6.7)."""

    angle_fields: ClassVar[tuple[str, ...]] = ("fov", "resolution")

    fov: float = Field(
        math.radians(270.0), gt=0.0, le=2 * math.pi, description="field of view [rad]"
    )
    resolution: float = Field(
        math.radians(0.5), gt=0.0, le=math.pi / 4, description="angle between beams [rad]"
    )
    max_range: float = Field(10.0, gt=0.0, le=500.0, description="D_max [m] (paper: 10)")
    scan_every: int = Field(1, ge=1, description="one scan every k control steps")
    noise_sigma: float = Field(0.0, ge=0.0, le=1.0, description="Gaussian range noise σ [m]")
    dropout: float = Field(
        0.0, ge=0.0, lt=1.0, description="probability that a beam returns nothing"
    )
    log_period: float = Field(
        0.25,
        ge=0.0,
        le=3600.0,
        description="time between the fleet scans stored in the run log (lidar.png, animation) "
        "[s]; a multiple of dt (of dt·scan_every with lidar perception); 0: none",
    )


class PerceptionConfig(_Model):
    """How obstacles are perceived (SPEC §6.3 item 1, §6.7)."""

    mode: Literal["oracle", "lidar"] = Field(
        "oracle", description="oracle: true enclosing ellipses in range; lidar: detected from scans"
    )
    gap: float = Field(0.5, gt=0.0, description="segmentation gap between consecutive returns [m]")
    min_points: int = Field(3, ge=1, description="smallest cluster kept")
    b_min: float = Field(0.2, gt=0.0, description="smallest semi-axis of a fitted ellipse [m]")
    assoc_dist: float = Field(1.0, gt=0.0, description="track association distance [m]")
    max_points: int = Field(
        2000, ge=8, le=1_000_000, description="points a track keeps (its memory cap)"
    )
    dedup_dist: float = Field(
        0.01, ge=0.0, description="a return this close to a kept point is not added [m]"
    )
    fleet_margin: float = Field(
        0.1,
        ge=0.0,
        description="returns this close to a fleet member's footprint are that vehicle [m]",
    )


class ReconfigureOnAvoid(_Model):
    """Obstacle-driven switches (SPEC §6.6), through the same SFR mechanism."""

    enabled: bool = Field(True, description="switch formation while avoiding")
    during: str = Field("Fn", description="shape taken when the leader starts avoiding")
    after: str | None = Field(
        None, description="shape taken back once the last follower has passed; none = initial"
    )


class CorridorConfig(_Model):
    """Switch to a narrower shape where the free width ahead is too small (a "tight corridor").

    The free width ahead is measured on the leader's scan (the true world in
    ``oracle`` perception): the nearest returns left and right of its heading
    within ``lookahead``.  When it is below the width of the shape in force
    (``max l − min l``) plus one vehicle width plus ``2·margin``, the formation
    switches to ``during``; once the width ahead fits ``after`` again, the
    formation switches back when every follower has passed the point where the
    leader found it wide.  Same SFR mechanism as every switch.
    """

    enabled: bool = Field(False, description="use the corridor trigger")
    lookahead: float = Field(10.0, gt=0.0, description="distance ahead that is measured [m]")
    probe_width: float = Field(
        10.0, gt=0.0, description="half-width of the measured band left and right [m]"
    )
    margin: float = Field(0.5, ge=0.0, description="free space wanted on each side [m]")
    during: str = Field("Fn", description="shape taken in the corridor")
    after: str | None = Field(None, description="shape taken after it; none = initial")


class AvoidanceConfig(_Model):
    """Elliptic limit-cycle avoidance and action selection (SPEC §6.1-§6.6)."""

    enabled: bool = Field(True, description="avoid obstacles (needs obstacles)")
    margin: float = Field(1.0, ge=0.0, description="vehicle margin Mv [m]")
    formation_margin: float | None = Field(
        None, ge=0.0, description="R_f [m]; none = max |l_i| of the shape in force at activation"
    )
    field: Literal["normalised", "literal"] = Field(
        "normalised", description="limit-cycle field scaling (SPEC §6.1, §10 item 3)"
    )
    mu0: float = Field(1.0, gt=0.0, description="radial gain μ0 of the normalised field")
    speed_factor: float = Field(
        0.5, gt=0.0, le=1.0, description="target speed while avoiding = speed_factor·v_max"
    )
    curvature_feedforward: bool = Field(
        True, description="feed the field's curvature κ as cT (SPEC §6.4); false: cT = 0"
    )
    reconfigure: ReconfigureOnAvoid = Field(
        default_factory=ReconfigureOnAvoid, description="formation switches while avoiding"
    )
    detect_range: float | None = Field(
        None, gt=0.0, description="obstacle detection range [m]; none = lidar.max_range (D_max)"
    )
    corridor: CorridorConfig = Field(
        default_factory=CorridorConfig, description="narrow-passage trigger"
    )


class OutcomeConfig(_Model):
    """How a run's outcome is decided (success, collision, deadlock, timeout, non-finite).

    Read by the run monitor only: the controllers never see it.
    """

    goal_tolerance: float = Field(
        1.0, gt=0.0, description="the leader has arrived within this distance of its goal [m]"
    )
    node_tolerance: float = Field(
        1.0, gt=0.0, description="a follower is settled within this distance of its node [m]"
    )
    deadlock_window: float = Field(
        10.0,
        gt=0.0,
        description="a vehicle neither settled nor moved `progress` for this long is stalled [s]",
    )
    progress: float = Field(0.1, gt=0.0, description="the displacement that counts as progress [m]")


class SafetyConfig(_Model):
    """Safety options beyond the paper; the ``robust`` preset turns them on but ``stable_side``.

    ``reverse: turn`` is on in both presets: the paper's vehicles cannot reverse
    either, and keeping the law's steering for a reversed motion while driving
    forward at ``v_min`` takes the vehicle away from its target for good.
    """

    reverse: Literal["turn", "clip", "back"] = Field(
        "turn",
        description="when the law asks to reverse and the target cannot catch up at v_min: "
        "turn towards the target, or towards the limit cycle's heading when that is over "
        "90 deg off (turn), or keep the law's steering at v_min (clip, literal); back: as "
        "turn, but a follower whose node lies just behind it (within its turning diameter) "
        "reverses onto it on the law's steering, at most back_off_speed, when nothing is "
        "behind it (vehicles that can reverse; not in robust)",
    )
    braking: bool = Field(
        False,
        description="cap each speed by its stopping distance to R_int (v²/2amax and one "
        "step), so the acceleration limit cannot carry a vehicle through the penalty band",
    )
    deadlock: Literal["none", "yield", "side_step", "back_off"] = Field(
        "none",
        description="none: the paper's penalty (every vehicle within R_ext counts); yield: "
        "a vehicle is held back only by the vehicles ahead of it (its forward half-plane), "
        "so one with the other beside or behind it drives off; side_step: yield, and two "
        "followers each ahead of the other within R_ext steer away from each other, more "
        "the closer and the more squarely they face, so they do not stop face to face "
        "(not within M_v + follower_lookahead of an obstacle); back_off: side_step, and a "
        "follower that stands held by a stopped vehicle ahead reverses at back_off_speed "
        "until that vehicle is beyond R_ext, if nothing is within braking reach behind it (of a "
        "pair that hold each other, the one later in the fleet's order; near an obstacle or "
        "on its own limit cycle only where reversing moves its footprint away from every "
        "obstacle near)",
    )
    swap_nodes: bool = Field(
        False,
        description="a follower that stands behind another at rest on its node trades nodes "
        "with it when that brings both nearer their nodes (summed squares, by more than 1 m²), "
        "so followers out of order in a column sort themselves instead of waiting for good",
    )
    back_off_speed: float = Field(
        0.3,
        gt=0.0,
        le=5.0,
        description="with deadlock: back_off: the speed at which a follower reverses [m/s]",
    )
    follower_avoidance: bool = Field(
        False,
        description="each follower runs its own limit cycle around an obstacle that its "
        "way to its node or its own motion would cross (the leader's mechanism, per "
        "follower, going round the way its heading already turns)",
    )
    follower_lookahead: float = Field(
        3.0,
        ge=0.0,
        le=100.0,
        description="with follower_avoidance: how far ahead of its node, along the node's "
        "heading, and beyond its braking distance along its own heading, a follower looks "
        "for an obstacle on its way [m]",
    )
    drivable_cycles: bool = Field(
        False,
        description="enlarge each limit cycle until its tightest bend is within the turning "
        "radius wheelbase/tan(gamma_max), and detect obstacles early enough for it",
    )
    stable_side: bool = Field(
        False,
        description="the leader (and a follower on its own cycle) judges the side to pass a "
        "perceived (LIDAR) obstacle again as its ellipse grows, from where it took the "
        "obstacle up, until it comes near the cycle (a first ellipse fitted to the near face "
        "has its centre off the obstacle's); not in robust: with drivable_cycles it helps "
        "no more",
    )
    side_band: float = Field(
        0.2,
        ge=0.0,
        le=10.0,
        description="with stable_side: the side changes only when the point where the leader "
        "took the obstacle up lies more than this far on the other side [m] (hysteresis)",
    )
    pose_margin: float = Field(
        0.0,
        ge=0.0,
        le=10.0,
        description="under faults.localization: the spacing rules (penalty, yield, side-step, "
        "braking cap) act on the estimated positions, so R_int and R_ext grow by this many "
        "standard deviations of a pair's estimated distance (sqrt(2) sigma_xy); 0: off",
    )


class LocalizationFault(_Model):
    """Error of each vehicle's own pose estimate, which its controllers and the penalty use.

    The vehicles move with their true poses; the run monitor, the LIDAR and every metric
    use those.  The estimate is the true pose plus ``bias`` plus Gaussian noise: a
    first-order Gauss–Markov process of correlation time ``tau`` (``exp(−dt/τ)`` of
    the previous error plus a fresh draw, stationary from the start; ``tau = 0``:
    white, drawn anew every step), seeded from the scenario's ``seed``.
    """

    angle_fields: ClassVar[tuple[str, ...]] = ("sigma_theta", "bias_theta")

    sigma_xy: float = Field(0.0, ge=0.0, le=10.0, description="noise σ on x and on y [m]")
    sigma_theta: float = Field(0.0, ge=0.0, le=1.0, description="noise σ on the heading [rad]")
    tau: float = Field(
        1.0, ge=0.0, le=3600.0, description="correlation time of the noise [s]; 0: white"
    )
    bias: tuple[float, float] = Field(
        (0.0, 0.0), description="constant offset of every position estimate [m, m]"
    )
    bias_theta: float = Field(
        0.0, ge=-0.5, le=0.5, description="constant offset of every heading estimate [rad]"
    )

    @model_validator(mode="after")
    def _bias_bounds(self) -> LocalizationFault:
        if max(abs(self.bias[0]), abs(self.bias[1])) > 100.0:
            raise field_error("bias", "give offsets within ±100 m")
        return self


class LeaderLinkFault(_Model):
    """The link that carries the leader's state to the followers (SPEC §7: R_ext's reason).

    Each step the leader sends its pose, speed, curvature and curvature rate; a
    message arrives ``delay`` later, or is lost with probability ``loss``.  The
    followers keep the newest message received, extrapolate it along its arc to the
    present, and come to a safe stop (braking at a_max, steering held) while it is
    older than ``max_age``.
    """

    delay: float = Field(0.0, ge=0.0, le=10.0, description="latency of the link [s] (whole steps)")
    loss: float = Field(0.0, ge=0.0, lt=1.0, description="probability that a message is lost")
    max_age: float = Field(
        1.0, gt=0.0, le=60.0, description="followers stop once their leader state is older [s]"
    )

    @model_validator(mode="after")
    def _age(self) -> LeaderLinkFault:
        if self.max_age <= self.delay:
            raise field_error(
                "max_age",
                f"{self.max_age} s does not exceed the delay ({self.delay} s): every message "
                "would arrive too old; give max_age above delay",
            )
        return self


class ActuatorFault(_Model):
    """First-order lags between the commands and the applied speed and steering."""

    tau_v: float = Field(
        0.0, ge=0.0, le=10.0, description="time constant of the speed [s]; 0: none"
    )
    tau_gamma: float = Field(
        0.0, ge=0.0, le=10.0, description="time constant of the steering [s]; 0: none"
    )


class FaultsConfig(_Model):
    """Fault models (the paper's future work); every one off by default."""

    localization: LocalizationFault = Field(
        default_factory=LocalizationFault, description="own-pose estimation error"
    )
    leader_link: LeaderLinkFault = Field(
        default_factory=LeaderLinkFault, description="delay and loss of the leader's state"
    )
    actuator: ActuatorFault = Field(default_factory=ActuatorFault, description="actuator lag")


class ScenarioConfig(_Model):
    """A whole scenario file, validated, in SI units and radians."""

    name: str = Field(
        pattern=r"^[A-Za-z0-9_.-]+$", description="scenario name (output folder; not '.' or '..')"
    )
    description: str = Field("", description="one-line purpose")
    seed: int = Field(0, ge=0, description="seed of every random generator of the run")
    preset: Literal["paper", "robust"] = Field(
        "paper",
        description="paper: the paper's method (every safety option off but safety.reverse); "
        "robust: every safety option on but safety.stable_side (keys given in the file win)",
    )
    time: TimeConfig = Field(default_factory=TimeConfig, description="time base")
    vehicle: VehicleConfig = Field(default_factory=VehicleConfig, description="vehicle model")
    control: ControlConfig = Field(default_factory=ControlConfig, description="control law")
    stop_rule: StopRuleConfig = Field(
        default_factory=StopRuleConfig, description="stop rule for static targets"
    )
    fleet: FleetConfig = Field(description="the vehicles")
    formation: FormationConfig = Field(
        default_factory=FormationConfig, description="formation shapes and switches"
    )
    penalty: PenaltyConfig = Field(
        default_factory=PenaltyConfig, description="inter-vehicle velocity penalty"
    )
    obstacles: list[Obstacle] = Field(
        default_factory=list,
        description="static obstacles (kind: circle|ellipse|rectangle|polygon)",
    )
    lidar: LidarConfig = Field(default_factory=LidarConfig, description="LIDAR of every vehicle")
    perception: PerceptionConfig = Field(
        default_factory=PerceptionConfig, description="obstacle perception"
    )
    avoidance: AvoidanceConfig = Field(
        default_factory=AvoidanceConfig, description="limit-cycle obstacle avoidance"
    )
    outcome: OutcomeConfig = Field(
        default_factory=OutcomeConfig, description="how the run's outcome is decided"
    )
    safety: SafetyConfig = Field(
        default_factory=SafetyConfig, description="safety options beyond the paper"
    )
    faults: FaultsConfig = Field(
        default_factory=FaultsConfig, description="fault models (localisation, link, actuators)"
    )

    @model_validator(mode="after")
    def _consistency(self) -> ScenarioConfig:
        if self.name in (".", ".."):
            raise field_error(
                "name", f"'{self.name}' is not a folder name of its own; give the scenario a name"
            )
        v0 = self.fleet.leader.start.v
        if v0 > self.vehicle.v_max:
            raise field_error(
                "fleet.leader.start.v",
                f"initial speed {v0} m/s exceeds vehicle.v_max = {self.vehicle.v_max} m/s",
            )
        n = self.fleet.followers.n
        for name, shape in self.formation.shapes.items():
            if shape.kind == "explicit" and n and shape.nodes is not None and len(shape.nodes) != n:
                raise field_error(
                    f"formation.shapes.{name}.nodes",
                    f"{len(shape.nodes)} nodes for {n} followers; give one [h, l] per follower",
                )
        shapes = list(self.formation.shapes)

        def check_shape(path: str, wanted: str | None, given: bool) -> None:
            if wanted is None or wanted in self.formation.shapes:
                return
            origin = "" if given else " (the default)"
            close = difflib.get_close_matches(wanted, shapes, n=1, cutoff=0.5)
            hint = f"did you mean '{close[0]}'? " if close else ""
            raise field_error(
                path,
                f"no formation shape named '{wanted}'{origin}; {hint}set it to one of the "
                f"shapes {', '.join(shapes)}, or disable this switch with enabled: false",
            )

        cor = self.avoidance.corridor
        if cor.enabled and n:
            for key in ("during", "after"):
                check_shape(
                    f"avoidance.corridor.{key}", getattr(cor, key), key in cor.model_fields_set
                )
        rec = self.avoidance.reconfigure
        if self.obstacles and self.avoidance.enabled and rec.enabled and n:
            for key in ("during", "after"):
                check_shape(
                    f"avoidance.reconfigure.{key}", getattr(rec, key), key in rec.model_fields_set
                )
        tgt = self.fleet.leader.target
        r_min = self.vehicle.wheelbase / math.tan(self.vehicle.gamma_max)
        if isinstance(tgt, PathTarget) and tgt.turn_radius < r_min:
            raise field_error(
                "fleet.leader.target.turn_radius",
                f"{tgt.turn_radius} m is tighter than the vehicle can turn "
                f"(wheelbase / tan(gamma_max) = {r_min:.2f} m); give at least that",
            )
        if isinstance(tgt, CircleTarget) and tgt.radius < r_min:
            raise field_error(
                "fleet.leader.target.radius",
                f"{tgt.radius} m is tighter than the vehicle can turn "
                f"(wheelbase / tan(gamma_max) = {r_min:.2f} m); give at least that",
            )
        ids = self.vehicle_ids
        seen: set[str] = set()
        for k, vid in enumerate(ids):
            if vid in seen:
                path = "fleet.leader.id" if k == 0 else f"fleet.followers.vehicles.{k - 1}.id"
                raise field_error(path, f"vehicle id '{vid}' is used twice; ids must be unique")
            seen.add(vid)
        stop = self.stop_rule
        for key in ("goal_tolerance", "node_tolerance"):
            tol = getattr(self.outcome, key)
            if stop.enabled and tol <= stop.d_stop and (key == "goal_tolerance" or n):
                raise field_error(
                    f"outcome.{key}",
                    f"{tol} m is within the stop rule's d_stop = {stop.d_stop} m, so a vehicle "
                    "the stop rule halted would never count as arrived; give more than d_stop",
                )
        radii = self.r_int
        if n and self.penalty.enabled and max(radii) >= self.penalty.r_ext:
            raise field_error(
                "penalty.r_ext",
                f"R_ext = {self.penalty.r_ext} m must exceed every R_int (largest {max(radii)} m)",
            )
        return self

    @property
    def vehicle_ids(self) -> list[str]:
        """Labels of all vehicles, leader first."""
        return [self.fleet.leader.id] + [f for f, _, _ in self.fleet.followers.resolved()]

    def effective_v_max(self, i: int) -> float:
        """Speed limit of vehicle ``i`` (the leader's includes its ``v_cap``) [m/s]."""
        cap = self.fleet.leader.v_cap if i == 0 else None
        return self.vehicle.v_max if cap is None else min(self.vehicle.v_max, cap)

    @property
    def r_int(self) -> list[float]:
        """Penalty radius ``R_int`` of every vehicle, leader first [m]."""
        return [self.fleet.leader.r_int] + [r for _, r, _ in self.fleet.followers.resolved()]

    @property
    def n_vehicles(self) -> int:
        """Number of vehicles N (leader included)."""
        return 1 + self.fleet.followers.n


#: What each preset sets, as dotted keys; a key the scenario gives itself wins.
PRESETS: dict[str, dict[str, Any]] = {
    "paper": {},
    "robust": {
        "safety.braking": True,
        "safety.deadlock": "back_off",
        "safety.follower_avoidance": True,
        "safety.drivable_cycles": True,
        "safety.pose_margin": 4.0,
        "safety.swap_nodes": True,
    },
}


def vehicle_limits(cfg: VehicleConfig) -> VehicleLimits:
    """Numeric :class:`~formnav.model.params.VehicleLimits` of a vehicle configuration."""
    rate = math.inf if cfg.gamma_rate_max is None else cfg.gamma_rate_max
    return VehicleLimits(cfg.wheelbase, cfg.v_min, cfg.v_max, cfg.gamma_max, cfg.a_max, rate)


def control_params(cfg: ControlConfig) -> ControlParams:
    """Numeric :class:`~formnav.model.params.ControlParams` of a control configuration."""
    g = cfg.gains
    return ControlParams(
        g.kd,
        g.kl,
        g.ko,
        g.kx,
        g.krt,
        g.ktheta,
        cfg.eps_s,
        cfg.c_min,
        cfg.xi,
        CURVATURE_CODES[cfg.curvature_in_v],
    )


def stop_rule(cfg: StopRuleConfig) -> StopRule:
    """Numeric :class:`~formnav.model.params.StopRule` of a stop-rule configuration."""
    return StopRule(cfg.enabled, cfg.d_stop, cfg.d_pass)


def fault_params(cfg: FaultsConfig, dt: float) -> FaultParams:
    """Numeric :class:`~formnav.model.params.FaultParams` of a faults configuration."""
    loc, link, act = cfg.localization, cfg.leader_link, cfg.actuator
    localization = (
        loc.sigma_xy > 0.0 or loc.sigma_theta > 0.0 or loc.bias != (0.0, 0.0)
        or loc.bias_theta != 0.0
    )  # fmt: skip

    def lag(tau: float) -> float:
        return 1.0 if tau <= 0.0 else float(-math.expm1(-dt / tau))

    return FaultParams(
        localization=bool(localization),
        sigma_xy=float(loc.sigma_xy),
        sigma_theta=float(loc.sigma_theta),
        loc_a=0.0 if loc.tau <= 0.0 else math.exp(-dt / loc.tau),
        bias_x=float(loc.bias[0]),
        bias_y=float(loc.bias[1]),
        bias_theta=float(loc.bias_theta),
        link=bool(link.delay > 0.0 or link.loss > 0.0),
        delay_steps=round(link.delay / dt),
        loss=float(link.loss),
        max_age=float(link.max_age),
        lag_v=lag(act.tau_v),
        lag_gamma=lag(act.tau_gamma),
    )


def safety_params(cfg: SafetyConfig, faults: FaultsConfig) -> SafetyParams:
    """Numeric :class:`~formnav.model.params.SafetyParams` of a safety configuration.

    ``faults``: the pose error the spacing margin is sized to (``safety.pose_margin``).
    """
    return SafetyParams(
        cfg.reverse in ("turn", "back"),
        cfg.braking,
        DEADLOCK_CODES[cfg.deadlock],
        cfg.follower_avoidance,
        cfg.drivable_cycles,
        float(cfg.follower_lookahead),
        cfg.stable_side,
        float(cfg.side_band),
        float(cfg.back_off_speed),
        float(cfg.pose_margin * math.sqrt(2.0) * faults.localization.sigma_xy),
        cfg.reverse == "back",
        cfg.swap_nodes,
    )
