"""Slice a cloud file band by band: streamed, placed, sorted into a store on disk.

Memory follows the band, not the cloud: the file is read in chunks (twice), each chunk
placed as ``slicer_core.placement.place`` places the whole cloud, the rows sorted by
height into a ``SortedStore`` in a scratch folder, and the layers sliced window by
window from it (``slicer_core.pipeline.plan_rows`` and ``slice_layers``). The result is
the one ``slice_point_cloud`` computes for the whole cloud in memory.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from slicer_core.bands import SAMPLE, WINDOW_ROWS
from slicer_core.io.buckets import BAND_BUCKET_ROWS, Buckets, bucket_into
from slicer_core.io.store import (
    BANDED_BYTES,
    BUCKET_ROWS,
    SortedStore,
    scratch_folder,
    sort_into_store,
)
from slicer_core.io.stream import StreamedCloud, open_stream
from slicer_core.layers import rotation_to_z
from slicer_core.parameters import SliceParameters
from slicer_core.placement import MILLIMETRES_PER_UNIT, Placement
from slicer_core.result import SliceResult


def store_cloud(
    stream: StreamedCloud,
    parameters: SliceParameters,
    folder: Path,
    *,
    bucket_rows: int = BUCKET_ROWS,
) -> tuple[SortedStore, float]:
    """The stream's points placed for ``parameters`` and sorted by height into ``folder``.

    Returns
    -------
    store : SortedStore
    z_offset : float
        What the placement added to the heights (``Placement.offset[2]``).
    """
    chunks, offset, shift = _placed(stream, parameters)
    store = sort_into_store(chunks, folder, offset=offset, bucket_rows=bucket_rows)
    return store, shift[0]


def bucket_cloud(
    stream: StreamedCloud,
    parameters: SliceParameters,
    folder: Path,
    *,
    bucket_rows: int = BAND_BUCKET_ROWS,
) -> tuple[Buckets, list[Path], float]:
    """The stream's points placed for ``parameters`` and bucketed by height into
    ``folder`` (``slicer_core.io.buckets``: not sorted).

    Returns
    -------
    buckets : Buckets
    paths : list of Path
        Each bucket's file (``read_bucket``).
    z_offset : float
        What the placement added to the heights (``Placement.offset[2]``).
    """
    chunks, offset, shift = _placed(stream, parameters)
    buckets, paths = bucket_into(chunks, folder, offset=offset, bucket_rows=bucket_rows)
    return buckets, paths, shift[0]


def _placed(
    stream: StreamedCloud, parameters: SliceParameters
) -> tuple[
    Callable[[], Iterator[NDArray[np.float64]]],
    Callable[[float], NDArray[np.float64] | None],
    list[float],
]:
    """The stream's chunks placed as ``slicer_core.placement.place`` places the whole
    cloud but for the bed offset; the offset given the lowest height (as ``place``);
    a list whose item is set to the offset's z once it is known."""
    rotation = rotation_to_z(parameters.build_direction)
    factor = MILLIMETRES_PER_UNIT[parameters.units] * parameters.scale
    base = Placement(
        parameters.units,
        float(parameters.scale),
        parameters.z_origin,
        rotation,
        factor,
        np.zeros(3),
    )
    moved = not np.array_equal(rotation, np.eye(3)) or factor != 1.0
    shift: list[float] = [0.0]

    def chunks() -> Iterator[NDArray[np.float64]]:
        return (base.apply(chunk) for chunk in stream.chunks())

    def offset(lowest: float) -> NDArray[np.float64] | None:
        # as place(): the bed offset is added when the points moved or it is not zero
        if parameters.z_origin != "bed":
            return None
        vector = np.array([0.0, 0.0, -lowest])
        shift[0] = float(vector[2])
        return vector if moved or vector.any() else None

    return chunks, offset, shift


def slice_store(
    store: SortedStore,
    parameters: SliceParameters,
    *,
    z_offset: float,
    progress: Callable[[int, int], None] | None = None,
    sample: int = SAMPLE,
    window: int = WINDOW_ROWS,
    processes: int | None = None,
) -> SliceResult:
    """Slice the placed, sorted points of a store band by band (see the module).

    ``sample``, ``window`` and ``processes`` as for ``plan_rows`` and ``slice_layers``.
    Raises as ``slice_point_cloud`` does.
    """
    from slicer_core.pipeline import assemble, plan_rows, slice_layers

    plan = plan_rows(store, parameters, z_offset=z_offset, sample=sample)
    if progress is not None:
        progress(0, plan.layers)
    counting = None if progress is None else (lambda index: progress(index + 1, plan.layers))
    layers = slice_layers(
        plan, 0, plan.layers, progress=counting, window=window, processes=processes
    )
    return assemble(plan.resolved, layers)


def slice_stream(
    stream: StreamedCloud,
    parameters: SliceParameters,
    folder: Path,
    *,
    progress: Callable[[int, int], None] | None = None,
    bucket_rows: int = BUCKET_ROWS,
    sample: int = SAMPLE,
    window: int = WINDOW_ROWS,
) -> SliceResult:
    """Slice a streamed cloud band by band, its store in ``folder`` (see the module).

    Raises as ``slice_point_cloud`` does.
    """
    store, z_offset = store_cloud(stream, parameters, folder, bucket_rows=bucket_rows)
    return slice_store(
        store, parameters, z_offset=z_offset, progress=progress, sample=sample, window=window
    )


def is_banded(
    path: str | os.PathLike[str],
    *,
    format: str | None = None,
    as_points: bool = False,
    threshold: int = BANDED_BYTES,
) -> bool:
    """Whether ``path`` is sliced band by band: a point cloud file (not a mesh) of at
    least ``threshold`` bytes. A file that cannot be read gives False (the reader of
    the in-memory path reports it)."""
    from slicer_core.io import input_kind

    try:
        if os.stat(path).st_size < threshold:
            return False
    except OSError:
        return False
    return input_kind(path, format=format, as_points=as_points) == "points"


def slice_file(
    path: str | os.PathLike[str],
    parameters: SliceParameters,
    *,
    format: str | None = None,
    progress: Callable[[int, int], None] | None = None,
    stored: Callable[[], None] | None = None,
    scratch: str | os.PathLike[str] | None = None,
    bucket_rows: int = BUCKET_ROWS,
    sample: int = SAMPLE,
    window: int = WINDOW_ROWS,
    processes: int | None = None,
) -> tuple[SliceResult, dict[str, Any]]:
    """Slice a point cloud file band by band from a store in a temporary folder (in
    ``scratch``, else the system's; removed afterwards).

    ``stored()`` is called once the file is read into the store, before the plan.
    Returns the result and the source's description (``source_of`` of the cloud the
    in-memory path would read). Raises as ``load_point_cloud`` and
    ``slice_point_cloud`` do. ``processes`` as for ``slice_layers`` (the CLI's).
    """
    from slicer_core.pipeline import kernels_loading

    with scratch_folder(scratch) as folder:
        with open_stream(path, format=format) as stream, kernels_loading(processes):
            store, z_offset = store_cloud(stream, parameters, folder, bucket_rows=bucket_rows)
            source = stream.source()
        if stored is not None:
            stored()
        result = slice_store(
            store,
            parameters,
            z_offset=z_offset,
            progress=progress,
            sample=sample,
            window=window,
            processes=processes,
        )
        return result, source


__all__ = [
    "BANDED_BYTES",
    "bucket_cloud",
    "is_banded",
    "slice_file",
    "slice_store",
    "slice_stream",
    "store_cloud",
]
