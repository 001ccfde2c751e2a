"""One vehicle tracks a target moving on a 10 m circle at 1 m/s (SPEC check C5).

Shows the basic API round trip: ``load_scenario`` with a ``key.path=value`` override,
``simulate`` (a :class:`~formnav.RunLog` of shape (T, 1, 1)), ``compute_metrics``, and two
figures saved headless through ``PlotHandle.figure.savefig``: the trajectory and the errors
d, eθ (the paper's Fig. 7).
"""

from __future__ import annotations

from pathlib import Path

import formnav
from formnav.viz.plots import plot_errors, plot_trajectory


def main(out_dir: Path, duration: float = 60.0) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    cfg = formnav.load_scenario("target-circle", overrides=[f"time.duration={duration}"])
    log = formnav.simulate(cfg)
    leader = formnav.compute_metrics(log)["vehicles"]["L"]
    conv = leader["time_to_converge_s"]  # None if never inside d < 0.1 m, |eθ| < 1° for good
    print(f"converged after: {conv:.2f} s" if conv is not None else "converged after: never")
    print(f"final distance to the target: {leader['final_d_m']:.3f} m")
    plot_trajectory(log).figure.savefig(out_dir / "trajectory.png")
    plot_errors(log).figure.savefig(out_dir / "errors.png")


if __name__ == "__main__":
    main(Path("out/examples/01_single_vehicle"))
