"""Hypothesis strategies and seeded numpy samplers shared by the tests.

Hypothesis strategies (``poses``, ``vehicle_states``, ``targets``,
``tracking_situations``) draw single situations, on purpose including the awkward
corners: huge coordinates, headings at and near ±π and ±π/2, distances of exactly 0,
sub-ξ and subnormal size, and negative zeros.

:func:`sample_states` is the numpy counterpart for bulk checks: it draws ``shape``
random (vehicle, target) situations with ``np.random.default_rng`` and rejects those a
predicate refuses (STYLE §3.6 point 7: draw away from switching thresholds).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import numpy as np
from hypothesis import strategies as st

#: Headings and heading errors that sit on a singularity or a wrap point.
SPECIAL_ANGLES = (
    0.0,
    -0.0,
    math.pi,
    -math.pi,
    math.nextafter(math.pi, 0.0),
    math.nextafter(-math.pi, 0.0),
    0.5 * math.pi,
    -0.5 * math.pi,
    math.nextafter(0.5 * math.pi, 4.0),
    math.nextafter(-0.5 * math.pi, -4.0),
    1e-300,
    -1e-300,
    5e-324,
)

#: Largest vehicle-target offset component drawn [m].  Beyond about 1e154 m the
#: products ``ℓ·δ`` of the law overflow (see ``test_control``); 1e12 m is already
#: far outside any physical scene.
MAX_OFFSET = 1e12


def finite_floats(max_abs: float = 1.7e308) -> st.SearchStrategy[float]:
    """Finite floats in ``[-max_abs, max_abs]``, negative zero and subnormals included."""
    return st.floats(-max_abs, max_abs, allow_nan=False, allow_infinity=False)


def angles() -> st.SearchStrategy[float]:
    """Angles [rad]: anywhere in ``[-4π, 4π]`` (the schema's range) or a special value."""
    return st.one_of(
        st.sampled_from(SPECIAL_ANGLES),
        st.floats(-4.0 * math.pi, 4.0 * math.pi, allow_nan=False),
        st.sampled_from((math.pi, -math.pi, 0.5 * math.pi, -0.5 * math.pi)).flatmap(
            lambda a: st.floats(a - 1e-6, a + 1e-6)
        ),
    )


def poses(max_coord: float = 1.7e308) -> st.SearchStrategy[tuple[float, float, float]]:
    """``(x, y, θ)`` with any finite coordinates up to ``max_coord`` [m]."""
    coord = st.one_of(finite_floats(max_coord), finite_floats(100.0))
    return st.tuples(coord, coord, angles())


def offsets(max_abs: float = MAX_OFFSET) -> st.SearchStrategy[tuple[float, float]]:
    """A planar offset: large, ordinary, around ξ = 1e-3 m, tiny or exactly (±)0."""
    return st.one_of(
        st.tuples(finite_floats(max_abs), finite_floats(max_abs)),
        st.tuples(finite_floats(10.0), finite_floats(10.0)),
        st.tuples(finite_floats(2e-3), finite_floats(2e-3)),
        st.sampled_from(((0.0, 0.0), (-0.0, -0.0), (0.0, -0.0), (1e-3, 0.0), (5e-324, 0.0))),
    )


def vehicle_states(
    v_max: float = 1.5, max_coord: float = 1.7e308
) -> st.SearchStrategy[tuple[float, float, float, float]]:
    """``(x, y, θ, v)`` with ``v ∈ [0, v_max]``."""
    return st.tuples(poses(max_coord), st.floats(0.0, v_max)).map(lambda pv: (*pv[0], pv[1]))


class Target(NamedTuple):
    """A target pose with its speed and signed curvature (SPEC §2)."""

    x: float
    y: float
    theta: float
    v: float
    c: float


def targets(max_coord: float = 1.7e308) -> st.SearchStrategy[Target]:
    """Targets with ``vT ∈ [0, 100]`` m/s and ``|cT| ≤ 10`` 1/m (radius ≥ 0.1 m), zeros included."""
    speed = st.one_of(st.sampled_from((0.0, -0.0, 1.0)), st.floats(0.0, 100.0))
    curvature = st.one_of(st.sampled_from((0.0, -0.0, 0.1, -0.1)), st.floats(-10.0, 10.0))
    return st.builds(
        lambda p, v, c: Target(p[0], p[1], p[2], abs(v), c), poses(max_coord), speed, curvature
    )


@st.composite
def tracking_situations(draw: st.DrawFn) -> tuple[tuple[float, float, float], Target]:
    """A vehicle pose and a target placed at a drawn offset, with a drawn heading error.

    Coordinates may be huge (up to 1e308), the offset is at most ``MAX_OFFSET`` per axis
    and may be exactly zero; ``θT = θ + eθ`` with ``eθ`` drawn by :func:`angles`.
    """
    x, y, theta = draw(poses())
    dx, dy = draw(offsets())
    e_theta = draw(angles())
    base = draw(targets(max_coord=1.0))
    x_t = x + dx if dx != 0.0 else x  # keep an exact zero offset exactly zero
    y_t = y + dy if dy != 0.0 else y
    return (x, y, theta), base._replace(x=x_t, y=y_t, theta=theta + e_theta)


class States(NamedTuple):
    """Arrays of random (vehicle, target) situations, all of one shape."""

    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    x_t: np.ndarray
    y_t: np.ndarray
    theta_t: np.ndarray
    v_t: np.ndarray
    c_t: np.ndarray


def sample_states(
    rng: np.random.Generator,
    shape: tuple[int, ...],
    *,
    d_max: float = 5.0,
    v_t_max: float = 2.0,
    c_t_max: float = 0.3,
    p_close: float = 0.0,
    keep: Callable[[States], np.ndarray] | None = None,
) -> States:
    """Draw ``shape`` random situations, rejecting those where ``keep`` is False.

    Vehicle positions are uniform in ``[-20, 20]²``, headings uniform in ``[-π, π)``,
    the target lies at distance ``U(0, d_max)`` (or, with probability ``p_close``,
    ``U(0, 2e-3)`` to cover the ``d ≤ ξ`` branch) in a uniform direction with a uniform
    heading; ``vT ~ U(0, v_t_max)`` and ``cT ~ U(-c_t_max, c_t_max)``.
    """
    n = int(np.prod(shape))
    chunks: list[States] = []
    total = 0
    for _ in range(1000):
        m = 4 * n + 16
        x = rng.uniform(-20.0, 20.0, m)
        y = rng.uniform(-20.0, 20.0, m)
        theta = rng.uniform(-np.pi, np.pi, m)
        close = rng.random(m) < p_close
        dist = np.where(close, rng.uniform(0.0, 2e-3, m), rng.uniform(0.0, d_max, m))
        bearing = rng.uniform(-np.pi, np.pi, m)
        cand = States(
            x,
            y,
            theta,
            x + dist * np.cos(bearing),
            y + dist * np.sin(bearing),
            rng.uniform(-np.pi, np.pi, m),
            rng.uniform(0.0, v_t_max, m),
            rng.uniform(-c_t_max, c_t_max, m),
        )
        mask = np.ones(m, dtype=bool) if keep is None else np.asarray(keep(cand), dtype=bool)
        chunks.append(States(*(a[mask] for a in cand)))
        total += int(mask.sum())
        if total >= n:
            break
    else:  # pragma: no cover - only with a predicate that rejects almost everything
        raise RuntimeError("sample_states: the predicate rejects too many samples")
    return States(*(np.concatenate(cols)[:n].reshape(shape) for cols in zip(*chunks, strict=True)))
