"""The documentation site builds offline with no warning, and says what the docstrings say.

One build (``sphinx-build -W --keep-going -n``, as ``make docs``; ``tests/sitebuild.py``):
the one ``make test`` made while the engine compiled, or one of the session's own. Then
checks of its pages: an API page per layer, every function whose docstring summary cites an
equation listed with it, the equation index, MathJax from the site itself, the gallery's
links.
"""

from __future__ import annotations

import importlib
import importlib.util
import inspect
import os
import pkgutil
import re
from pathlib import Path

import pytest

import formnav
import sitebuild
from runcache import SharedBuild

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
LAYERS = [
    "formnav",
    "config",
    "scenario",
    "model",
    "behaviour",
    "sensing",
    "sim",
    "results",
    "viz",
    "sweep",
    "envs",
    "baselines",
]
_CITATION = re.compile(r"Eqs?\.\s*((?:\(\d+\)(?:\s*[-–]\s*\(\d+\))?(?:\s*,\s*|\s+and\s+)?)+)")
_GROUP = re.compile(r"\((\d+)\)(?:\s*[-–]\s*\((\d+)\))?")

pytestmark = pytest.mark.slow  # one full Sphinx build: about 35 s on 2 cores


def _numbers(text: str) -> set[int]:
    out: set[int] = set()
    for citation in _CITATION.finditer(text):
        for lo, hi in _GROUP.findall(citation.group(1)):
            out.update(range(int(lo), int(hi or lo) + 1))
    return out


@pytest.fixture(scope="module")
def site(shared_build: SharedBuild) -> Path:
    """The site: the build ``make test`` made while the engine compiled, or one of our own.

    Our own is built once per session (the test workers share it).
    """
    if importlib.util.find_spec("sphinx") is None:
        pytest.skip("sphinx is not installed (pip install 'formnav[docs]')")
    prebuilt = os.environ.get(sitebuild.PREBUILT_ENV)
    if prebuilt:
        return sitebuild.check(sitebuild.wait_for(Path(prebuilt)))
    return sitebuild.check(shared_build("site", sitebuild.build))


def _page(site: Path, name: str) -> str:
    return (site / name).read_text(encoding="utf-8")


def test_there_is_an_api_page_per_layer_with_a_section_per_module(site: Path) -> None:
    for layer in LAYERS:
        name = "formnav" if layer == "formnav" else f"formnav.{layer}"
        html = _page(site, f"api/{layer}.html")
        assert f'id="module-{name}"' in html, layer
        module = importlib.import_module(name)
        if name != "formnav" and hasattr(module, "__path__"):
            for info in pkgutil.iter_modules(module.__path__, name + "."):
                if not info.name.rsplit(".", 1)[1].startswith("_"):
                    assert f'id="module-{info.name}"' in html, info.name


def _summary_rows(site: Path) -> dict[str, set[int]]:
    """Object → equation numbers linked in its row of the API pages' summary tables."""
    rows: dict[str, set[int]] = {}
    for page in (site / "api").glob("*.html"):
        for row in re.findall(r"<tr[^>]*>(.*?)</tr>", page.read_text(encoding="utf-8"), re.S):
            name = re.search(r'<td><p><a class="reference internal" href="[^"]*#([^"]+)"', row)
            if name:
                eqs = {int(n) for n in re.findall(r'equation-index\.html#eq-(\d+)"', row)}
                rows.setdefault(name.group(1), set()).update(eqs)
    return rows


def _citing_functions() -> dict[str, set[int]]:
    """Production function → the equations its docstring summary cites."""
    found: dict[str, set[int]] = {}
    for info in pkgutil.walk_packages(formnav.__path__, "formnav."):
        if ".reference" in info.name:
            continue
        module = importlib.import_module(info.name)
        for name, member in vars(module).items():
            obj = getattr(member, "py_func", member)  # a numba dispatcher: its Python source
            if name.startswith("_") or not inspect.isfunction(obj):
                continue
            if obj.__module__ != module.__name__:
                continue
            numbers = _numbers((inspect.getdoc(obj) or "").split("\n", 1)[0])
            if numbers:
                found[f"{module.__name__}.{name}"] = numbers
    return found


def test_every_function_citing_an_equation_is_listed_with_its_equations(site: Path) -> None:
    rows = _summary_rows(site)
    cited = _citing_functions()
    assert len(cited) >= 15
    missing = {name: eqs for name, eqs in cited.items() if not eqs <= rows.get(name, set())}
    assert not missing, missing


def test_the_equation_index_lists_every_equation_of_the_map(site: Path) -> None:
    listed: set[int] = set()
    for line in (DOCS / "equations.md").read_text(encoding="utf-8").splitlines():
        cells = [c.strip() for c in re.split(r"(?<!\\)\|", line)[1:-1]]
        if len(cells) > 2 and cells[0].startswith("(") and "formnav." in cells[2]:
            for lo, hi in _GROUP.findall(cells[0]):
                listed.update(range(int(lo), int(hi or lo) + 1))
    assert listed >= set(range(1, 24))
    html = _page(site, "api/equation-index.html")
    for n in sorted(listed):
        row = re.search(rf'<tr[^>]*id="eq-{n}"[^>]*>(.*?)</tr>', html, re.S)
        assert row, f"Eq. ({n}) has no row"
        assert re.search(r'href="[a-z]+\.html#formnav\.[\w.]+"', row.group(1)), n


def test_the_tricycle_model_and_the_law_appear_with_their_equations(site: Path) -> None:
    index = _page(site, "api/equation-index.html")
    eq1 = re.search(r'id="eq-1"(.*?)</tr>', index, re.S)
    assert eq1
    assert 'href="model.html#formnav.model.vehicle.car_rates"' in eq1.group(1)
    eq12 = re.search(r'id="eq-12"(.*?)</tr>', index, re.S)
    assert eq12
    assert "#formnav.model.control.target_reaching_law" in eq12.group(1)
    rows = _summary_rows(site)
    assert rows["formnav.model.vehicle.car_rates"] >= {1}
    assert rows["formnav.model.control.target_reaching_law"] >= {12, 13}
    model = _page(site, "api/model.html")
    entry = re.search(r'id="formnav\.model\.vehicle\.car_rates"(.*?)</dd>', model, re.S)
    assert entry
    assert "Eq. (1)" in entry.group(1)
    # a numba dispatcher, documented with its Python source's signature
    sig = re.search(r'id="formnav\.model\.penalty\.fleet_penalty_into"(.*?)</dt>', model, re.S)
    assert sig
    assert all(f'<span class="pre">{p}</span>' in sig.group(1) for p in ("x", "psi"))
    assert "Compiled" in model


def test_math_renders_with_the_sites_own_mathjax(site: Path) -> None:
    assert (site / "_static" / "mathjax" / "tex-chtml.js").is_file()
    for page in ("model.html", "api/model.html"):
        html = _page(site, page)
        assert 'class="math' in html, page
        assert re.search(r'<script[^>]*src="(\.\./)?_static/mathjax/tex-chtml\.js"', html), page
    for page in site.rglob("*.html"):  # the gallery's replays included
        scripts = re.findall(r'<script[^>]*src="([^"]+)"', page.read_text(encoding="utf-8"))
        assert not [s for s in scripts if "://" in s], page


def test_the_gallery_links_resolve(site: Path) -> None:
    if not (DOCS / "gallery.md").exists():
        pytest.skip("no docs/gallery.md (make gallery)")
    html = _page(site, "gallery.html")
    body = html[html.index("<article") : html.index("</article>")]
    links = re.findall(r'(?:href|src)="([^"#][^"]*)"', body)
    local = [link.split("#")[0] for link in links if "://" not in link]
    assert any(link.startswith("gallery/") and link.endswith(".html") for link in local)
    missing = [link for link in local if not (site / link).is_file()]
    assert not missing, missing
