"""Generate ``docs/scenario-format.md`` from the scenario schema.

The schema in :mod:`formnav.config` is the single source of keys, units and
defaults; this module renders it, and a test checks the committed document is
current.  Regenerate with ``python -m formnav.schema_doc > docs/scenario-format.md``.
"""

from __future__ import annotations

import math
import types
import typing
from typing import Any, Literal, get_args, get_origin

from pydantic import BaseModel
from pydantic_core import PydanticUndefined

from formnav.config import ScenarioConfig

_HEADER = """\
# Scenario file format

A scenario is a YAML mapping validated by `formnav validate FILE` (which prints
it resolved, with every default filled in, in SI units and radians). Units are
SI; angles are radians inside, and every angle key can instead be given **in
degrees with the `_deg` suffix** (`gamma_max_deg: 30` for `gamma_max: 0.5236`),
never both. Unknown keys, wrong types, NaN/Inf and out-of-range values are
errors that name the key path and the fix. Any key can be overridden from the
command line: `formnav run FILE --set time.duration=20 --set vehicle.v_max=1.2`.

*This page is generated from the schema (`python -m formnav.schema_doc`); a test
keeps it in step with the code.*

"""

_EXAMPLE = """\
## Example

```yaml
name: target-line
description: One vehicle tracks a target moving straight at 1 m/s.
time: {dt: 0.01, duration: 60}
vehicle: {wheelbase: 2.6, v_min: 0.1, v_max: 1.5, gamma_max_deg: 30, a_max: 1.0}
control:
  gains: {kd: 1, kl: 2.2, ko: 8, kx: 0.1, krt: 0.01, ktheta: 0.6}
  eps_s: 0.05
  curvature_in_v: applied      # applied | ideal | cc_only
fleet:
  leader:
    id: L
    start: {x: -1.0, y: -0.5, theta_deg: 0, v: 1.0}
    target: {kind: line, x: 0.0, y: 0.0, theta_deg: 0, speed: 1.0}
```

Target kinds: `static` (`x, y, theta`), `line` (`x, y, theta, speed`: the pose at
t = 0 and the speed), `circle` (`center, radius, speed, direction, phase`), `sine`
(`x, y, theta, speed, amplitude, wavelength`) and `path` (`waypoints, speed,
turn_radius`). Obstacle kinds: `circle`, `ellipse`, `rectangle`, `polygon`. List items
can be overridden by index: `--set obstacles.0.a=2`.
"""


def _type_name(annotation: Any) -> str:
    origin = get_origin(annotation)
    if origin is Literal:
        return " \\| ".join(f"`{a}`" for a in get_args(annotation))
    if origin is typing.Annotated:
        return _type_name(get_args(annotation)[0])
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_type_name(a) for a in get_args(annotation))
    if origin is tuple:
        return "[" + ", ".join(_type_name(a) for a in get_args(annotation)) + "]"
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return "mapping"
    return getattr(annotation, "__name__", str(annotation))


def _default(field: Any, name: str, model: type[BaseModel]) -> str:
    if field.default is PydanticUndefined and field.default_factory is None:
        return "**required**"
    if field.default_factory is not None:
        return "(section)"
    value = field.default
    if name in getattr(model, "angle_fields", ()) and value is not None:
        return f"{value:.6g} rad ({math.degrees(value):.6g}°)"
    return f"`{value!r}`" if isinstance(value, str) else f"`{value}`"


def _constraints(field: Any) -> str:
    out = []
    for meta in field.metadata:
        for attr, sym in (("gt", ">"), ("ge", "≥"), ("lt", "<"), ("le", "≤")):
            bound = getattr(meta, attr, None)
            if bound is not None:
                out.append(f"{sym} {bound:.6g}" if isinstance(bound, float) else f"{sym} {bound}")
        pattern = getattr(meta, "pattern", None)
        if pattern:
            out.append(f"matches `{pattern}`")
        min_len = getattr(meta, "min_length", None)
        if min_len:
            out.append(f"length ≥ {min_len}")
    return ", ".join(out)


def _models(annotation: Any) -> list[type[BaseModel]]:
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    return [m for a in get_args(annotation) for m in _models(a)]


def _escape(text: str) -> str:
    return text.replace("|", "\\|")


def _section(model: type[BaseModel], path: str, out: list[str]) -> None:
    title = f"`{path}`" if path else "top level"
    doc = (model.__doc__ or "").strip().splitlines()[0]
    out.append(f"## {title}\n\n{doc}\n")
    out.append("| key | type | default | allowed | meaning |")
    out.append("|---|---|---|---|---|")
    nested: list[tuple[type[BaseModel], str]] = []
    for name, field in model.model_fields.items():
        key = f"`{name}`"
        if name in getattr(model, "angle_fields", ()):
            key += f" / `{name}_deg`"
        out.append(
            f"| {key} | {_type_name(field.annotation)} | {_default(field, name, model)} "
            f"| {_constraints(field)} | {_escape(field.description or '')} |"
        )
        for sub in _models(field.annotation):
            sub_path = f"{path}.{name}" if path else name
            if len(_models(field.annotation)) > 1:
                kind = sub.model_fields["kind"].default
                sub_path += f" (kind: {kind})"
            nested.append((sub, sub_path))
    out.append("")
    for sub, sub_path in nested:
        _section(sub, sub_path, out)


def scenario_format_markdown() -> str:
    """The whole scenario-format document as Markdown."""
    out: list[str] = [_HEADER, _EXAMPLE]
    _section(ScenarioConfig, "", out)
    return "\n".join(out).rstrip() + "\n"


if __name__ == "__main__":  # pragma: no cover
    print(scenario_format_markdown(), end="")
