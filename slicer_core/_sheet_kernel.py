"""One-sheet test kernel in numba: how many points have a second sheet among their nearest."""

from __future__ import annotations

import math

import numpy as np

from slicer_core._jit import njit


@njit(cache=True, nogil=True)
def second_sheets(points, asked, k, rise):  # type: ignore[no-untyped-def]
    """How many of the ``asked`` rows have, among their ``k`` nearest other points in the
    xy plane, one more than ``rise`` higher or lower.

    The points are put in a grid of about two points a cell; each asked point's grid
    rings are searched outwards until its ``k``-th nearest is nearer than every cell
    not searched yet (exact k nearest, as a k-d tree query finds them but for ties).

    Parameters
    ----------
    points : (n, 3) float64, n >= 2
    asked : (q,) intp, rows of ``points``
    k : int, 1 <= k < n
    rise : float

    Returns
    -------
    int
    """
    n = points.shape[0]
    lo_x, lo_y = points[0, 0], points[0, 1]
    hi_x, hi_y = lo_x, lo_y
    for i in range(n):
        lo_x, hi_x = min(lo_x, points[i, 0]), max(hi_x, points[i, 0])
        lo_y, hi_y = min(lo_y, points[i, 1]), max(hi_y, points[i, 1])
    width, height = hi_x - lo_x, hi_y - lo_y
    cell = max(math.sqrt(2.0 * max(width * height, 1e-300) / n), max(width, height) / n, 1e-300)
    nx = min(int(width / cell) + 1, 4 * n + 1)
    ny = min(int(height / cell) + 1, 4 * n + 1)
    while nx * ny > 4 * n + 16:  # a long thin cloud: cells of its length's share
        cell *= 2.0
        nx, ny = int(width / cell) + 1, int(height / cell) + 1
    keys = np.empty(n, dtype=np.int64)
    counts = np.zeros(nx * ny + 1, dtype=np.int64)
    for i in range(n):
        ix = min(int((points[i, 0] - lo_x) / cell), nx - 1)
        iy = min(int((points[i, 1] - lo_y) / cell), ny - 1)
        keys[i] = ix * ny + iy
        counts[keys[i] + 1] += 1
    starts = np.cumsum(counts)
    filled = starts[:-1].copy()
    rows = np.empty(n, dtype=np.int64)
    packed = np.empty((n, 3), dtype=np.float64)  # the points cell by cell (for the cache)
    for i in range(n):
        r = filled[keys[i]]
        rows[r] = i
        packed[r, 0], packed[r, 1], packed[r, 2] = points[i, 0], points[i, 1], points[i, 2]
        filled[keys[i]] += 1
    best = np.empty(k, dtype=np.float64)
    best_z = np.empty(k, dtype=np.float64)
    found = 0
    for a in range(asked.shape[0]):
        q = asked[a]
        qx, qy, qz = points[q, 0], points[q, 1], points[q, 2]
        cx, cy = keys[q] // ny, keys[q] % ny
        best[:] = np.inf
        ring = 0
        while True:
            for ix in range(max(cx - ring, 0), min(cx + ring, nx - 1) + 1):
                edge = ix == cx - ring or ix == cx + ring
                step = 1 if edge else 2 * ring
                iy = cy - ring
                while iy <= cy + ring:
                    if 0 <= iy < ny:
                        key = ix * ny + iy
                        for r in range(starts[key], starts[key + 1]):
                            if rows[r] == q:
                                continue
                            dx, dy = packed[r, 0] - qx, packed[r, 1] - qy
                            d = dx * dx + dy * dy
                            if d < best[k - 1]:
                                m = k - 1
                                while m > 0 and best[m - 1] > d:
                                    best[m], best_z[m] = best[m - 1], best_z[m - 1]
                                    m -= 1
                                best[m], best_z[m] = d, packed[r, 2]
                    iy += step
            # every point not searched yet lies beyond the searched square's border
            reach = np.inf
            if cx - ring > 0:
                reach = min(reach, qx - (lo_x + (cx - ring) * cell))
            if cx + ring < nx - 1:
                reach = min(reach, lo_x + (cx + ring + 1) * cell - qx)
            if cy - ring > 0:
                reach = min(reach, qy - (lo_y + (cy - ring) * cell))
            if cy + ring < ny - 1:
                reach = min(reach, lo_y + (cy + ring + 1) * cell - qy)
            if best[k - 1] <= reach * reach:
                break
            ring += 1
        for m in range(k):
            if abs(best_z[m] - qz) > rise:
                found += 1
                break
    return found
