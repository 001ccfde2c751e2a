"""The settings of a learning environment: what the agents command, see and are rewarded for.

Every default of :mod:`formnav.envs` lives here.  The settings are validated like a
scenario file: an unknown key or an impossible value raises :class:`EnvSettingsError`
naming the key and what it accepts.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from formnav.scenario import format_errors

#: Outcomes that can end an episode (:mod:`formnav.results.outcomes`); ``timeout`` is the
#: scenario's duration, which truncates instead.
TERMINAL_OUTCOMES = ("collision", "non_finite", "deadlock", "success")


class EnvSettingsError(ValueError):
    """Invalid environment settings (the message names the key and the fix)."""


class RewardWeights(BaseModel):
    """Weights of the reward terms (every term is documented in docs/envs.md).

    Per agent and control period ``T``::

        r = − distance · d · T − heading · |eθ| · T − effort · ‖a‖²
            − collision · [own footprint in contact]
            − breach · [closer than its R_int to another vehicle] · T
            + success · [the episode ends in success]
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    distance: float = Field(1.0, ge=0.0, description="per metre from the node (goal), per second")
    heading: float = Field(0.0, ge=0.0, description="per radian of heading error, per second")
    effort: float = Field(0.0, ge=0.0, description="per squared action norm, per step")
    collision: float = Field(100.0, ge=0.0, description="once per step of contact")
    breach: float = Field(10.0, ge=0.0, description="per second inside a pair's R_int")
    success: float = Field(100.0, ge=0.0, description="once, to every agent, on success")


class EnvSettings(BaseModel):
    """How a scenario becomes an environment.

    Attributes
    ----------
    agents : {"followers", "all"}
        Which vehicles the agents drive (PettingZoo); ``all`` makes the leader an agent
        too.  The other vehicles run the paper's controller.
    action : {"residual", "direct", "gains"}
        ``direct``: ``(v, γ)`` scaled to ``[−1, 1]`` (``v = (a₀ + 1)/2 · v_max``,
        ``γ = a₁ · γ_max``); ``residual``: added to the paper's law
        (``a₀ · residual_v``, ``a₁ · residual_gamma``); ``gains``: each of the law's gains
        ``kd, kl, ko, kx, ktheta`` and the penalty radius ``R_int`` multiplied by
        ``gain_factor ** a_j``.
    control_period : float
        Seconds per environment step; the action is held over the steps of ``time.dt``
        it spans (rounded to a whole number of them).
    neighbours : int
        Nearest other vehicles in each observation.
    obstacles : {"ellipses", "lidar"}
        The nearest perceived ellipses (oracle or LIDAR tracks, as the controller sees
        them), or the vehicle's own LIDAR ranges (needs ``perception.mode: lidar``).
    ellipses : int
        Perceived ellipses in each observation (``obstacles: ellipses``).
    start_jitter, start_jitter_theta : float
        Uniform jitter of every vehicle's start position [m] and heading [rad] at each
        reset, drawn from the environment's seeded generator (0: the scenario's starts).
    terminate_on : list of str
        Outcomes that end an episode (``timeout`` is the duration: it truncates).
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    agents: Literal["followers", "all"] = "followers"
    action: Literal["residual", "direct", "gains"] = "residual"
    control_period: float = Field(0.1, gt=0.0, le=10.0, description="seconds per env step")
    neighbours: int = Field(2, ge=0, le=64)
    obstacles: Literal["ellipses", "lidar"] = "ellipses"
    ellipses: int = Field(2, ge=0, le=64)
    residual_v: float = Field(0.5, gt=0.0, description="speed residual at |a| = 1 [m/s]")
    residual_gamma: float = Field(0.3, gt=0.0, description="steering residual at |a| = 1 [rad]")
    gain_factor: float = Field(2.0, gt=1.0, le=100.0, description="gain × factor**a, a ∈ [−1, 1]")
    start_jitter: float = Field(0.0, ge=0.0, le=10.0, description="start position jitter [m]")
    start_jitter_theta: float = Field(0.0, ge=0.0, le=3.2, description="start heading jitter [rad]")
    terminate_on: tuple[str, ...] = ("collision", "non_finite", "success")
    reward: RewardWeights = RewardWeights()

    @model_validator(mode="after")
    def _known_outcomes(self) -> EnvSettings:
        unknown = [o for o in self.terminate_on if o not in TERMINAL_OUTCOMES]
        if unknown:
            raise ValueError(
                f"terminate_on: unknown outcome(s) {unknown}; use any of {list(TERMINAL_OUTCOMES)}"
            )
        return self


def env_settings(settings: EnvSettings | dict[str, Any] | None = None, **kw: Any) -> EnvSettings:
    """Validated settings from an :class:`EnvSettings`, a dict and/or keywords (keywords win)."""
    base: dict[str, Any] = {}
    if isinstance(settings, EnvSettings):
        base = settings.model_dump()
    elif settings is not None:
        base = dict(settings)
    base.update(kw)
    try:
        return EnvSettings(**base)
    except ValidationError as exc:  # the scenario loader's messages: key path, value, fix
        lines = "\n".join(f"  - {p}" for p in format_errors(exc))
        raise EnvSettingsError(f"invalid environment settings:\n{lines}") from None
