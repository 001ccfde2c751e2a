"""The documentation says what the code does."""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import re
from pathlib import Path

import formnav
from formnav.scenario import packaged_scenarios
from formnav.schema_doc import scenario_format_markdown

ROOT = Path(__file__).resolve().parents[1]


def test_scenario_format_doc_is_generated_from_the_current_schema():
    """Regenerate with `python -m formnav.schema_doc > docs/scenario-format.md`."""
    assert (ROOT / "docs" / "scenario-format.md").read_text(encoding="utf-8") == (
        scenario_format_markdown()
    )


def _functions_citing_equations() -> dict[str, str]:
    found = {}
    for info in pkgutil.walk_packages(formnav.__path__, "formnav."):
        if ".reference" in info.name:
            continue
        module = importlib.import_module(info.name)
        for name, member in inspect.getmembers(module):
            obj = getattr(member, "py_func", member)  # compiled functions: their Python source
            if not inspect.isfunction(obj) or obj.__module__ != module.__name__:
                continue
            summary = (obj.__doc__ or "").strip().splitlines()[:1]
            if summary and re.search(r"Eqs?\. \(\d+\)", summary[0]):
                found[f"{module.__name__}.{name}"] = summary[0]
    return found


def _attribute(qualified: str) -> object:
    module, name = qualified.rsplit(".", 1)
    return getattr(importlib.import_module(module), name)


def test_every_function_citing_an_equation_is_in_the_equation_map():
    table = (ROOT / "docs" / "equations.md").read_text(encoding="utf-8")
    cited = _functions_citing_equations()
    assert len(cited) >= 15
    compiled = [n for n in cited if hasattr(_attribute(n), "py_func")]
    assert compiled, "the map should cover compiled functions too (numba dispatchers)"
    missing = [name for name in cited if name.rsplit(".", 1)[1] not in table]
    assert not missing, f"functions citing equations but absent from docs/equations.md: {missing}"


def test_readme_lists_every_packaged_scenario():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    missing = [name for name in packaged_scenarios() if f"`{name}`" not in readme]
    assert not missing, missing
