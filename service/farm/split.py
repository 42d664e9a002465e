"""Slice one job in layer ranges: a small plan computed once, then any range of it.

A split job streams its input once into a height-sorted store (``slicer_core.io``),
plans it (``slicer_core.pipeline.plan_rows``: the spacing from a sample, the slabs'
row ranges) and stores the sorted rows in blocks of ``BLOCK_ROWS`` with the plan in the
result store. Each part reads only the blocks of its own layers' bands plus the
neighbours of their points (``StoredRows``), computes those points' local spacing, and
slices its range with ``slice_layers``; the merged layers (``assemble``) are the very
values an unsplit run computes (``tests/service/farm/test_split.py`` holds that
equality).
"""

from __future__ import annotations

import io
import json
import pickle
import shutil
import tempfile
from collections import OrderedDict
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from service.storage import ObjectStore
from service.storage.keys import join
from slicer_core.bands import ArrayRows
from slicer_core.parameters import ResolvedParameters, SliceParameters
from slicer_core.pipeline import SlicePlan as Plan
from slicer_core.pipeline import assemble as merge
from slicer_core.pipeline import placed_and_sorted, plan_rows
from slicer_core.pipeline import slice_layers as slice_range
from slicer_core.result import Layer

PLAN_DIR = "plan"
# Sorted rows per stored block (24 MB); a part holds at most BLOCKS_HELD of them.
BLOCK_ROWS = 1_000_000
BLOCKS_HELD = 4
_ARRAYS = ("heights", "starts", "stops", "band_starts", "band_stops")

__all__ = ["PLAN_DIR", "Plan", "make_plan", "merge", "plan_file", "slice_range"]


def ranges(layers: int, size: int) -> list[tuple[int, int]]:
    """``[first, stop)`` ranges of at most ``size`` layers covering ``0 .. layers - 1``."""
    return [(first, min(first + size, layers)) for first in range(0, layers, size)]


def make_plan(points: NDArray[np.float64], parameters: SliceParameters) -> Plan:
    """The split plan of an in-memory cloud (as :func:`plan_file` plans a file)."""
    cloud, z_offset = placed_and_sorted(points, parameters)
    return plan_rows(ArrayRows(cloud), parameters, z_offset=z_offset)


def plan_file(
    path: Path, format: str | None, parameters: SliceParameters, folder: Path
) -> tuple[Plan, dict[str, Any], float]:
    """The split plan of a cloud file, its sorted rows in a store in ``folder``.

    Returns the plan, the result's ``source`` mapping and the seconds spent reading
    (streaming the file into the store).
    """
    import time

    from slicer_core.io.banded import store_cloud
    from slicer_core.io.stream import open_stream

    started = time.perf_counter()
    with open_stream(path, format=format) as stream:
        store, z_offset = store_cloud(stream, parameters, folder)
        source = stream.source()
    read_s = time.perf_counter() - started
    return plan_rows(store, parameters, z_offset=z_offset), source, read_s


# ---- in the result store, shared by the parts of one attempt -------------------------


def plan_prefix(prefix: str) -> str:
    """The folder of the plan inside a split attempt's folder ``prefix``."""
    return join(prefix, f"{PLAN_DIR}/")


def _block_key(prefix: str, block: int) -> str:
    return join(plan_prefix(prefix), f"cloud-{block:06d}.npy")


def save_plan(
    storage: ObjectStore,
    prefix: str,
    plan: Plan,
    source: dict[str, Any],
    *,
    scratch: Path,
    block_rows: int = BLOCK_ROWS,
) -> None:
    """Store the plan under ``prefix``: the sorted rows in blocks, the slab arrays, the
    resolved parameters and the spacing figures.

    The files are written in a temp folder in ``scratch`` first, then stored one by one
    (a local store moves them in place).
    """
    rows = plan.cloud if not isinstance(plan.cloud, np.ndarray) else ArrayRows(plan.cloud)
    if plan.local is not None:
        raise ValueError("a split plan computes each part's local spacing (plan_rows)")
    scratch.mkdir(parents=True, exist_ok=True)
    folder = Path(tempfile.mkdtemp(prefix="upload-plan-", dir=scratch))
    try:
        for block, begin in enumerate(range(0, len(rows), block_rows)):
            path = folder / "block.npy"
            np.save(path, rows.rows(begin, min(begin + block_rows, len(rows))))
            storage.put_file(_block_key(prefix, block), path)
        for name in _ARRAYS:
            np.save(folder / f"{name}.npy", getattr(plan, name))
            storage.put_file(join(plan_prefix(prefix), f"{name}.npy"), folder / f"{name}.npy")
        figures = {
            "resolved": plan.resolved,
            "profile": plan.profile,
            "rows": len(rows),
            "block_rows": block_rows,
        }
        storage.put(join(plan_prefix(prefix), "plan.pkl"), pickle.dumps(figures))
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    # stored last: its presence means the plan is complete
    storage.put(join(plan_prefix(prefix), "source.json"), json.dumps(source).encode())


def plan_saved(storage: ObjectStore, prefix: str) -> bool:
    """Whether the attempt's plan is complete (its folder may be gone: a later attempt)."""
    return storage.exists(join(plan_prefix(prefix), "source.json"))


def load_plan(storage: ObjectStore, prefix: str) -> tuple[Plan, dict[str, Any]]:
    """The plan stored under ``prefix`` and the source; its rows are read block by
    block when a range is sliced (`StoredRows`), never all at once."""
    folder = plan_prefix(prefix)
    source: dict[str, Any] = json.loads(storage.read(join(folder, "source.json")))
    figures = pickle.loads(storage.read(join(folder, "plan.pkl")))
    arrays = {
        name: np.load(io.BytesIO(storage.read(join(folder, f"{name}.npy")))) for name in _ARRAYS
    }
    resolved: ResolvedParameters = figures["resolved"]
    rows = StoredRows(storage, prefix, int(figures["rows"]), int(figures["block_rows"]))
    plan = Plan(cloud=rows, local=None, resolved=resolved, profile=figures["profile"], **arrays)
    return plan, source


class StoredRows:
    """The sorted rows of a stored plan as ``slicer_core.bands.Rows``: blocks fetched
    from the result store when first needed, at most ``BLOCKS_HELD`` kept."""

    def __init__(self, storage: ObjectStore, prefix: str, rows: int, block_rows: int) -> None:
        self._storage, self._prefix, self._rows = storage, prefix, rows
        self._block_rows = block_rows
        self._held: OrderedDict[int, NDArray[np.float64]] = OrderedDict()
        self.fetched: set[int] = set()  # blocks fetched (a part reads only its own)

    def __len__(self) -> int:
        """Number of rows."""
        return self._rows

    def rows(self, begin: int, end: int) -> NDArray[np.float64]:
        """Rows ``begin .. end - 1`` as a fresh ``(m, 3)`` float64 array."""
        begin, end = max(0, begin), min(end, self._rows)
        if end <= begin:
            return np.zeros((0, 3))
        parts = []
        size = self._block_rows
        for block in range(begin // size, (end - 1) // size + 1):
            data, first = self._block(block), block * size
            parts.append(data[max(begin - first, 0) : end - first])
        return np.concatenate(parts) if len(parts) > 1 else parts[0].copy()

    def _block(self, block: int) -> NDArray[np.float64]:
        if block in self._held:
            self._held.move_to_end(block)
            return self._held[block]
        with self._storage.local_path(_block_key(self._prefix, block)) as path:
            data: NDArray[np.float64] = np.load(path)
        self.fetched.add(block)
        self._held[block] = data
        while len(self._held) > BLOCKS_HELD:
            self._held.popitem(last=False)
        return data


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
