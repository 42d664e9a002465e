"""Split a layer's projected points into classes under the distance threshold r (II.B)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree


def classify_points(
    points: NDArray[np.float64],
    *,
    cluster_distance: float,
    radii: NDArray[np.float64] | None = None,
) -> NDArray[np.intp]:
    """Label the connected components of the graph joining points closer than r.

    These are exactly the classes of conditions (1) and (2) of the paper: any two
    classes are farther apart than r, and any two points of a class are linked by a
    chain of steps shorter than r. O(n log n) with a KD-tree pair query.

    Parameters
    ----------
    points : (n, 2) float64
    cluster_distance : float
        The threshold r.
    radii : (n,) float64, optional
        A threshold per point instead of r: points i and j are joined when closer
        than the smaller of theirs (automatic parameters scale r with the local
        spacing, so that a sparse region holds together and a dense one keeps close
        walls apart).

    Returns
    -------
    (n,) intp
        Class labels ``0 .. c-1``, numbered by each class's first point in input order.
    """
    n = len(points)
    if n == 0:
        return np.zeros(0, dtype=np.intp)
    tree = cKDTree(points)
    if radii is None:
        pairs = tree.query_pairs(cluster_distance, output_type="ndarray")
    else:
        # Joined only when each is within the other's radius: closer than the smaller.
        pairs = tree.query_pairs(float(np.max(radii)), output_type="ndarray")
        gap = np.linalg.norm(points[pairs[:, 0]] - points[pairs[:, 1]], axis=1)
        pairs = pairs[gap <= np.minimum(radii[pairs[:, 0]], radii[pairs[:, 1]])]
    graph = coo_matrix(
        (np.ones(len(pairs), dtype=np.int8), (pairs[:, 0], pairs[:, 1])), shape=(n, n)
    )
    _, labels = connected_components(graph, directed=False)
    # Renumber by first appearance so the order does not depend on scipy internals.
    _, first = np.unique(labels, return_index=True)
    order = np.argsort(first)
    remap = np.empty_like(order)
    remap[order] = np.arange(len(order))
    result: NDArray[np.intp] = remap[labels].astype(np.intp)
    return result
