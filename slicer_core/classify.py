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
    tangents: NDArray[np.float64] | None = None,
    lateral: NDArray[np.float64] | None = None,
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
    tangents : (n, 2) float64, optional
        The curve's unit direction at each point, zero where unknown (see
        ``slicer_core.tangents``). With them, two points are not joined across the
        curve: when each end that knows its direction sees the other more than
        ``lateral`` of its own (and more than ``SLANT`` of the distance) off its
        tangent line, and two such ends run parallel (within ``PARALLEL``). That is
        the step from one wall to a parallel one beside it (a thin wall's two faces,
        two tubes side by side), which a curve with gaps between its samples as wide
        as the walls' distance would otherwise take; along a curve, and across a
        corner (tangents not parallel), points join as before.
    lateral : (n,) float64, optional
        How far off its tangent line a point tolerates a partner (noise), with
        ``tangents``.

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
    if tangents is None:
        labels: NDArray[np.intp] = _components(points, radii).astype(np.intp)
        return labels
    lateral = np.zeros(n) if lateral is None else lateral
    along: NDArray[np.intp] = _components_along(
        points,
        radii,
        np.ascontiguousarray(tangents, dtype=np.float64),
        np.ascontiguousarray(lateral, dtype=np.float64),
        SLANT,
        PARALLEL,
    ).astype(np.intp)
    return along


# A partner more than this share of the distance off a point's tangent line is across
# the curve (about 25 degrees: a well sampled curve turns much less between the points
# of a gap, see classify_points) ...
SLANT = float(np.sin(np.deg2rad(17.5)))
# ... and two such points' tangents are parallel within about 30 degrees.
PARALLEL = float(np.cos(np.deg2rad(30.0)))
# A step off both points' tangent lines and within about 37 degrees of either one's
# normal crosses the curve whatever the tangents (across a corner, where the samples
# miss the corner point, the step runs at about 45 degrees to both).
SQUARE = 0.8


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
    return _labels(parent)


@njit(cache=True, nogil=True)
def _across(tangents, lateral, slant, p, dx, dy):  # type: ignore[no-untyped-def]
    """True when ``(dx, dy)`` from point p leaves its tangent line (False: unknown)."""
    tx, ty = tangents[p, 0], tangents[p, 1]
    if tx == 0.0 and ty == 0.0:
        return False
    off = abs(dx * ty - dy * tx)
    return off > lateral[p] and off > slant * np.sqrt(dx * dx + dy * dy)


@njit(cache=True, nogil=True)
def _square(tangents, p, q, dx, dy):  # type: ignore[no-untyped-def]
    """True when ``(dx, dy)`` is within ``SQUARE`` of either point's normal."""
    limit = SQUARE * SQUARE * (dx * dx + dy * dy)
    off_p = dx * tangents[p, 1] - dy * tangents[p, 0]
    off_q = dx * tangents[q, 1] - dy * tangents[q, 0]
    return off_p * off_p >= limit or off_q * off_q >= limit


@njit(cache=True, nogil=True)
def _continues(points, tangents, lateral, slant, grid, p, dx, dy):  # type: ignore[no-untyped-def]
    """True when p's curve goes on towards ``(dx, dy)``: a point lies on p's tangent
    line (within ``lateral[p]`` or ``slant`` of its distance) ahead of p in that
    direction, nearer along the line than ``(dx, dy)``. A step that leaves its curve
    there goes sideways to another curve (two tubes nearly touching); at a corner the
    samples miss, the last point of one side has no such point."""
    start, items, x0, y0, cell, nx, ny = grid
    tx, ty = tangents[p, 0], tangents[p, 1]
    along = dx * tx + dy * ty
    if along < 0.0:
        tx, ty, along = -tx, -ty, -along
    px, py = points[p, 0], points[p, 1]
    i0, j0 = cell_of(px - along, py - along, x0, y0, cell, nx, ny)
    i1, j1 = cell_of(px + along, py + along, x0, y0, cell, nx, ny)
    for i in range(i0, i1 + 1):
        for j in range(j0, j1 + 1):
            c = i * ny + j
            for e in range(start[c], start[c + 1]):
                w = items[e]
                wx = points[w, 0] - px
                wy = points[w, 1] - py
                ahead = wx * tx + wy * ty
                if ahead <= 0.0 or ahead >= along:
                    continue
                off = abs(wx * ty - wy * tx)
                if off <= lateral[p] or off <= slant * np.sqrt(wx * wx + wy * wy):
                    return True
    return False


@njit(cache=True, nogil=True)
def _components_along(points, radii, tangents, lateral, slant, parallel):  # type: ignore[no-untyped-def]
    """``_components`` without the joins across the curve (see ``classify_points``)."""
    n = points.shape[0]
    x0 = points[:, 0].min()
    y0 = points[:, 1].min()
    cell, nx, ny = grid_shape(x0, y0, points[:, 0].max(), points[:, 1].max(), np.median(radii), n)
    start, items = bucket_points(points, x0, y0, cell, nx, ny)
    parent = np.arange(n)
    for p in range(n):
        px, py, rp = points[p, 0], points[p, 1], radii[p]
        known_p = tangents[p, 0] != 0.0 or tangents[p, 1] != 0.0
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
                    if dx * dx + dy * dy > reach * reach:
                        continue
                    known_q = tangents[q, 0] != 0.0 or tangents[q, 1] != 0.0
                    off_p = _across(tangents, lateral, slant, p, dx, dy)
                    off_q = _across(tangents, lateral, slant, q, -dx, -dy)
                    if known_p and known_q:
                        dot = abs(tangents[p, 0] * tangents[q, 0] + tangents[p, 1] * tangents[q, 1])
                        if (off_p or off_q) and dot >= parallel:
                            continue
                        if off_p and off_q and _square(tangents, p, q, dx, dy):
                            continue
                    elif _across(tangents, lateral, 0.0, p if known_p else q, dx, dy):
                        # one end knows the direction: the other (in a clump, at a
                        # corner) lies within the noise of its tangent line
                        continue
                    elif not (known_p or known_q):
                        # neither knows the curve's direction: only as close as the
                        # noise they tolerate (two lone points on parallel walls)
                        lone = lateral[p] + lateral[q]
                        if dx * dx + dy * dy > lone * lone:
                            continue
                    # a step that leaves an end's curve where that curve goes on: to
                    # another curve (at a corner the samples miss, no point goes on)
                    grid = (start, items, x0, y0, cell, nx, ny)
                    if off_p and _continues(points, tangents, lateral, slant, grid, p, dx, dy):
                        continue
                    if off_q and _continues(points, tangents, lateral, slant, grid, q, -dx, -dy):
                        continue
                    a = _root(parent, p)
                    b = _root(parent, q)
                    if a != b:
                        parent[max(a, b)] = min(a, b)
    return _labels(parent)


@njit(cache=True, nogil=True)
def _labels(parent):  # type: ignore[no-untyped-def]
    """Class labels from a union-find forest, numbered by first point in input order."""
    n = parent.shape[0]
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
