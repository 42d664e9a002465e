"""Split a layer's projected points into classes under the distance threshold r (II.B)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from slicer_core._grid import bucket_points, cell_of, grid_shape
from slicer_core._jit import njit


def classify_points(
    points: NDArray[np.float64],
    *,
    cluster_distance: float,
    radii: NDArray[np.float64] | None = None,
) -> NDArray[np.intp]:
    """Label the connected components of the graph joining points closer than r.

    These are exactly the classes of conditions (1) and (2) of the paper: any two
    classes are farther apart than r, and any two points of a class are linked by a
    chain of steps shorter than r. Union-find over a grid, about linear in n.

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
    points = np.ascontiguousarray(points, dtype=np.float64)
    if radii is None:
        radii = np.full(n, float(cluster_distance))
    radii = np.ascontiguousarray(radii, dtype=np.float64)
    labels: NDArray[np.intp] = _components(points, radii).astype(np.intp)
    return labels


@njit(cache=True, nogil=True)
def _root(parent, i):  # type: ignore[no-untyped-def]
    while parent[i] != i:
        parent[i] = parent[parent[i]]  # path halving
        i = parent[i]
    return i


@njit(cache=True, nogil=True)
def _components(points, radii):  # type: ignore[no-untyped-def]
    """Labels of the components joining i, j when ``|p_i - p_j| <= min(r_i, r_j)``.

    Union-find over a grid of median-radius cells: each point scans the cells within
    its own radius for later points (a joined pair is within both radii).
    """
    n = points.shape[0]
    x0 = points[:, 0].min()
    y0 = points[:, 1].min()
    cell, nx, ny = grid_shape(x0, y0, points[:, 0].max(), points[:, 1].max(), np.median(radii), n)
    start, items = bucket_points(points, x0, y0, cell, nx, ny)
    parent = np.arange(n)
    for p in range(n):
        px, py, rp = points[p, 0], points[p, 1], radii[p]
        i0, j0 = cell_of(px - rp, py - rp, x0, y0, cell, nx, ny)
        i1, j1 = cell_of(px + rp, py + rp, x0, y0, cell, nx, ny)
        for i in range(i0, i1 + 1):
            for j in range(j0, j1 + 1):
                c = i * ny + j
                for e in range(start[c], start[c + 1]):
                    q = items[e]
                    if q <= p:
                        continue
                    reach = min(rp, radii[q])
                    dx = points[q, 0] - px
                    dy = points[q, 1] - py
                    if dx * dx + dy * dy <= reach * reach:
                        a = _root(parent, p)
                        b = _root(parent, q)
                        if a != b:
                            parent[max(a, b)] = min(a, b)
    # Number the classes by their first point in input order.
    labels = np.empty(n, dtype=np.int64)
    label_of_root = np.full(n, -1, dtype=np.int64)
    count = 0
    for p in range(n):
        root = _root(parent, p)
        if label_of_root[root] < 0:
            label_of_root[root] = count
            count += 1
        labels[p] = label_of_root[root]
    return labels
