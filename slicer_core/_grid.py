"""A uniform 2D bucket grid for numba kernels: points counted into cells (CSR layout)."""

from __future__ import annotations

import math

import numpy as np

from slicer_core._jit import njit

# Grids never get more cells than this many per bucketed item (plus a floor), so that
# a far outlier or a tiny cell cannot make a huge, mostly empty grid.
CELLS_PER_ITEM = 4
MIN_CELLS = 1024


@njit(cache=True, nogil=True)
def grid_shape(x0, y0, x1, y1, cell, items):  # type: ignore[no-untyped-def]
    """Cell size and counts for the box ``[x0, x1] x [y0, y1]``: at least ``cell``.

    Parameters
    ----------
    x0, y0, x1, y1 : float, the box
    cell : float, the wanted cell size, > 0
    items : int, how many things will be bucketed (bounds the cell count)

    Returns
    -------
    cell : float, possibly enlarged
    nx, ny : int, cells along x and y (each >= 1)
    """
    limit = max(CELLS_PER_ITEM * items, MIN_CELLS)
    width = max(x1 - x0, 0.0)
    height = max(y1 - y0, 0.0)
    cell = max(cell, 1e-300)
    if (width / cell + 1.0) * (height / cell + 1.0) > limit:
        # the smallest cell with (w / c + 1)(h / c + 1) <= limit, rounded up a little
        grown = math.sqrt(width * height / limit) + (width + height) / limit
        cell = max(cell, grown * 1.0001)
        while (width / cell + 1.0) * (height / cell + 1.0) > limit:
            cell *= 1.25
    return cell, int(width / cell) + 1, int(height / cell) + 1


@njit(cache=True, nogil=True)
def cell_of(x, y, x0, y0, cell, nx, ny):  # type: ignore[no-untyped-def]
    """The (column, row) of the cell holding (x, y), clamped into the grid."""
    i = int((x - x0) / cell)
    j = int((y - y0) / cell)
    return min(max(i, 0), nx - 1), min(max(j, 0), ny - 1)


@njit(cache=True, nogil=True)
def bucket_points(xy, x0, y0, cell, nx, ny):  # type: ignore[no-untyped-def]
    """Points counted into cells: cell ``c = i * ny + j`` holds ``items[start[c]:start[c + 1]]``.

    Parameters
    ----------
    xy : (m, >=2) float64, points (only the first two columns are read)
    x0, y0, cell, nx, ny : the grid (see ``grid_shape``)

    Returns
    -------
    start : (nx * ny + 1,) int64
    items : (m,) int64, point indices, in increasing order within each cell
    """
    m = xy.shape[0]
    owner = np.empty(m, dtype=np.int64)
    start = np.zeros(nx * ny + 1, dtype=np.int64)
    for p in range(m):
        i, j = cell_of(xy[p, 0], xy[p, 1], x0, y0, cell, nx, ny)
        owner[p] = i * ny + j
        start[owner[p] + 1] += 1
    for c in range(nx * ny):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    items = np.empty(m, dtype=np.int64)
    for p in range(m):
        items[fill[owner[p]]] = p
        fill[owner[p]] += 1
    return start, items
