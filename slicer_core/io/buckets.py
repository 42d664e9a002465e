"""A cloud bucketed by height: unsorted files of disjoint height ranges, read as sorted rows.

A stream's rows are placed and appended, in stream order, to the file of the height
range (bucket) they fall in: no sort. `BucketRows` reads any range of the height-sorted
cloud from those buckets (``slicer_core.bands.Rows``): a bucket is sorted when a range
covers most of it, and a few rows at the edge of a bucket are selected from it without
sorting it (a partition). Rows come out exactly as ``cloud[argsort(z, kind="stable")]``:
the buckets hold disjoint height ranges in order, and a bucket keeps its rows in stream
order. A split farm job (``service.farm.split``) stores its cloud this way, so that each
part sorts only the buckets of its own band.
"""

from __future__ import annotations

import contextlib
from collections import OrderedDict
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from slicer_core.layers import height_order

# Points per bucket of a cloud stored to be read by bands (6 MB of rows).
BAND_BUCKET_ROWS = 250_000
# Every this-many-th height of the stream is kept to place the bucket edges.
SAMPLE_STRIDE = 64
# Buckets held in memory at once by `BucketRows`, besides those a read needs.
HELD = 8

Chunks = Callable[[], Iterable[NDArray[np.float64]]]
"""Opens the stream again: each call yields the same ``(m, 3)`` float64 chunks."""


@dataclass(frozen=True)
class Buckets:
    """Where the rows of a bucketed cloud are.

    Attributes
    ----------
    edges : (B - 1,) float64
        Bucket ``b`` holds the rows with ``edges[b - 1] <= z < edges[b]``.
    counts : (B,) int64
        Rows per bucket.
    z_first, z_last : float
        The lowest and highest height (``nan`` for an empty cloud).
    """

    edges: NDArray[np.float64]
    counts: NDArray[np.int64]
    z_first: float
    z_last: float

    @property
    def offsets(self) -> NDArray[np.int64]:
        """``(B + 1,)``: bucket ``b`` is rows ``offsets[b] .. offsets[b + 1] - 1`` sorted."""
        return np.concatenate([[0], np.cumsum(self.counts)]).astype(np.int64)


def bucket_into(
    chunks: Chunks,
    folder: Path,
    *,
    offset: Callable[[float], NDArray[np.float64] | None] = lambda lowest: None,
    bucket_rows: int = BAND_BUCKET_ROWS,
) -> tuple[Buckets, list[Path]]:
    """Append the stream's rows to bucket files ``folder/{b}.f8`` (raw float64 rows).

    Two passes: the first counts the rows and samples their heights (the bucket
    edges: about ``bucket_rows`` rows each), the second writes each chunk's rows to
    their buckets, in stream order.

    Parameters
    ----------
    chunks : callable
        Yields the cloud's ``(m, 3)`` float64 chunks, the same ones at each call.
    folder : Path
        An existing folder.
    offset : callable(lowest z) -> (3,) float64 or None
        Added to every row (``None``: nothing), given the lowest height of the stream.
    bucket_rows : int

    Returns
    -------
    buckets : Buckets
    paths : list of Path
        The file of each bucket.
    """
    count, lowest, sample = _survey(chunks)
    shift = offset(lowest) if count else None
    if shift is not None:
        sample = sample + shift[2]
    number = max(1, -(-count // max(bucket_rows, 1)))
    edges = np.zeros(0)
    if count:
        edges = np.unique(np.quantile(sample, np.arange(1, number) / number))
    paths = [folder / f"{b}.f8" for b in range(len(edges) + 1)]
    counts = np.zeros(len(paths), dtype=np.int64)
    z_first, z_last = np.inf, -np.inf
    with contextlib.ExitStack() as files:
        handles = [files.enter_context(open(path, "wb")) for path in paths]
        for chunk in chunks():
            placed = chunk if shift is None else chunk + shift
            if len(placed):
                z_first = min(z_first, float(placed[:, 2].min()))
                z_last = max(z_last, float(placed[:, 2].max()))
            counts += _bucket(placed, edges, handles)
    if not count:
        z_first = z_last = np.nan
    return Buckets(edges, counts, z_first, z_last), paths


def _survey(chunks: Chunks) -> tuple[int, float, NDArray[np.float64]]:
    """Number of rows, lowest z and a strided sample of the heights of a stream."""
    count, lowest, sample = 0, np.inf, []
    for chunk in chunks():
        if len(chunk):
            z = chunk[:, 2]
            lowest = min(lowest, float(z.min()))
            sample.append(z[(-count) % SAMPLE_STRIDE :: SAMPLE_STRIDE].copy())
            count += len(chunk)
    heights = np.concatenate(sample) if sample else np.zeros(0)
    return count, float(lowest), heights


def _bucket(
    rows: NDArray[np.float64],
    edges: NDArray[np.float64],
    handles: list,  # type: ignore[type-arg]
) -> NDArray[np.int64]:
    """Append each row to its bucket's file (rows keep their order within a bucket);
    the rows written per bucket ``(B,)``."""
    which = np.searchsorted(edges, rows[:, 2], side="right")
    if len(handles) <= 1 << 16:  # a radix sort
        which = which.astype(np.uint8 if len(handles) <= 1 << 8 else np.uint16)
    order = np.argsort(which, kind="stable")
    bounds = np.searchsorted(which[order], np.arange(len(handles) + 1))
    ordered = np.take(rows, order, axis=0)
    for b, handle in enumerate(handles):
        if bounds[b + 1] > bounds[b]:
            handle.write(np.ascontiguousarray(ordered[bounds[b] : bounds[b + 1]]).data)
    return np.diff(bounds).astype(np.int64)


def read_bucket(path: Path) -> NDArray[np.float64]:
    """The ``(m, 3)`` float64 rows of a bucket file of `bucket_into`."""
    return np.fromfile(path, dtype=np.float64).reshape(-1, 3)


class BucketRows:
    """The height-sorted rows of a bucketed cloud (``slicer_core.bands.Rows``).

    Parameters
    ----------
    buckets : Buckets
    load : callable(b) -> (counts[b], 3) float64
        The rows of bucket ``b`` in stream order (a file, a download).
    held : int
        Buckets kept in memory besides those of the current read.

    Attributes
    ----------
    loaded : set of int
        The buckets loaded so far (a part of a split job reads only its own band's).
    """

    def __init__(
        self,
        buckets: Buckets,
        load: Callable[[int], NDArray[np.float64]],
        *,
        held: int = HELD,
    ) -> None:
        self.buckets, self._load, self._held_max = buckets, load, held
        self._offsets = buckets.offsets
        self._held: OrderedDict[int, tuple[NDArray[np.float64], bool]] = OrderedDict()
        self.loaded: set[int] = set()

    def __len__(self) -> int:
        """Number of rows."""
        return int(self._offsets[-1])

    def rows(self, begin: int, end: int) -> NDArray[np.float64]:
        """Rows ``begin .. end - 1`` of the sorted cloud as a fresh ``(m, 3)`` array."""
        begin, end = max(0, begin), min(end, len(self))
        if end <= begin:
            return np.zeros((0, 3))
        first = int(np.searchsorted(self._offsets, begin, side="right")) - 1
        last = int(np.searchsorted(self._offsets, end, side="left")) - 1
        parts = []
        for b in range(first, last + 1):
            lo = max(begin - int(self._offsets[b]), 0)
            hi = min(end, int(self._offsets[b + 1])) - int(self._offsets[b])
            if hi > lo:
                parts.append(self._ranks(b, lo, hi))
        self._trim()
        return np.concatenate(parts) if len(parts) > 1 else parts[0].copy()

    def bounds(self, values: NDArray[np.float64], side: str) -> NDArray[np.intp]:
        """``np.searchsorted(z, values, side)`` over the sorted heights of every row,
        reading only the buckets that hold the values."""
        out = np.zeros(len(values), dtype=np.intp)
        which = np.searchsorted(self.buckets.edges, values, side="right")
        for b in np.unique(which):
            chosen = which == b
            z = self._get(int(b))[0][:, 2]
            counts = [np.count_nonzero(z < v if side == "left" else z <= v) for v in values[chosen]]
            out[chosen] = int(self._offsets[b]) + np.array(counts, dtype=np.intp)
        self._trim()
        return out

    def _ranks(self, b: int, lo: int, hi: int) -> NDArray[np.float64]:
        """Ranks ``lo .. hi - 1`` of bucket ``b`` in its stable height order."""
        data, ordered = self._get(b)
        if not ordered and 2 * (hi - lo) >= len(data):  # most of it: sort it once
            data, ordered = np.take(data, height_order(data[:, 2]), axis=0), True
            self._held[b] = (data, True)
        if ordered:
            return data[lo:hi]
        return _select(data, lo, hi)

    def _get(self, b: int) -> tuple[NDArray[np.float64], bool]:
        if b not in self._held:
            self._held[b] = (self._load(b), False)
            self.loaded.add(b)
        self._held.move_to_end(b)
        return self._held[b]

    def _trim(self) -> None:
        while len(self._held) > self._held_max:
            self._held.popitem(last=False)


def _select(data: NDArray[np.float64], lo: int, hi: int) -> NDArray[np.float64]:
    """Rows of ranks ``lo .. hi - 1`` of ``data`` in its stable height order, found by a
    partition and a sort of the rows between the two heights only."""
    z = data[:, 2]
    low, high = np.partition(z, (lo, hi - 1))[[lo, hi - 1]]
    between = np.flatnonzero((z >= low) & (z <= high))  # in stream order
    between = between[height_order(z[between])]
    below = int(np.count_nonzero(z < low))
    chosen: NDArray[np.float64] = np.take(data, between[lo - below : hi - below], axis=0)
    return chosen


__all__ = [
    "BAND_BUCKET_ROWS",
    "BucketRows",
    "Buckets",
    "bucket_into",
    "read_bucket",
]
