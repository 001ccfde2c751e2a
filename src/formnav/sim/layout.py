"""The fleet's layout from a scenario: formation shapes' nodes and the start poses."""

from __future__ import annotations

import numpy as np

from formnav._typing import FloatArray
from formnav.config import ScenarioConfig, ShapeConfig
from formnav.model.formation import node_position
from formnav.model.shapes import abreast, diamond, line, triangle, v_shape


def shape_nodes(shape: ShapeConfig, n_followers: int) -> FloatArray:
    """Nodes ``(n_followers, 2)`` of a shape configuration."""
    if n_followers == 0:
        return np.zeros((0, 2))
    if shape.kind == "explicit":
        assert shape.nodes is not None
        return np.asarray(shape.nodes, dtype=np.float64).reshape(n_followers, 2)
    if shape.kind in ("triangle", "wedge"):
        return triangle(n_followers, shape.dh, shape.dl)
    if shape.kind == "v":
        return v_shape(n_followers, shape.dh, shape.dl)
    if shape.kind == "line":
        return line(n_followers, shape.dh)
    if shape.kind == "abreast":
        return abreast(n_followers, shape.dl)
    return diamond(n_followers, shape.dh, shape.dl)


def initial_poses(cfg: ScenarioConfig) -> FloatArray:
    """Start ``(x, y, theta, v)`` of every vehicle ``(N, 4)``, leader first.

    Followers start at their node of the initial shape (Eq. (15), from the
    leader's start pose) plus their offset in the world frame, with the
    leader's heading and zero speed (SPEC §9).
    """
    lead = cfg.fleet.leader.start
    out = [(lead.x, lead.y, lead.theta, lead.v)]
    followers = cfg.fleet.followers.resolved()
    if followers:
        nodes = shape_nodes(cfg.formation.shapes[cfg.formation.initial], len(followers))
        nx, ny = node_position(lead.x, lead.y, lead.theta, nodes[:, 0], nodes[:, 1])
        for k, (_, _, (ox, oy)) in enumerate(followers):
            out.append((float(nx[k]) + ox, float(ny[k]) + oy, lead.theta, 0.0))
    return np.asarray(out, dtype=np.float64)
