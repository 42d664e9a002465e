"""Compounded projection of a slab's points onto its slicing plane (paper II.A)."""

from __future__ import annotations

import math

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
    intersection (edges are judged against the surface with each point's local
    spacing, see ``project_points``); of the others only the slab's correlated points
    ``band[slab]`` within ``VERTICAL_SPACINGS`` of the plane are projected vertically
    (``compound``): a band wider than the slab adds virtual edges, never a smear of
    vertical projections, and a nearly flat surface in a thick slab (whose partners
    across the plane lie beyond R) does not fill the section with a patch.

    Returns
    -------
    projected : (k, 2) float64
    on_edge : (k,) bool
        True where a merged point came from at least one virtual edge.
    spacing : (k,) float64 or None
        The largest local spacing of each merged point's sources (None without
        ``local``).
    flat : (f, 2) float64
        The xy of the slab's other points (no virtual edge, farther from the plane)
        but those whose every edge was off the surface: a surface lying in the slab,
        outlined apart (``flat_outlines``). A point whose edges leave the surface lies
        beside a crossing the others make (a face beside a wall rising from it, the
        belly over a leg): it is left out, not outlined as a face of its own.

    A point near the plane without a virtual edge is left out too where its
    tangent plane meets the plane farther than ``VERTICAL_SPACINGS`` local spacings
    away in xy (a level or gently sloped surface just beside the plane: a plate's top
    face 0.8 spacings above it, the flat underside of a body), or where no point
    across the plane lies within R of it (a face by a wall's foot, beside no
    crossing): its vertical projection lies that far from where the surface crosses
    the plane, and such points smear a patch over the section and its holes (plate-0
    at t = s, layer 12: no hole; horse t = s layer 96: a leg's ring around the belly's
    underside) where their neighbours' edges already outline it.
    """
    spacing = np.full(len(band), params.point_spacing)
    if local is not None:
        spacing = np.maximum(spacing, local)
    slack = EDGE_SLACK_SPACINGS * params.point_spacing
    projected, has_edge, off, level = _project(
        band, height, params.method, params.column_radius, slack, spacing
    )
    keep = has_edge.copy()
    flat = np.zeros((0, 2))
    if params.method == "vertical":  # the baseline: every point projected
        keep[:] = True
    elif params.method == "compound":
        near = np.abs(band[slab, 2] - height) <= VERTICAL_SPACINGS * params.point_spacing
        flat = band[slab][~near & ~has_edge[slab] & ~off[slab], :2]
        keep[slab] |= near & ~level[slab]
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
    spacing: NDArray[np.float64] | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Project every point of a slab, keeping the correspondence (see ``project_slab``).

    A virtual edge stands for the surface between its ends; one that does not is not
    made (the point then counts as having no partner). With ``spacing`` (each point's
    local spacing), an edge more than ``JUDGED_SPACINGS`` spacings long across must
    run within ``TANGENT_DEGREES`` of the tangent plane at each of its ends that has
    one (the plane of the points within ``NORMAL_SPACINGS`` spacings of it, where they
    lie on one: not at an edge or a corner of the part, nor on a wall thinner than
    that), and cross the plane within ``OFF_SURFACE_SPACINGS`` spacings of that
    tangent plane. An edge from a flat face lying beside the plane to a wall rising
    from it runs across the corner between them and crosses the plane in the air
    beside the wall, as far from the face as the face is from the plane; an edge along
    a steep surface that crosses the plane does neither. An edge off the surface gives
    way to the point's nearest one across the plane that is on it (within
    ``PARTNER_SPACINGS``): a point of one of two close walls whose nearest point
    across the plane lies on the other wall. Unless both ends have a
    tangent plane steeper than 45 degrees, and always without ``spacing``, a finite
    ``edge_slack`` also applies the older rule: an edge longer than ``EDGE_SLOPE``
    times the two ends' distances to the plane plus ``edge_slack`` is not made (on a
    surface sloped under about 20 degrees it is; a flat face lying at the plane, its
    points lifted across it by noise, makes no long edges).

    Parameters
    ----------
    points : (m, 3) float64
    height : float
    method, column_radius : see ``project_slab``
    edge_slack : float
    spacing : (m,) float64, optional

    Returns
    -------
    projected : (m, 2) float64
        Row i is the projection of ``points[i]``.
    has_edge : (m,) bool
        True where the projection lies on a virtual edge (or the point on the plane);
        ``virtual-edge`` keeps only these, ``vertical`` has none but on-plane points.
    """
    projected, has_edge, _, _ = _project(points, height, method, column_radius, edge_slack, spacing)
    return projected, has_edge


def _project(
    points: NDArray[np.float64],
    height: float,
    method: str,
    column_radius: float,
    edge_slack: float,
    spacing: NDArray[np.float64] | None,
) -> tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_], NDArray[np.bool_]]:
    """``project_points``, and two (m,) bool: True where a point's every edge was off
    the surface (it lies beside the plane near a crossing made by other points); True
    where a point without an edge within ``VERTICAL_SPACINGS`` of the plane (with
    ``spacing`` only) has a tangent plane that meets the plane farther than that many
    spacings away in xy (see ``layer_projection``)."""
    if method not in ("compound", "vertical", "virtual-edge"):
        raise ParameterError(f"unknown projection method {method!r}")
    if len(points) == 0 or method == "vertical":
        on_plane = points[:, 2] == height
        none = np.zeros_like(on_plane)
        return np.ascontiguousarray(points[:, :2]), on_plane, none, none.copy()
    result: tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_], NDArray[np.bool_]] = (
        _compound_kernel(
            np.ascontiguousarray(points, dtype=np.float64),
            float(height),
            float(column_radius),
            float(edge_slack),
            np.zeros(0) if spacing is None else np.ascontiguousarray(spacing, dtype=np.float64),
        )
    )
    return result


# A virtual edge may be at most this many times as long as its ends' distances to the
# plane together (plus a slack): on a surface sloped more than about 20 degrees it is.
EDGE_SLOPE = 3.0
# A virtual edge runs along the surface when it lies within this angle of the tangent
# plane at its ends: a chord of a curved surface leaves it at half the angle it
# subtends, 30 degrees for a chord as long as the radius of curvature.
TANGENT_DEGREES = 30.0
# The tangent plane at a point is fitted to the points within this many local
# spacings of it (about 18 points of a surface sampled at that spacing) ...
NORMAL_SPACINGS = 5.0
# ... and counts when there are at least this many and they spread across it by at
# most this share of their smaller spread along it (a plane, not an edge or a corner).
NORMAL_NEIGHBOURS = 6
FLATNESS = 0.25
# Only an edge more than this many local spacings long across the plane is judged
# against the surface ...
JUDGED_SPACINGS = 2.0
# ... and its intersection with the plane must lie within this many local spacings of
# the tangent plane at each end that has one. An edge from a face lying beside the
# plane to a wall rising from it crosses the plane as far above (or below) the face as
# the plane is: the face's points farther from the plane than VERTICAL_SPACINGS are
# left out of the section, and so are their edges. (A crossing in a gap of a random
# sample lies on the surface although the nearest point may be 2.5 spacings away:
# measured on a sphere, the crossings of its long edges lie within 0.6 spacings of
# their ends' tangent planes, 0.23 at the 99th percentile.)
OFF_SURFACE_SPACINGS = VERTICAL_SPACINGS
# An edge whose ends both lie on surfaces steeper than this is not held to the slope
# rule; on a level one (a flat face lying at the plane, noise lifting its points
# across it) the rule stands.
STEEP_COSINE = math.cos(math.radians(45.0))


@njit(cache=True, nogil=True)
def _compound_kernel(points, height, radius, slack, spacing):  # type: ignore[no-untyped-def]
    """Each point's virtual-edge intersection with the plane, or its own xy (see above)."""
    projected = points[:, :2].copy()
    has_edge = points[:, 2] == height
    off_surface = np.zeros(points.shape[0], dtype=np.bool_)
    level = np.zeros(points.shape[0], dtype=np.bool_)
    upper = np.flatnonzero(points[:, 2] > height)
    lower = np.flatnonzero(points[:, 2] < height)
    if len(upper) == 0 or len(lower) == 0:
        return projected, has_edge, off_surface, level
    judged = spacing.shape[0] == points.shape[0]
    surface = _surface_grid(points, NORMAL_SPACINGS * spacing if judged else spacing)
    # a normal is computed once a point: 0 not yet, 1 known, -1 none (too few points)
    normals = np.zeros((points.shape[0], 3))
    state = np.zeros(points.shape[0], dtype=np.int8)
    rules = (height, slack, math.sin(math.radians(TANGENT_DEGREES)))
    alone = np.ones(points.shape[0], dtype=np.bool_)  # no point across within radius
    for side, opposite in ((upper, lower), (lower, upper)):
        partner = _column_kernel(points[side], points[opposite], radius, height, True)
        for i in range(len(side)):
            if partner[i] < 0:
                continue
            a, b = side[i], opposite[partner[i]]
            alone[a] = False
            verdict = _edge_verdict(points, spacing, surface, normals, state, rules, a, b, False)
            if verdict == OFF_SURFACE:
                grid = (spacing, surface, normals, state, rules)
                b = _partner_on_surface(points, grid, a, b, radius)
                verdict = MADE if b >= 0 else OFF_SURFACE
            if verdict != MADE:
                off_surface[a] = verdict == OFF_SURFACE
                continue
            p, q = points[a], points[b]
            t = (height - p[2]) / (q[2] - p[2])
            projected[a, 0] = p[0] + t * (q[0] - p[0])
            projected[a, 1] = p[1] + t * (q[1] - p[1])
            has_edge[a] = True
    if judged:
        _level_points(points, height, spacing, surface, normals, state, has_edge, level, projected)
        level |= alone & ~has_edge  # (nothing across the plane near it: no crossing)
    return projected, has_edge, off_surface, level


@njit(cache=True, nogil=True)
def _level_points(points, height, spacing, surface, normals, state, has_edge, level, projected):  # type: ignore[no-untyped-def]
    """Each point without an edge within ``VERTICAL_SPACINGS`` local spacings of the
    plane that has a tangent plane is moved in ``projected`` to where that meets the
    plane, nearest in xy (``|dz| |n_z| / |n_xy|`` away), or marked in ``level`` where
    that lies farther than ``LEVEL_SPACINGS`` local spacings (a level surface)."""
    for a in range(points.shape[0]):
        lift = points[a, 2] - height
        if has_edge[a] or abs(lift) > VERTICAL_SPACINGS * spacing[a]:
            continue
        if state[a] == 0:
            state[a] = 1 if _normal(points, surface, a, normals[a]) else -1
        if state[a] < 0:
            continue
        n = normals[a]
        across = n[0] * n[0] + n[1] * n[1]
        if abs(lift * n[2]) > LEVEL_SPACINGS * spacing[a] * math.sqrt(across):
            level[a] = True
            continue
        # along the tangent plane's steepest line down (or up) to the plane
        projected[a, 0] = points[a, 0] + lift * n[2] * n[0] / across
        projected[a, 1] = points[a, 1] + lift * n[2] * n[1] / across


# A point beside the plane without an edge whose tangent plane meets the plane farther
# than this many local spacings away lies on a level surface (see layer_projection).
LEVEL_SPACINGS = 3.0


# The verdicts on a virtual edge (``_edge_verdict``).
MADE, TOO_LONG, OFF_SURFACE = 0, 1, 2
# An edge off the surface is replaced by the nearest (3D) one on it among the points
# across the plane within this many local spacings (up to PARTNER_TRIES of them), held
# to the slope rule even between steep ends: a point of one of two close walls whose
# nearest point across the plane is on the other wall has its own wall below it; a
# point lying at the plane keeps its own xy rather than take an edge running sideways
# along a wall (bunny-scan layer 0: 10 spacings).
PARTNER_SPACINGS = 8.0
PARTNER_TRIES = 12


@njit(cache=True, nogil=True)
def _edge_verdict(points, spacing, surface, normals, state, rules, a, b, sloped):  # type: ignore[no-untyped-def]
    """``MADE``, ``TOO_LONG`` (the slope rule, always applied when ``sloped``) or
    ``OFF_SURFACE`` for the edge a-b."""
    height, slack, sine = rules
    p, q = points[a], points[b]
    dx, dy, dz = q[0] - p[0], q[1] - p[1], q[2] - p[2]
    steep = 0
    off = OFF_SURFACE_SPACINGS * spacing[a] if spacing.shape[0] > 0 else 0.0
    if (
        spacing.shape[0] == points.shape[0]
        and dx * dx + dy * dy > (JUDGED_SPACINGS * spacing[a]) ** 2
    ):
        t = (height - p[2]) / dz
        crossing = (p[0] + t * dx, p[1] + t * dy, height)
        steep = _along_surface(points, surface, normals, state, a, b, sine, crossing, off)
        if steep < 0:
            return OFF_SURFACE  # (an edge across a corner, through the air)
    # (a point this near the plane is its own projection: no edge sideways along a wall)
    if steep < 1 or sloped or abs(p[2] - height) <= off:
        reach = EDGE_SLOPE * (abs(p[2] - height) + abs(q[2] - height)) + slack
        if dx * dx + dy * dy + dz * dz > reach * reach:
            return TOO_LONG
    return MADE


@njit(cache=True, nogil=True)
def _partner_on_surface(points, grid, a, first, radius):  # type: ignore[no-untyped-def]
    """The nearest point across the plane from a, farther than ``first``, within
    ``PARTNER_SPACINGS`` local spacings and ``radius`` in xy, whose edge is made
    (-1 if none among the ``PARTNER_TRIES`` nearest); ``grid`` is ``(spacing,
    surface, normals, state, rules)`` of ``_compound_kernel``."""
    spacing, surface, normals, state, rules = grid
    _, x0, y0, cell, nx, ny, start, items = surface
    height = rules[0]
    p = points[a]
    reach = PARTNER_SPACINGS * spacing[a]
    floor = _distance2(points, a, first)
    i0, j0 = cell_of(p[0] - reach, p[1] - reach, x0, y0, cell, nx, ny)
    i1, j1 = cell_of(p[0] + reach, p[1] + reach, x0, y0, cell, nx, ny)
    found = np.empty(0, dtype=np.int64)
    distances = np.empty(0)
    count = 0
    for i in range(i0, i1 + 1):
        for j in range(j0, j1 + 1):
            c = i * ny + j
            for e in range(start[c], start[c + 1]):
                q = items[e]
                if (points[q, 2] - height) * (p[2] - height) >= 0:
                    continue  # (the same side of the plane, or on it)
                d = _distance2(points, a, q)
                xy = (points[q, 0] - p[0]) ** 2 + (points[q, 1] - p[1]) ** 2
                if d <= floor or d > reach * reach or xy > radius * radius:
                    continue
                if count == found.shape[0]:
                    found = np.concatenate((found, np.empty(max(8, count), dtype=np.int64)))
                    distances = np.concatenate((distances, np.empty(max(8, count))))
                found[count] = q
                distances[count] = d
                count += 1
    order = np.argsort(distances[:count], kind="mergesort")
    for k in range(min(count, PARTNER_TRIES)):
        b = found[order[k]]
        if _edge_verdict(points, spacing, surface, normals, state, rules, a, b, True) == MADE:
            return b
    return -1


@njit(cache=True, nogil=True)
def _distance2(points, a, b):  # type: ignore[no-untyped-def]
    return (
        (points[b, 0] - points[a, 0]) ** 2
        + (points[b, 1] - points[a, 1]) ** 2
        + (points[b, 2] - points[a, 2]) ** 2
    )


@njit(cache=True, nogil=True)
def _along_surface(points, surface, normals, state, a, b, sine, crossing, off):  # type: ignore[no-untyped-def]
    """-1 when the edge a-b leaves the tangent plane at one of its ends by more than
    the angle of ``sine``, or its ``crossing`` (x, y, z) lies farther than ``off``
    from that plane; 1 when it lies in both and both are steeper than
    ``STEEP_COSINE``; else 0 (an end without a tangent plane, or a level one)."""
    length = math.sqrt(
        (points[b, 0] - points[a, 0]) ** 2
        + (points[b, 1] - points[a, 1]) ** 2
        + (points[b, 2] - points[a, 2]) ** 2
    )
    steep = 0
    for end in (a, b):
        if state[end] == 0:
            state[end] = 1 if _normal(points, surface, end, normals[end]) else -1
        if state[end] < 0:
            continue
        across = 0.0
        lift = 0.0
        for k in range(3):
            across += normals[end, k] * (points[b, k] - points[a, k])
            lift += normals[end, k] * (crossing[k] - points[end, k])
        if abs(across) > sine * length or abs(lift) > off:
            return -1
        steep += abs(normals[end, 2]) < STEEP_COSINE
    return 1 if steep == 2 else 0


@njit(cache=True, nogil=True)
def _surface_grid(points, radii):  # type: ignore[no-untyped-def]
    """The points bucketed in xy for ``_normal``: ``(radii, x0, y0, cell, nx, ny, start,
    items)``, cells of the median radius (one cell for no radii)."""
    x0 = points[:, 0].min()
    y0 = points[:, 1].min()
    if radii.shape[0] == 0:
        cell, nx, ny = 1.0, 1, 1
    else:
        cell, nx, ny = grid_shape(
            x0, y0, points[:, 0].max(), points[:, 1].max(), np.median(radii), points.shape[0]
        )
    start, items = bucket_points(points, x0, y0, cell, nx, ny)
    return radii, x0, y0, cell, nx, ny, start, items


@njit(cache=True, nogil=True)
def _normal(points, grid, k, out):  # type: ignore[no-untyped-def]
    """Write the surface normal at point k into ``out`` (3,): the direction of least
    spread of the points within its radius; False where they are fewer than
    ``NORMAL_NEIGHBOURS`` or lie on no plane."""
    radii, x0, y0, cell, nx, ny, start, items = grid
    r = radii[k]
    px, py, pz = points[k, 0], points[k, 1], points[k, 2]
    i0, j0 = cell_of(px - r, py - r, x0, y0, cell, nx, ny)
    i1, j1 = cell_of(px + r, py + r, x0, y0, cell, nx, ny)
    count = 0
    sx = sy = sz = sxx = syy = szz = sxy = sxz = syz = 0.0
    for i in range(i0, i1 + 1):
        for j in range(j0, j1 + 1):
            c = i * ny + j
            for e in range(start[c], start[c + 1]):
                q = items[e]
                d0, d1, d2 = points[q, 0] - px, points[q, 1] - py, points[q, 2] - pz
                if d0 * d0 + d1 * d1 + d2 * d2 > r * r:
                    continue
                count += 1
                sx += d0
                sy += d1
                sz += d2
                sxx += d0 * d0
                syy += d1 * d1
                szz += d2 * d2
                sxy += d0 * d1
                sxz += d0 * d2
                syz += d1 * d2
    if count < NORMAL_NEIGHBOURS:
        return False
    m = (
        sxx - sx * sx / count,
        syy - sy * sy / count,
        szz - sz * sz / count,
        sxy - sx * sy / count,
        sxz - sx * sz / count,
        syz - sy * sz / count,
    )
    least, middle = _two_least_eigenvalues(m)
    if not least <= FLATNESS * FLATNESS * middle:
        return False  # an edge or a corner of the part, a thin wall's rim: no plane
    return _eigenvector(m, least, out)


@njit(cache=True, nogil=True)
def _two_least_eigenvalues(m):  # type: ignore[no-untyped-def]
    """The two smallest eigenvalues of the symmetric 3 x 3 matrix ``m = (xx, yy, zz,
    xy, xz, yz)``, in closed form (the trigonometric solution of its characteristic
    cubic: ``np.linalg.eigh`` cost 5 us a call, most of a band's projection)."""
    xx, yy, zz, xy, xz, yz = m
    off = xy * xy + xz * xz + yz * yz
    q = (xx + yy + zz) / 3.0
    if off == 0.0:
        low, mid, high = min(xx, yy, zz), 0.0, max(xx, yy, zz)
        mid = xx + yy + zz - low - high
        return low, mid
    p = math.sqrt(((xx - q) ** 2 + (yy - q) ** 2 + (zz - q) ** 2 + 2 * off) / 6.0)
    a, b, c = (xx - q) / p, (yy - q) / p, (zz - q) / p
    d, e, f = xy / p, xz / p, yz / p
    half = 0.5 * (a * (b * c - f * f) - d * (d * c - f * e) + e * (d * f - b * e))
    phi = math.acos(min(max(half, -1.0), 1.0)) / 3.0
    largest = q + 2 * p * math.cos(phi)
    least = q + 2 * p * math.cos(phi + 2 * math.pi / 3)
    return least, 3 * q - largest - least


@njit(cache=True, nogil=True)
def _eigenvector(m, value, out):  # type: ignore[no-untyped-def]
    """Write the unit eigenvector of ``m = (xx, yy, zz, xy, xz, yz)`` for its simple
    eigenvalue ``value`` into ``out`` (3,): the longest cross product of two rows of
    ``m - value I`` (False if all vanish)."""
    xx, yy, zz, xy, xz, yz = m
    r0 = (xx - value, xy, xz)
    r1 = (xy, yy - value, yz)
    r2 = (xz, yz, zz - value)
    best = 0.0
    for u, v in ((r0, r1), (r0, r2), (r1, r2)):
        cx = u[1] * v[2] - u[2] * v[1]
        cy = u[2] * v[0] - u[0] * v[2]
        cz = u[0] * v[1] - u[1] * v[0]
        norm = math.sqrt(cx * cx + cy * cy + cz * cz)
        if norm > best:
            best = norm
            out[0], out[1], out[2] = cx / norm, cy / norm, cz / norm
    return best > 0.0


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
