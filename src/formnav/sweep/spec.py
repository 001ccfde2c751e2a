"""Sweep files: a base scenario, a parameter space over its dotted keys, seeds per point.

A sweep file is YAML::

    scenario: avoid-formation        # a packaged scenario name, or a path beside this file
    set: {time.duration: 100}        # fixed changes to the base, as with --set
    seed: 7                          # the sweep's seed
    seeds: 4                         # runs per point
    space:
      variants:                      # named sets of changes (column ``variant``)
        paper: {}
        smooth-l: {formation.sfr.smooth_l: true}
      grid:                          # every combination of the listed values
        formation.sfr.k_r: [0.1, 0.3, 0.5]
      zip:                           # lists of equal length, varied together
        obstacles.0.x: [30, 40, 50]
        obstacles.0.y: [0, 1, 2]
      samples: 100                   # random draws of the keys under ``random``
      random:
        control.k1: {uniform: [0.5, 1.5]}
        fleet.leader.start.theta_deg: {normal: [0, 10]}
        perception.mode: {choice: [oracle, lidar]}
        control.k_v: {log_uniform: [0.05, 0.5]}

Runs are every variant × zip entry × grid combination × random sample × seed, in
that order.  The random draws and the run seeds depend only on the sample and seed
indices (``numpy.random.SeedSequence(seed, spawn_key=…)``), never on the variant or
grid point: every point is run on the same draws and seeds (common random numbers),
so a difference between points comes from the swept values, and growing the grid
leaves the existing runs (and their ids) as they were.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from formnav.config import ScenarioConfig, _did_you_mean, field_error
from formnav.scenario import (
    ScenarioError,
    apply_values,
    format_errors,
    load_scenario,
    parse_yaml,
    read_scenario_text,
)

__all__ = [
    "MAX_RUNS",
    "Run",
    "SweepError",
    "SweepSpec",
    "load_sweep",
    "resolve_runs",
    "run_id",
]

#: A sweep is refused above this many runs (a typo in a grid is more likely than the need).
MAX_RUNS = 1_000_000
#: Keys the sweep sets itself, never swept.
RESERVED_KEYS = ("seed", "name")


class SweepError(ValueError):
    """A sweep file or folder that cannot be used; the message names the key and the fix."""


class _Spec(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    @model_validator(mode="before")
    @classmethod
    def _known_keys(cls, data: Any) -> Any:
        if isinstance(data, dict):
            for key in data:
                if key not in cls.model_fields:
                    allowed = list(cls.model_fields)
                    raise field_error(str(key), "unknown key" + _did_you_mean(str(key), allowed))
        return data


class Uniform(_Spec):
    """Uniform on ``[low, high)``."""

    uniform: tuple[float, float]

    def draw(self, rng: np.random.Generator) -> float:
        return float(rng.uniform(*self.uniform))


class Normal(_Spec):
    """Normal with ``[mean, std]``."""

    normal: tuple[float, Annotated[float, Field(ge=0.0)]]

    def draw(self, rng: np.random.Generator) -> float:
        return float(rng.normal(*self.normal))


class LogUniform(_Spec):
    """Log-uniform on ``[low, high)``, both positive."""

    log_uniform: tuple[Annotated[float, Field(gt=0.0)], Annotated[float, Field(gt=0.0)]]

    def draw(self, rng: np.random.Generator) -> float:
        low, high = self.log_uniform
        return float(math.exp(rng.uniform(math.log(low), math.log(high))))


class Choice(_Spec):
    """One of the listed values, each equally likely."""

    choice: list[Any] = Field(min_length=1)

    def draw(self, rng: np.random.Generator) -> Any:
        return self.choice[int(rng.integers(len(self.choice)))]


class Integers(_Spec):
    """An integer on ``[low, high]`` (both included)."""

    integers: tuple[int, int]

    def draw(self, rng: np.random.Generator) -> int:
        return int(rng.integers(self.integers[0], self.integers[1], endpoint=True))


Sampler = Uniform | Normal | LogUniform | Choice | Integers
#: What each sampler takes.
SAMPLER_ARGS = {
    "uniform": "give [low, high]",
    "normal": "give [mean, std], std ≥ 0",
    "log_uniform": "give [low, high], both > 0",
    "choice": "give a non-empty list of values",
    "integers": "give [low, high], integers, both included",
}
#: The samplers of ``space.random`` by name.
SAMPLERS: dict[str, type[Sampler]] = {
    "uniform": Uniform,
    "normal": Normal,
    "log_uniform": LogUniform,
    "choice": Choice,
    "integers": Integers,
}


class Space(_Spec):
    """The parameter space: variants × zip × grid × random samples."""

    variants: dict[str, dict[str, Any]] = Field(
        default_factory=dict, description="named sets of changes to the base (column `variant`)"
    )
    grid: dict[str, list[Any]] = Field(
        default_factory=dict, description="key → values: every combination is run"
    )
    zip: dict[str, list[Any]] = Field(
        default_factory=dict, description="key → values, all lists of one length, varied together"
    )
    random: dict[str, Sampler] = Field(
        default_factory=dict,
        description="key → sampler (uniform, normal, log_uniform, choice, integers)",
    )
    samples: int = Field(
        1, ge=1, description="random draws (each variant and grid point runs on all of them)"
    )

    @field_validator("random", mode="before")
    @classmethod
    def _samplers(cls, value: Any) -> Any:
        if not isinstance(value, dict):
            return value
        out = {}
        for key, spec in value.items():
            kinds = list(SAMPLERS)
            if not isinstance(spec, dict) or len(spec) != 1 or next(iter(spec)) not in SAMPLERS:
                raise field_error(
                    str(key),
                    f"expected one sampler {{NAME: ARGS}}, got {spec!r}; NAME is one of "
                    + ", ".join(kinds),
                )
            name = next(iter(spec))
            try:
                out[key] = SAMPLERS[name].model_validate(spec)
            except ValidationError as exc:
                detail = "; ".join(p.split(": ", 1)[-1] for p in format_errors(exc))
                raise field_error(
                    f"{key}.{name}", f"{detail} (got {spec[name]!r}); {SAMPLER_ARGS[name]}"
                ) from None
        return out

    @model_validator(mode="after")
    def _check(self) -> Space:
        for key, values in self.grid.items():
            if not values:
                raise ValueError(f"grid.{key}: an empty list would make no runs; give values")
        lengths = {len(v) for v in self.zip.values()}
        if len(lengths) > 1:
            raise ValueError(
                "zip: every list must have the same length (got "
                + ", ".join(f"{k}: {len(v)}" for k, v in self.zip.items())
                + ")"
            )
        if self.zip and not next(iter(self.zip.values())):
            raise ValueError("zip: empty lists would make no runs; give values")
        seen: dict[str, str] = {}
        groups: list[tuple[str, Mapping[str, Any]]] = [
            ("grid", self.grid), ("zip", self.zip), ("random", self.random)
        ]  # fmt: skip
        groups += [(f"variants.{name}", changes) for name, changes in self.variants.items()]
        for group, keys in groups:
            for key in keys:
                if key in RESERVED_KEYS:
                    raise ValueError(
                        f"{group}.{key}: '{key}' is set by the sweep for every run "
                        "(the run seed comes from the sweep's seed: use `seeds: N`)"
                    )
                if key in seen and not (group.startswith("variants") and seen[key] == "variant"):
                    raise ValueError(f"{group}.{key}: already swept under {seen[key]}; sweep once")
                seen[key] = "variant" if group.startswith("variants") else group
        return self


class SweepSpec(_Spec):
    """A whole sweep file, validated."""

    name: str | None = Field(None, pattern=r"^[A-Za-z0-9_.-]+$", description="the sweep's name")
    scenario: str = Field(description="base scenario: packaged name or path (beside this file)")
    set: dict[str, Any] = Field(default_factory=dict, description="fixed changes to the base")
    seed: int = Field(0, ge=0, description="the sweep's seed (draws and run seeds derive from it)")
    seeds: int = Field(1, ge=1, description="runs per point, each with its own seed")
    chunk: int = Field(64, ge=1, description="runs simulated together in one batch")
    engine: Literal["auto", "numba", "numpy"] = Field("auto", description="simulation engine")
    space: Space = Field(default_factory=Space, description="the parameter space")

    @property
    def columns(self) -> list[str]:
        """The swept keys, one table column each (``variant`` first when there are variants)."""
        keys: list[str] = ["variant"] if self.space.variants else []
        for changes in self.space.variants.values():
            keys += [k for k in changes if k not in keys]
        for group in (self.space.zip, self.space.grid, self.space.random):
            keys += [k for k in group if k not in keys]
        return keys

    @property
    def n_runs(self) -> int:
        """The number of runs the space makes."""
        s = self.space
        zipped = len(next(iter(s.zip.values()))) if s.zip else 1
        grid = math.prod(len(v) for v in s.grid.values())
        samples = s.samples if s.random else 1
        return max(len(s.variants), 1) * zipped * grid * samples * self.seeds


@dataclass(frozen=True)
class Run:
    """One run of a sweep: its index, id, seed, swept values and resolved scenario."""

    index: int
    run_id: str
    seed: int
    sample: int
    values: dict[str, Any]
    config: ScenarioConfig


def run_id(cfg: ScenarioConfig) -> str:
    """16 hex digits of the SHA-256 of the resolved scenario (its seed included).

    The scenario as JSON (every default filled in, SI units, radians), keys sorted.
    """
    text = json.dumps(cfg.model_dump(mode="json"), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def load_sweep(path: str | Path) -> tuple[SweepSpec, dict[str, Any], str]:
    """The validated sweep file, the base scenario's raw data and the sweep's name.

    Raises
    ------
    SweepError
        Every problem, each naming its key path (``space.grid.control.k1: …``).
    """
    path = Path(path)
    if not path.exists() and str(path) in packaged_sweeps():
        path = Path(str(resources.files("formnav.scenarios") / "sweeps" / f"{path}.yaml"))
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise SweepError(f"{path}: cannot read the sweep file ({exc.strerror or exc})") from None
    except UnicodeDecodeError:
        raise SweepError(f"{path}: not UTF-8 text; save the sweep file as UTF-8") from None
    try:
        data = parse_yaml(text, str(path))
    except ScenarioError as exc:
        raise SweepError(str(exc)) from None
    if not isinstance(data, Mapping):
        raise SweepError(f"{path}: a sweep file is a mapping (scenario:, space:, ...)")
    try:
        spec = SweepSpec.model_validate(data)
    except ValidationError as exc:
        lines = "\n".join(f"  - {p}" for p in format_errors(exc))
        raise SweepError(f"invalid sweep file {path}:\n{lines}") from None
    if spec.n_runs > MAX_RUNS:
        raise SweepError(
            f"{path}: the space makes {spec.n_runs:,} runs, more than {MAX_RUNS:,}; "
            "check the grid and samples, or split the sweep"
        )
    source: str | Path = spec.scenario
    beside = path.parent / spec.scenario
    if beside.is_file():
        source = beside
    try:
        text, label = read_scenario_text(source)
        base = parse_yaml(text, label)
    except ScenarioError as exc:
        raise SweepError(f"scenario: {exc}") from None
    if not isinstance(base, Mapping):
        raise SweepError(f"scenario: '{spec.scenario}' is not a mapping of scenario keys")
    name = spec.name or path.stem
    return spec, dict(base), name


def packaged_sweeps() -> list[str]:
    """Names of the example sweep files shipped with formnav (``formnav sweep NAME``)."""
    folder = resources.files("formnav.scenarios") / "sweeps"
    return sorted(e.name[: -len(".yaml")] for e in folder.iterdir() if e.name.endswith(".yaml"))


def _draws(spec: SweepSpec, sample: int) -> dict[str, Any]:
    """The random keys' values of ``sample`` (the same at every variant and grid point)."""
    if not spec.space.random:
        return {}
    rng = np.random.default_rng(np.random.SeedSequence(spec.seed, spawn_key=(0, sample)))
    return {key: sampler.draw(rng) for key, sampler in spec.space.random.items()}


def run_seed(spec: SweepSpec, sample: int, repeat: int) -> int:
    """The scenario seed of the ``repeat``-th run of random sample ``sample``."""
    words = np.random.SeedSequence(spec.seed, spawn_key=(1, sample, repeat)).generate_state(1)
    return int(words[0])


def points(spec: SweepSpec) -> list[tuple[dict[str, Any], dict[str, Any]]]:
    """``(changes, columns)`` of every point before the random samples, in run order."""
    s = spec.space
    variants = list(s.variants.items()) or [("", {})]
    zipped: list[dict[str, Any]] = (
        [dict(zip(s.zip, row, strict=True)) for row in zip(*s.zip.values(), strict=True)]
        if s.zip
        else [{}]
    )
    grid = [dict(zip(s.grid, row, strict=True)) for row in itertools.product(*s.grid.values())]
    out = []
    for (label, changes), z, g in itertools.product(variants, zipped, grid):
        merged = {**changes, **z, **g}
        columns = ({"variant": label} if s.variants else {}) | merged
        out.append((merged, columns))
    return out


def resolve_runs(
    spec: SweepSpec,
    base: Mapping[str, Any],
    progress: Any = None,
) -> list[Run]:
    """Every run of the sweep, its scenario validated; ``progress(n)`` after each.

    Raises
    ------
    SweepError
        A run's scenario is invalid: the message names the swept values that made it.
    """
    fixed = apply_values(base, spec.set, "set")
    samples = spec.space.samples if spec.space.random else 1
    columns_all = spec.columns
    runs: list[Run] = []
    for changes, columns in points(spec):
        for sample in range(samples):
            draws = _draws(spec, sample)
            for repeat in range(spec.seeds):
                seed = run_seed(spec, sample, repeat)
                values = {**changes, **draws}
                data = apply_values(fixed, values, "space")
                data["seed"] = seed
                try:
                    cfg = load_scenario(data)
                except ScenarioError as exc:
                    where = ", ".join(f"{k}={v!r}" for k, v in values.items()) or "the base"
                    raise SweepError(
                        f"the run with {where} (seed {seed}) is not a valid scenario:\n"
                        + "\n".join(f"  - {p}" for p in exc.problems)
                    ) from None
                row = {key: None for key in columns_all} | columns | draws
                runs.append(Run(len(runs), run_id(cfg), seed, sample, row, cfg))
                if progress is not None:
                    progress(1)
    return runs
