"""Independent scalar reference implementation of the vehicle model and control law.

:mod:`formnav.reference.vehicle` holds the tricycle model (1) and the actuation
post-processing; :mod:`formnav.reference.control` holds the errors (2)-(5), the
Lyapunov function and the target-reaching law (12)-(14), and a single-vehicle
closed loop.  Plain floats and :mod:`math` only, one vehicle at a time: slow, but
written to be read against the paper and used as an oracle for the fast kernels.
"""

from __future__ import annotations

from formnav.reference import control, vehicle

__all__ = ["control", "vehicle"]
