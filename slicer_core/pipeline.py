"""Compose the slicing stages: layers, projection, classes, contours, topology, accuracy."""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from slicer_core._knn_kernel import knn_distances
from slicer_core.accuracy import layer_error, slice_metrics
from slicer_core.auto import SPARSE_QUANTILE, resolve_parameters
from slicer_core.bands import (
    NEIGHBORS,
    SAMPLE,
    WINDOW_ROWS,
    Rows,
    SpacingScale,
    sample_rows,
    sorted_bounds,
    spacing_scale,
    windowed_knn,
    windows,
)
from slicer_core.errors import ParameterError, PointCloudError, SlicerError
from slicer_core.forked import fork_available, forked_map, usable_cpus
from slicer_core.layers import height_order, plan_heights, slab_bounds, slab_faces
from slicer_core.parameters import ResolvedParameters, SliceParameters
from slicer_core.placement import place
from slicer_core.projection import layer_projection
from slicer_core.quality import result_warnings
from slicer_core.result import Layer, SliceResult
from slicer_core.sections import flat_outlines, layer_sections, one_sheet, sheet_stride
from slicer_core.spacing import DEFAULT_SAMPLE, point_spacing, spacing_profile

Progress = Callable[[int, int], None]

# Layers are sliced on at most this many threads (see slice_layers).
MAX_THREADS = 4


def slice_point_cloud(
    points: NDArray[np.float64],
    parameters: SliceParameters,
    *,
    progress: Progress | None = None,
    processes: int | None = None,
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
    processes : int, optional
        Slice the layers on this many forked processes (see :func:`slice_layers`).

    Returns
    -------
    SliceResult
        Layers in increasing height; contour points in the plane of the build
        direction (for the default +z, the input's x and y), in millimetres; heights
        from the bed by default (``parameters.z_origin``).

    Raises
    ------
    PointCloudError
        Fewer than two distinct points, a wrong shape, or non-finite values.
    ParameterError
        A plan beyond ``parameters.max_layers``.
    """
    with kernels_loading(processes):
        plan = plan_slice(points, parameters)
    if progress is not None:
        progress(0, plan.layers)
    layers = slice_layers(
        plan,
        0,
        plan.layers,
        progress=None if progress is None else _counting(progress, plan),
        processes=processes,
    )
    return assemble(plan.resolved, layers)


@contextmanager
def kernels_loading(processes: int | None) -> Iterator[None]:
    """With layers to be sliced on forked processes, load the kernels a slice calls on a
    second thread while the block runs (the plan: mostly sorting and a neighbour search
    that release the GIL), and wait for it at the end, before any fork.

    The workers then inherit the kernels: each loaded the ones the first layer does
    not reach (crust's, ...) on its own, about 0.3 s of CPU each on a 1M-point slice.
    """
    if processes is None or processes < 2 or not fork_available():
        yield
        return
    from slicer_core.kernels import load_cloud_kernels

    with ThreadPoolExecutor(1, thread_name_prefix="slicer-kernels") as pool:
        loading = pool.submit(load_cloud_kernels)
        yield
        loading.result()


@dataclass(frozen=True)
class SlicePlan:
    """What every layer of a slice needs, computed once (see :func:`plan_slice`).

    Attributes
    ----------
    cloud : (n, 3) float64 or Rows
        The points placed (millimetres, build direction +z, on the bed unless
        ``z_origin="source"``; see ``slicer_core.placement``), sorted by z: an array,
        or rows read window by window (:func:`plan_rows`).
    local : (n,) float64 or None
        Each point's local spacing (automatic r with an array cloud only).
    heights : (L,) float64
    starts, stops : (L,) intp
        Slab ``i`` (its correlated points) is ``cloud[starts[i]:stops[i]]``.
    band_starts, band_stops : (L,) intp
        The points section ``i`` is taken from, ``cloud[band_starts[i]:band_stops[i]]``:
        the slab, widened to ``resolved.section_band`` where the layers are thin.
    resolved : ResolvedParameters
    profile : SpacingScale or None
        With a `Rows` cloud and automatic r: turns the neighbour distances of a
        window's points into their local spacing (``local`` is then None).
    sheet : bool
        The cloud is one sheet over the layer plane (``sections.one_sheet``, decided
        once for the whole cloud): every layer's curves are open surfaces.
    """

    cloud: NDArray[np.float64] | Rows
    local: NDArray[np.float64] | None
    heights: NDArray[np.float64]
    starts: NDArray[np.intp]
    stops: NDArray[np.intp]
    band_starts: NDArray[np.intp]
    band_stops: NDArray[np.intp]
    resolved: ResolvedParameters
    profile: SpacingScale | None = None
    sheet: bool = False

    @property
    def layers(self) -> int:
        """Number of layers of the plan."""
        return len(self.heights)


def plan_slice(
    points: NDArray[np.float64], parameters: SliceParameters, *, sample: int = SAMPLE
) -> SlicePlan:
    """Validate, place (units, scale, rotation, bed), sort by height, plan the layers and
    resolve the parameters.

    ``sample``: the spacing rules read at most this many points' neighbours (see
    :func:`plan_rows`). Raises as :func:`slice_point_cloud` does. Slicing the plan's
    layers in any ranges (:func:`slice_layers`) and assembling them gives exactly
    ``slice_point_cloud``.
    """
    cloud, z_offset = placed_and_sorted(points, parameters)
    return _plan_sorted(cloud, parameters, z_offset, sample)


def placed_and_sorted(
    points: NDArray[np.float64], parameters: SliceParameters
) -> tuple[NDArray[np.float64], float]:
    """The cloud validated, placed (see ``slicer_core.placement``) and sorted by height
    ``(n, 3)``, and what the placement added to the heights (for :func:`plan_rows`).

    Raises as :func:`slice_point_cloud` does.
    """
    placement, cloud = place(
        _validated(points),
        units=parameters.units,
        scale=parameters.scale,
        z_origin=parameters.z_origin,
        build_direction=parameters.build_direction,
    )
    order = height_order(cloud[:, 2])
    cloud = np.take(cloud, order, axis=0)  # (3x faster than cloud[order] for rows)
    return cloud, float(placement.offset[2])


def _plan_sorted(
    cloud: NDArray[np.float64], parameters: SliceParameters, z_offset: float, sample: int
) -> SlicePlan:
    """The plan of a placed cloud ``(n, 3)`` sorted by z."""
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
        spacing, local, sparse = _local_spacing(cloud, sample)
    else:
        spacing, local, sparse = point_spacing(cloud), None, None
    resolved = resolve_parameters(
        parameters,
        point_spacing=spacing,
        layer_thickness=thickness,
        sparse_spacing=sparse,
        z_offset=z_offset,
    )
    starts, stops = slab_bounds(z, heights, thickness / 2)
    band_starts, band_stops = starts, stops
    if resolved.section_band > thickness:
        band_starts, band_stops = slab_bounds(z, heights, resolved.section_band / 2)
    stride = sheet_stride(len(cloud))
    sheet = one_sheet(cloud[::stride], resolved.point_spacing, stride)
    return SlicePlan(
        cloud, local, heights, starts, stops, band_starts, band_stops, resolved, sheet=sheet
    )


def _local_spacing(
    cloud: NDArray[np.float64], sample: int
) -> tuple[float, NDArray[np.float64], float]:
    """The spacing, each point's local spacing and the sparse spacing of a sorted cloud.

    Up to ``sample`` points: ``spacing_profile`` over every point. A bigger cloud
    reads the cloud-wide figures off the spread sample of ``bands.sample_rows`` (as
    :func:`plan_rows` does, so both give the same plan).
    """
    if len(cloud) > sample:
        distances = knn_distances(cloud, NEIGHBORS)
        profile = spacing_scale(distances[sample_rows(len(cloud), sample)])
        if profile is not None:
            return profile.spacing, profile.local(distances[:, -1]), profile.sparse
    spacing, local = spacing_profile(cloud)
    return spacing, local, float(np.quantile(local, SPARSE_QUANTILE))


def plan_rows(
    rows: Rows, parameters: SliceParameters, *, z_offset: float, sample: int = SAMPLE
) -> SlicePlan:
    """The plan of placed rows sorted by z, read window by window (bounded memory).

    The same plan as :func:`plan_slice` gives for those points, but for its cloud: the
    rows themselves (each window's points and local spacing are read when it is
    sliced, see :func:`slice_layers`). A cloud mostly of repeated points is
    deduplicated in memory (its sample says nothing of the spacing).

    Parameters
    ----------
    rows : Rows
        Placed as ``parameters`` asks (``slicer_core.placement``), sorted by z.
    parameters : SliceParameters
    z_offset : float
        What the placement added to the heights.
    sample : int
        The cloud-wide spacing figures are read off the neighbours of at most this
        many points (``bands.sample_rows``), so the plan never holds the whole cloud.

    Raises
    ------
    PointCloudError
        Fewer than two points.
    ParameterError
        A plan beyond ``parameters.max_layers``.
    """
    resolution = resolve_rows(rows, parameters, z_offset=z_offset, sample=sample)
    if resolution is None:
        return _plan_sorted(rows.rows(0, len(rows)), parameters, z_offset, sample)
    return resolution.plan(rows, lambda faces: sorted_bounds(rows, *faces))


@dataclass(frozen=True)
class RowsResolution:
    """What :func:`plan_rows` finds before it bounds the slabs (see :func:`resolve_rows`).

    Attributes
    ----------
    heights : (L,) float64
    thickness : float
    scale : float
        The largest magnitude of the lowest and highest height.
    resolved : ResolvedParameters
    profile : SpacingScale or None
        With automatic r (see `SlicePlan`).
    sheet : bool
        See `SlicePlan`.
    """

    heights: NDArray[np.float64]
    thickness: float
    scale: float
    resolved: ResolvedParameters
    profile: SpacingScale | None
    sheet: bool = False

    @property
    def banded(self) -> bool:
        """Whether the sections are taken from bands wider than the slabs."""
        return self.resolved.section_band > self.thickness

    def slab_faces(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The lower and upper faces ``(L,)`` of the slabs (``layers.slab_faces``)."""
        return slab_faces(self.heights, self.thickness / 2, self.scale)

    def band_faces(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The lower and upper faces ``(L,)`` of the section bands."""
        return slab_faces(self.heights, self.resolved.section_band / 2, self.scale)

    def plan(
        self,
        rows: Rows,
        bounds: Callable[
            [tuple[NDArray[np.float64], NDArray[np.float64]]],
            tuple[NDArray[np.intp], NDArray[np.intp]],
        ],
    ) -> SlicePlan:
        """The plan of ``rows`` whose slab and band bounds ``(L,)`` are ``bounds(faces)``."""
        starts, stops = bounds(self.slab_faces())
        band_starts, band_stops = starts, stops
        if self.banded:
            band_starts, band_stops = bounds(self.band_faces())
        return SlicePlan(
            rows,
            None,
            self.heights,
            starts,
            stops,
            band_starts,
            band_stops,
            self.resolved,
            self.profile,
            self.sheet,
        )


def resolve_rows(
    rows: Rows, parameters: SliceParameters, *, z_offset: float, sample: int = SAMPLE
) -> RowsResolution | None:
    """The layer heights and the resolved parameters of placed rows sorted by z.

    Reads the lowest and the highest row and the neighbours of ``sample`` rows (see
    :func:`plan_rows`); None for a cloud mostly of repeated points (it must be
    deduplicated in memory). Raises as :func:`plan_rows` does.
    """
    n = len(rows)
    if n < 2:
        raise PointCloudError(f"slicing needs at least two points, got {n}")
    z_first, z_last = float(rows.rows(0, 1)[0, 2]), float(rows.rows(n - 1, n)[0, 2])
    heights, thickness = plan_heights(
        z_first,
        z_last,
        layers=parameters.layers,
        layer_thickness=parameters.layer_thickness,
        max_layers=parameters.max_layers,
    )
    profile: SpacingScale | None = None
    if parameters.cluster_distance is None:
        queries = sample_rows(n, sample)
        profile = spacing_scale(windowed_knn(rows, min(NEIGHBORS, n - 1), queries))
        spacing, sparse = (None, None) if profile is None else (profile.spacing, profile.sparse)
    else:
        spacing, sparse = _rows_point_spacing(rows), None
    if spacing is None:
        return None
    resolved = resolve_parameters(
        parameters,
        point_spacing=spacing,
        layer_thickness=thickness,
        sparse_spacing=sparse,
        z_offset=z_offset,
    )
    scale = max(abs(z_first), abs(z_last))
    stride = sheet_stride(n)
    sheet = one_sheet(_strided_rows(rows, stride), resolved.point_spacing, stride)
    return RowsResolution(heights, thickness, scale, resolved, profile, sheet)


def _strided_rows(rows: Rows, stride: int, window: int = WINDOW_ROWS) -> NDArray[np.float64]:
    """Every ``stride``-th row ``(ceil(n / stride), 3)`` (``cloud[::stride]`` of the
    sorted cloud), read window by window."""
    n, step = len(rows), max(stride, (window // stride) * stride)
    parts = [rows.rows(begin, min(begin + step, n))[::stride] for begin in range(0, n, step)]
    return np.concatenate(parts) if parts else np.zeros((0, 3))


def _rows_point_spacing(rows: Rows) -> float | None:
    """``point_spacing`` of the rows, window by window; None for a cloud mostly of
    repeated points (``point_spacing`` deduplicates it)."""
    n = len(rows)
    if n <= 2 * DEFAULT_SAMPLE:
        return point_spacing(rows.rows(0, n))
    queries = np.sort(np.random.default_rng(0).choice(n, size=DEFAULT_SAMPLE, replace=False))
    distances = windowed_knn(rows, 2, queries)
    positive = np.where(distances[:, 0] > 0, distances[:, 0], distances[:, 1])
    positive = positive[np.isfinite(positive) & (positive > 0)]
    if len(positive) < len(distances) / 2:
        return None
    return float(np.median(positive))


def slice_layers(
    plan: SlicePlan,
    first: int,
    stop: int,
    *,
    progress: Callable[[int], None] | None = None,
    threads: int | None = None,
    window: int = WINDOW_ROWS,
    processes: int | None = None,
) -> list[Layer]:
    """Layers ``first .. stop - 1`` of a plan; ``progress(index)`` after each one, in order.

    Layers are independent and their kernels release the GIL, so they are sliced on
    ``threads`` threads (default: the CPUs this process may use, at most
    ``MAX_THREADS``); the result does not depend on the number. An exception from
    ``progress`` stops the slice (layers not started are dropped) and propagates.

    With ``processes`` of 2 or more where processes can be forked (Linux), the
    layers are sliced on that many forked processes instead (see
    ``slicer_core.forked``; the same layers): the Python between a layer's kernels
    holds the GIL for about half its time, so threads gain little. Only from a
    process that runs no other threads (the CLI), where a fork is safe.

    A plan of `Rows` is sliced in windows of consecutive layers whose bands span at
    most ``window`` rows: only a window's points (and their local spacing) are held
    at a time.
    """
    forks = processes if processes is not None and processes > 1 and fork_available() else 0
    if isinstance(plan.cloud, np.ndarray):
        return _slice_range(plan, first, stop, progress, threads, forks)
    layers: list[Layer] = []
    for a, b in windows(plan.band_starts, plan.band_stops, first, stop, window=window):
        layers += _slice_range(_window_plan(plan, a, b), a, b, progress, threads, forks)
    return layers


def _window_plan(plan: SlicePlan, first: int, stop: int) -> SlicePlan:
    """The plan of layers ``first .. stop - 1`` of a `Rows` plan, their points in memory."""
    rows = plan.cloud
    assert not isinstance(rows, np.ndarray)
    begin, end = int(plan.band_starts[first]), int(plan.band_stops[stop - 1])
    cloud = rows.rows(begin, end)
    local = None
    if plan.profile is not None and end > begin:
        queries = np.arange(begin, end, dtype=np.intp)
        k = min(NEIGHBORS, len(rows) - 1)
        local = plan.profile.local(windowed_knn(rows, k, queries, window=end - begin)[:, -1])
    elif plan.profile is not None:
        local = np.zeros(0)
    return replace(
        plan,
        cloud=cloud,
        local=local,
        starts=plan.starts - begin,
        stops=plan.stops - begin,
        band_starts=plan.band_starts - begin,
        band_stops=plan.band_stops - begin,
        profile=None,
    )


def _slice_range(
    plan: SlicePlan,
    first: int,
    stop: int,
    progress: Callable[[int], None] | None,
    threads: int | None,
    forks: int = 0,
) -> list[Layer]:
    if forks > 1 and stop - first > forks:
        return _slice_forked(plan, first, stop, progress, forks)
    count = max(1, min(threads or usable_cpus(), MAX_THREADS, stop - first))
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


def _slice_forked(
    plan: SlicePlan,
    first: int,
    stop: int,
    progress: Callable[[int], None] | None,
    forks: int,
) -> list[Layer]:
    """Layers ``first .. stop - 1`` on ``forks`` forked processes (``forked_map``).

    The layer with the widest band is sliced here first, so that the kernels most
    layers call are loaded once, before the fork, not in every process.
    """
    lead = first + int(np.argmax(plan.band_stops[first:stop] - plan.band_starts[first:stop]))
    ahead = _plan_layer(plan, lead)

    def job(position: int) -> Layer:
        return _plan_layer(plan, position if position < lead else position + 1)

    layers = []
    sliced = forked_map(job, first, stop - 1, forks)
    try:
        for index in range(first, stop):
            layer = ahead if index == lead else _refrozen(next(sliced))
            layers.append(layer)
            if progress is not None:
                progress(index)
    except BrokenProcessPool as error:
        raise SlicerError(
            "a process slicing the layers died (killed, or out of memory?)"
        ) from error
    finally:
        sliced.close()  # after an exception: stop the workers
    return layers


def _refrozen(layer: Layer) -> Layer:
    """A layer from another process, its contours' points read-only again (as made)."""
    for contour in layer.contours:
        contour.points.flags.writeable = False
    return layer


def _plan_layer(plan: SlicePlan, index: int) -> Layer:
    begin, end = int(plan.band_starts[index]), int(plan.band_stops[index])
    assert isinstance(plan.cloud, np.ndarray)
    # np.asarray: the plan's arrays may be memory-mapped (a split job's saved plan).
    band = np.asarray(plan.cloud[begin:end])
    local = None if plan.local is None else np.asarray(plan.local[begin:end])
    slab = slice(int(plan.starts[index]) - begin, int(plan.stops[index]) - begin)
    height = float(plan.heights[index])
    return _slice_layer(index, height, band, slab, local, plan.resolved, sheet=plan.sheet)


def assemble(parameters: ResolvedParameters, layers: Sequence[Layer]) -> SliceResult:
    """The result of a plan's layers (any order), as :func:`slice_point_cloud` gives it."""
    ordered = sorted(layers, key=lambda layer: layer.index)
    return SliceResult(
        parameters=parameters,
        layers=tuple(ordered),
        metrics=slice_metrics(ordered),
        warnings=result_warnings(parameters, ordered),
    )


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
    band: NDArray[np.float64],
    slab: slice,
    local: NDArray[np.float64] | None,
    params: ResolvedParameters,
    *,
    sheet: bool = False,
) -> Layer:
    projected, on_edge, spacing, flat = layer_projection(band, slab, height, local, params)
    support = np.ascontiguousarray(band[:, :2])  # (the chord check's kernels take it so)
    contours = layer_sections(projected, on_edge, spacing, params, support=support, sheet=sheet)
    contours += flat_outlines(flat, params, sections=contours)
    correlated = band[slab]
    return Layer(index, height, len(correlated), tuple(contours), layer_error(correlated, contours))


__all__ = [
    "ParameterError",
    "Progress",
    "RowsResolution",
    "SlicePlan",
    "assemble",
    "placed_and_sorted",
    "plan_rows",
    "plan_slice",
    "resolve_rows",
    "slice_layers",
    "slice_point_cloud",
]
