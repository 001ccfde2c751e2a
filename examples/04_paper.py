"""The paper's Section 4 simulation, end to end (``paper``): three vehicles, one obstacle.

The triangle F meets an elliptic obstacle, switches to the line Fn while the leader
avoids it on a limit cycle, switches back to F and stops at the goal 90 m ahead.  The full
130 s take ~15 s; ``duration`` shortens the run (the test uses 40 s).  ``write_run_dir``
writes the whole run directory (trajectory.csv, run.json, metrics.json, log.npz,
scenario.resolved.yaml, figures/) and the summary table is printed.
"""

from __future__ import annotations

from pathlib import Path

import formnav
from formnav.results.io import write_run_dir
from formnav.results.report import summary_table


def main(out_dir: Path, duration: float | None = None) -> None:
    if duration is None:
        log = formnav.simulate("paper", progress=True)  # the packaged scenario as it is
    else:
        log = formnav.simulate(formnav.load_scenario("paper", [f"time.duration={duration}"]))
    metrics = write_run_dir(log, out_dir)
    print(summary_table(metrics))
    print(f"run directory: {out_dir}")


if __name__ == "__main__":
    main(Path("out/examples/04_paper"))
