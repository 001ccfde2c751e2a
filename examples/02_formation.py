"""The paper's triangle F switches to the line Fn and back, on schedule (``formation-switch``).

The packaged scenario runs 110 s with switches at 20 s and 60 s; ``key.path=value``
overrides shorten it (switches at 5 s and 20 s, 40 s in all) so the example takes a few
seconds.  It prints the minimum distance of every pair and how long the inter-vehicle
penalty held each follower, and saves the pair distances (paper Fig. 8) and the formation
coordinates h, l (Fig. 11).
"""

from __future__ import annotations

from pathlib import Path

import formnav
from formnav.viz.plots import plot_distances, plot_formation_coordinates

SHORTER = ["formation.switches=[{at_s: 5, to: Fn}, {at_s: 20, to: F}]"]


def main(out_dir: Path, duration: float = 40.0) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    cfg = formnav.load_scenario("formation-switch", [*SHORTER, f"time.duration={duration}"])
    log = formnav.simulate(cfg)  # (T, 1, 3): leader L, followers F1, F2
    m = formnav.compute_metrics(log)
    for pair, dist in m["min_distance_m"].items():
        print(f"min distance {pair}: {dist:.2f} m")
    for vid in ("F1", "F2"):
        print(f"{vid} stopped by the penalty: {m['vehicles'][vid]['penalty_stop_time_s']:.2f} s")
    plot_distances(log).figure.savefig(out_dir / "distances.png")
    plot_formation_coordinates(log).figure.savefig(out_dir / "formation.png")


if __name__ == "__main__":
    main(Path("out/examples/02_formation"))
