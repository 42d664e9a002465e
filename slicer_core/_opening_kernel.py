"""A ring's share of length that may lie outside its opening: contour's doubled-ring bound."""

from __future__ import annotations

import math

import numpy as np

from slicer_core._grid import bucket_points, cell_of, grid_shape
from slicer_core._jit import njit

# Relative margin of every test below: 3 times the 1 % by which GEOS simplifies a
# buffer's input line (BufferParameters' simplify factor) before it offsets it.
MARGIN = 0.03
# GEOS's mitre limit (BufferParameters' default): a mitre join reaches at most this
# many buffer distances from its vertex.
MITRE_LIMIT = 5.0
# An edge's midpoint is also tried against the edges this many steps before and after,
NEIGHBOURS = 2
# ... when it lies outside their line by at most this many halves, and by half a half
# less than the opening grows beyond the polygon (a clear margin inside the opening).
OUTSIDE = 1.0


@njit(cache=True, nogil=True)
def uncertain_share(ring, half, reach):  # type: ignore[no-untyped-def]
    """An upper bound on the share of a simple ring's length whose edge midpoints lie
    outside its opening (see ``sure_edges``): the share of the edges not sure.

    Parameters
    ----------
    ring : (L, 2) float64
        A simple ring, the first vertex not repeated, L >= 3.
    half : float
        Half the minimum width, > 0.
    reach : float
        The opening grows the shrunk polygon by ``reach half``.

    Returns
    -------
    float
        Length of the edges not sure over the ring's length, in [0, 1].
    """
    size = ring.shape[0]
    sure = sure_edges(ring, half, reach)
    total = 0.0
    uncertain = 0.0
    for i in range(size):
        j = i + 1 if i + 1 < size else 0
        length = math.hypot(ring[j, 0] - ring[i, 0], ring[j, 1] - ring[i, 1])
        total += length
        if not sure[i]:
            uncertain += length
    return min(1.0, uncertain / total) if total > 0.0 else 1.0


@njit(cache=True, nogil=True)
def sure_edges(ring, half, reach):  # type: ignore[no-untyped-def]
    """The edges of a simple ring whose midpoints lie certainly inside its opening
    ``(polygon shrunk by half, mitre joins) grown by reach half`` as GEOS buffers it.

    A midpoint ``m`` is certainly inside when it lies square to an edge ``g`` (its own
    or one of ``NEIGHBOURS`` on either side), within ``OUTSIDE half`` outside it or
    less than ``half`` inside, and the foot ``f`` of ``m`` on ``g`` moved ``half``
    inwards lies on an edge of the shrunk polygon: no edge but ``g`` within
    ``half (1 + MARGIN)`` of ``f``, and ``f`` outside the mitre corner of every vertex
    not on ``g`` that turns away from the inside (which the shrink cuts off beyond its
    exact erosion, see ``_mitre_reaches``). Then ``m`` lies square to that edge of the shrunk
    polygon, nearer than ``reach half``: inside the grown polygon, whose edges GEOS
    offsets exactly (only its round joins are cut short).

    Parameters
    ----------
    ring : (L, 2) float64
        A simple ring, the first vertex not repeated, L >= 3.
    half : float
        Half the minimum width, > 0.
    reach : float
        The opening grows the shrunk polygon by ``reach half``.

    Returns
    -------
    (L,) bool
        True for edge ``i`` (from vertex ``i`` to ``i + 1``) when sure.
    """
    size = ring.shape[0]
    sure = np.zeros(size, dtype=np.bool_)
    if size < 3 or not half > 0.0:
        return sure
    side = _inward_side(ring)
    reaches = _mitre_reaches(ring, side, half)
    clearance = half * (1.0 + MARGIN)
    outside = min(OUTSIDE, reach - 1.5) * half
    if outside < 0.0:
        return sure
    x0, y0, x1, y1 = _box(ring)
    x0, y0, x1, y1 = x0 - clearance, y0 - clearance, x1 + clearance, y1 + clearance
    cell, nx, ny = grid_shape(x0, y0, x1, y1, clearance, size)
    edge_start, edge_items = _bucket_edges(ring, x0, y0, cell, nx, ny)
    widest = max(reaches.max(), clearance)
    v_cell, v_nx, v_ny = grid_shape(x0, y0, x1, y1, widest, size)
    vertex_start, vertex_items = bucket_points(ring, x0, y0, v_cell, v_nx, v_ny)
    limits = (side, half, outside, clearance)
    grids = (x0, y0, cell, nx, ny, edge_start, edge_items)
    vertex_grid = (v_cell, v_nx, v_ny, vertex_start, vertex_items, widest)
    for e in range(size):
        f = e + 1 if e + 1 < size else 0
        mx, my = 0.5 * (ring[e, 0] + ring[f, 0]), 0.5 * (ring[e, 1] + ring[f, 1])
        for step in range(2 * NEIGHBOURS + 1):
            offset = (step + 1) // 2 * (1 if step % 2 else -1)  # 0, 1, -1, 2, -2, ...
            g = (e + offset) % size
            if _square_to(ring, g, mx, my, limits, reaches, grids, vertex_grid):
                sure[e] = True
                break
    return sure


@njit(cache=True, nogil=True)
def _square_to(ring, g, mx, my, limits, reaches, grids, vertex_grid):  # type: ignore[no-untyped-def]
    """Whether (mx, my) lies square to edge ``g`` near enough, its foot clear (see
    ``sure_edges``; ``limits``: the ring's inward side, half, how far outside the
    edge's line and the clearance)."""
    side, half, outside, clearance = limits
    size = ring.shape[0]
    h = g + 1 if g + 1 < size else 0
    ax, ay = ring[g, 0], ring[g, 1]
    dx, dy = ring[h, 0] - ax, ring[h, 1] - ay
    length = math.hypot(dx, dy)
    if length <= 0.0:
        return False
    ux, uy = dx / length, dy / length
    nx_, ny_ = -side * uy, side * ux  # inward unit normal
    along = (mx - ax) * ux + (my - ay) * uy
    if not 0.0 < along < length:
        return False
    beyond = -((mx - ax) * nx_ + (my - ay) * ny_)  # distance outside the edge's line
    if not -half * (1.0 - MARGIN) < beyond <= outside:
        return False
    fx = ax + along * ux + half * nx_
    fy = ay + along * uy + half * ny_
    return _clear_of_edges(ring, g, fx, fy, clearance, grids) and _clear_of_mitres(
        ring, g, fx, fy, reaches, grids, vertex_grid
    )


@njit(cache=True, nogil=True)
def _inward_side(ring):  # type: ignore[no-untyped-def]
    """+1 for a counter-clockwise ring (inward normal: the direction turned by +90
    degrees), -1 for a clockwise one."""
    size = ring.shape[0]
    area = 0.0  # twice the signed area, about the first vertex
    ox, oy = ring[0, 0], ring[0, 1]
    for i in range(size):
        j = i + 1 if i + 1 < size else 0
        area += (ring[i, 0] - ox) * (ring[j, 1] - oy) - (ring[i, 1] - oy) * (ring[j, 0] - ox)
    return 1.0 if area > 0.0 else -1.0


@njit(cache=True, nogil=True)
def _mitre_reaches(ring, side, half):  # type: ignore[no-untyped-def]
    """Each vertex's mitre reach ``(L,)``: 0 where the shrink cuts off no corner.

    A vertex that turns away from the inside by ``a`` has its mitre corner within
    ``half / cos(a / 2)`` (at most ``MITRE_LIMIT half``). GEOS's simplification keeps
    such vertices but may drop shallow ones beside them (within 1 % of half of the
    new edge), which turns each edge at ``v`` by up to ``asin(0.01 half / length)``:
    ``a`` is taken that much larger (three times, the margin), also for vertices that
    turn inwards by less.
    """
    size = ring.shape[0]
    tolerance = MARGIN * half
    reaches = np.zeros(size, dtype=np.float64)
    for v in range(size):
        p = v - 1 if v > 0 else size - 1
        n = v + 1 if v + 1 < size else 0
        ax, ay = ring[v, 0] - ring[p, 0], ring[v, 1] - ring[p, 1]
        bx, by = ring[n, 0] - ring[v, 0], ring[n, 1] - ring[v, 1]
        before, after = math.hypot(ax, ay), math.hypot(bx, by)
        if before <= tolerance or after <= tolerance:
            angle = math.pi
        else:
            away = -math.atan2(ax * by - ay * bx, ax * bx + ay * by) * side
            angle = away + math.asin(tolerance / before) + math.asin(tolerance / after)
        if angle <= 0.0:
            continue
        cosine = math.cos(0.5 * min(angle, math.pi))
        reach = MITRE_LIMIT * half if cosine * MITRE_LIMIT <= 1.0 else half / cosine
        reaches[v] = reach * (1.0 + MARGIN) + MARGIN * half
    return reaches


@njit(cache=True, nogil=True)
def _box(ring):  # type: ignore[no-untyped-def]
    """The ring's bounding box ``(x0, y0, x1, y1)``."""
    x0, y0 = ring[0, 0], ring[0, 1]
    x1, y1 = x0, y0
    for i in range(ring.shape[0]):
        x0, x1 = min(x0, ring[i, 0]), max(x1, ring[i, 0])
        y0, y1 = min(y0, ring[i, 1]), max(y1, ring[i, 1])
    return x0, y0, x1, y1


@njit(cache=True, nogil=True)
def _bucket_edges(ring, x0, y0, cell, nx, ny):  # type: ignore[no-untyped-def]
    """A ring's edges counted into the cells their bounding boxes cover (CSR, as
    ``bucket_points``: cell ``i * ny + j`` holds ``items[start[c]:start[c + 1]]``)."""
    size = ring.shape[0]
    spans = np.empty((size, 4), dtype=np.int64)
    start = np.zeros(nx * ny + 1, dtype=np.int64)
    for e in range(size):
        f = e + 1 if e + 1 < size else 0
        ax, ay, bx, by = ring[e, 0], ring[e, 1], ring[f, 0], ring[f, 1]
        spans[e, 0], spans[e, 1] = cell_of(min(ax, bx), min(ay, by), x0, y0, cell, nx, ny)
        spans[e, 2], spans[e, 3] = cell_of(max(ax, bx), max(ay, by), x0, y0, cell, nx, ny)
        for i in range(spans[e, 0], spans[e, 2] + 1):
            for j in range(spans[e, 1], spans[e, 3] + 1):
                start[i * ny + j + 1] += 1
    for c in range(nx * ny):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    items = np.empty(start[-1], dtype=np.int64)
    for e in range(size):
        for i in range(spans[e, 0], spans[e, 2] + 1):
            for j in range(spans[e, 1], spans[e, 3] + 1):
                items[fill[i * ny + j]] = e
                fill[i * ny + j] += 1
    return start, items


@njit(cache=True, nogil=True)
def _segment_distance(px, py, ax, ay, bx, by):  # type: ignore[no-untyped-def]
    """Distance from (px, py) to the segment a-b."""
    dx, dy = bx - ax, by - ay
    squared = dx * dx + dy * dy
    t = 0.0
    if squared > 0.0:
        t = min(1.0, max(0.0, ((px - ax) * dx + (py - ay) * dy) / squared))
    return math.hypot(px - ax - t * dx, py - ay - t * dy)


@njit(cache=True, nogil=True)
def _clear_of_edges(ring, g, px, py, clearance, grids):  # type: ignore[no-untyped-def]
    """Whether no edge but ``g`` passes within ``clearance`` of (px, py)."""
    size = ring.shape[0]
    x0, y0, cell, nx, ny, start, items = grids
    i0, j0 = cell_of(px - clearance, py - clearance, x0, y0, cell, nx, ny)
    i1, j1 = cell_of(px + clearance, py + clearance, x0, y0, cell, nx, ny)
    for i in range(i0, i1 + 1):
        for j in range(j0, j1 + 1):
            c = i * ny + j
            for k in range(start[c], start[c + 1]):
                e = items[k]
                if e == g:
                    continue
                f = e + 1 if e + 1 < size else 0
                d = _segment_distance(px, py, ring[e, 0], ring[e, 1], ring[f, 0], ring[f, 1])
                if d < clearance:
                    return False
    return True


@njit(cache=True, nogil=True)
def _clear_of_mitres(ring, g, px, py, reaches, grids, vertex_grid):  # type: ignore[no-untyped-def]
    """Whether (px, py) lies beyond the mitre reach of every vertex not on edge ``g``."""
    size = ring.shape[0]
    x0, y0 = grids[0], grids[1]
    cell, nx, ny, start, items, widest = vertex_grid
    h = g + 1 if g + 1 < size else 0
    i0, j0 = cell_of(px - widest, py - widest, x0, y0, cell, nx, ny)
    i1, j1 = cell_of(px + widest, py + widest, x0, y0, cell, nx, ny)
    for i in range(i0, i1 + 1):
        for j in range(j0, j1 + 1):
            c = i * ny + j
            for k in range(start[c], start[c + 1]):
                v = items[k]
                if v in (g, h) or reaches[v] <= 0.0:
                    continue
                if math.hypot(ring[v, 0] - px, ring[v, 1] - py) < reaches[v]:
                    return False
    return True
