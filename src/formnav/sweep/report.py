"""Views of a sweep table: outcome rates and metrics against the swept parameters.

Everything here reads the stored table only (``runs.parquet`` and the parts so far):
a report can be drawn while a sweep is still running, or long after, without
formnav's engine.  A parameter with more than :data:`MAX_LEVELS` distinct numeric
values is binned into :data:`BINS` quantile bins; a per-vehicle metric is reduced
to one value per run (its minimum over the vehicles for ``min_*`` names, its maximum
otherwise).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from formnav.results.outcomes import OUTCOMES
from formnav.sweep.runner import load_table
from formnav.sweep.spec import SweepError

__all__ = ["BINS", "DEFAULT_METRICS", "MAX_LEVELS", "per_run", "rates_by", "write_report"]

#: Distinct values drawn as they are; more are binned.
MAX_LEVELS = 8
#: Quantile bins of a parameter with more than :data:`MAX_LEVELS` distinct values.
BINS = 4
#: Metrics of a report when none are named.
DEFAULT_METRICS = (
    "min_pair_margin_to_r_int_m",
    "min_clearance_m",
    "final_d_m",
    "max_gamma_step_deg",
)


def _pandas() -> Any:
    try:
        import pandas
    except ImportError:
        raise SweepError("sweep reports need pandas: pip install 'formnav[sweep]'") from None
    return pandas


def per_run(table: Any, metrics: Sequence[str] = ()) -> Any:
    """One row per run (pandas): the swept columns, the outcome and ``metrics`` reduced."""
    pd = _pandas()
    df = table.to_pandas() if not isinstance(table, pd.DataFrame) else table
    unknown = [m for m in metrics if m not in df.columns]
    if unknown:
        some = sorted(c for c in df.columns if c.endswith(("_m", "_s", "_deg")))[:12]
        raise SweepError(
            f"--metrics: no column {', '.join(map(repr, unknown))} in the table; "
            f"columns include {', '.join(some)}, …"
        )
    keys = ["run"]
    first = df.groupby("run", sort=True).first()
    out = first[[c for c in first.columns if c not in metrics]].copy()
    for name in metrics:
        df[name] = pd.to_numeric(df[name], errors="coerce")  # None (not defined) → NaN
        grouped = df.groupby("run", sort=True)[name]
        out[name] = grouped.min() if name.startswith("min") else grouped.max()
    return out.reset_index().sort_values(keys)


def _levels(series: Any) -> Any:
    """The series as plotting levels: itself, or quantile bins of a many-valued number."""
    pd = _pandas()
    numeric = pd.api.types.is_numeric_dtype(series) and not pd.api.types.is_bool_dtype(series)
    if numeric and series.nunique() > MAX_LEVELS:
        return pd.qcut(series, BINS, duplicates="drop")
    return series.astype("string").fillna("(base)") if not numeric else series


def rates_by(runs: Any, column: str) -> Any:
    """Outcome rates [%] and run counts per level of one swept column."""
    pd = _pandas()
    level = _levels(runs[column])
    counts = pd.crosstab(level, runs["outcome"])
    for name in OUTCOMES:
        if name not in counts.columns:
            counts[name] = 0
    counts = counts[list(OUTCOMES)]
    rates = 100.0 * counts.div(counts.sum(axis=1), axis=0)
    rates["runs"] = counts.sum(axis=1).astype(int)
    rates.index.name = column
    return rates


def _label(value: Any) -> str:
    """A level's label: numbers in their shortest form."""
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, tuple):
        return ", ".join(_label(v) for v in value)
    return str(value)


def markdown(df: Any, digits: int = 1) -> str:
    """A DataFrame as a Markdown table (no extra dependency)."""
    cols = [str(df.index.name or "")] + [str(c) for c in df.columns]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for row in df.itertuples(name=None):
        idx, values = row[0], row[1:]
        cells = [_label(idx)] + [
            f"{v:.{digits}f}" if isinstance(v, float) else str(v) for v in values
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def summary_text(out_dir: str | Path, columns: Sequence[str]) -> str:
    """The end-of-sweep summary: overall outcome counts, then rates per swept value."""
    runs = per_run(load_table(out_dir))
    counts = runs["outcome"].value_counts()
    total = len(runs)
    lines = [
        f"{total} runs: "
        + ", ".join(f"{name} {int(counts.get(name, 0))}" for name in OUTCOMES if counts.get(name))
    ]
    for column in columns:
        if column in runs.columns and runs[column].nunique(dropna=False) > 1:
            lines += ["", f"outcome rates [%] by {column}:", markdown(rates_by(runs, column))]
    return "\n".join(lines)


def write_report(
    out_dir: str | Path, metrics: Sequence[str] = DEFAULT_METRICS, dest: str | Path | None = None
) -> Path:
    """PNG figures and ``report.md`` of a sweep folder into ``dest`` (default ``DIR/report``)."""
    import json

    from formnav.viz.sweep import plot_metric_bands, plot_outcome_rates, plot_success_map

    out_dir = Path(out_dir)
    manifest_path = out_dir / "sweep.json"
    if not manifest_path.is_file():
        raise SweepError(
            f"'{out_dir}' is not a sweep folder (no sweep.json); give the -o of a sweep"
        )
    manifest = json.loads(manifest_path.read_text(encoding="utf-8"))
    table = load_table(out_dir)
    if metrics is DEFAULT_METRICS:
        metrics = [m for m in metrics if m in table.column_names]
    runs = per_run(table, metrics)
    empty = [m for m in metrics if runs[m].isna().all()]
    metrics = [m for m in metrics if m not in empty]  # not defined in these runs
    dest = Path(dest) if dest is not None else out_dir / "report"
    dest.mkdir(parents=True, exist_ok=True)
    swept = [c for c in manifest["columns"] if c in runs.columns and runs[c].nunique() > 1]
    md = [
        f"# Sweep `{manifest['name']}`",
        "",
        f"{len(runs)} of {manifest['runs']} runs stored; base scenario "
        f"`{manifest['sweep']['scenario']}`, formnav {manifest['versions']['formnav']}.",
        "",
        "| outcome | runs | % |",
        "|---|---|---|",
    ]
    counts = runs["outcome"].value_counts()
    for name in OUTCOMES:
        n = int(counts.get(name, 0))
        md.append(f"| {name} | {n} | {100.0 * n / max(len(runs), 1):.1f} |")
    if empty:
        md += ["", f"Not defined in these runs (no value to draw): {', '.join(empty)}."]
    for column in swept:
        rates = rates_by(runs, column)
        safe = column.replace(".", "_")
        plot_outcome_rates(rates, OUTCOMES, column, dest / f"outcomes_by_{safe}.png")
        md += ["", f"## Outcome rates [%] by `{column}`", "", markdown(rates),
               "", f"![outcomes by {column}](outcomes_by_{safe}.png)"]  # fmt: skip
        if metrics:
            groups = runs.groupby(_levels(runs[column]), observed=True)
            md += ["", f"Medians by `{column}`:", "", markdown(groups[metrics].median(), 3)]
            plot_metric_bands(groups, metrics, column, dest / f"metrics_by_{safe}.png")
            md += [
                "",
                f"![metrics by {column}](metrics_by_{safe}.png) (median, interquartile band)",
            ]
    if len(swept) >= 2:
        a, b = swept[0], swept[1]
        ok = (runs["outcome"] == "success").astype(float) * 100.0
        grid = ok.groupby([_levels(runs[a]), _levels(runs[b])], observed=True).mean().unstack()
        safe = f"{a}_{b}".replace(".", "_")
        plot_success_map(grid, a, b, dest / f"success_{safe}.png")
        md += ["", f"## Success rate [%] by `{a}` and `{b}`", "", markdown(grid),
               "", f"![success by {a} and {b}](success_{safe}.png)"]  # fmt: skip
    (dest / "report.md").write_text("\n".join(md) + "\n", encoding="utf-8")
    return dest
