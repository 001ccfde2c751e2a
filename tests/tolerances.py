"""Named tolerances of the test suite (STYLE §3.9).

Loosening one of these is a visible, reviewed change: do not inline numbers in tests.
"""

from __future__ import annotations

#: Two codes that evaluate the same formula (same operations, possibly another libm or
#: another association order) on O(1)-O(100) inputs: a few ulps, with a wide margin.
SAME_FORMULA = 1e-12

#: Two different algorithms for the same quantity (e.g. ``sin eRT`` via ``atan2`` and
#: ``wrap`` in the reference vs ``ℓ/d`` in the kernels), identities checked in floating
#: point (Lyapunov identity C1, regular form of X C3), and whole closed-loop runs.
ORACLE = 1e-9

#: Exact-arc integration (SPEC §3) against ``scipy.integrate.solve_ivp`` (DOP853,
#: ``rtol = atol = 1e-12``).  The arc formula itself is exact up to rounding; the oracle
#: has a local error of about 1e-12 per call.  Measured: at most 8e-13 (m, rad) after
#: 2000 steps of 0.01 s with random commands, 5e-13 after a 10 s constant arc.  1e-10 leaves
#: a factor of 100 for other platforms and is still seven orders of magnitude below the
#: error of a first-order (Euler) scheme at dt = 0.01 s (about 1e-3 m over such a run).
INTEGRATOR = 1e-10

#: Whole target-line run, kernels vs reference.  Both integrate with the SPEC §3 arc
#: formula ``x += (v/w)(sin θ⁺ − sin θ)``, which cancels catastrophically at small yaw
#: rates (error ~ v·eps/|w| per step).  On the line the steering crosses zero near 18.9 s
#: and then settles at |w| < 1e-6 rad/s for 2500 steps, so the two implementations round
#: apart: measured 4.3e-8 m (y), 4.5e-8 rad (γ).  With a sinc-form arc they agree to 3e-15.
#: The ORACLE-level version of this check is kept as a strict xfail; this one bounds the
#: damage until the integrator is fixed.
ARC_CANCELLATION_RUN = 1e-6
