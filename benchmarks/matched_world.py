"""The numbers of the matched benchmark world, one copy.

The world is described in docs/performance.md, section 'The matched benchmark world'.

Plain constants and the car poses, with no formnav or numpy import, so that both
formnav's side (:mod:`matched`) and the peer scripts (``peers/_common.py``, run in the
peers' own virtual environment, which has no formnav) read the same numbers.
"""

from __future__ import annotations

WIDTH_M, HEIGHT_M = 60.0, 30.0
LANES = (5.0, 15.0, 25.0)
CIRCLES = ((12.0, 10.0, 1.5), (24.0, 20.0, 2.0), (30.0, 10.0, 1.2), (40.0, 20.0, 1.8),
           (48.0, 10.0, 1.5), (55.0, 20.0, 1.0))  # fmt: skip
PENTAGON = ((-1.5, -1.0), (1.5, -1.2), (1.8, 1.0), (0.0, 1.8), (-1.6, 0.9))
PENTAGON_CENTRES = ((18.0, 20.0), (36.0, 10.0), (44.0, 20.0), (52.0, 10.0))
LENGTH, WIDTH, WHEELBASE = 1.0, 0.5, 0.6
REAR_OVERHANG = 0.2  # footprint from 0.2 m behind to 0.8 m ahead of the rear axle
MAX_RANGE = 10.0
DT = 0.01
SPEED = 1.0  # the peers' open-loop speed, and the leader's line target in formnav


def car_poses(n_cars: int) -> list[tuple[float, float, float]]:
    """Rear-axle start poses: lane-major, x = 2 + 3j, heading +x.

    3 cars = one per lane; 30 cars = ten per lane (``n_cars`` a multiple of 3).
    """
    if n_cars % 3:
        raise ValueError("the matched world has three lanes: n_cars must be a multiple of 3")
    per_lane = n_cars // 3
    return [(2.0 + 3.0 * j, y, 0.0) for y in LANES for j in range(per_lane)]
