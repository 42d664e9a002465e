"""The numba kernel of the minimum-angle contour walk (Algorithm 1 with safeguards)."""

from __future__ import annotations

import math

import numpy as np

from slicer_core._grid import bucket_points, cell_of
from slicer_core._jit import njit

CLOSED = 0
STALLED = 1
STEP_LIMIT = 2


@njit(cache=True, nogil=True)
def _orient(ax: float, ay: float, bx: float, by: float, cx: float, cy: float) -> float:
    return (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)


@njit(cache=True, nogil=True)
def _on_segment(ax: float, ay: float, bx: float, by: float, cx: float, cy: float) -> bool:
    return min(ax, bx) <= cx <= max(ax, bx) and min(ay, by) <= cy <= max(ay, by)


@njit(cache=True, nogil=True)
def _segments_touch(pts, a, b, c, d):  # type: ignore[no-untyped-def]
    """True when segment a-b and segment c-d share any point (indices into pts)."""
    ax, ay = pts[a, 0], pts[a, 1]
    bx, by = pts[b, 0], pts[b, 1]
    cx, cy = pts[c, 0], pts[c, 1]
    dx, dy = pts[d, 0], pts[d, 1]
    d1 = _orient(cx, cy, dx, dy, ax, ay)
    d2 = _orient(cx, cy, dx, dy, bx, by)
    d3 = _orient(ax, ay, bx, by, cx, cy)
    d4 = _orient(ax, ay, bx, by, dx, dy)
    if ((d1 > 0 and d2 < 0) or (d1 < 0 and d2 > 0)) and (
        (d3 > 0 and d4 < 0) or (d3 < 0 and d4 > 0)
    ):
        return True
    if d1 == 0 and _on_segment(cx, cy, dx, dy, ax, ay):
        return True
    if d2 == 0 and _on_segment(cx, cy, dx, dy, bx, by):
        return True
    if d3 == 0 and _on_segment(ax, ay, bx, by, cx, cy):
        return True
    return d4 == 0 and _on_segment(ax, ay, bx, by, dx, dy)


@njit(cache=True, nogil=True)
def _cell_range(pts, a, b, x0, y0, cell, nx, ny):  # type: ignore[no-untyped-def]
    i0 = int((min(pts[a, 0], pts[b, 0]) - x0) / cell)
    i1 = int((max(pts[a, 0], pts[b, 0]) - x0) / cell)
    j0 = int((min(pts[a, 1], pts[b, 1]) - y0) / cell)
    j1 = int((max(pts[a, 1], pts[b, 1]) - y0) / cell)
    return max(i0, 0), min(i1, nx - 1), max(j0, 0), min(j1, ny - 1)


@njit(cache=True, nogil=True)
def _edge_is_free(pts, p, q, grid, segments):  # type: ignore[no-untyped-def]
    """True when edge p-q touches no alive path segment (except at its own ends)."""
    x0, y0, cell, nx, ny, head, entry_next, entry_seg = grid
    seg_a, seg_b, alive = segments
    i0, i1, j0, j1 = _cell_range(pts, p, q, x0, y0, cell, nx, ny)
    for ci in range(i0, i1 + 1):
        for cj in range(j0, j1 + 1):
            e = head[ci * ny + cj]
            while e >= 0:
                s = entry_seg[e]
                e = entry_next[e]
                if not alive[s]:
                    continue
                a, b = seg_a[s], seg_b[s]
                if a == p or b == p or a == q or b == q:  # noqa: SIM109 (numba)
                    continue
                if _segments_touch(pts, p, q, a, b):
                    return False
    return True


@njit(cache=True, nogil=True)
def _angle(pts, cur, c, bx, by):  # type: ignore[no-untyped-def]
    """Angle of the step cur -> c from the direction (bx, by), counter-clockwise, in [0, 2 pi)."""
    vx = pts[c, 0] - pts[cur, 0]
    vy = pts[c, 1] - pts[cur, 1]
    angle = math.atan2(bx * vy - by * vx, bx * vx + by * vy)
    return angle + 2.0 * math.pi if angle < 0.0 else angle


@njit(cache=True, nogil=True)
def _gather(pts, cur, c, radius, bx, by, wide, count):  # type: ignore[no-untyped-def]
    """Append c to ``wide`` (point, squared distance, angle) when within radius of cur."""
    dx = pts[c, 0] - pts[cur, 0]
    dy = pts[c, 1] - pts[cur, 1]
    d2 = dx * dx + dy * dy
    if d2 <= radius * radius:
        wide[count, 0] = c
        wide[count, 1] = d2
        wide[count, 2] = _angle(pts, cur, c, bx, by)
        count += 1
    return count


@njit(cache=True, nogil=True)
def _first_free(pts, cur, idx, ang, count, grid, seg_a, seg_b, alive, wide):  # type: ignore[no-untyped-def]
    """The candidate of smallest angle whose edge from cur crosses no path segment, or -1.

    ``idx[:count]``, ``ang[:count]`` are the candidates (both are reordered): point
    indices, or, when ``wide`` has rows, rows of ``wide`` (point, squared distance,
    angle), where a crossing row gets angle -1 so that later tries skip it (the path
    does not change between tries: it would cross again).
    """
    rows = wide.shape[0] > 0
    while count > 0:
        best = 0
        for j in range(1, count):
            if ang[j] < ang[best]:
                best = j
        c = idx[best]
        point = int(wide[c, 0]) if rows else c
        if _edge_is_free(pts, cur, point, grid, (seg_a, seg_b, alive)):
            return c
        if rows:
            wide[c, 2] = -1.0
        count -= 1
        idx[best] = idx[count]
        ang[best] = ang[count]
    return -1


@njit(cache=True, nogil=True)
def _nearest(pts, cur, k, radius, x0, y0, cell, nx, ny, start, items, out_idx, out_d2):  # type: ignore[no-untyped-def]
    """The ``k`` points nearest ``cur`` within ``radius`` (<= cell), nearest first.

    Fills ``out_idx[:count]`` (ties: lower index first) and returns ``count``.
    """
    count = 0
    r2 = radius * radius
    gi = int((pts[cur, 0] - x0) / cell)
    gj = int((pts[cur, 1] - y0) / cell)
    for ci in range(max(gi - 1, 0), min(gi + 1, nx - 1) + 1):
        for cj in range(max(gj - 1, 0), min(gj + 1, ny - 1) + 1):
            cell_id = ci * ny + cj
            for e in range(start[cell_id], start[cell_id + 1]):
                c = items[e]
                if c == cur:
                    continue
                dx = pts[c, 0] - pts[cur, 0]
                dy = pts[c, 1] - pts[cur, 1]
                d2 = dx * dx + dy * dy
                if d2 > r2:
                    continue
                if count == k and (
                    d2 > out_d2[k - 1] or (d2 == out_d2[k - 1] and c > out_idx[k - 1])
                ):
                    continue
                # insertion into the sorted buffer
                pos = count if count < k else k - 1
                while pos > 0 and (
                    out_d2[pos - 1] > d2 or (out_d2[pos - 1] == d2 and out_idx[pos - 1] > c)
                ):
                    out_d2[pos] = out_d2[pos - 1]
                    out_idx[pos] = out_idx[pos - 1]
                    pos -= 1
                out_d2[pos] = d2
                out_idx[pos] = c
                if count < k:
                    count += 1
    return count


@njit(cache=True, nogil=True)
def _ensure_nearest(pts, p, k, radius, points_grid, near_idx, near_count, near_d2):  # type: ignore[no-untyped-def]
    """Fill row ``p`` of the lazily built neighbour table unless it is filled already."""
    if near_count[p] < 0:
        x0, y0, cell, nx, ny, start, items = points_grid
        near_count[p] = _nearest(
            pts, p, k, radius, x0, y0, cell, nx, ny, start, items, near_idx[p], near_d2
        )


@njit(cache=True, nogil=True)
def trace(pts, k_first, max_step, stop_distance, cell, min_turn, start, far, max_backtracks):  # type: ignore[no-untyped-def]
    """Walk the boundary of one class by minimum angle; see ``contour.trace_contour``.

    Parameters
    ----------
    pts : (m, 2) float64, unique points
    k_first : int, neighbours tried first (K): the K nearest within ``max_step``
    max_step : float, longest step of the first try (r)
    stop_distance : float, epsilon (< r)
    cell : float, cell size of the point and segment grids, >= r
    min_turn : float, angles below this (sharp right hairpins) are tried last
    start : int, -1 for the outer boundary (seed: minimum x, first heading -y); else
        the seed of a walk around a hole east of it (first heading +y, hole on the right)
    far : float, how far the walk must get from its seed before it may close; -1 for
        0.49 times the class's extent (an outer boundary reaches the extreme points)
    max_backtracks : int, the walk stalls after backing out of this many dead ends
        (-1: no limit but the step bound)

    Returns
    -------
    path : (L,) int64, point indices of the ring in walking order
    status : int, CLOSED, STALLED or STEP_LIMIT
    """
    m = pts.shape[0]
    # Seed: minimum x (ties: maximum y, so tied points lie straight ahead).
    seed = 0
    for i in range(1, m):
        if pts[i, 0] < pts[seed, 0] or (pts[i, 0] == pts[seed, 0] and pts[i, 1] > pts[seed, 1]):
            seed = i
    heading = -1.0
    if start >= 0:
        seed = start
        heading = 1.0
    x0 = pts[:, 0].min()
    y0 = pts[:, 1].min()
    nx = int((pts[:, 0].max() - x0) / cell) + 1
    ny = int((pts[:, 1].max() - y0) / cell) + 1
    head = np.full(nx * ny, -1, dtype=np.int64)
    # Points bucketed by grid cell: cell_points[cell_start[c]:cell_start[c + 1]].
    cell_start, cell_points = bucket_points(pts, x0, y0, cell, nx, ny)
    point_cell = np.empty(m, dtype=np.int64)
    for i in range(m):
        ci, cj = cell_of(pts[i, 0], pts[i, 1], x0, y0, cell, nx, ny)
        point_cell[i] = ci * ny + cj
    points_grid = (x0, y0, cell, nx, ny, cell_start, cell_points)
    # Unused points per cell (a cell of used points is skipped by the wide search).
    free_in_cell = np.diff(cell_start)
    wide = np.empty((m + 1, 3), dtype=np.float64)  # point, squared distance, angle
    no_rows = wide[:0]  # (candidates given as point indices)
    # The K nearest within r of each point, found when the walk first stands on it.
    k = max(min(k_first, m - 1), 1)
    near_idx = np.empty((m, k), dtype=np.int64)
    near_count = np.full(m, -1, dtype=np.int64)
    near_d2 = np.empty(k, dtype=np.float64)
    cap = 4 * m + 16
    entry_next = np.empty(cap, dtype=np.int64)
    entry_seg = np.empty(cap, dtype=np.int64)
    n_entries = 0
    # Segment s joins path[s] and path[s + 1]; it is alive while both are on the path.
    seg_a = np.empty(m + 1, dtype=np.int64)
    seg_b = np.empty(m + 1, dtype=np.int64)
    alive = np.zeros(m + 1, dtype=np.bool_)
    used = np.zeros(m, dtype=np.bool_)
    path = np.empty(m, dtype=np.int64)
    path[0] = seed
    length = 1
    used[seed] = True
    free_in_cell[point_cell[seed]] -= 1
    left_seed = False
    # The walk may return to the seed only after reaching half the class's extent: an
    # outer boundary passes through the extreme points, at least that far away.
    if far < 0.0:
        far = 0.49 * max(pts[:, 0].max() - x0, pts[:, 1].max() - y0)
    far2 = max(far * far, 4.0 * stop_distance * stop_distance)
    scratch_idx = np.empty(m, dtype=np.int64)
    scratch_ang = np.empty(m, dtype=np.float64)
    status = STEP_LIMIT
    stop2 = stop_distance * stop_distance
    backtracks = 0
    for _ in range(3 * m + 16):
        cur = path[length - 1]
        _ensure_nearest(pts, cur, k, max_step, points_grid, near_idx, near_count, near_d2)
        # e1 from the latest path point at least epsilon away: steps inside a clump of
        # near-coincident points would give a meaningless frame.
        ex, ey = 0.0, 0.0
        back = length - 2
        while back >= 0:
            ex = pts[cur, 0] - pts[path[back], 0]
            ey = pts[cur, 1] - pts[path[back], 1]
            if ex * ex + ey * ey > stop2:
                break
            back -= 1
        if back < 0:
            ex, ey = 0.0, heading  # a virtual previous point: first heading -y (or +y)
        norm = math.sqrt(ex * ex + ey * ey)
        bx, by = -ex / norm, -ey / norm  # -e1: angles are measured from here, through e2
        # First the K nearest within r; when none gives an admissible step, every
        # point within 2 r, 4 r, 8 r, then 8 r with hairpins (K nearest may all lie on
        # one side in a dense stretch); when none of those does either, the walk backs
        # out of the dead end instead of jumping far (a long chord cuts the shape).
        seed_ok = length >= 3 and left_seed
        count = 0
        for j in range(near_count[cur]):
            c = near_idx[cur, j]
            if (c == seed and seed_ok) or not used[c]:
                angle = _angle(pts, cur, c, bx, by)
                if min_turn <= angle <= 2.0 * math.pi - min_turn:
                    scratch_idx[count] = c
                    scratch_ang[count] = angle
                    count += 1
        grid = (x0, y0, cell, nx, ny, head, entry_next, entry_seg)
        chosen = _first_free(
            pts, cur, scratch_idx, scratch_ang, count, grid, seg_a, seg_b, alive, no_rows
        )
        if chosen < 0:
            # The unused points within 8 r (and the seed), gathered as the tries widen,
            # each cell once; cells whose points are all used are skipped.
            gi = int((pts[cur, 0] - x0) / cell)
            gj = int((pts[cur, 1] - y0) / cell)
            count = 0
            if seed_ok and seed != cur:
                count = _gather(pts, cur, seed, max_step * 8.0, bx, by, wide, count)
            done = -1  # cells within this Chebyshev span of (gi, gj) are gathered
            for attempt in range(1, 5):
                radius = max_step * 2.0 ** min(attempt, 3)
                # Gather the square ring of cells the wider radius adds (once).
                span = math.ceil(radius / cell)
                for ci in range(max(gi - span, 0), min(gi + span, nx - 1) + 1):
                    for cj in range(max(gj - span, 0), min(gj + span, ny - 1) + 1):
                        if max(abs(ci - gi), abs(cj - gj)) <= done:
                            continue
                        cell_id = ci * ny + cj
                        if free_in_cell[cell_id] == 0:
                            continue
                        for e in range(cell_start[cell_id], cell_start[cell_id + 1]):
                            c = cell_points[e]
                            if not used[c]:
                                count = _gather(pts, cur, c, max_step * 8.0, bx, by, wide, count)
                done = max(done, span)
                kept = 0
                for j in range(count):
                    angle = wide[j, 2]
                    if wide[j, 1] > radius * radius or angle < 0.0:
                        continue
                    if attempt < 4 and (angle < min_turn or angle > 2.0 * math.pi - min_turn):
                        # A hairpin walks back over ground already passed: allowed
                        # only in the last try (the tip of a thin spike or of an
                        # open arc needs one).
                        continue
                    scratch_idx[kept] = j
                    scratch_ang[kept] = angle
                    kept += 1
                pick = _first_free(
                    pts, cur, scratch_idx, scratch_ang, kept, grid, seg_a, seg_b, alive, wide
                )
                if pick >= 0:
                    chosen = int(wide[pick, 0])
                    break
        if chosen < 0:
            backtracks += 1
            if length <= 1 or backtracks == max_backtracks + 1:
                status = STALLED
                break
            # Backtrack: drop the dead end (it stays used) and retry from the point before.
            length -= 1
            alive[length - 1] = False
            continue
        if chosen == seed:
            status = CLOSED
            break
        s = length - 1
        seg_a[s] = cur
        seg_b[s] = chosen
        alive[s] = True
        i0, i1, j0, j1 = _cell_range(pts, cur, chosen, x0, y0, cell, nx, ny)
        for ci in range(i0, i1 + 1):
            for cj in range(j0, j1 + 1):
                if n_entries == cap:
                    cap *= 2
                    grown_next = np.empty(cap, dtype=np.int64)
                    grown_seg = np.empty(cap, dtype=np.int64)
                    grown_next[:n_entries] = entry_next[:n_entries]
                    grown_seg[:n_entries] = entry_seg[:n_entries]
                    entry_next = grown_next
                    entry_seg = grown_seg
                entry_seg[n_entries] = s
                entry_next[n_entries] = head[ci * ny + cj]
                head[ci * ny + cj] = n_entries
                n_entries += 1
        path[length] = chosen
        length += 1
        if not used[chosen]:  # (the seed is used from the start)
            used[chosen] = True
            free_in_cell[point_cell[chosen]] -= 1
        # Absorb the points within epsilon of the new vertex: stepping between them
        # would zigzag inside a clump and wall the walk in with its own tiny edges.
        _ensure_nearest(pts, chosen, k, max_step, points_grid, near_idx, near_count, near_d2)
        for j in range(near_count[chosen]):
            c = near_idx[chosen, j]
            dxs = pts[c, 0] - pts[chosen, 0]
            dys = pts[c, 1] - pts[chosen, 1]
            if dxs * dxs + dys * dys > stop2:
                break
            if c != seed and not used[c]:
                used[c] = True
                free_in_cell[point_cell[c]] -= 1
        dxs = pts[chosen, 0] - pts[seed, 0]
        dys = pts[chosen, 1] - pts[seed, 1]
        d2 = dxs * dxs + dys * dys
        if d2 > far2:
            left_seed = True
        elif left_seed and length >= 3 and d2 <= stop2:
            # Within epsilon of the seed: close if the closing edge is free.
            grid = (x0, y0, cell, nx, ny, head, entry_next, entry_seg)
            if _edge_is_free(pts, chosen, seed, grid, (seg_a, seg_b, alive)):
                status = CLOSED
                break
    return path[:length].copy(), status
