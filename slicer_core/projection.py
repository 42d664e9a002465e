"""Compounded projection of a slab's points onto its slicing plane (paper II.A)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from slicer_core._grid import bucket_points, cell_of, grid_shape
from slicer_core._jit import njit
from slicer_core.errors import ParameterError
from slicer_core.parameters import ResolvedParameters

# Projected points closer than about this many spacings count as repeated (Step 5).
MERGE_SPACINGS = 0.25
# A point without a virtual edge is projected vertically (the paper's rule) only when it
# lies within this many spacings of the plane; farther ones say nothing of where the
# surface crosses it. Measured at 40 layers (t about 6 s): 1 s gave horse.ply / fertility
# mean IoU 0.966 / 0.978 but broke the paper's claim on cat.off (its tail lies flat in a
# slab: compound's cumulative error 100952 against vertical's 69377); 3 s gives 0.962 /
# 0.976 and 49611 (28% below vertical; the paper reports 26%); the paper's rule (no
# limit) 0.956 / 0.969.
VERTICAL_SPACINGS = 1.0
# A virtual edge longer than its ends' heights over the plane allow (see
# project_points) plus this many spacings joins a flat patch to another part.
EDGE_SLACK_SPACINGS = 2.0


def project_slab(
    points: NDArray[np.float64], height: float, *, method: str, column_radius: float
) -> NDArray[np.float64]:
    """Project the correlated points of one slab onto the plane ``z = height``.

    ``compound`` (the paper): a point whose R-column neighbourhood in the opposite
    half-space is not empty is replaced by the intersection of the plane with the
    virtual edge (VE) to its nearest (3D) column neighbour; otherwise it is projected
    vertically. ``vertical`` projects every point; ``virtual-edge`` keeps VE points
    only. A point exactly on the plane is its own projection. Exact duplicates are
    removed (Step 5).

    Parameters
    ----------
    points : (m, 3) float64
        The slab's correlated points.
    height : float
    method : {"compound", "vertical", "virtual-edge"}
    column_radius : float
        ``R`` of DEF.2, in the plane.

    Returns
    -------
    (k, 2) float64
        Unique projected points, lexicographically sorted.
    """
    projected, has_edge = project_points(points, height, method=method, column_radius=column_radius)
    if len(points) == 0:
        return np.zeros((0, 2))
    if method == "virtual-edge":
        projected = projected[has_edge]
    return np.unique(projected, axis=0)


def layer_projection(
    band: NDArray[np.float64],
    slab: slice,
    height: float,
    local: NDArray[np.float64] | None,
    params: ResolvedParameters,
) -> tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.float64] | None, NDArray[np.float64]]:
    """The band's projected points, near-coincident ones merged (Step 5).

    Every point of the band that has a virtual edge across the plane gives its
    intersection; of the others only the slab's correlated points ``band[slab]``
    within ``VERTICAL_SPACINGS`` of the plane are projected vertically (``compound``):
    a band wider than the slab adds virtual edges, never a smear of vertical
    projections, and a nearly flat surface in a thick slab (whose partners across the
    plane lie beyond R) does not fill the section with a patch.

    Returns
    -------
    projected : (k, 2) float64
    on_edge : (k,) bool
        True where a merged point came from at least one virtual edge.
    spacing : (k,) float64 or None
        The largest local spacing of each merged point's sources (None without
        ``local``).
    flat : (f, 2) float64
        The xy of the slab's other points (no virtual edge, farther from the plane):
        a surface lying in the slab, outlined apart (``flat_outlines``).
    """
    projected, has_edge = project_points(
        band,
        height,
        method=params.method,
        column_radius=params.column_radius,
        edge_slack=EDGE_SLACK_SPACINGS * params.point_spacing,
    )
    keep = has_edge.copy()
    flat = np.zeros((0, 2))
    if params.method == "vertical":  # the baseline: every point projected
        keep[:] = True
    elif params.method == "compound":
        near = np.abs(band[slab, 2] - height) <= VERTICAL_SPACINGS * params.point_spacing
        flat = band[slab][~near & ~has_edge[slab], :2]
        keep[slab] |= near
    if not keep.all():
        projected, has_edge = projected[keep], has_edge[keep]
        local = None if local is None else local[keep]
    merged, group = merge_groups(projected, MERGE_SPACINGS * params.point_spacing)
    on_edge = np.bincount(group, weights=has_edge, minlength=len(merged)) > 0
    if local is None:
        return merged, on_edge, None, flat
    return merged, on_edge, group_max(group, local, len(merged)), flat


def project_points(
    points: NDArray[np.float64],
    height: float,
    *,
    method: str,
    column_radius: float,
    edge_slack: float = np.inf,
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Project every point of a slab, keeping the correspondence (see ``project_slab``).

    With a finite ``edge_slack``, a virtual edge longer than ``EDGE_SLOPE`` times the
    two ends' distances to the plane plus ``edge_slack`` is not made: such an edge
    joins a nearly flat patch of surface lying beside the plane to some other part of
    the cloud, and its intersection says nothing of where the surface crosses the
    plane (the point then counts as having no partner).

    Returns
    -------
    projected : (m, 2) float64
        Row i is the projection of ``points[i]``.
    has_edge : (m,) bool
        True where the projection lies on a virtual edge (or the point on the plane);
        ``virtual-edge`` keeps only these, ``vertical`` has none but on-plane points.
    """
    if method not in ("compound", "vertical", "virtual-edge"):
        raise ParameterError(f"unknown projection method {method!r}")
    if len(points) == 0 or method == "vertical":
        return np.ascontiguousarray(points[:, :2]), points[:, 2] == height
    projected, has_edge = _compound_kernel(
        np.ascontiguousarray(points, dtype=np.float64),
        float(height),
        float(column_radius),
        float(edge_slack),
    )
    return projected, has_edge


# A virtual edge may be at most this many times as long as its ends' distances to the
# plane together (plus a slack): on a surface sloped more than about 20 degrees it is.
EDGE_SLOPE = 3.0


@njit(cache=True, nogil=True)
def _compound_kernel(points, height, radius, slack):  # type: ignore[no-untyped-def]
    """Each point's virtual-edge intersection with the plane, or its own xy (see above)."""
    projected = points[:, :2].copy()
    has_edge = points[:, 2] == height
    upper = np.flatnonzero(points[:, 2] > height)
    lower = np.flatnonzero(points[:, 2] < height)
    if len(upper) == 0 or len(lower) == 0:
        return projected, has_edge
    above = points[upper]
    below = points[lower]
    for side, this, other in ((upper, above, below), (lower, below, above)):
        partner = _column_kernel(this, other, radius, height, True)
        for i in range(len(side)):
            if partner[i] < 0:
                continue
            p = this[i]
            q = other[partner[i]]
            reach = EDGE_SLOPE * (abs(p[2] - height) + abs(q[2] - height)) + slack
            if (p[0] - q[0]) ** 2 + (p[1] - q[1]) ** 2 + (p[2] - q[2]) ** 2 > reach * reach:
                continue
            t = (height - p[2]) / (q[2] - p[2])
            projected[side[i], 0] = p[0] + t * (q[0] - p[0])
            projected[side[i], 1] = p[1] + t * (q[1] - p[1])
            has_edge[side[i]] = True
    return projected, has_edge


def merge_close(points: NDArray[np.float64], tolerance: float) -> NDArray[np.float64]:
    """Merge points closer than ``tolerance`` to an earlier point into that point's group.

    Step 5 of the paper deletes repeated points; virtual edges of a thick slab often
    end a hair apart near the same point, so "repeated" here means closer than
    ``tolerance``. Leader clustering in lexicographic order: a point joins the first
    earlier leader within ``tolerance``, else leads a group of its own; each group is
    replaced by its mean. Depends only on differences of points, so translating the
    input translates the output. No chaining: groups are at most ``2 tolerance`` wide.

    Parameters
    ----------
    points : (k, 2) float64
    tolerance : float

    Returns
    -------
    (j, 2) float64, j <= k, in leader order
    """
    return merge_groups(points, tolerance)[0]


def merge_groups(
    points: NDArray[np.float64], tolerance: float
) -> tuple[NDArray[np.float64], NDArray[np.intp]]:
    """``merge_close`` that also says where each input point went.

    Returns
    -------
    merged : (j, 2) float64
    group : (k,) intp
        Row of ``merged`` that replaced ``points[i]``.
    """
    if len(points) == 0 or tolerance <= 0:
        return points, np.arange(len(points), dtype=np.intp)
    merged, group = _merge_kernel(np.ascontiguousarray(points, dtype=np.float64), float(tolerance))
    return merged, group.astype(np.intp, copy=False)


@njit(cache=True, nogil=True)
def _lexicographic(points):  # type: ignore[no-untyped-def]
    """The order of ``points (k, 2)`` by x, then y, then index (``np.lexsort``'s).

    Sorted by x, then each run of equal x (rare, mostly short) by (y, index) in place.
    """
    order = np.argsort(points[:, 0])
    k = order.shape[0]
    begin = 0
    while begin < k:
        end = begin + 1
        while end < k and points[order[end], 0] == points[order[begin], 0]:
            end += 1
        if end - begin > 32:  # a long run: by index, then stably by y
            run = np.sort(order[begin:end])
            order[begin:end] = run[np.argsort(points[run, 1], kind="mergesort")]
            begin = end
            continue
        for i in range(begin + 1, end):  # insertion sort of the run
            item = order[i]
            y = points[item, 1]
            j = i - 1
            while j >= begin and (
                points[order[j], 1] > y or (points[order[j], 1] == y and order[j] > item)
            ):
                order[j + 1] = order[j]
                j -= 1
            order[j + 1] = item
        begin = end
    return order


@njit(cache=True, nogil=True)
def _merge_kernel(points, tolerance):  # type: ignore[no-untyped-def]
    """``merge_groups`` of ``points (k, 2)``, k >= 1: leader clustering in lexicographic
    order (x, then y, then index: ``np.lexsort``), each group's mean summed in order."""
    order = _lexicographic(points)
    ordered = np.empty((order.shape[0], 2))
    for i in range(order.shape[0]):
        ordered[i, 0] = points[order[i], 0]
        ordered[i, 1] = points[order[i], 1]
    group_sorted = _leader_groups(ordered, tolerance)
    groups = group_sorted.max() + 1
    sums = np.zeros((groups, 2))
    counts = np.zeros(groups, dtype=np.int64)
    for i in range(order.shape[0]):
        g = group_sorted[i]
        sums[g, 0] += ordered[i, 0]
        sums[g, 1] += ordered[i, 1]
        counts[g] += 1
    merged = np.empty((groups, 2))
    for g in range(groups):
        merged[g, 0] = sums[g, 0] / counts[g]
        merged[g, 1] = sums[g, 1] / counts[g]
    group = np.empty(order.shape[0], dtype=np.int64)
    for i in range(order.shape[0]):
        group[order[i]] = group_sorted[i]
    return merged, group


def group_max(
    group: NDArray[np.intp], values: NDArray[np.float64], groups: int
) -> NDArray[np.float64]:
    """The largest of ``values (k,)`` in each of ``groups`` groups (``merge_groups``'s).

    Returns
    -------
    (groups,) float64
        0 for a group without members.
    """
    result: NDArray[np.float64] = _group_max(
        np.ascontiguousarray(group, dtype=np.int64),
        np.ascontiguousarray(values, dtype=np.float64),
        groups,
    )
    return result


@njit(cache=True, nogil=True)
def _group_max(group, values, groups):  # type: ignore[no-untyped-def]
    result = np.zeros(groups)
    for i in range(group.shape[0]):
        result[group[i]] = max(result[group[i]], values[i])
    return result


@njit(cache=True, nogil=True)
def _leader_groups(points, tolerance):  # type: ignore[no-untyped-def]
    """Group index of each point (sorted by x) under leader clustering."""
    n = points.shape[0]
    group = np.empty(n, dtype=np.int64)
    leaders = np.empty(n, dtype=np.int64)
    count = 0
    first = 0  # leaders before this one are more than tolerance to the left in x
    t2 = tolerance * tolerance
    for i in range(n):
        while first < count and points[leaders[first], 0] < points[i, 0] - tolerance:
            first += 1
        found = -1
        for j in range(first, count):
            dx = points[i, 0] - points[leaders[j], 0]
            dy = points[i, 1] - points[leaders[j], 1]
            if dx * dx + dy * dy < t2:
                found = j
                break
        if found < 0:
            leaders[count] = i
            group[i] = count
            count += 1
        else:
            group[i] = found
    return group


def _nearest_column_neighbour(
    queries: NDArray[np.float64], candidates: NDArray[np.float64], radius: float
) -> NDArray[np.intp]:
    """For each query, the candidate nearest in 3D among those within ``radius`` in xy.

    Exact: the candidates are bucketed in a grid of ``radius`` cells in xy and every
    candidate of the cells a query's column touches is measured (ties: the lower
    index).

    Parameters
    ----------
    queries : (q, 3) float64
    candidates : (c, 3) float64
    radius : float

    Returns
    -------
    (q,) intp
        Index into ``candidates``, or -1 where the column neighbourhood is empty.
    """
    if len(queries) == 0 or len(candidates) == 0:
        return np.full(len(queries), -1, dtype=np.intp)
    queries = np.ascontiguousarray(queries, dtype=np.float64)
    candidates = np.ascontiguousarray(candidates, dtype=np.float64)
    found = _column_kernel(queries, candidates, float(radius), 0.0, False)
    result: NDArray[np.intp] = found.astype(np.intp)
    return result


@njit(cache=True, nogil=True)
def _column_kernel(queries, candidates, radius, height, across):  # type: ignore[no-untyped-def]
    """Nearest (3D) candidate within ``radius`` in xy of each query, -1 if none.

    With ``across``, every candidate lies strictly on the other side of the plane
    ``z = height`` from every query: a candidate is then at least as far from a query
    (squared, in floating point too) as its xy distance squared plus the query's
    height over the plane squared, which stops the search sooner.
    """
    x0 = candidates[:, 0].min()
    y0 = candidates[:, 1].min()
    # Quarter-radius cells, searched in square rings outwards from the query's cell:
    # ring rho + 1 lies at least rho cells away in xy, so once that exceeds the best
    # 3D distance found (or the radius) nothing farther can win.
    cell, nx, ny = grid_shape(
        x0, y0, candidates[:, 0].max(), candidates[:, 1].max(), radius / 4, candidates.shape[0]
    )
    start, items = bucket_points(candidates, x0, y0, cell, nx, ny)
    ordered = candidates[items]  # each cell's candidates side by side in memory
    r2 = radius * radius
    result = np.full(queries.shape[0], -1, dtype=np.int64)
    for q in range(queries.shape[0]):
        qx, qy, qz = queries[q, 0], queries[q, 1], queries[q, 2]
        rise = height - qz if across else 0.0
        floor = rise * rise  # no candidate is nearer across the plane than this
        qi, qj = cell_of(qx, qy, x0, y0, cell, nx, ny)
        # a query outside the grid: start from the clamped cell, count rings from there
        ox = max(x0 - qx, qx - (x0 + nx * cell), 0.0)
        oy = max(y0 - qy, qy - (y0 + ny * cell), 0.0)
        if ox * ox + oy * oy > r2:
            result[q] = -1
            continue
        best = np.inf
        found = -1
        rho = 0
        while True:
            for i in range(max(qi - rho, 0), min(qi + rho, nx - 1) + 1):
                edge = i == qi - rho or i == qi + rho
                step = 1 if edge else 2 * rho
                for j in range(qj - rho, qj + rho + 1, max(step, 1)):
                    if j < 0 or j >= ny:
                        continue
                    gx = max(x0 + i * cell - qx, qx - (x0 + (i + 1) * cell), 0.0)
                    gy = max(y0 + j * cell - qy, qy - (y0 + (j + 1) * cell), 0.0)
                    g2 = gx * gx + gy * gy
                    if g2 > r2 or g2 + floor > best:
                        continue
                    c = i * ny + j
                    for e in range(start[c], start[c + 1]):
                        dx = ordered[e, 0] - qx
                        dy = ordered[e, 1] - qy
                        dxy = dx * dx + dy * dy
                        if dxy > r2:
                            continue
                        dz = ordered[e, 2] - qz
                        d = dxy + dz * dz
                        if d < best or (d == best and items[e] < found):
                            best = d
                            found = items[e]
            gap = rho * cell
            if (
                gap * gap > r2
                or gap * gap + floor > best
                or (qi - rho <= 0 and qj - rho <= 0 and qi + rho >= nx - 1 and qj + rho >= ny - 1)
            ):
                break
            rho += 1
        result[q] = found
    return result
