"""Slice one job in layer ranges: a small plan computed once, then any range of it.

A split job streams its input into a band store in the result store: the placed rows
bucketed by height (``slicer_core.io.buckets``; not sorted), and a small plan: the
layer heights and the resolved parameters, from the lowest and highest row and the
neighbours of a spread sample (``slicer_core.pipeline.resolve_rows``: only the rows of
the sample and their neighbours are selected from their buckets). Each part loads only
the buckets of its own layers' bands plus the neighbours of their points
(``BucketRows``), sorts them, bounds its own slabs and bands, computes its points'
local spacing and slices its range with ``slice_layers``; no process holds the whole
cloud. The merged layers (``assemble``) are the very values an unsplit run computes
(``tests/service/farm/test_split.py`` holds that equality).
"""

from __future__ import annotations

import json
import pickle
import time
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from service.storage import ObjectStore
from service.storage.keys import join
from slicer_core.bands import SAMPLE, WINDOW_ROWS
from slicer_core.io.buckets import BAND_BUCKET_ROWS, BucketRows, Buckets, read_bucket
from slicer_core.parameters import SliceParameters
from slicer_core.pipeline import RowsResolution, SlicePlan, resolve_rows
from slicer_core.pipeline import assemble as merge
from slicer_core.pipeline import slice_layers as slice_range
from slicer_core.result import Layer

PLAN_DIR = "plan"
# A part holds at most this many buckets besides those of one window of layers.
HELD_BUCKETS = 4

__all__ = ["PLAN_DIR", "merge", "part_plan", "plan_file", "slice_range"]


def ranges(layers: int, size: int) -> list[tuple[int, int]]:
    """``[first, stop)`` ranges of at most ``size`` layers covering ``0 .. layers - 1``."""
    return [(first, min(first + size, layers)) for first in range(0, layers, size)]


# ---- in the result store, shared by the parts of one attempt -------------------------


def plan_prefix(prefix: str) -> str:
    """The folder of the plan inside a split attempt's folder ``prefix``."""
    return join(prefix, f"{PLAN_DIR}/")


def _bucket_key(prefix: str, bucket: int) -> str:
    return join(plan_prefix(prefix), f"bucket-{bucket:06d}.f8")


def plan_file(
    path: Path,
    format: str | None,
    parameters: SliceParameters,
    storage: ObjectStore,
    prefix: str,
    *,
    scratch: Path,
    bucket_rows: int = BAND_BUCKET_ROWS,
    sample: int = SAMPLE,
) -> int | None:
    """Plan a cloud file and store the plan and its band store under ``prefix``.

    The buckets are written in a temp folder in ``scratch`` and stored once the plan
    has read what it needs of them (a local store moves them in place). Returns the
    number of layers, or None for a cloud mostly of repeated points, which is sliced
    unsplit (its spacing needs the whole cloud deduplicated; nothing is stored then).
    Raises as ``slicer_core.io.banded.slice_file`` does.
    """
    from slicer_core.io.banded import bucket_cloud
    from slicer_core.io.store import scratch_folder
    from slicer_core.io.stream import open_stream

    started = time.perf_counter()
    scratch.mkdir(parents=True, exist_ok=True)
    with scratch_folder(scratch) as folder, open_stream(path, format=format) as stream:
        buckets, paths, z_offset = bucket_cloud(stream, parameters, folder, bucket_rows=bucket_rows)
        source = stream.source()
        read_s = time.perf_counter() - started
        rows = BucketRows(buckets, lambda b: read_bucket(paths[b]))
        resolution = resolve_rows(rows, parameters, z_offset=z_offset, sample=sample)
        if resolution is None:
            return None
        for bucket, file in enumerate(paths):
            storage.put_file(_bucket_key(prefix, bucket), file)
    figures = {"buckets": buckets, "resolution": resolution}
    storage.put(join(plan_prefix(prefix), "plan.pkl"), pickle.dumps(figures))
    meta = {"source": source, "read_s": read_s}
    # stored last: its presence means the plan is complete
    storage.put(join(plan_prefix(prefix), "source.json"), json.dumps(meta).encode())
    return len(resolution.heights)


def plan_saved(storage: ObjectStore, prefix: str) -> bool:
    """Whether the attempt's plan is complete (its folder may be gone: a later attempt)."""
    return storage.exists(join(plan_prefix(prefix), "source.json"))


def part_plan(
    storage: ObjectStore, prefix: str, first: int, stop: int
) -> tuple[SlicePlan, dict[str, Any]]:
    """The plan stored under ``prefix`` as the part of layers ``first .. stop - 1``
    needs it, and the stored ``source`` / ``read_s`` mapping.

    Its rows (`BucketRows`) load their buckets from the store when first read; the
    slab and band bounds are those of layers ``first .. stop - 1`` only (each read
    from the buckets that hold its faces; the other layers' are 0): slice no other
    layer of it.
    """
    folder = plan_prefix(prefix)
    meta: dict[str, Any] = json.loads(storage.read(join(folder, "source.json")))
    figures = pickle.loads(storage.read(join(folder, "plan.pkl")))
    buckets: Buckets = figures["buckets"]
    resolution: RowsResolution = figures["resolution"]

    def load(bucket: int) -> NDArray[np.float64]:
        with storage.local_path(_bucket_key(prefix, bucket)) as path:
            return read_bucket(path)

    held = HELD_BUCKETS + -(-WINDOW_ROWS // max(1, int(buckets.counts.max(initial=1))))
    rows = BucketRows(buckets, load, held=held)
    span = slice(first, stop)

    def bounds(
        faces: tuple[NDArray[np.float64], NDArray[np.float64]],
    ) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        lower, upper = (np.zeros(len(resolution.heights), dtype=np.intp) for _ in range(2))
        lower[span] = rows.bounds(faces[0][span], "left")
        upper[span] = rows.bounds(faces[1][span], "right")
        return lower, upper

    return resolution.plan(rows, bounds), meta


def part_key(prefix: str, first: int) -> str:
    """Where the layers of the part starting at ``first`` are stored."""
    return join(prefix, f"part-{first:06d}.pkl")


def started_key(prefix: str, first: int) -> str:
    """The marker a part stores (exclusively) when it starts."""
    return join(prefix, f"part-{first:06d}.started")


def save_part(storage: ObjectStore, prefix: str, first: int, layers: list[Layer]) -> None:
    storage.put(part_key(prefix, first), pickle.dumps(layers))


def load_parts(storage: ObjectStore, prefix: str) -> list[Layer]:
    """The layers of every stored part, in layer order."""
    layers: list[Layer] = []
    for key in storage.list(prefix):
        name = key.rsplit("/", 1)[-1]
        if name.startswith("part-") and name.endswith(".pkl"):
            layers.extend(pickle.loads(storage.read(key)))
    return layers
