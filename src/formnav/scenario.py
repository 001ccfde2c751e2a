"""Loading scenario files: YAML → validated :class:`~formnav.config.ScenarioConfig`.

Every failure is a :class:`ScenarioError` whose message names the key path
(``fleet.leader.start.x``), what is wrong and how to fix it.  Nothing falls back
to a silent default: a missing file, a YAML syntax error, an unknown key or a
NaN all stop the load.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterable, Mapping, Sequence
from importlib import resources
from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError

from formnav.config import PRESETS, ScenarioConfig, StaticTarget

__all__ = [
    "ScenarioError",
    "apply_overrides",
    "apply_preset",
    "apply_values",
    "dump_scenario",
    "load_scenario",
    "packaged_scenarios",
    "read_scenario_text",
]

_PACKAGE = "formnav.scenarios"

_FIXES = {
    "missing": "add this key",
    "finite_number": "give a finite number (NaN and Inf are not allowed)",
    "float_parsing": "give a number",
    "float_type": "give a number",
    "int_parsing": "give a whole number",
    "int_type": "give a whole number",
    "int_from_float": "give a whole number",
    "bool_parsing": "give true or false",
    "string_type": "give a text value",
    "dict_type": "give a mapping of keys to values",
    "model_type": "give a mapping of keys to values",
    "tuple_type": "give a list",
    "too_short": "give more items",
    "too_long": "give fewer items",
    "list_type": "give a list [...]",
    "model_attributes_type": "give a mapping of keys to values",
    "string_pattern_mismatch": "use only letters, digits, '.', '_' and '-'",
    "literal_error": "use one of the listed values",
}


#: Tags pydantic inserts into error locations of discriminated unions (not user keys).
_UNION_TAGS = ("static", "line", "circle", "sine", "path", "ellipse", "rectangle", "polygon")


class ScenarioError(ValueError):
    """A scenario could not be loaded; ``problems`` lists one message per bad key."""

    def __init__(self, problems: Sequence[str], source: str = "scenario") -> None:
        self.problems = list(problems)
        self.source = source
        lines = "\n".join(f"  - {p}" for p in self.problems)
        super().__init__(f"invalid {source}:\n{lines}")


def _format_loc(loc: Iterable[Any]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out or "(top level)"


def format_errors(exc: ValidationError) -> list[str]:
    problems = []
    for err in exc.errors():
        # pydantic puts the chosen member's tag after a discriminated-union field
        # (``target`` or ``obstacles[i]``); a user key with the same name is kept
        raw = list(err["loc"])
        loc = [
            p
            for k, p in enumerate(raw)
            if not (
                p in _UNION_TAGS
                and k > 0
                and (raw[k - 1] == "target" or (isinstance(raw[k - 1], int) and "obstacles" in raw))
            )
        ]
        ctx = err.get("ctx") or {}
        if err["type"] == "formnav_field":
            parts = [int(p) if p.isdigit() else p for p in str(ctx["path"]).split(".")]
            path = _format_loc([*loc, *parts])
            problems.append(f"{path}: {ctx['message']}")
            continue
        if err["type"] == "union_tag_not_found":
            kinds = (
                "circle | ellipse | rectangle | polygon"
                if "obstacles" in loc
                else "static | line | circle | sine | path"
            )
            problems.append(f"{_format_loc([*loc, 'kind'])}: missing; add kind: {kinds}")
            continue
        if err["type"] == "union_tag_invalid":
            tags = str(ctx.get("expected_tags", "")).replace("'", "")
            got = ctx.get("tag")
            problems.append(
                f"{_format_loc([*loc, 'kind'])}: unknown kind {got!r}; use one of {tags}"
            )
            continue
        path = _format_loc(loc)
        msg = err["msg"]
        fix = _FIXES.get(err["type"])
        got = err.get("input")
        if err["type"] != "missing" and not isinstance(got, dict | list):
            msg += f" (got {got!r})"
        if fix:
            msg += f"; {fix}"
        problems.append(f"{path}: {msg}")
    return problems


def packaged_scenarios() -> dict[str, str]:
    """Names and one-line descriptions of the scenarios shipped with formnav.

    Examples
    --------
    >>> "target-line" in packaged_scenarios()
    True
    """
    out = {}
    entries = [e for e in resources.files(_PACKAGE).iterdir() if e.name.endswith(".yaml")]
    for entry in sorted(entries, key=lambda e: e.name[: -len(".yaml")]):
        if entry.name.endswith(".yaml"):
            data = yaml.safe_load(entry.read_text(encoding="utf-8")) or {}
            out[entry.name[: -len(".yaml")]] = str(data.get("description", ""))
    return out


#: Largest number of YAML nodes a scenario may expand to through aliases (a "billion
#: laughs" file of a few hundred bytes would otherwise grow to gigabytes).
MAX_YAML_NODES = 1_000_000


class _StrictLoader(yaml.SafeLoader):
    """YAML's safe loader that refuses a key given twice in one mapping."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: dict[Any, int] = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if key in seen:
                raise yaml.constructor.ConstructorError(
                    None, None,
                    f"key '{key}' given twice in one mapping (lines {seen[key] + 1} and "
                    f"{key_node.start_mark.line + 1}); keep one",
                    key_node.start_mark,
                )  # fmt: skip
            seen[key] = key_node.start_mark.line
        return super().construct_mapping(node, deep=deep)


def _expanded_size(node: yaml.Node, memo: dict[int, int]) -> int:
    """Nodes of ``node`` with every alias expanded (shared sub-trees counted each time)."""
    done = memo.get(id(node))
    if done is not None:
        return done
    size = 1
    if isinstance(node, yaml.SequenceNode):
        for child in node.value:
            size += _expanded_size(child, memo)
    elif isinstance(node, yaml.MappingNode):
        for key, value in node.value:
            size += _expanded_size(key, memo) + _expanded_size(value, memo)
    size = min(size, MAX_YAML_NODES + 1)
    memo[id(node)] = size
    return size


def parse_yaml(text: str, label: str) -> Any:
    """Scenario data from YAML text: safe types, no key twice, a bounded alias expansion.

    Raises
    ------
    ScenarioError
        On a syntax error (with its line and column), a duplicate key, or a document
        whose aliases expand to more than :data:`MAX_YAML_NODES` nodes.
    """
    loader = _StrictLoader(text)  # parsed once: composed, measured, then constructed
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        if _expanded_size(node, {}) > MAX_YAML_NODES:
            raise ScenarioError(
                [f"(top level): the YAML expands to more than {MAX_YAML_NODES:,} nodes through "
                 "its aliases (&anchor / *alias); write the values out"], label,
            )  # fmt: skip
        return loader.construct_document(node)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}" if mark else "somewhere"
        kind = "error" if isinstance(exc, yaml.constructor.ConstructorError) else "syntax error"
        raise ScenarioError(
            [f"YAML {kind} at {where}: {getattr(exc, 'problem', None) or exc}"], label
        ) from None
    finally:
        loader.dispose()


def _decode(raw: bytes, label: str) -> str:
    """Scenario text from file bytes: UTF-8 (a BOM allowed), or UTF-16/32 with their BOM."""
    for bom, codec in (
        (b"\xef\xbb\xbf", "utf-8-sig"), (b"\xff\xfe\x00\x00", "utf-32"),
        (b"\x00\x00\xfe\xff", "utf-32"), (b"\xff\xfe", "utf-16"), (b"\xfe\xff", "utf-16"),
    ):  # fmt: skip
        if raw.startswith(bom):
            return raw.decode(codec)
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise ScenarioError(
            [f"(file): not UTF-8 text (byte 0x{raw[exc.start]:02x} on line {line}); save the "
             "file as UTF-8"], label,
        ) from None  # fmt: skip


def read_scenario_text(source: str | Path) -> tuple[str, str]:
    """Text of a scenario given as a file path or a packaged name.

    Returns
    -------
    tuple of str
        ``(text, label)`` where ``label`` names the source in error messages.
    """
    path = Path(source)
    if path.is_file():
        return _decode(path.read_bytes(), str(path)), str(path)
    name = str(source)
    packaged = packaged_scenarios()
    if name in packaged:
        return resources.files(_PACKAGE).joinpath(f"{name}.yaml").read_text("utf-8"), name
    if path.suffix in (".yaml", ".yml") or path.parent != Path("."):
        hint = "check the path"
    else:
        close = difflib.get_close_matches(name, list(packaged), n=1)
        hint = f"did you mean '{close[0]}'?" if close else "`formnav scenarios` lists them"
    raise ScenarioError(
        [f"'{source}' is neither an existing file nor a packaged scenario name; {hint}"],
        source="scenario source",
    )


def _parse_value(text: str) -> Any:
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError:
        return text


def apply_overrides(data: Mapping[str, Any], overrides: Sequence[str]) -> dict[str, Any]:
    """Apply ``key.path=value`` overrides (values parsed as YAML) to raw scenario data.

    Examples
    --------
    >>> apply_overrides({"time": {"dt": 0.01}}, ["time.dt=0.02", "seed=3"])
    {'time': {'dt': 0.02}, 'seed': 3}
    """
    out: dict[str, Any] = _deep_copy(data)
    for item in overrides:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ScenarioError(
                [f"override '{item}': expected KEY.PATH=VALUE, e.g. time.duration=10"],
                source="override",
            )
        assign(out, key.strip(), _parse_value(value), f"override '{item}'")
    return out


def apply_values(
    data: Mapping[str, Any], values: Mapping[str, Any], label: str = "value"
) -> dict[str, Any]:
    """Set dotted ``key.path`` entries of raw scenario data to already-parsed values.

    The same paths as :func:`apply_overrides` (list items by index, ``*_deg`` replacing
    its radian twin); ``label`` names the source in error messages.

    Examples
    --------
    >>> apply_values({"obstacles": [{"x": 1.0}]}, {"obstacles.0.x": 4.0, "control.k1": 0.5})
    {'obstacles': [{'x': 4.0}], 'control': {'k1': 0.5}}
    """
    out: dict[str, Any] = _deep_copy(data)
    for key, value in values.items():
        assign(out, key, _deep_copy(value), f"{label} '{key}'")
    return out


def assign(out: dict[str, Any], key: str, value: Any, label: str) -> None:
    """Set the dotted ``key`` of raw data ``out`` in place (see :func:`apply_overrides`)."""
    node: Any = out
    parts = key.split(".")
    for part in parts[:-1]:
        if isinstance(node, list):
            if not part.isdigit() or int(part) >= len(node):
                raise ScenarioError(
                    [f"{label}: '{part}' is not an index of that list (0 to {len(node) - 1})"],
                    source="override",
                )
            node = node[int(part)]
            continue
        child = node.get(part)
        if child is None:
            child = node[part] = {}
        if not isinstance(child, dict | list):
            raise ScenarioError([f"{label}: '{part}' is not a section"], source="override")
        node = child
    last = parts[-1]
    if isinstance(node, list):
        if not last.isdigit() or int(last) >= len(node):
            raise ScenarioError(
                [f"{label}: '{last}' is not an index of that list"], source="override"
            )
        node[int(last)] = value
        return
    # An override replaces the key in either unit: theta=… drops theta_deg and vice versa.
    node.pop(last[: -len("_deg")] if last.endswith("_deg") else f"{last}_deg", None)
    node[last] = value


def _has_key(data: Any, key: str) -> bool:
    """Whether raw data gives the dotted ``key`` (in either unit for an angle)."""
    node = data
    parts = key.split(".")
    for part in parts[:-1]:
        node = node.get(part) if isinstance(node, Mapping) else None
        if node is None:
            return False
    last = parts[-1]
    return isinstance(node, Mapping) and (last in node or f"{last}_deg" in node)


def apply_preset(data: Mapping[str, Any]) -> dict[str, Any]:
    """Raw data with its ``preset``'s keys (:data:`formnav.config.PRESETS`) filled in.

    Every key the data gives itself wins; an unknown preset is left for the schema
    to report.

    Examples
    --------
    >>> apply_preset({"preset": "robust"})["safety"]["braking"]
    True
    >>> apply_preset({"preset": "robust", "safety": {"braking": False}})["safety"]["braking"]
    False
    """
    out: dict[str, Any] = _deep_copy(data)
    preset = out.get("preset", "paper")
    if not isinstance(preset, str) or preset not in PRESETS:
        return out
    for key, value in PRESETS[preset].items():
        if not _has_key(out, key):
            node = out
            for part in key.split(".")[:-1]:
                if not isinstance(node.get(part), dict):
                    if part in node:  # not a section: the schema reports it
                        break
                    node[part] = {}
                node = node[part]
            else:
                node[key.split(".")[-1]] = value
    return out


def _deep_copy(data: Any) -> Any:
    if isinstance(data, Mapping):
        return {k: _deep_copy(v) for k, v in data.items()}
    if isinstance(data, list):
        return [_deep_copy(v) for v in data]
    return data


def _check_nan(data: Any, path: str = "") -> list[str]:
    """Find NaN/Inf anywhere in raw data (YAML's .nan/.inf) with their key paths."""
    found = []
    if isinstance(data, Mapping):
        for k, v in data.items():
            found += _check_nan(v, f"{path}.{k}" if path else str(k))
    elif isinstance(data, list):
        for i, v in enumerate(data):
            found += _check_nan(v, f"{path}[{i}]")
    elif isinstance(data, float) and not math.isfinite(data):
        found.append(f"{path}: {data!r} is not allowed; give a finite number")
    return found


def load_scenario(
    source: str | Path | Mapping[str, Any], overrides: Sequence[str] = ()
) -> ScenarioConfig:
    """Load and validate a scenario.

    Parameters
    ----------
    source : str, Path or mapping
        A YAML file path, the name of a packaged scenario (see
        :func:`packaged_scenarios`), or already-parsed data.
    overrides : sequence of str
        ``key.path=value`` items applied before validation.

    Returns
    -------
    ScenarioConfig

    Raises
    ------
    ScenarioError
        With one message per problem, each naming its key path and the fix.

    Examples
    --------
    >>> cfg = load_scenario("target-line", overrides=["time.duration=5"])
    >>> cfg.time.steps
    500
    """
    label = "scenario"
    if isinstance(source, Mapping):
        data: Any = source
    else:
        text, label = read_scenario_text(source)
        data = parse_yaml(text, label)
    if not isinstance(data, Mapping):
        raise ScenarioError(
            ["(top level): a scenario must be a mapping of keys (name, fleet, ...)"], label
        )
    data = apply_preset(apply_overrides(data, overrides))
    problems = _check_nan(data)
    try:
        cfg = ScenarioConfig.model_validate(data)
    except ValidationError as exc:
        flagged = {p.split(":", 1)[0] for p in problems}
        problems += [p for p in format_errors(exc) if p.split(":", 1)[0] not in flagged]
    if problems:
        raise ScenarioError(problems, label)
    from formnav.sensing.world import build_world, goal_problems, start_problems
    from formnav.sim.layout import initial_poses  # geometry needs the fleet layout

    keys = ["fleet.leader.start"] + [
        f"fleet.followers.vehicles[{k}].offset" if cfg.fleet.followers.vehicles
        else "fleet.followers.offset" for k in range(cfg.n_vehicles - 1)
    ]  # fmt: skip
    world = build_world(cfg.obstacles)
    problems = start_problems(world, cfg.vehicle, initial_poses(cfg), cfg.vehicle_ids, keys)
    goal = cfg.fleet.leader.target
    if isinstance(goal, StaticTarget):
        problems += goal_problems(world, goal.x, goal.y, "fleet.leader.target")
    if problems:
        raise ScenarioError(problems, label)
    return cfg


def dump_scenario(cfg: ScenarioConfig) -> str:
    """The resolved scenario as YAML (SI units, radians, every default filled in).

    The text loads back into an equal configuration.
    """
    return yaml.safe_dump(cfg.model_dump(mode="json"), sort_keys=False, allow_unicode=True)


def scenario_warnings(cfg: ScenarioConfig) -> list[str]:
    """What a valid scenario will do that its author may not expect, one line each.

    ``formnav run`` and ``formnav validate`` print them.  Today one kind:

    * with ``safety.drivable_cycles``, an obstacle whose limit cycle cannot grow until
      its tightest bend is the turning radius ``wheelbase / tan(gamma_max)``, because
      other obstacles stand too close (the growth is capped by the room they leave,
      :func:`formnav.behaviour.ellipse.growth_room`).  The cycle is the obstacle's
      enclosing ellipse enlarged by ``M_v + R_f``, with ``R_f`` the
      ``avoidance.formation_margin`` or, when none is given, the largest lateral
      offset of the initial shape.  Perceived (LIDAR) ellipses can differ.
    """
    if not cfg.safety.drivable_cycles or len(cfg.obstacles) < 2:
        return []  # a lone obstacle always has room to grow
    from formnav.behaviour.ellipse import growth_room
    from formnav.model.limitcycle import drivable_growth
    from formnav.sensing.world import build_world
    from formnav.sim.layout import shape_nodes

    room_of = getattr(growth_room, "py_func", growth_room)  # no compilation at load time
    enc = build_world(cfg.obstacles).enclosing
    r_turn = cfg.vehicle.wheelbase / math.tan(cfg.vehicle.gamma_max)
    av = cfg.avoidance
    if av.formation_margin is not None:
        r_f = float(av.formation_margin)
    else:
        nodes = shape_nodes(cfg.formation.shapes[cfg.formation.initial], cfg.n_vehicles - 1)
        r_f = float(abs(nodes[:, 1]).max()) if len(nodes) else 0.0
    out = []
    for k in range(len(enc)):
        a, b = enc[k, 2] + av.margin + r_f, enc[k, 3] + av.margin + r_f
        need = float(drivable_growth(a, b, r_turn))
        room = float(room_of(enc, len(enc), k, enc[k, 0], enc[k, 1], a, b, av.margin))
        if need > room:
            bend = (min(a, b) + room) ** 2 / (max(a, b) + room)
            out.append(
                f"obstacles[{k}]: its limit cycle needs {need:.2f} m of growth to turn no "
                f"tighter than the turning radius ({r_turn:.2f} m), but the obstacles near "
                f"it leave {room:.2f} m: its tightest bend stays {bend:.2f} m (space the "
                "obstacles further apart, or accept the tighter cycle)"
            )
    return out
