"""A custom formation from a Python dict, and a 3-member batch sweeping the SFR rate k_r.

Five vehicles (a leader and four followers with their own R_int) start in a staggered
``v`` and switch at ``switch_at`` seconds to an explicit column (nodes given as a list).
No YAML file is involved: ``formnav.load_scenario`` validates the dict directly.  Three
copies that differ only in ``formation.sfr.k_r`` run side by side through
``formnav.simulate_batch`` (one (T, B, N) log), and the minimum distance between any two
vehicles of each batch member is printed, next to the worst follower's final node error.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import formnav
from formnav.viz.plots import plot_distances

K_R = (0.1, 0.2, 0.5)  # SFR rate of the exponential branch [1/s], one per batch member


def scenario(k_r: float, duration: float, switch_at: float) -> dict[str, Any]:
    """The scenario as plain data; spacings (dh = 3.5 m, dl = 3 m) exceed R_ext = 2.7 m."""
    return {
        "name": f"custom-kr{k_r:g}",
        "time": {"dt": 0.01, "duration": duration},
        "fleet": {
            "leader": {
                "id": "L",
                "start": {"x": 0.0, "y": 0.0, "theta_deg": 0.0, "v": 0.0},
                "target": {"kind": "line", "x": 2.0, "y": 0.0, "theta_deg": 0.0, "speed": 1.0},
                "r_int": 1.8,
            },
            "followers": {"count": 4, "r_int": [2.2, 2.0, 2.2, 2.0], "offset": [0.0, 0.0]},
        },
        "formation": {
            "initial": "V",
            "shapes": {
                "V": {"kind": "v", "dh": 3.5, "dl": 3.0},
                "column": {"kind": "explicit", "nodes": [[-5, 0], [-10, 0], [-15, 0], [-20, 0]]},
            },
            "switches": [{"at_s": switch_at, "to": "column"}],
            "sfr": {"k_r": k_r},
        },
        "penalty": {"enabled": True, "r_ext": 2.7},
    }


def main(out_dir: Path, duration: float = 40.0, switch_at: float = 10.0) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    configs = [formnav.load_scenario(scenario(k, duration, switch_at)) for k in K_R]
    log = formnav.simulate_batch(configs)  # B = 3 members, N = 5 vehicles each
    print(f"{'k_r [1/s]':>10} {'min pair distance [m]':>22} {'worst final node error [m]':>27}")
    for b, k_r in enumerate(K_R):
        m = formnav.compute_metrics(log, b)
        worst = max(v["final_d_m"] for vid, v in m["vehicles"].items() if vid != "L")
        print(f"{k_r:10.2f} {m['min_distance_any_pair_m']:22.2f} {worst:27.2f}")
        plot_distances(log, b).figure.savefig(out_dir / f"distances_kr{k_r:g}.png")


if __name__ == "__main__":
    main(Path("out/examples/05_custom_formation"))
