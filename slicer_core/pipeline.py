"""Compose the slicing stages: layers, projection, classes, contours, topology, accuracy."""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
import shapely
from numpy.typing import NDArray

from slicer_core.accuracy import contour_segments, distances_to_segments
from slicer_core.auto import cluster_radius, resolve_parameters
from slicer_core.classify import classify_points
from slicer_core.contour import TracedRing, trace_contour, trace_hole
from slicer_core.errors import ParameterError, PointCloudError
from slicer_core.layers import height_order, plan_heights, rotation_to_z, slab_bounds
from slicer_core.parameters import ResolvedParameters, SliceParameters
from slicer_core.projection import group_max, merge_groups, project_points
from slicer_core.result import Contour, Layer, LayerError, SliceMetrics, SliceResult
from slicer_core.spacing import point_spacing, spacing_profile
from slicer_core.topology import (
    nest_rings,
    points_in_ring,
    ring_edges,
    ring_perimeter,
    signed_area,
)

Progress = Callable[[int, int], None]

# Layers are sliced on at most this many threads (see slice_layers).
MAX_THREADS = 4

# Projected points closer than about this many spacings count as repeated (Step 5).
MERGE_SPACINGS = 0.25
# A hole whose class points lie deeper than this (median, in spacings) inside its ring
# is a filled patch, not a wall.
PATCH_DEPTH_SPACINGS = 2.0
# A class of local radii that makes no ring is split with radii this much smaller,
# at most this many times.
SPLIT_FACTOR = 0.6
SPLIT_DEPTH = 2
# A closed ring that leaves more than this share of its class deeper inside than this
# many spacings encloses a second, close wall: the inner points are traced apart.
INNER_WALL_SPACINGS = 2.0
INNER_WALL_SHARE = 0.1
# ... and a ring traced from those inner points counts if its class holds this share
# of them and lines its ring (median depth at most one spacing: a wall, not a patch).
INNER_WALL_HOLD = 0.5
INNER_WALL_EDGE_SHARE = 0.5  # ... and crosses the plane (virtual edges), unlike a floor
INNER_WALL_AREA = 0.05  # ... and encloses this share of the outer ring's area
# The walk around a hole looks at this many times K neighbours (the inner wall's points
# bunch, and its K nearest may all lie behind the walk).
HOLE_NEIGHBORS = 4
# ... and its ring counts if the points lining it are at least this dense (per length)
# relative to the outer ring's (measured: 0.84 to 1.09 on thin pipes, 0.40 for a ring
# strung between stray points inside a hoof of the noisy horse).
HOLE_DENSITY = 0.6
# A closed ring thinner on average than this (in spacings) is a sliver, not a section.
SLIVER_SPACINGS = 1.0
# ... and one with fewer virtual-edge points than this share bounds no section.
PATCH_EDGE_SHARE = 0.1
_PATCH = "a filled patch (a surface lying in the slab), not a section of a wall"


def slice_point_cloud(
    points: NDArray[np.float64],
    parameters: SliceParameters,
    *,
    progress: Progress | None = None,
) -> SliceResult:
    """Slice a cloud into layers of contours.

    Parameters
    ----------
    points : (n, 3) float64
        The cloud; rows must be finite.
    parameters : SliceParameters
        What to do; ``None`` fields are resolved automatically and reported.
    progress : callable(layers_done, layers_total), optional
        Called once before the first layer (with 0) and after every layer. An
        exception it raises (a cancel, say) stops the slice and propagates.

    Returns
    -------
    SliceResult
        Layers in increasing height; contour points in the plane of the build
        direction (for the default +z, the input's x and y).

    Raises
    ------
    PointCloudError
        Fewer than two distinct points, a wrong shape, or non-finite values.
    ParameterError
        A plan beyond ``parameters.max_layers``.
    """
    plan = plan_slice(points, parameters)
    if progress is not None:
        progress(0, plan.layers)
    layers = slice_layers(
        plan, 0, plan.layers, progress=None if progress is None else _counting(progress, plan)
    )
    return assemble(plan.resolved, layers)


@dataclass(frozen=True)
class SlicePlan:
    """What every layer of a slice needs, computed once (see :func:`plan_slice`).

    Attributes
    ----------
    cloud : (n, 3) float64
        The points rotated so the build direction is +z, sorted by z.
    local : (n,) float64 or None
        Each point's local spacing (automatic r only).
    heights : (L,) float64
    starts, stops : (L,) intp
        Slab ``i`` is ``cloud[starts[i]:stops[i]]``.
    resolved : ResolvedParameters
    """

    cloud: NDArray[np.float64]
    local: NDArray[np.float64] | None
    heights: NDArray[np.float64]
    starts: NDArray[np.intp]
    stops: NDArray[np.intp]
    resolved: ResolvedParameters

    @property
    def layers(self) -> int:
        """Number of layers of the plan."""
        return len(self.heights)


def plan_slice(points: NDArray[np.float64], parameters: SliceParameters) -> SlicePlan:
    """Validate, rotate, sort by height, plan the layers and resolve the parameters.

    Raises as :func:`slice_point_cloud` does. Slicing the plan's layers in any ranges
    (:func:`slice_layers`) and assembling them gives exactly ``slice_point_cloud``.
    """
    cloud = _validated(points)
    rotation = rotation_to_z(parameters.build_direction)
    if not np.array_equal(rotation, np.eye(3)):
        cloud = cloud @ rotation.T
    order = height_order(cloud[:, 2])
    cloud = np.take(cloud, order, axis=0)  # (3x faster than cloud[order] for rows)
    z = cloud[:, 2]
    heights, thickness = plan_heights(
        float(z[0]),
        float(z[-1]),
        layers=parameters.layers,
        layer_thickness=parameters.layer_thickness,
        max_layers=parameters.max_layers,
    )
    # Automatic r follows the local density (see classify_points).
    local: NDArray[np.float64] | None
    if parameters.cluster_distance is None:
        spacing, local = spacing_profile(cloud)
    else:
        spacing, local = point_spacing(cloud), None
    resolved = resolve_parameters(parameters, point_spacing=spacing, layer_thickness=thickness)
    starts, stops = slab_bounds(z, heights, thickness / 2)
    return SlicePlan(cloud, local, heights, starts, stops, resolved)


def slice_layers(
    plan: SlicePlan,
    first: int,
    stop: int,
    *,
    progress: Callable[[int], None] | None = None,
    threads: int | None = None,
) -> list[Layer]:
    """Layers ``first .. stop - 1`` of a plan; ``progress(index)`` after each one, in order.

    Layers are independent and their heavy steps release the GIL, so they are sliced
    on ``threads`` threads (default: the CPU count, at most ``MAX_THREADS``); the
    result does not depend on the number. An exception from ``progress`` stops the
    slice (layers not started are dropped) and propagates.
    """
    count = max(1, min(threads or os.cpu_count() or 1, MAX_THREADS, stop - first))
    pool = ThreadPoolExecutor(count, thread_name_prefix="slicer-layer") if count > 1 else None
    try:
        if pool is None:
            sliced = (_plan_layer(plan, index) for index in range(first, stop))
        else:
            futures = [pool.submit(_plan_layer, plan, index) for index in range(first, stop)]
            sliced = (future.result() for future in futures)
        layers = []
        for index, layer in zip(range(first, stop), sliced, strict=True):
            layers.append(layer)
            if progress is not None:
                progress(index)
        return layers
    finally:
        if pool is not None:  # after an exception: drop the layers not started
            pool.shutdown(cancel_futures=True)


def _plan_layer(plan: SlicePlan, index: int) -> Layer:
    begin, end = int(plan.starts[index]), int(plan.stops[index])
    # np.asarray: the plan's arrays may be memory-mapped (a split job's saved plan).
    slab = np.asarray(plan.cloud[begin:end])
    local = None if plan.local is None else np.asarray(plan.local[begin:end])
    return _slice_layer(index, float(plan.heights[index]), slab, local, plan.resolved)


def assemble(parameters: ResolvedParameters, layers: Sequence[Layer]) -> SliceResult:
    """The result of a plan's layers (any order), as :func:`slice_point_cloud` gives it."""
    ordered = sorted(layers, key=lambda layer: layer.index)
    return SliceResult(parameters=parameters, layers=tuple(ordered), metrics=_metrics(ordered))


def _counting(progress: Progress, plan: SlicePlan) -> Callable[[int], None]:
    return lambda index: progress(index + 1, plan.layers)


def _validated(points: NDArray[np.float64]) -> NDArray[np.float64]:
    array = np.asarray(points, dtype=np.float64)
    if array.ndim != 2 or array.shape[1] != 3:
        raise PointCloudError(f"points must have shape (n, 3), got {array.shape}")
    if not np.isfinite(array).all():
        raise PointCloudError("points contain NaN or infinite values")
    if len(array) < 2:
        raise PointCloudError(f"slicing needs at least two points, got {len(array)}")
    return array


def _slice_layer(
    index: int,
    height: float,
    slab: NDArray[np.float64],
    local: NDArray[np.float64] | None,
    params: ResolvedParameters,
) -> Layer:
    projected, on_edge, spacing = _projected_points(slab, height, local, params)
    rings: list[NDArray[np.float64]] = []
    members_of: list[NDArray[np.intp]] = []
    open_contours: list[Contour] = []
    if len(projected):
        radii = None if spacing is None else cluster_radius(spacing, params.layer_thickness)
        labels = classify_points(projected, cluster_distance=params.cluster_distance, radii=radii)
        order = np.argsort(labels, kind="stable")
        for group in np.split(order, np.flatnonzero(np.diff(labels[order])) + 1):
            for members, traced in _trace_class(
                projected, group, radii, on_edge, params, SPLIT_DEPTH
            ):
                if traced.closed:
                    rings.append(traced.points)
                    members_of.append(members)
                else:
                    open_contours.append(
                        Contour(
                            _frozen(traced.points), False, False, 0.0, len(members), traced.reason
                        )
                    )
    oriented, holes = nest_rings(rings)
    # A class with (almost) no virtual edge is a surface lying in the slab that does
    # not cross the plane: no section. A filled patch nested in a ring bounds no hole.
    # Such rings are reported open, and the rest nested again.
    drop = set()
    for i, (ring, hole) in enumerate(zip(oriented, holes, strict=True)):
        members = members_of[i]
        crossing = params.method == "vertical" or on_edge[members].mean() >= PATCH_EDGE_SHARE
        if not crossing or (hole and _is_patch(projected[members], ring, params.point_spacing)):
            drop.add(i)
            open_contours.append(Contour(_frozen(ring), False, False, 0.0, len(members), _PATCH))
    if drop:
        keep = [i for i in range(len(rings)) if i not in drop]
        rings = [rings[i] for i in keep]
        members_of = [members_of[i] for i in keep]
        oriented, holes = nest_rings(rings)
    contours = [
        Contour(_frozen(ring), True, hole, signed_area(ring), len(members))
        for ring, hole, members in zip(oriented, holes, members_of, strict=True)
    ]
    contours.extend(open_contours)
    return Layer(index, height, len(slab), tuple(contours), _layer_error(slab, contours))


def _trace_class(
    projected: NDArray[np.float64],
    members: NDArray[np.intp],
    radii: NDArray[np.float64] | None,
    on_edge: NDArray[np.bool_],
    params: ResolvedParameters,
    depth: int,
) -> list[tuple[NDArray[np.intp], TracedRing]]:
    """Trace one class; with local radii, look again at classes that hide a second curve.

    Local radii hold a sparse curve together, but where two sections pass close by
    they can join them into one class. Two cases are looked at again, down to
    ``depth`` times:

    - the class makes no ring (two curves side by side): it is classified again with
      radii ``SPLIT_FACTOR`` times smaller and each part traced;
    - the ring leaves a share of its class deep inside (a second wall close inside,
      as in a thin-walled tube): those inner points are classified and traced on
      their own; the ring is kept, and an inner ring that holds most of them is
      added (nesting makes it a hole).
    """
    # A class without a single virtual edge lies in the slab without crossing the plane
    # (a flat base on the build plate, say): whatever ring it makes is reported as a
    # patch, so its walk is not retried with more neighbours (a walk through a filled
    # patch backs out of nearly every point, and a wider one does it again).
    patch = params.method != "vertical" and not on_edge[members].any()
    traced = trace_contour(
        projected[members],
        neighbors=params.neighbors,
        max_step=params.cluster_distance,
        stop_distance=params.stop_distance,
        min_width=SLIVER_SPACINGS * params.point_spacing,
        attempts=1 if patch else None,
    )
    if radii is None or depth == 0 or len(members) < 6:
        return [(members, traced)]
    if traced.closed:
        ring = traced.points
        d = distances_to_segments(projected[members], *ring_edges(ring))
        inside = points_in_ring(projected[members], ring)
        inner = members[inside & (d > INNER_WALL_SPACINGS * params.point_spacing)]
        if len(inner) <= INNER_WALL_SHARE * len(members):
            return [(members, traced)]
        walls = [
            (part, ring)
            for part, ring in _trace_subclasses(projected, inner, radii, on_edge, params, depth)
            if ring.closed
            and len(part) >= INNER_WALL_HOLD * len(inner)
            and on_edge[part].mean() >= INNER_WALL_EDGE_SHARE
            and abs(signed_area(ring.points)) >= INNER_WALL_AREA * abs(signed_area(traced.points))
            and _median_depth(projected[part], ring.points) <= params.point_spacing
        ]
        if not walls:
            hole = _hole_wall(projected, members, traced.points, d, on_edge, inner, params)
            walls = [] if hole is None else [hole]
        # Only a coherent inner wall counts: scattered bits inside are left as they were.
        return [(members, traced), *walls] if walls else [(members, traced)]
    smaller = radii.copy()
    smaller[members] *= SPLIT_FACTOR
    parts = _trace_subclasses(projected, members, smaller, on_edge, params, depth)
    return parts if len(parts) > 1 else [(members, traced)]


def _hole_wall(
    projected: NDArray[np.float64],
    members: NDArray[np.intp],
    ring: NDArray[np.float64],
    depth: NDArray[np.float64],
    on_edge: NDArray[np.bool_],
    inner: NDArray[np.intp],
    params: ResolvedParameters,
) -> tuple[NDArray[np.intp], TracedRing] | None:
    """An inner wall too close to the outer one to be a class of its own, as a hole.

    Walls a few spacings apart share one class, and the outer ring dips onto the inner
    wall where the outer one has a gap, which breaks the inner points into arcs. So
    the class (without the outer ring's vertices) is walked once more around the
    empty middle (see ``trace_hole``), from the first point met going west from the
    inner points' centre, if no class point lies within r of it. The ring counts
    if it lies inside the outer ring, on average a few spacings from it (a second
    wall, not the first one seen from inside), encloses a share of its area, and its
    points (the class points nearer to it than to the outer ring) cross the plane and
    line it about as densely as the outer ring's points line that one.

    Parameters
    ----------
    projected : (k, 2) float64
    members : (m,) intp, the class
    ring : (L, 2) float64, the class's outer ring
    depth : (m,) float64, each member's distance to ``ring``
    on_edge : (k,) bool
    inner : (j,) intp, the members inside ``ring``, deeper than a wall's thickness
    params : ResolvedParameters
    """
    points = projected[members]
    on_ring = np.isin(_rows(points), _rows(ring))
    keep = np.flatnonzero(~on_ring)
    # The seed: the first point met going west from the inner points' centre (the
    # middle of the hole when the inner points line it), within a band of r.
    cx, cy = projected[inner].mean(axis=0)
    if float(np.hypot(points[:, 0] - cx, points[:, 1] - cy).min()) < params.cluster_distance:
        return None  # the inner points fill the middle: no hole to walk around
    rest = points[keep]
    west = np.flatnonzero(
        (rest[:, 0] < cx) & (np.abs(rest[:, 1] - cy) <= params.cluster_distance / 2)
    )
    if len(keep) < 3 or len(west) == 0:
        return None
    seed = west[np.argmax(rest[west, 0])]
    far = 0.49 * float(np.ptp(projected[inner], axis=0).max())
    hole = trace_hole(
        rest,
        int(seed),
        neighbors=params.neighbors * HOLE_NEIGHBORS,
        max_step=params.cluster_distance,
        stop_distance=params.stop_distance,
        far=far,
    )
    if not hole.closed:
        return None
    spacing = params.point_spacing
    gap = distances_to_segments(hole.points, *ring_edges(ring))
    if float(np.median(gap)) < INNER_WALL_SPACINGS * spacing:
        return None  # the same wall seen from inside
    if abs(signed_area(hole.points)) < INNER_WALL_AREA * abs(signed_area(ring)):
        return None
    if not shapely.Polygon(ring).contains(shapely.Polygon(hole.points)):
        return None
    nearer = members[distances_to_segments(points, *ring_edges(hole.points)) < depth]
    if len(nearer) == 0 or on_edge[nearer].mean() < INNER_WALL_EDGE_SHARE:
        return None
    # A wall is sampled about as densely as the one around it; a ring strung between
    # stray points inside a sparse section is not.
    density = len(nearer) / ring_perimeter(hole.points)
    if density < HOLE_DENSITY * (len(members) - len(nearer)) / ring_perimeter(ring):
        return None
    return nearer, hole


def _rows(points: NDArray[np.float64]) -> NDArray[np.void]:
    """Each row of ``(n, 2)`` float64 as one opaque value (for exact row matching)."""
    contiguous = np.ascontiguousarray(points, dtype=np.float64)
    return contiguous.view(np.dtype((np.void, 16))).ravel()


def _trace_subclasses(
    projected: NDArray[np.float64],
    members: NDArray[np.intp],
    radii: NDArray[np.float64],
    on_edge: NDArray[np.bool_],
    params: ResolvedParameters,
    depth: int,
) -> list[tuple[NDArray[np.intp], TracedRing]]:
    labels = classify_points(
        projected[members], cluster_distance=params.cluster_distance, radii=radii[members]
    )
    order = np.argsort(labels, kind="stable")
    parts = []
    for part in np.split(order, np.flatnonzero(np.diff(labels[order])) + 1):
        parts.extend(_trace_class(projected, members[part], radii, on_edge, params, depth - 1))
    return parts


def _projected_points(
    slab: NDArray[np.float64],
    height: float,
    local: NDArray[np.float64] | None,
    params: ResolvedParameters,
) -> tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.float64] | None]:
    """The slab's projected points, near-coincident ones merged (Step 5).

    Returns
    -------
    projected : (k, 2) float64
    on_edge : (k,) bool
        True where a merged point came from at least one virtual edge.
    spacing : (k,) float64 or None
        The largest local spacing of each merged point's sources (None without
        ``local``).
    """
    projected, has_edge = project_points(
        slab, height, method=params.method, column_radius=params.column_radius
    )
    if params.method == "virtual-edge":
        keep = has_edge
        projected, has_edge = projected[keep], has_edge[keep]
        local = None if local is None else local[keep]
    merged, group = merge_groups(projected, MERGE_SPACINGS * params.point_spacing)
    on_edge = np.bincount(group, weights=has_edge, minlength=len(merged)) > 0
    if local is None:
        return merged, on_edge, None
    return merged, on_edge, group_max(group, local, len(merged))


def _is_patch(members: NDArray[np.float64], ring: NDArray[np.float64], spacing: float) -> bool:
    """True when a class fills its ring instead of lining it (median depth > a few s)."""
    return _median_depth(members, ring) > PATCH_DEPTH_SPACINGS * spacing


def _median_depth(members: NDArray[np.float64], ring: NDArray[np.float64]) -> float:
    """Median distance from a class's points ``(m, 2)`` to its ring ``(L, 2)``."""
    d = distances_to_segments(members, *ring_edges(ring))
    return float(np.median(d))


def _layer_error(slab: NDArray[np.float64], contours: list[Contour]) -> LayerError:
    if len(slab) == 0:
        return LayerError(0.0, 0.0)
    starts, ends = contour_segments([c.points for c in contours], [c.closed for c in contours])
    if len(starts) == 0:
        return LayerError(None, None)
    d = distances_to_segments(np.ascontiguousarray(slab[:, :2]), starts, ends)
    total = float(d.sum())
    return LayerError(total / len(slab), total)


def _metrics(layers: list[Layer]) -> SliceMetrics:
    scored = [layer for layer in layers if layer.error.sum is not None]
    cumulative = float(sum(layer.error.sum or 0.0 for layer in scored))
    points = sum(layer.points for layer in scored)
    return SliceMetrics(
        layers=len(layers),
        contours=sum(len(layer.contours) for layer in layers),
        cumulative_error=cumulative,
        mean_error=cumulative / points if points else 0.0,
        unscored_layers=len(layers) - len(scored),
    )


def _frozen(array: NDArray[np.float64]) -> NDArray[np.float64]:
    array = np.ascontiguousarray(array, dtype=np.float64)
    array.flags.writeable = False
    return array


__all__ = [
    "ParameterError",
    "Progress",
    "SlicePlan",
    "assemble",
    "plan_slice",
    "slice_layers",
    "slice_point_cloud",
]
