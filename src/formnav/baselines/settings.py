"""The settings of the baseline controllers and of the CBF safety filter, in one place.

Validated like a scenario file: an unknown key or an impossible value raises
:class:`BaselineSettingsError` naming the key and what it accepts.
"""

from __future__ import annotations

from typing import Any, Literal, get_args

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from formnav.scenario import format_errors

#: The controllers a vehicle can run: the paper's law (with the scenario's own options,
#: so ``robust`` is the paper's law on the robust preset) or one of navground's.
Controller = Literal["paper", "orca", "hl", "hrvo"]
CONTROLLERS: tuple[str, ...] = get_args(Controller)
#: navground's behaviour type of each navground controller.
NAVGROUND_TYPES = {"orca": "ORCA", "hl": "HL", "hrvo": "HRVO"}


class BaselineSettingsError(ValueError):
    """Invalid baseline settings (the message names the key and the fix)."""


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class NavgroundSettings(_Model):
    """How a navground behaviour drives one formnav vehicle.

    The behaviour sees the vehicle as a disc at the footprint's centre, of the radius
    that holds the footprint, with navground's bicycle kinematics (the vehicle's
    wheelbase, speed and steering limits).  Its target is the vehicle's own: the goal or
    reference for the leader, the virtual target (the node) for a follower, as a velocity
    ``v_T e_T + tracking_gain · (p_T − p)``; a target that does not move is a point.
    """

    tracking_gain: float = Field(
        0.5, gt=0.0, le=10.0, description="gain on the position error to the target [1/s]"
    )
    arrival_tolerance: float = Field(
        0.3, gt=0.0, description="a static target is reached within this distance [m]"
    )
    horizon: float = Field(10.0, gt=0.0, description="neighbours and obstacles seen within [m]")
    time_horizon: float = Field(5.0, gt=0.0, description="ORCA's time horizon [s]")
    safety_margin: float = Field(0.1, ge=0.0, description="navground's safety margin [m]")
    ellipse_sides: int = Field(
        32, ge=8, le=512, description="sides of the polygon an elliptic obstacle becomes"
    )


class CbfSettings(_Model):
    r"""The control-barrier-function filter on each fleet's commands.

    For every vehicle the decision is :math:`u = (v, \omega)`; the barrier point is the
    footprint's centre ``c`` (``l_c`` ahead of the rear axle), whose velocity
    :math:`\dot c = v e + l_c \omega e^\perp` is linear in ``u``.  Barriers: ``h = |c − q|
    − r − obstacle_margin`` to the nearest point ``q`` of each obstacle (``r`` the radius
    that holds the footprint) and ``h = |c_i − c_j| − D_ij`` for each pair, ``D_ij`` the
    pair's smaller ``R_int`` plus ``l_c |e_i − e_j|`` plus ``pair_margin``.  Each must
    satisfy :math:`\dot h \ge -\alpha \max(h, 0)`.
    """

    alpha: float = Field(1.0, gt=0.0, le=100.0, description="class-K gain of the barriers [1/s]")
    obstacle_margin: float = Field(0.2, ge=0.0, description="kept from obstacles [m]")
    pair_margin: float = Field(0.1, ge=0.0, description="kept beyond R_int between vehicles [m]")
    steer_weight: float = Field(
        1.0, gt=0.0, description="cost of a change of ω [(rad/s)²] against one of v [(m/s)²]"
    )
    tolerance: float = Field(
        1e-4, gt=0.0, description="a solved command may miss a barrier by this much [m/s]"
    )
    change: float = Field(
        1e-3,
        gt=0.0,
        description="a command counts as changed by more than this (m/s, rad); the paper's "
        "law keeps the others",
    )


class BaselineSettings(_Model):
    """A baseline run: its controller, the filter on top, and the period both act at."""

    controller: Controller = Field("paper", description="the law every vehicle runs")
    cbf: bool = Field(False, description="filter every command through the CBF-QP")
    control_period: float = Field(
        0.1, gt=0.0, le=10.0, description="commands are computed and held this long [s]"
    )
    navground: NavgroundSettings = Field(default_factory=NavgroundSettings)
    filter: CbfSettings = Field(default_factory=CbfSettings)

    @property
    def label(self) -> str:
        """The controller's name in tables: ``paper``, ``orca+cbf``, …."""
        return self.controller + ("+cbf" if self.cbf else "")


def baseline_settings(data: dict[str, Any] | None = None, **kwargs: Any) -> BaselineSettings:
    """Validated settings, or :class:`BaselineSettingsError` naming each bad key."""
    try:
        return BaselineSettings.model_validate({**(data or {}), **kwargs})
    except ValidationError as exc:
        raise BaselineSettingsError(
            "invalid baseline settings:\n" + "\n".join(f"  - {p}" for p in format_errors(exc))
        ) from None
