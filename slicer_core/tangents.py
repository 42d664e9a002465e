"""The direction of the section curve at each of a layer's points, from its neighbours."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from slicer_core._grid import bucket_points, cell_of, grid_shape
from slicer_core._jit import njit

# A point's tangent is the main axis of its neighbours within this many local spacings
# (a section's samples lie about a spacing apart along the curve, with gaps up to 8),
# ...
TANGENT_SPACINGS = 4.0
# ... counted when at least this many neighbours lie there ...
TANGENT_NEIGHBOURS = 4
# ... and their spread across is at most this share of their spread along (a line,
# not a corner, a clump or two walls).
LINEARITY = 0.25
# ... or else of those within this share of that radius.
NEARER = 0.5


def curve_tangents(
    points: NDArray[np.float64], spacing: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Unit tangent of the curve through each point, zero where the points are no line.

    The tangent of point i is the principal axis of the points within
    ``TANGENT_SPACINGS * spacing[i]`` of it, when there are at least
    ``TANGENT_NEIGHBOURS`` and they spread across that axis by at most ``LINEARITY``
    of their spread along it (at a corner, in a clump or where two walls meet there is
    no single direction: zero).

    Parameters
    ----------
    points : (n, 2) float64
    spacing : (n,) float64, each point's local spacing, > 0

    Returns
    -------
    (n, 2) float64
        Unit vectors (sign arbitrary) or zero rows.
    """
    n = len(points)
    if n == 0:
        return np.zeros((0, 2))
    points = np.ascontiguousarray(points, dtype=np.float64)
    radii = TANGENT_SPACINGS * np.ascontiguousarray(spacing, dtype=np.float64)
    result: NDArray[np.float64] = _tangents(points, radii, TANGENT_NEIGHBOURS, LINEARITY)
    # Where the neighbourhood holds a second curve (two walls closer than its radius)
    # or a clump, the nearer neighbours may still lie on a line: asked again at half
    # the radius (a thick band projects many points along each curve).
    unknown = ~result.any(axis=1)
    if unknown.any():
        closer = _tangents(points, radii * NEARER, TANGENT_NEIGHBOURS, LINEARITY)
        result[unknown] = closer[unknown]
    return result


@njit(cache=True, nogil=True)
def _tangents(points, radii, least, linearity):  # type: ignore[no-untyped-def]
    n = points.shape[0]
    x0 = points[:, 0].min()
    y0 = points[:, 1].min()
    cell, nx, ny = grid_shape(x0, y0, points[:, 0].max(), points[:, 1].max(), np.median(radii), n)
    start, items = bucket_points(points, x0, y0, cell, nx, ny)
    out = np.zeros((n, 2))
    for p in range(n):
        px, py, rp = points[p, 0], points[p, 1], radii[p]
        i0, j0 = cell_of(px - rp, py - rp, x0, y0, cell, nx, ny)
        i1, j1 = cell_of(px + rp, py + rp, x0, y0, cell, nx, ny)
        count = 0
        sx = sy = sxx = syy = sxy = 0.0
        for i in range(i0, i1 + 1):
            for j in range(j0, j1 + 1):
                c = i * ny + j
                for e in range(start[c], start[c + 1]):
                    q = items[e]
                    dx = points[q, 0] - px
                    dy = points[q, 1] - py
                    if dx * dx + dy * dy <= rp * rp:
                        count += 1
                        sx += dx
                        sy += dy
                        sxx += dx * dx
                        syy += dy * dy
                        sxy += dx * dy
        if count < least + 1:  # the point itself is one of them
            continue
        mx, my = sx / count, sy / count
        a = sxx / count - mx * mx
        b = sxy / count - mx * my
        d = syy / count - my * my
        half = 0.5 * (a + d)
        root = np.sqrt(max(0.25 * (a - d) ** 2 + b * b, 0.0))
        big, small = half + root, half - root
        if big <= 0.0 or small > linearity * linearity * big:
            continue
        # eigenvector of the larger eigenvalue
        if abs(b) > 1e-300:
            vx, vy = big - d, b
        elif a >= d:
            vx, vy = 1.0, 0.0
        else:
            vx, vy = 0.0, 1.0
        norm = np.sqrt(vx * vx + vy * vy)
        out[p, 0] = vx / norm
        out[p, 1] = vy / norm
    return out
