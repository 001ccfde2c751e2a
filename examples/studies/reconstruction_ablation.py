"""The reconstruction ablation: which of the paper's Section 4 claims hold under each choice.

Runs ``reconstruction-ablation.yaml`` (the ``paper`` scenario, one open choice changed per
variant) with ``formnav sweep`` keeping every run's log, checks each claim on each run,
and writes the generated part of ``docs/studies/reconstruction-ablation.md`` (between its
``<!-- generated -->`` markers) and its figures.

    .venv/bin/python examples/studies/reconstruction_ablation.py [-o out/studies/ablation]

A rerun reuses the stored runs (the sweep resumes); remove the folder to run them again.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
SWEEP_FILE = HERE / "reconstruction-ablation.yaml"
DOC = ROOT / "docs" / "studies" / "reconstruction-ablation.md"
FIGURES = ROOT / "docs" / "studies" / "figures"
START, END = "<!-- generated:start -->", "<!-- generated:end -->"

#: The thresholds that turn the paper's words into checks (the doc explains each).
SETTLED_AFTER_S = 10.0  # "small error peaks": after the initial convergence ...
SMALL_PEAK_M = 4.5  # ... a follower's d stays below the node's distance to the leader
JUMP_DEG = 10.0  # "reduced command peaks": no step of γ larger than this at a transition
TRANSITION_S = 0.5  # ... within this long after a switch or an avoidance (de)activation
WAIT_S = 0.5  # "follower 1 waits": ψ1 = 0 this long during the first reconfiguration
BACK_TO_ZERO_M, BACK_TO_ZERO_DEG = 0.1, 1.0  # "errors back to ≈ 0" at the end
CLAIMS = (
    "no collision",
    "d_ij > R_int",
    "F1 waits until its target is ahead",
    "small error peaks",
    "no steering jump at transitions",
    "errors back to ≈ 0",
    "leader reaches its goal",
)


def _transitions(log: Any) -> tuple[np.ndarray, np.ndarray]:
    """Sample indices of the formation switches and of the avoidance (de)activations."""
    shape = log["shape"][:, 0, 1]
    mode = log["mode"][:, 0, 0]
    switches = np.flatnonzero(np.diff(shape) != 0) + 1
    modes = np.flatnonzero(np.diff(mode) != 0) + 1
    return switches, modes


def evaluate(log: Any, rows: Any) -> dict[str, Any]:
    """Each claim's figures and verdict for one run (``rows``: its table rows)."""
    t = log.t
    run = rows.iloc[0]
    fol = rows[rows["role"] == "follower"].set_index("vehicle")
    switches, modes = _transitions(log)
    out: dict[str, Any] = {"variant": run["variant"], "outcome": run["outcome"]}
    out["collisions"] = int(run["collisions"])
    out["min margin to R_int [m]"] = float(run["min_pair_margin_to_r_int_m"])
    out["time below R_int [s]"] = float(run["time_below_r_int_s"])
    # follower 1 during the first reconfiguration (first switch to the second)
    wait, ahead = 0.0, float("nan")
    if switches.size:
        k0 = switches[0]
        k1 = switches[1] if switches.size > 1 else t.size
        stopped = log["psi"][k0:k1, 0, 1] == 0.0
        wait = float(stopped.sum() * (t[1] - t[0]))
        if stopped.any():
            first = int(np.argmax(stopped))
            end = first + int(np.argmax(~stopped[first:])) if (~stopped[first:]).any() else -1
            ahead = float(log["ex"][k0 + end, 0, 1]) if end >= 0 else float("nan")
    out["F1 wait [s]"] = wait
    out["F1 target ahead at resume [m]"] = ahead  # x of the virtual target in F1's frame
    after = t >= SETTLED_AFTER_S
    peaks = log["d"][after, 0, 1:].max(axis=0)
    out["peak d F1, F2 [m]"] = (float(peaks[0]), float(peaks[1]))
    gamma = np.degrees(log["gamma"][:, 0, 1:])
    steps = np.abs(np.diff(gamma, axis=0))  # steps[k]: from sample k to k + 1
    window = round(TRANSITION_S / float(t[1] - t[0]))

    def near(marks: np.ndarray) -> np.ndarray:
        mask = np.zeros(steps.shape[0], dtype=bool)
        for k in marks:
            mask[max(k - 1, 0) : k + window] = True
        return mask

    on_off = near(modes)
    alone = near(switches) & ~on_off  # switches that are not also an avoidance (de)activation
    at = on_off | near(switches)
    out["max |Δγ| at avoidance on/off [°]"] = float(steps[on_off].max()) if on_off.any() else 0.0
    out["max |Δγ| at switches alone [°]"] = float(steps[alone].max()) if alone.any() else 0.0
    out["max |Δγ| elsewhere [°]"] = float(steps[~at].max())
    out["final d F1, F2 [m]"] = (
        float(fol.loc["F1", "final_d_m"]),
        float(fol.loc["F2", "final_d_m"]),
    )
    leader = rows[rows["role"] == "leader"].iloc[0]
    out["leader stop [s]"] = leader["stop_time_s"]
    verdicts = (
        out["collisions"] == 0,
        out["time below R_int [s]"] == 0.0,
        wait >= WAIT_S and ahead > 0.0,
        max(peaks) <= SMALL_PEAK_M,
        max(out["max |Δγ| at avoidance on/off [°]"], out["max |Δγ| at switches alone [°]"])
        <= JUMP_DEG,
        bool(
            (fol["final_d_m"] < BACK_TO_ZERO_M).all()
            and (fol["final_etheta_deg"] < BACK_TO_ZERO_DEG).all()
        ),
        bool(leader["settled"]),
    )
    out["holds"] = dict(zip(CLAIMS, verdicts, strict=True))
    return out


def _fmt(value: Any) -> str:
    if isinstance(value, tuple):
        return " / ".join(_fmt(v) for v in value)
    if isinstance(value, float):
        return "—" if value != value else f"{value:.2f}"
    if value is None:
        return "—"
    return str(value)


def claims_table(results: list[dict[str, Any]]) -> str:
    head = ["variant", *CLAIMS, "held"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in results:
        marks = ["yes" if r["holds"][c] else "**no**" for c in CLAIMS]
        held = sum(r["holds"].values())
        lines.append(f"| `{r['variant']}` | " + " | ".join(marks) + f" | {held}/7 |")
    return "\n".join(lines)


def figures_table(results: list[dict[str, Any]]) -> str:
    keys = [k for k in results[0] if k not in ("variant", "holds")]
    heads = [k.replace("|", "\\|") for k in keys]  # a pipe would end the cell
    lines = ["| variant | " + " | ".join(heads) + " |", "|" + "---|" * (len(keys) + 1)]
    for r in results:
        lines.append(f"| `{r['variant']}` | " + " | ".join(_fmt(r[k]) for k in keys) + " |")
    return "\n".join(lines)


def draw(results: list[dict[str, Any]], logs: dict[str, Any], folder: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder.mkdir(parents=True, exist_ok=True)
    names = []
    grid = np.array([[r["holds"][c] for c in CLAIMS] for r in results], dtype=float)
    fig, ax = plt.subplots(figsize=(8.5, 0.32 * len(results) + 1.8))
    ax.imshow(grid, cmap="RdYlGn", vmin=0, vmax=1, aspect="auto")
    ax.set_xticks(range(len(CLAIMS)), CLAIMS, rotation=25, ha="right", fontsize=8)
    ax.set_yticks(range(len(results)), [r["variant"] for r in results], fontsize=8)
    ax.set_title("Section 4 claims per variant (green: holds)", fontsize=10)
    fig.tight_layout()
    fig.savefig(folder / "ablation-claims.png", dpi=110)
    plt.close(fig)
    names.append("ablation-claims.png")
    shown = [v for v in ("paper", "smooth-l") if v in logs]
    fig, axes = plt.subplots(
        len(shown), 1, figsize=(8.5, 2.6 * len(shown)), sharex=True, squeeze=False
    )
    for ax, variant in zip(axes[:, 0], shown, strict=True):
        log = logs[variant]
        switches, modes = _transitions(log)
        for i, colour in ((1, "tab:red"), (2, "tab:green")):
            ax.plot(log.t, np.degrees(log["gamma"][:, 0, i]), lw=0.8, color=colour, label=f"F{i}")
        for k in switches:
            ax.axvline(log.t[k], color="k", ls="--", lw=0.7)
        for k in modes:
            ax.axvline(log.t[k], color="tab:blue", ls=":", lw=0.9)
        ax.set_ylabel("γ [°]")
        ax.set_title(f"{variant}: followers' steering (dashed: switch, dotted: avoidance on/off)",
                     fontsize=9)  # fmt: skip
        ax.set_xlim(20, 70)
        ax.legend(fontsize=7, loc="upper right")
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(folder / "ablation-steering.png", dpi=110)
    plt.close(fig)
    names.append("ablation-steering.png")
    return names


def main(out: Path = ROOT / "out" / "studies" / "reconstruction-ablation", doc: Path = DOC) -> None:
    from formnav import RunLog
    from formnav.sweep import load_table, sweep

    sweep(SWEEP_FILE, out, keep_logs="all", progress=True)
    table = load_table(out).to_pandas()
    results, logs = [], {}
    for _, rows in table.groupby("run", sort=True):
        run_id = rows["run_id"].iloc[0]
        log = RunLog.load(out / "logs" / run_id / "log.npz")
        result = evaluate(log, rows)
        results.append(result)
        logs[result["variant"]] = log
    pictures = draw(results, logs, FIGURES)
    body = "\n".join([
        START,
        "",
        "### Claims per variant",
        "",
        claims_table(results),
        "",
        f"![claims](figures/{pictures[0]})",
        "",
        "### The figures behind each verdict",
        "",
        figures_table(results),
        "",
        f"![steering](figures/{pictures[1]})",
        "",
        END,
    ])  # fmt: skip
    text = doc.read_text(encoding="utf-8")
    before, _, rest = text.partition(START)
    _, _, after = rest.partition(END)
    doc.write_text(before + body + after, encoding="utf-8")
    print(claims_table(results))
    print(f"wrote {doc} and {len(pictures)} figures in {FIGURES}")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    default = ROOT / "out" / "studies" / "reconstruction-ablation"
    parser.add_argument("-o", "--out", type=Path, default=default)
    main(parser.parse_args().out)
