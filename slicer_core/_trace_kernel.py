"""The numba kernel of the minimum-angle contour walk (Algorithm 1 with safeguards)."""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np

from slicer_core._grid import bucket_points, cell_of
from slicer_core._jit import njit

CLOSED = 0
STALLED = 1
STEP_LIMIT = 2

# Compile time: numba compiles a helper once for each argument type it meets, and a
# loop variable that starts as a constant (``count = 0``) is first typed as that
# literal, so such variables passed to helpers start as ``np.int64(0)`` instead; the
# smallest helpers are inlined into their callers (``inline="always"``).

# The walk's spatial index, one record passed to every helper (arrays written in place).
# Points: cell ``c = i * ny + j`` holds ``cell_points[cell_start[c]:cell_start[c + 1]]``;
# ``point_cell`` is each point's cell and ``free_in_cell`` counts its unused points.
# Segments: segment ``s`` joins ``seg_a[s]`` and ``seg_b[s]`` (path[s] and path[s + 1])
# and is ``alive`` while both are on the path; the segments whose bounding box covers a
# cell are a linked list from ``head[c]`` through ``entry_next``, naming ``entry_seg``,
# ``entries[0]`` entries in all.
_Grid = namedtuple(
    "_Grid",
    [
        "x0",
        "y0",
        "cell",
        "nx",
        "ny",
        "cell_start",
        "cell_points",
        "point_cell",
        "free_in_cell",
        "head",
        "entry_next",
        "entry_seg",
        "entries",
        "seg_a",
        "seg_b",
        "alive",
    ],
)

# The walk's state and parameters: the points, the seed and its first heading (-1: -y,
# 1: +y), each point's step limit r, the path and the points used, the lazily built
# table of each point's K nearest within its r (``near_count`` -1 until built), scratch
# candidates, and the rows (point, squared distance, angle) of the wide search.
_Walk = namedtuple(
    "_Walk",
    [
        "pts",
        "seed",
        "heading",
        "k",
        "steps",
        "wide_step",
        "stop2",
        "far2",
        "min_turn",
        "path",
        "used",
        "near_idx",
        "near_count",
        "near_d2",
        "scratch_idx",
        "scratch_ang",
        "wide",
    ],
)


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


@njit(cache=True, nogil=True, inline="always")
def _cell_range(pts, a, b, grid):  # type: ignore[no-untyped-def]
    """The cells (i0, i1, j0, j1, inclusive) covered by the bounding box of segment a-b."""
    i0 = int((min(pts[a, 0], pts[b, 0]) - grid.x0) / grid.cell)
    i1 = int((max(pts[a, 0], pts[b, 0]) - grid.x0) / grid.cell)
    j0 = int((min(pts[a, 1], pts[b, 1]) - grid.y0) / grid.cell)
    j1 = int((max(pts[a, 1], pts[b, 1]) - grid.y0) / grid.cell)
    return max(i0, 0), min(i1, grid.nx - 1), max(j0, 0), min(j1, grid.ny - 1)


@njit(cache=True, nogil=True)
def _edge_is_free(pts, p, q, grid):  # type: ignore[no-untyped-def]
    """True when edge p-q touches no alive path segment (except at its own ends)."""
    i0, i1, j0, j1 = _cell_range(pts, p, q, grid)
    for ci in range(i0, i1 + 1):
        for cj in range(j0, j1 + 1):
            e = grid.head[ci * grid.ny + cj]
            while e >= 0:
                s = grid.entry_seg[e]
                e = grid.entry_next[e]
                if not grid.alive[s]:
                    continue
                a, b = grid.seg_a[s], grid.seg_b[s]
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
def _first_free(pts, cur, idx, ang, count, grid):  # type: ignore[no-untyped-def]
    """The candidate of smallest angle whose edge from cur crosses no path segment, or -1.

    ``idx[:count]``, ``ang[:count]`` are the candidate points and their angles (both
    are reordered; a few, K at most: each try looks for the smallest angle left).
    """
    while count > 0:
        best = 0
        for j in range(1, count):
            if ang[j] < ang[best]:
                best = j
        c = idx[best]
        if _edge_is_free(pts, cur, c, grid):
            return c
        count -= 1
        idx[best] = idx[count]
        ang[best] = ang[count]
    return -1


@njit(cache=True, nogil=True)
def _first_free_row(pts, cur, rows, ang, count, grid, wide):  # type: ignore[no-untyped-def]
    """The row of ``wide`` of smallest angle whose edge from cur is free, or -1.

    ``rows[:count]``, ``ang[:count]`` are the candidate rows (point, squared distance,
    angle) and their angles, tried in order of angle (sorted once: a dead end's wide
    tries hold thousands of rows, most of them crossing the path); a crossing row gets
    angle -1 so that later tries skip it (the path does not change between tries).

    Each row's edge is tested against the same segments as ``_edge_is_free`` tests
    (the alive ones listed in a cell of the edge's cell range: the same answer), taken
    from one list of the alive segments near cur, the latest first: the segment an
    edge crosses is mostly one of the last few, so a crossing row costs a few tests.
    """
    if count == 0:
        return -1
    reach2 = 0.0
    for j in range(count):
        reach2 = max(reach2, wide[rows[j], 1])
    near = _segments_near(pts, cur, math.sqrt(reach2) * (1.0 + 1e-9) + grid.cell, grid)
    for j in np.argsort(ang[:count], kind="mergesort"):
        c = rows[j]
        if _row_is_free(pts, cur, int(wide[c, 0]), grid, near):
            return c
        wide[c, 2] = -1.0
    return -1


@njit(cache=True, nogil=True)
def _segments_near(pts, cur, reach, grid):  # type: ignore[no-untyped-def]
    """The alive segments whose cell ranges meet the cells within ``reach`` of cur:
    ``(n, 5)`` rows of segment, i0, i1, j0, j1 (``_cell_range``), the latest first."""
    qi0 = max(int((pts[cur, 0] - reach - grid.x0) / grid.cell), 0)
    qi1 = min(int((pts[cur, 0] + reach - grid.x0) / grid.cell), grid.nx - 1)
    qj0 = max(int((pts[cur, 1] - reach - grid.y0) / grid.cell), 0)
    qj1 = min(int((pts[cur, 1] + reach - grid.y0) / grid.cell), grid.ny - 1)
    near = np.empty((grid.alive.shape[0], 5), dtype=np.int64)
    n = 0
    for s in range(grid.alive.shape[0] - 1, -1, -1):
        if not grid.alive[s]:
            continue
        i0, i1, j0, j1 = _cell_range(pts, grid.seg_a[s], grid.seg_b[s], grid)
        if i1 < qi0 or i0 > qi1 or j1 < qj0 or j0 > qj1:
            continue
        near[n, 0] = s
        near[n, 1] = i0
        near[n, 2] = i1
        near[n, 3] = j0
        near[n, 4] = j1
        n += 1
    return near[:n]


@njit(cache=True, nogil=True)
def _row_is_free(pts, p, q, grid, near):  # type: ignore[no-untyped-def]
    """``_edge_is_free(pts, p, q, grid)`` over the segments ``near`` (``_segments_near``
    of a reach that covers edge p-q): the segments whose cell range meets the edge's."""
    i0, i1, j0, j1 = _cell_range(pts, p, q, grid)
    for r in range(near.shape[0]):
        if near[r, 2] < i0 or near[r, 1] > i1 or near[r, 4] < j0 or near[r, 3] > j1:
            continue
        s = near[r, 0]
        a, b = grid.seg_a[s], grid.seg_b[s]
        if a == p or b == p or a == q or b == q:  # noqa: SIM109 (numba)
            continue
        if _segments_touch(pts, p, q, a, b):
            return False
    return True


@njit(cache=True, nogil=True)
def _nearest(pts, cur, k, radius, grid, out_idx, out_d2):  # type: ignore[no-untyped-def]
    """The ``k`` points nearest ``cur`` within ``radius``, nearest first.

    Fills ``out_idx[:count]`` (ties: lower index first) and returns ``count``.
    """
    count = 0
    r2 = radius * radius
    gi = int((pts[cur, 0] - grid.x0) / grid.cell)
    gj = int((pts[cur, 1] - grid.y0) / grid.cell)
    nx, ny = grid.nx, grid.ny
    span = max(math.ceil(radius / grid.cell), 1)
    for ci in range(max(gi - span, 0), min(gi + span, nx - 1) + 1):
        for cj in range(max(gj - span, 0), min(gj + span, ny - 1) + 1):
            cell_id = ci * ny + cj
            for e in range(grid.cell_start[cell_id], grid.cell_start[cell_id + 1]):
                c = grid.cell_points[e]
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


@njit(cache=True, nogil=True, inline="always")
def _ensure_nearest(walk, grid, p):  # type: ignore[no-untyped-def]
    """Fill row ``p`` of the lazily built neighbour table unless it is filled already."""
    if walk.near_count[p] < 0:
        walk.near_count[p] = _nearest(
            walk.pts, p, walk.k, walk.steps[p], grid, walk.near_idx[p], walk.near_d2
        )


@njit(cache=True, nogil=True)
def _new_grid(pts, cell):  # type: ignore[no-untyped-def]
    """The grid record of ``pts`` with cells of size ``cell``: no point used, no segment."""
    m = pts.shape[0]
    x0 = pts[:, 0].min()
    y0 = pts[:, 1].min()
    nx = int((pts[:, 0].max() - x0) / cell) + 1
    ny = int((pts[:, 1].max() - y0) / cell) + 1
    cell_start, cell_points = bucket_points(pts, x0, y0, cell, nx, ny)
    point_cell = np.empty(m, dtype=np.int64)
    for i in range(m):
        ci, cj = cell_of(pts[i, 0], pts[i, 1], x0, y0, cell, nx, ny)
        point_cell[i] = ci * ny + cj
    free_in_cell = np.empty(cell_start.shape[0] - 1, dtype=np.int64)
    for c in range(free_in_cell.shape[0]):  # np.diff (a loop compiles in far less time)
        free_in_cell[c] = cell_start[c + 1] - cell_start[c]
    cap = 4 * m + 16
    return _Grid(
        x0,
        y0,
        cell,
        nx,
        ny,
        cell_start,
        cell_points,
        point_cell,
        free_in_cell,
        np.full(nx * ny, -1, dtype=np.int64),
        np.empty(cap, dtype=np.int64),
        np.empty(cap, dtype=np.int64),
        np.zeros(1, dtype=np.int64),
        np.empty(m + 1, dtype=np.int64),
        np.empty(m + 1, dtype=np.int64),
        np.zeros(m + 1, dtype=np.bool_),
    )


@njit(cache=True, nogil=True)
def _new_walk(pts, grid, k_first, steps, wide_step, stop_distance, min_turn, start, far):  # type: ignore[no-untyped-def]
    """The walk record: seed and first heading, ``far`` resolved, empty path (see ``trace``)."""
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
    # The walk may return to the seed only after reaching half the class's extent: an
    # outer boundary passes through the extreme points, at least that far away.
    if far < 0.0:
        far = 0.49 * max(pts[:, 0].max() - grid.x0, pts[:, 1].max() - grid.y0)
    far2 = max(far * far, 4.0 * stop_distance * stop_distance)
    k = max(min(k_first, m - 1), 1)
    wide = np.empty((m + 1, 3), dtype=np.float64)
    return _Walk(
        pts,
        seed,
        heading,
        k,
        steps,
        wide_step,
        stop_distance * stop_distance,
        far2,
        min_turn,
        np.empty(m, dtype=np.int64),
        np.zeros(m, dtype=np.bool_),
        np.empty((m, k), dtype=np.int64),
        np.full(m, -1, dtype=np.int64),
        np.empty(k, dtype=np.float64),
        np.empty(m, dtype=np.int64),
        np.empty(m, dtype=np.float64),
        wide,
    )


@njit(cache=True, nogil=True, inline="always")
def _use(walk, grid, p):  # type: ignore[no-untyped-def]
    """Mark point p used (its cell has one unused point fewer), unless it is already."""
    if not walk.used[p]:
        walk.used[p] = True
        grid.free_in_cell[grid.point_cell[p]] -= 1


@njit(cache=True, nogil=True, inline="always")
def _frame(walk, length):  # type: ignore[no-untyped-def]
    """-e1 at the path's last point, the direction angles are measured from, through e2."""
    pts, path = walk.pts, walk.path
    cur = path[length - 1]
    # e1 from the latest path point at least epsilon away: steps inside a clump of
    # near-coincident points would give a meaningless frame.
    ex, ey = 0.0, 0.0
    back = length - 2
    while back >= 0:
        ex = pts[cur, 0] - pts[path[back], 0]
        ey = pts[cur, 1] - pts[path[back], 1]
        if ex * ex + ey * ey > walk.stop2:
            break
        back -= 1
    if back < 0:
        ex, ey = 0.0, walk.heading  # a virtual previous point: first heading -y (or +y)
    norm = math.sqrt(ex * ex + ey * ey)
    return -ex / norm, -ey / norm


@njit(cache=True, nogil=True)
def _near_step(walk, grid, cur, bx, by, seed_ok):  # type: ignore[no-untyped-def]
    """The free step of smallest angle to one of cur's K nearest within r, or -1.

    Candidates are the unused points (and the seed once it may close) within their own
    step limit of cur too, hairpins (angles below ``min_turn`` either way) excluded.
    """
    pts, used, seed, min_turn, steps = walk.pts, walk.used, walk.seed, walk.min_turn, walk.steps
    count = np.int64(0)
    for j in range(walk.near_count[cur]):
        c = walk.near_idx[cur, j]
        dx = pts[c, 0] - pts[cur, 0]
        dy = pts[c, 1] - pts[cur, 1]
        if dx * dx + dy * dy > steps[c] * steps[c]:
            continue
        if (c == seed and seed_ok) or not used[c]:
            angle = _angle(pts, cur, c, bx, by)
            if min_turn <= angle <= 2.0 * math.pi - min_turn:
                walk.scratch_idx[count] = c
                walk.scratch_ang[count] = angle
                count += 1
    return _first_free(pts, cur, walk.scratch_idx, walk.scratch_ang, count, grid)


@njit(cache=True, nogil=True)
def _gather_cells(walk, grid, cur, done, span, bx, by, count):  # type: ignore[no-untyped-def]
    """Add to ``wide`` the unused points within 8 r in the cells ``done < d <= span`` away.

    ``d`` is the Chebyshev distance in cells from cur's cell; cells whose points are all
    used are skipped. Returns the new row count.
    """
    pts, used = walk.pts, walk.used
    reach = _wide_radius(walk, cur, 3)
    gi = int((pts[cur, 0] - grid.x0) / grid.cell)
    gj = int((pts[cur, 1] - grid.y0) / grid.cell)
    ny = grid.ny
    for ci in range(max(gi - span, 0), min(gi + span, grid.nx - 1) + 1):
        for cj in range(max(gj - span, 0), min(gj + span, ny - 1) + 1):
            if max(abs(ci - gi), abs(cj - gj)) <= done:
                continue
            cell_id = ci * ny + cj
            if grid.free_in_cell[cell_id] == 0:
                continue
            for e in range(grid.cell_start[cell_id], grid.cell_start[cell_id + 1]):
                c = grid.cell_points[e]
                if not used[c]:
                    count = _gather(pts, cur, c, reach, bx, by, walk.wide, count)
    return count


@njit(cache=True, nogil=True, inline="always")
def _admissible_rows(walk, count, radius, hairpins):  # type: ignore[no-untyped-def]
    """Copy the rows of ``wide`` within radius (not known to cross) into the scratch.

    Hairpins are kept only when ``hairpins``. Returns how many rows were kept.
    """
    wide, min_turn = walk.wide, walk.min_turn
    kept = np.int64(0)
    for j in range(count):
        angle = wide[j, 2]
        if wide[j, 1] > radius * radius or angle < 0.0:
            continue
        if not hairpins and (angle < min_turn or angle > 2.0 * math.pi - min_turn):
            continue
        walk.scratch_idx[kept] = j
        walk.scratch_ang[kept] = angle
        kept += 1
    return kept


@njit(cache=True, nogil=True, inline="always")
def _wide_radius(walk, cur, doubling):  # type: ignore[no-untyped-def]
    """The reach of a wide try from cur: 2 ** doubling typical steps, at least cur's own."""
    return max(walk.steps[cur], walk.wide_step * 2.0**doubling)


@njit(cache=True, nogil=True)
def _wide_step(walk, grid, cur, bx, by, seed_ok):  # type: ignore[no-untyped-def]
    """The free step of smallest angle within 2 r, 4 r, 8 r, then 8 r with hairpins, or -1.

    When the K nearest give no admissible step (they may all lie on one side in a dense
    stretch), every unused point (and the seed once it may close) is a candidate, the
    radius widening try by try; the points are gathered as the tries widen, each cell
    once. A hairpin walks back over ground already passed: allowed only in the last
    try (the tip of a thin spike or of an open arc needs one).
    """
    pts, seed = walk.pts, walk.seed
    count = np.int64(0)
    if seed_ok and seed != cur:
        count = _gather(pts, cur, seed, _wide_radius(walk, cur, 3), bx, by, walk.wide, count)
    done = np.int64(-1)  # cells within this Chebyshev span of cur's cell are gathered
    for attempt in range(1, 5):
        radius = _wide_radius(walk, cur, min(attempt, 3))
        span = math.ceil(radius / grid.cell)
        count = _gather_cells(walk, grid, cur, done, span, bx, by, count)
        done = max(done, span)
        kept = _admissible_rows(walk, count, radius, attempt == 4)
        pick = _first_free_row(pts, cur, walk.scratch_idx, walk.scratch_ang, kept, grid, walk.wide)
        if pick >= 0:
            return int(walk.wide[pick, 0])
    return -1


@njit(cache=True, nogil=True, inline="always")
def _with_room(grid, extra):  # type: ignore[no-untyped-def]
    """The grid record itself, or a copy with room for ``extra`` more segment entries."""
    used = grid.entries[0]
    cap = grid.entry_next.shape[0]
    if used + extra <= cap:
        return grid
    while cap < used + extra:
        cap *= 2
    entry_next = np.empty(cap, dtype=np.int64)
    entry_seg = np.empty(cap, dtype=np.int64)
    for i in range(used):  # (a loop: a slice copy compiles numba's shape-error code)
        entry_next[i] = grid.entry_next[i]
        entry_seg[i] = grid.entry_seg[i]
    return _Grid(
        grid.x0,
        grid.y0,
        grid.cell,
        grid.nx,
        grid.ny,
        grid.cell_start,
        grid.cell_points,
        grid.point_cell,
        grid.free_in_cell,
        grid.head,
        entry_next,
        entry_seg,
        grid.entries,
        grid.seg_a,
        grid.seg_b,
        grid.alive,
    )


@njit(cache=True, nogil=True)
def _add_segment(pts, grid, s, a, b):  # type: ignore[no-untyped-def]
    """Make segment s = a-b alive and list it in every cell its bounding box covers.

    Returns the grid record (a new one when the entry lists had to grow).
    """
    grid.seg_a[s] = a
    grid.seg_b[s] = b
    grid.alive[s] = True
    i0, i1, j0, j1 = _cell_range(pts, a, b, grid)
    grid = _with_room(grid, (i1 - i0 + 1) * (j1 - j0 + 1))
    n = grid.entries[0]
    for ci in range(i0, i1 + 1):
        for cj in range(j0, j1 + 1):
            grid.entry_seg[n] = s
            grid.entry_next[n] = grid.head[ci * grid.ny + cj]
            grid.head[ci * grid.ny + cj] = n
            n += 1
    grid.entries[0] = n
    return grid


@njit(cache=True, nogil=True)
def _absorb_clump(walk, grid, p):  # type: ignore[no-untyped-def]
    """Mark used the points within epsilon of the new vertex p (the seed excepted).

    Stepping between them would zigzag inside a clump and wall the walk in with its own
    tiny edges.
    """
    pts = walk.pts
    _ensure_nearest(walk, grid, p)
    for j in range(walk.near_count[p]):
        c = walk.near_idx[p, j]
        dx = pts[c, 0] - pts[p, 0]
        dy = pts[c, 1] - pts[p, 1]
        if dx * dx + dy * dy > walk.stop2:
            break
        if c != walk.seed:
            _use(walk, grid, c)


@njit(cache=True, nogil=True, inline="always")
def _closes(walk, grid, p, length, left_seed):  # type: ignore[no-untyped-def]
    """(left_seed, closed) after the step onto p, the path's ``length``-th point.

    The walk has left the seed once it got farther than ``far`` from it; after that, a
    step within epsilon of the seed closes the ring if the closing edge is free.
    """
    pts, seed = walk.pts, walk.seed
    dx = pts[p, 0] - pts[seed, 0]
    dy = pts[p, 1] - pts[seed, 1]
    d2 = dx * dx + dy * dy
    if d2 > walk.far2:
        return True, False
    if left_seed and length >= 3 and d2 <= walk.stop2:
        return left_seed, _edge_is_free(pts, p, seed, grid)
    return left_seed, False


@njit(cache=True, nogil=True)
def trace(  # type: ignore[no-untyped-def]
    pts, k_first, steps, wide_step, stop_distance, cell, min_turn, start, far, max_backtracks
):
    """Walk the boundary of one class by minimum angle; see ``contour.trace_contour``.

    Parameters
    ----------
    pts : (m, 2) float64, unique points
    k_first : int, neighbours tried first (K): the K nearest within the step limit
    steps : (m,) float64, each point's step limit r: the first try steps from p to q
        only within both limits (min of the two)
    wide_step : float, the typical step: the wide tries reach 2, 4 and 8 times it (at
        least the point's own limit)
    stop_distance : float, epsilon (< r)
    cell : float, cell size of the point and segment grids (about the typical r)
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
    grid = _new_grid(pts, cell)
    walk = _new_walk(pts, grid, k_first, steps, wide_step, stop_distance, min_turn, start, far)
    path, seed = walk.path, walk.seed
    path[0] = seed
    length = np.int64(1)
    _use(walk, grid, seed)
    left_seed = np.bool_(False)
    backtracks = 0
    status = STEP_LIMIT
    for _ in range(3 * pts.shape[0] + 16):
        cur = path[length - 1]
        _ensure_nearest(walk, grid, cur)
        bx, by = _frame(walk, length)
        seed_ok = length >= 3 and left_seed
        # The K nearest within r first, then ever wider; when none gives an admissible
        # step, the walk backs out of the dead end instead of jumping far (a long chord
        # cuts the shape).
        chosen = _near_step(walk, grid, cur, bx, by, seed_ok)
        if chosen < 0:
            chosen = _wide_step(walk, grid, cur, bx, by, seed_ok)
        if chosen < 0:
            backtracks += 1
            if length <= 1 or backtracks == max_backtracks + 1:
                status = STALLED
                break
            # Backtrack: drop the dead end (it stays used) and retry from the point before.
            length -= 1
            grid.alive[length - 1] = False
            continue
        if chosen == seed:
            status = CLOSED
            break
        grid = _add_segment(pts, grid, length - 1, cur, chosen)
        path[length] = chosen
        length += 1
        _use(walk, grid, chosen)
        _absorb_clump(walk, grid, chosen)
        left_seed, closed = _closes(walk, grid, chosen, length, left_seed)
        if closed:
            status = CLOSED
            break
    return path[:length].copy(), status
