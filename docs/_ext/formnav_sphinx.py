"""Sphinx extension of formnav's documentation site (``docs/conf.py`` loads it).

Directives (rst pages only: they generate rst, which a Markdown page would parse as
Markdown):

* ``formnav-module NAME`` / ``formnav-package NAME``: an API page section per module,
  its docstring, a summary table (name, kind, the equations it cites linked to the
  equation index, summary line) and its members (``automodule :members:``).
* ``formnav-equation-index``: the paper's equations, each with the functions whose
  docstring summary cites it (``Eq. (N)``, ``Eqs. (N)-(M)``), the records and settings
  citing it, the functions mentioning it further down; each row has the label ``eq-N``.

Hooks:

* compiled functions (numba dispatchers of :func:`formnav._jit.jit`; autodoc reads their
  Python source's signature and docstring through ``__wrapped__``) and kernels
  (:func:`formnav._kern.kernel`) get a line saying so after their summary;
* signatures: Sphinx 9's ``TypeAliasForwardRef(...)`` in unions, pydantic models'
  validation metadata, numpydoc's empty signature answer (:func:`clean_signature`);
* a Python reference by a bare name to another module resolves if one object has that
  name (:func:`resolve_unqualified`);
* links of included files (the README) and to files outside ``docs/``
  (:class:`IncludedLinks`); the gallery's replay pages (``gallery/*.html``) are
  copied into the built site and linked as pages, not downloads (:class:`GalleryLinks`).
"""

from __future__ import annotations

import importlib
import inspect
import os
import pkgutil
import re
import shutil
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType
from typing import Any

from docutils import nodes
from docutils.parsers.rst import directives
from docutils.statemachine import StringList
from sphinx import addnodes
from sphinx.application import Sphinx
from sphinx.transforms import SphinxTransform
from sphinx.util.docutils import SphinxDirective
from sphinx.util.nodes import make_refnode, nested_parse_with_titles

#: ``Eq. (1)``, ``Eqs. (2)-(5)``, ``Eqs. (2)–(5), (12)-(14)``, ``Eqs. (2)-(5) and (12)-(14)``.
_CITATION = re.compile(
    r"Eqs?\.\s*(\(\d+\)(?:\s*[-–]\s*\(\d+\))?(?:\s*(?:,|and)\s*\(\d+\)(?:\s*[-–]\s*\(\d+\))?)*)"
)
_GROUP = re.compile(r"\((\d+)\)(?:\s*[-–]\s*\((\d+)\))?")

#: The test oracles: left out of the equation index and of bare-name references where a
#: production object matches (their API page, ``api/reference.rst``, is labelled as such).
ORACLES = "formnav.reference"

#: Private members documented anyway, since the public docs refer to them.
EXTRA_MEMBERS = {"formnav.sim.loop": ["_member_steps"]}


def equation_numbers(text: str) -> list[int]:
    """Every equation number cited in ``text``, ranges expanded, in order, once each."""
    found: list[int] = []
    for citation in _CITATION.finditer(text):
        for lo, hi in _GROUP.findall(citation.group(1)):
            first, last = int(lo), int(hi or lo)
            found.extend(n for n in range(first, last + 1) if n not in found)
    return found


def python_source(obj: Any) -> Any:
    """A numba dispatcher's Python function (``py_func``); anything else unchanged."""
    return getattr(obj, "py_func", obj)


def is_compiled(obj: Any) -> bool:
    """Whether ``obj`` is a numba dispatcher (made by :func:`formnav._jit.jit`)."""
    return hasattr(obj, "py_func") and hasattr(obj, "signatures")


def is_kernel(obj: Any) -> bool:
    """Whether ``obj`` is marked by :func:`formnav._kern.kernel`."""
    return bool(getattr(obj, "__formnav_kernel__", False))


def summary(obj: Any) -> str:
    """The first line of ``obj``'s docstring (its Python source's for a dispatcher)."""
    doc = inspect.getdoc(python_source(obj)) or ""
    return doc.splitlines()[0].strip() if doc.strip() else ""


def defined_here(module: ModuleType, name: str, obj: Any) -> bool:
    """Whether ``name`` is a function or class that ``module`` itself defines."""
    src = python_source(obj)
    if not (inspect.isfunction(src) or inspect.isclass(src)):
        return False
    return getattr(src, "__module__", None) == module.__name__


def public_members(module: ModuleType) -> list[tuple[str, Any]]:
    """Functions and classes documented for ``module``: ``__all__``, else what it defines.

    For a module with ``__all__``, the names it lists that are functions or classes
    (re-exports included: the top-level :mod:`formnav`); otherwise its public functions
    and classes in source order, and :data:`EXTRA_MEMBERS`.
    """
    if hasattr(module, "__all__"):
        names = list(module.__all__)
        chosen = [(n, getattr(module, n)) for n in names]
        return [
            (n, o)
            for n, o in chosen
            if inspect.isfunction(python_source(o)) or inspect.isclass(python_source(o))
        ]
    members = [
        (name, obj)
        for name, obj in vars(module).items()
        if (not name.startswith("_") or name in EXTRA_MEMBERS.get(module.__name__, ()))
        and defined_here(module, name, obj)
    ]

    def line(item: tuple[str, Any]) -> int:
        try:
            return inspect.getsourcelines(python_source(item[1]))[1]
        except (OSError, TypeError):
            return 0

    return sorted(members, key=line)


def kind(obj: Any) -> str:
    """``compiled``, ``kernel``, ``function``, ``exception`` or ``class``."""
    if is_compiled(obj):
        return "compiled"
    if is_kernel(obj):
        return "kernel"
    if inspect.isclass(obj):
        return "exception" if issubclass(obj, BaseException) else "class"
    return "function"


def submodules(package: str) -> Iterator[str]:
    """Every module of ``package`` (``__init__`` first), private modules left out."""
    mod = importlib.import_module(package)
    yield package
    if not hasattr(mod, "__path__"):
        return
    for info in sorted(pkgutil.walk_packages(mod.__path__, package + "."), key=lambda i: i.name):
        if any(part.startswith("_") for part in info.name.split(".")):
            continue
        yield info.name


def _equation_refs(numbers: list[int]) -> str:
    return ", ".join(f":ref:`({n}) <eq-{n}>`" for n in numbers)


def _cell(text: str) -> list[str]:
    return [text] if text else ["\\ "]


def _list_table(header: list[str], rows: list[list[str]], widths: str, cls: str) -> list[str]:
    out = [
        ".. list-table::",
        "   :header-rows: 1",
        f"   :widths: {widths}",
        f"   :class: {cls}",
        "",
    ]
    for row in [header, *rows]:
        for i, cell in enumerate(row):
            lead = "   * - " if i == 0 else "     - "
            lines = _cell(cell)
            out.append(lead + lines[0])
            out.extend("       " + rest for rest in lines[1:])
    out.append("")
    return out


def summary_table(module: ModuleType) -> list[str]:
    """The rst of the summary table of ``module``'s functions and classes."""
    rows = []
    for name, obj in public_members(module):
        src = python_source(obj)
        first = summary(obj)
        implements = equation_numbers(first)
        mentions = [n for n in equation_numbers(inspect.getdoc(src) or "") if n not in implements]
        eqs = _equation_refs(implements)
        if mentions:
            eqs = (eqs + "; " if eqs else "") + "see " + _equation_refs(mentions)
        rows.append([f":py:obj:`~{module.__name__}.{name}`", kind(obj), eqs, first])
    if not rows:
        return []
    return _list_table(["Name", "Kind", "Eq.", "Summary"], rows, "22 10 12 56", "formnav-summary")


class ModuleDirective(SphinxDirective):
    """``formnav-module NAME``: a module's docstring, summary table and members.

    Option ``:heading:`` puts them in a section titled with the module's name.
    """

    required_arguments = 1
    option_spec = {"heading": directives.flag}  # noqa: RUF012  (docutils API)

    def run(self) -> list[nodes.Node]:
        """Parse the generated rst."""
        return self.render(self.arguments[0], "heading" in self.options)

    def render(self, name: str, heading: bool) -> list[nodes.Node]:
        """The nodes of module ``name``."""
        module = importlib.import_module(name)
        lines: list[str] = []
        if heading:
            lines += [f"``{name}``", "~" * (len(name) + 4), ""]
        lines += [f".. automodule:: {name}"]
        if name == "formnav":  # re-exports only: name them
            lines += [f"   :members: {', '.join(n for n, _ in public_members(module))}"]
        else:  # autodoc's choice: __all__, else what the module defines, documented data
            lines += ["   :members:"]
        if name in EXTRA_MEMBERS:
            lines += [f"   :private-members: {', '.join(EXTRA_MEMBERS[name])}"]
        lines += ["   :member-order: bysource", ""]
        table = summary_table(module)
        body = nodes.container()
        nested_parse_with_titles(self.state, StringList(lines, source=name), body)
        table_nodes = nodes.container()
        if table:
            nested_parse_with_titles(self.state, StringList(table, source=name), table_nodes)
        self._insert_table(body, table_nodes.children)
        return list(body.children)

    @staticmethod
    def _insert_table(body: nodes.Element, table: list[nodes.Node]) -> None:
        """Put the summary table after the module docstring, before the first member."""
        if not table:
            return
        target: nodes.Element = body
        sections = list(body.findall(nodes.section))
        if sections:
            target = sections[0]
        children = list(target.children)
        at = len(children)
        for i, child in enumerate(children):
            if isinstance(child, addnodes.desc):
                at = i - 1 if i and isinstance(children[i - 1], addnodes.index) else i
                break
        for offset, node in enumerate(table):
            target.insert(at + offset, node)


class PackageDirective(ModuleDirective):
    """``formnav-package NAME``: the package's docstring, then a section per module."""

    def run(self) -> list[nodes.Node]:
        """A section per submodule, the package's own docstring first."""
        package = self.arguments[0]
        out: list[nodes.Node] = []
        for name in submodules(package):
            out += self.render(name, name != package)
        return out


def _function_citations() -> tuple[
    dict[int, list[str]], dict[int, list[str]], dict[int, list[str]]
]:
    """Equation → functions citing it in their summary, classes likewise, body mentions."""
    functions: dict[int, list[str]] = {}
    classes: dict[int, list[str]] = {}
    mentions: dict[int, list[str]] = {}
    for layer in _layers():
        for modname in submodules(layer):
            module = importlib.import_module(modname)
            for name, obj in vars(module).items():
                if (
                    name.startswith("_") and name not in EXTRA_MEMBERS.get(modname, ())
                ) or not defined_here(module, name, obj):
                    continue
                qualified = f"{modname}.{name}"
                first = equation_numbers(summary(obj))
                into = classes if inspect.isclass(obj) else functions
                for n in first:
                    into.setdefault(n, []).append(qualified)
                for n in equation_numbers(inspect.getdoc(python_source(obj)) or ""):
                    if n not in first:
                        mentions.setdefault(n, []).append(qualified)
    return functions, classes, mentions


def _layers() -> list[str]:
    import formnav

    return [
        info.name
        for info in pkgutil.iter_modules(formnav.__path__, "formnav.")
        if not info.name.split(".")[-1].startswith("_") and info.name != ORACLES
    ]


def equations_md_rows(path: Path) -> dict[int, list[str]]:
    """Equation → the "What" cells of the rows of ``docs/equations.md`` covering it."""
    what: dict[int, list[str]] = {}
    for line in path.read_text(encoding="utf-8").splitlines():
        cells = [c.strip() for c in re.split(r"(?<!\\)\|", line.strip())[1:-1]]
        if len(cells) < 3 or not cells[0].startswith("("):
            continue
        text = markdown_cell_to_rst(cells[1])
        for lo, hi in _GROUP.findall(cells[0]):
            for n in range(int(lo), int(hi or lo) + 1):
                if text not in what.setdefault(n, []):
                    what[n].append(text)
    return what


def markdown_cell_to_rst(cell: str) -> str:
    """A Markdown table cell's text as rst: ``code``, escaped bars and stars."""
    parts = re.split(r"(`[^`]+`)", cell.replace("\\|", "|"))
    return "".join(
        f"`{p}`" if p.startswith("`") else p.replace("*", "\\*").replace("|", "\\|") for p in parts
    )


class EquationIndexDirective(SphinxDirective):
    """``formnav-equation-index``: the table equation → functions implementing it."""

    def run(self) -> list[nodes.Node]:
        """The table; each row labelled ``eq-N`` for the API pages' links."""
        functions, classes, mentions = _function_citations()
        whats = equations_md_rows(Path(self.env.srcdir) / "equations.md")
        numbers = sorted(set(functions) | set(classes) | set(mentions) | set(whats))

        def refs(names: list[str]) -> str:
            return ", ".join(f":py:obj:`~{n}`" for n in names)

        rows = []
        for n in numbers:
            what = "; ".join(whats.get(n, []))
            more = [refs(classes[n])] if n in classes else []
            if n in mentions:
                more.append("see also " + refs(mentions[n]))
            rows.append([f"\\({n})", what, refs(functions.get(n, [])), "; ".join(more)])
        table = _list_table(
            ["Eq.", "What (docs/equations.md)", "Implemented by", "Records, settings, mentions"],
            rows,
            "6 24 40 30",
            "formnav-equation-index",
        )
        holder = nodes.container()
        nested_parse_with_titles(self.state, StringList(table, source="equation-index"), holder)
        std: Any = _domain(self.env, "std")
        for table_node in holder.findall(nodes.table):
            body = next(table_node.findall(nodes.tbody))
            for n, row in zip(numbers, body.children, strict=True):
                label = f"eq-{n}"
                row["ids"].append(label)
                std.anonlabels[label] = (self.env.docname, label)
                std.labels[label] = (self.env.docname, label, f"Eq. ({n})")
        return holder.children


class GalleryLinks(SphinxTransform):
    """Links to ``gallery/*.html`` become plain links (the files are copied as they are)."""

    default_priority = 200

    def apply(self, **kwargs: Any) -> None:
        """Replace the download references to the replay pages."""
        for node in list(self.document.findall(addnodes.download_reference)):
            target = node.get("reftarget", "")
            if target.startswith("gallery/") and target.endswith(".html"):
                ref = nodes.reference("", "", *node.children, refuri=target, internal=False)
                node.replace_self(ref)


def copy_gallery(app: Sphinx, exc: Exception | None) -> None:
    """Copy ``docs/gallery/*.html`` (the replays) into the built site's ``gallery/``."""
    if exc is not None or app.builder.format != "html":
        return
    src = Path(app.srcdir) / "gallery"
    if not src.is_dir():
        return
    out = Path(app.outdir) / "gallery"
    out.mkdir(parents=True, exist_ok=True)
    for page in sorted(src.glob("*.html")):
        shutil.copy2(page, out / page.name)


def mark_compiled(
    app: Sphinx, what: str, name: str, obj: Any, options: Any, lines: list[str]
) -> None:
    """After the summary: a line saying that a function is compiled, or a kernel."""
    if is_compiled(obj):
        note = (
            "*Compiled* by :func:`formnav._jit.jit` (a numba dispatcher: the signature and "
            "this text are its Python source's, ``.py_func``)."
        )
    elif is_kernel(obj):
        note = (
            "*Kernel* (:func:`formnav._kern.kernel`): runs vectorised in numpy and, called "
            "from compiled code, compiled on scalars."
        )
    else:
        return
    first = next((i for i, line in enumerate(lines) if line.strip()), 0)
    at = next((i for i in range(first, len(lines)) if not lines[i].strip()), len(lines))
    lines[at:at] = ["", note]


_LITERAL = re.compile(r"(``.*?``)")


def escape_bars(
    app: Sphinx, what: str, name: str, obj: Any, options: Any, lines: list[str]
) -> None:
    """Escape the bars of ``|eθ|`` (an absolute value) in the ``#:`` comments of constants.

    Outside literals, rst would read them as a substitution reference.
    """
    if what not in ("data", "attribute"):
        return
    for i, line in enumerate(lines):
        parts = _LITERAL.split(line)
        lines[i] = "".join(
            p if p.startswith("``") else re.sub(r"(?<!\\)\|", r"\\|", p) for p in parts
        )


def skip_tuple_fields(
    app: Sphinx, what: str, name: str, obj: Any, skip: bool, options: Any
) -> bool | None:
    """Leave out the fields of named tuples and the ``model_config`` of pydantic models.

    numpydoc's ``Attributes`` section documents the fields (their own docstring is
    ``Alias for field number …``); ``model_config`` is pydantic's, with pydantic's text.
    """
    if (getattr(obj, "__doc__", None) or "").startswith("Alias for field number"):
        return True
    if what == "class" and name == "model_config":
        return True
    return None


_FORWARD_REF = re.compile(r"TypeAliasForwardRef\('([^']*)'\)")


def clean_signature(
    app: Sphinx,
    what: str,
    name: str,
    obj: Any,
    options: Any,
    signature: str | None,
    return_annotation: str | None,
) -> tuple[str | None, str | None] | None:
    """Signatures as written in the source.

    * Sphinx 9 prints a union of an :confval:`autodoc_type_aliases` alias with another
      type as ``TypeAliasForwardRef('formnav._typing.BoolArray') | bool``; the alias's
      name is kept.
    * A pydantic model's signature lists every field with its validation metadata
      (``Annotated[float, Ge(0.0)]``); only the keyword names and simple defaults are
      kept (the scenario format page has the keys, units and defaults).
    """
    if what == "class" and _is_pydantic_model(obj):
        params = []
        for p in inspect.signature(obj).parameters.values():
            default = p.default
            simple = default is None or isinstance(default, bool | int | float | str)
            if p.kind is inspect.Parameter.VAR_KEYWORD:
                params.append(f"**{p.name}")
            else:
                params.append(f"{p.name}={default!r}" if simple else f"{p.name}=...")
        return "(*, " + ", ".join(params) + ")" if params else "()", None
    if signature is None:
        # An object without a signature: Sphinx 9 fails on numpydoc's answer ("", "") for
        # one with no __init__ of its own (a generic alias, a Cython class) as it assigns
        # it into an empty list; this non-None, empty answer comes first and keeps none.
        return ()  # type: ignore[return-value]
    return _unalias(signature), _unalias(return_annotation)


def _unalias(text: str | None) -> str | None:
    return _FORWARD_REF.sub(r"\1", text) if text else text


def _is_pydantic_model(obj: Any) -> bool:
    return inspect.isclass(obj) and hasattr(obj, "model_fields") and hasattr(obj, "model_config")


def resolve_unqualified(
    app: Sphinx, env: Any, node: addnodes.pending_xref, contnode: nodes.Element
) -> nodes.reference | None:
    """A Python reference by a bare name (``:func:`scan_into```) to another module.

    Sphinx looks a bare name up in the current module and at top level only.  Here it
    is looked up as ``:func:`.scan_into``` would be (an object whose full name ends with
    it), and resolved if exactly one production object matches; qualified names
    (``formnav.…``) must resolve as written.
    """
    if node.get("refdomain") != "py":
        return None
    target = node.get("reftarget", "").lstrip("~.")
    if not target or target.startswith("formnav."):
        return None
    objects = _domain(env, "py").objects
    found = _unique_suffix_match(objects, target)
    if found is None and node.get("reftype") == "attr" and "." in target:
        # ``Record.field`` of a named tuple: its fields are listed in the record's entry
        record, field = target.rsplit(".", 1)
        found = _unique_suffix_match(objects, record)
        obj = _import_object(found) if found else None
        if field not in getattr(obj, "_fields", ()):
            found = None
    if found is None:
        return None
    entry = objects[found]
    return make_refnode(app.builder, node["refdoc"], entry.docname, entry.node_id, contnode, found)


def _unique_suffix_match(objects: dict[str, Any], target: str) -> str | None:
    """The one object named ``….target``: production code first, then the test oracles.

    An object documented both at the top level and at its home counts once (its home).
    """
    matches = [f for f, e in objects.items() if f.endswith("." + target) and not e.aliased]
    home = [f for f in matches if f.count(".") > 1 or f"formnav.{target}" != f]
    for pool in ([f for f in home if ORACLES not in f], home):
        if len(pool) == 1:
            return pool[0]
    return None


def _domain(env: Any, name: str) -> Any:
    """A domain of ``env`` (Sphinx ≥ 8.1 names them; older ones only look them up)."""
    named = {"std": "standard_domain", "py": "python_domain"}[name]
    return getattr(env.domains, named, None) or env.get_domain(name)


def _import_object(full: str) -> Any:
    module, _, name = full.rpartition(".")
    try:
        return getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError):
        return None


class IncludedLinks(SphinxTransform):
    """Relative links of an included file (the README) are relative to that file.

    MyST resolves them against the including page; here every link whose source is a
    file outside ``docs/`` is resolved again from that file's folder: to a page of the
    site (``docs/model.md``), to the page that includes a file
    (:confval:`formnav_included_pages`: ``examples/README.md`` → ``examples``), else,
    for a file that exists, to a download of it.  A link from a page of ``docs/`` to a
    Markdown file outside it (``../benchmarks/peers/README.md``) becomes a download too,
    as MyST already does for every other file outside ``docs/``.
    """

    default_priority = 210

    def apply(self, **kwargs: Any) -> None:
        """Re-resolve the links."""
        srcdir = Path(self.env.srcdir).resolve()
        root = srcdir.parent
        pages = {
            (root / path).resolve(): doc for path, doc in self.config.formnav_included_pages.items()
        }
        here = Path(self.env.doc2path(self.env.docname)).parent
        for node in list(self.document.findall(addnodes.pending_xref)):
            if node.get("reftype") != "myst":
                continue
            source = Path(node.source or self.env.doc2path(self.env.docname)).resolve()
            target = node.get("reftarget", "")
            if node.get("refdomain") == "doc":
                if (srcdir / target).resolve().is_relative_to(srcdir):
                    continue
                path, anchor = (srcdir / (target + ".md")).resolve(), node.get("reftargetid")
            elif node.get("refdomain") is None and not source.is_relative_to(srcdir):
                rel, _, anchor = target.partition("#")
                path = (source.parent / rel).resolve()
            else:
                continue
            self._relink(node, path, anchor or None, pages, srcdir, here)

    def _relink(
        self,
        node: addnodes.pending_xref,
        path: Path,
        anchor: str | None,
        pages: dict[Path, str],
        srcdir: Path,
        here: Path,
    ) -> None:
        doc = pages.get(path)
        if doc is None and path.is_relative_to(srcdir) and path.suffix == ".md":
            doc = path.relative_to(srcdir).with_suffix("").as_posix()
        if doc is not None:
            node["refdomain"], node["reftarget"], node["reftargetid"] = "doc", doc, anchor
            return
        if path.is_file():
            ref = addnodes.download_reference(
                "",
                "",
                *node.children,
                refdomain=None,
                reftype="myst",
                refexplicit=node.get("refexplicit", True),
                refdoc=self.env.docname,
                reftarget=Path(os.path.relpath(path, here)).as_posix(),
            )
            ref.source, ref.line = node.source, node.line
            node.replace_self(ref)


def _parallel_safe_mathjax(app: Sphinx) -> None:
    """Declare sphinx-mathjax-offline safe in parallel (it does not say).

    It only copies MathJax once the build is done and keeps no environment data; left
    undeclared, Sphinx would read serially, with a warning.
    """
    ext = app.extensions.get("sphinx-mathjax-offline")
    if ext is not None:
        ext.parallel_read_safe = True
        ext.parallel_write_safe = True


def setup(app: Sphinx) -> dict[str, Any]:
    """Register the directives, the transform and the hooks."""
    app.add_directive("formnav-module", ModuleDirective)
    app.add_directive("formnav-package", PackageDirective)
    app.add_directive("formnav-equation-index", EquationIndexDirective)
    app.add_config_value("formnav_included_pages", {}, "env", types=frozenset({dict}))
    app.add_transform(GalleryLinks)
    app.add_transform(IncludedLinks)
    app.connect("autodoc-process-signature", clean_signature, priority=400)
    app.connect("autodoc-process-docstring", escape_bars, priority=400)
    app.connect("missing-reference", resolve_unqualified)
    app.connect("builder-inited", _parallel_safe_mathjax)
    app.connect("build-finished", copy_gallery)
    app.connect("autodoc-process-docstring", mark_compiled, priority=600)
    app.connect("autodoc-skip-member", skip_tuple_fields)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
