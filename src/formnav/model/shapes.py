"""Formation shapes: node coordinates ``(h_i, l_i)`` in the leader frame.

``h`` is positive ahead of the leader, ``l`` positive to its left (SPEC §2).
Every built-in shape is defined for any number of followers; spacings are in
metres.  The paper's two formations are ``F = triangle(dh=4, dl=2)`` for two
followers, i.e. ``{(−4, −2), (−4, 2)}``, and ``Fn = {(−6, 0), (−3, 0)}``.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

from formnav._typing import FloatArray


def triangle(n: int, dh: float, dl: float) -> FloatArray:
    """Filled triangle behind the leader (its apex): row r holds r + 1 nodes.

    Row ``r`` lies at ``h = −r·dh`` with nodes at ``l = (2j − r)·dl`` from right
    to left.  ``triangle(2, 4, 2)`` is the paper's ``F``.

    Examples
    --------
    >>> triangle(2, 4.0, 2.0).tolist()
    [[-4.0, -2.0], [-4.0, 2.0]]
    """
    nodes: list[tuple[float, float]] = []
    row = 1
    while len(nodes) < n:
        nodes += [(-row * dh, (2 * j - row) * dl) for j in range(row + 1)]
        row += 1
    return np.asarray(nodes[:n], dtype=np.float64).reshape(n, 2)


def v_shape(n: int, dh: float, dl: float) -> FloatArray:
    """Two arms behind the leader, staggered: node k at ``(−(k+1)·dh, ∓(k//2 + 1)·dl)``.

    The right arm takes the even nodes, the left arm the odd ones, and each node
    is one ``dh`` behind the previous one, so ``v_shape`` and ``line`` with the
    same ``dh`` share every node's ``h``: a switch between them is a pure lateral
    move with no two followers merging at the same ``h`` (a zipper).

    Examples
    --------
    >>> v_shape(3, 2.0, 1.5).tolist()
    [[-2.0, -1.5], [-4.0, 1.5], [-6.0, -3.0]]
    """
    k = np.arange(n)
    rank = k // 2 + 1
    side = np.where(k % 2 == 0, -1.0, 1.0)
    return np.column_stack((-(k + 1.0) * dh, side * rank * dl)).astype(np.float64).reshape(n, 2)


def line(n: int, dh: float) -> FloatArray:
    """Column behind the leader: node k at ``(−(k+1)·dh, 0)``.

    Examples
    --------
    >>> line(2, 3.0).tolist()
    [[-3.0, 0.0], [-6.0, 0.0]]
    """
    k = np.arange(1, n + 1, dtype=np.float64)
    return np.column_stack((-k * dh, np.zeros(n))).reshape(n, 2)


def abreast(n: int, dl: float) -> FloatArray:
    """Side by side with the leader: ``(0, ∓rank·dl)``, right side first.

    Examples
    --------
    >>> abreast(3, 3.0).tolist()
    [[0.0, -3.0], [0.0, 3.0], [0.0, -6.0]]
    """
    k = np.arange(n)
    rank = k // 2 + 1
    side = np.where(k % 2 == 0, -1.0, 1.0)
    return np.column_stack((np.zeros(n), side * rank * dl)).reshape(n, 2)


def diamond(n: int, dh: float, dl: float) -> FloatArray:
    """Chain of diamonds: a pair ``(−dh, ∓dl)``, then one node ``(−2dh, 0)``, repeated.

    Examples
    --------
    >>> diamond(3, 3.0, 2.0).tolist()
    [[-3.0, -2.0], [-3.0, 2.0], [-6.0, 0.0]]
    """
    nodes: list[tuple[float, float]] = []
    cell = 0
    while len(nodes) < n:
        h0 = -2.0 * cell * dh
        nodes += [(h0 - dh, -dl), (h0 - dh, dl), (h0 - 2.0 * dh, 0.0)]
        cell += 1
    return np.asarray(nodes[:n], dtype=np.float64).reshape(n, 2)


def optimal_assignment(positions: FloatArray, nodes: FloatArray) -> np.ndarray:
    """Node index for each follower minimising the total squared distance.

    Parameters
    ----------
    positions : (n, 2) float array
        Current formation coordinates ``(h, l)`` of the followers.
    nodes : (n, 2) float array
        Nodes of the new shape.

    Returns
    -------
    (n,) int array
        ``perm`` such that follower k takes node ``perm[k]``
        (:func:`scipy.optimize.linear_sum_assignment`).

    Examples
    --------
    >>> optimal_assignment(np.array([[0.0, 1.0], [0.0, -1.0]]), np.array([[0, -1.0], [0, 1.0]]))
    array([1, 0])
    """
    cost = ((positions[:, None, :] - nodes[None, :, :]) ** 2).sum(axis=-1)
    rows, cols = linear_sum_assignment(cost)
    perm = np.empty(len(rows), dtype=np.int64)
    perm[rows] = cols
    return perm
