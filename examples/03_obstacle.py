"""One vehicle drives round an elliptic obstacle on a limit cycle (``avoid-single``).

The packaged run lasts 100 s (the vehicle stops at the goal 60 m ahead after ~84 s); the
avoidance itself is over by ~35 s, so the example keeps the first 40 s.  It prints the
minimum clearances (footprint to obstacle, reference point to the enclosing ellipse) and
the interval(s) in which avoidance was active, and saves the trajectory with the obstacle,
its enclosing ellipse and the limit cycle followed.
"""

from __future__ import annotations

from pathlib import Path

import formnav
from formnav.viz.plots import plot_trajectory


def main(out_dir: Path, duration: float = 40.0) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    cfg = formnav.load_scenario("avoid-single", [f"time.duration={duration}"])
    log = formnav.simulate(cfg)
    m = formnav.compute_metrics(log)
    print(f"min clearance, footprint: {m['min_clearance_m']['L']:.2f} m")
    print(f"min clearance, reference point to ellipse: {m['min_point_clearance_m']['L']:.2f} m")
    for on, off in zip(m["avoidance_on_s"], m["avoidance_off_s"], strict=False):
        print(f"avoiding from {on:.2f} s to {off:.2f} s")
    print(f"collisions: {m['collisions']}")
    plot_trajectory(log).figure.savefig(out_dir / "trajectory.png")


if __name__ == "__main__":
    main(Path("out/examples/03_obstacle"))
