"""A height-sorted store of points on disk: streamed chunks bucket-sorted into one .npy file.

A cloud larger than memory is sorted by height in two passes over its chunks: the first
counts the points and samples their heights (bucket edges with about ``bucket_rows``
points each), the second appends each chunk's rows to its bucket's file; each bucket is
then sorted alone (``SORT_THREADS`` at once) and written at its place in the store.
Equal heights stay in stream order, so the rows are exactly
``cloud[argsort(z, kind="stable")]``. Rows are read back with plain reads (not a
mapping), so the process holds only the rows it asked for.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from slicer_core.io.buckets import Chunks, bucket_into, read_bucket
from slicer_core.layers import height_order

# Points per bucket of the sort (a bucket is sorted in memory: ~40 bytes a point).
BUCKET_ROWS = 2_000_000
# A point cloud file at least this big is sliced from a store (``io.banded.slice_file``)
# by the CLI and by the service's job processes; a smaller one is read whole and sliced
# in memory.
BANDED_BYTES = 64_000_000
# Buckets sorted at once (numpy sorts without the GIL); each holds ~5 bucket-sizes.
SORT_THREADS = 2
_ROW = np.dtype((np.float64, 3))


class SortedStore:
    """``(n, 3)`` float64 rows sorted by z in a ``.npy`` file (``slicer_core.bands.Rows``).

    Parameters
    ----------
    path : Path
        A C-ordered ``(n, 3)`` float64 ``.npy`` file (``np.load`` maps it too).
    """

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        with open(self.path, "rb") as handle:
            major, _minor = np.lib.format.read_magic(handle)
            read_header = (
                np.lib.format.read_array_header_1_0
                if major == 1
                else np.lib.format.read_array_header_2_0
            )
            shape, fortran, dtype = read_header(handle)
            self._offset = handle.tell()
        if len(shape) != 2 or shape[1] != 3 or fortran or dtype != np.float64:
            raise ValueError(f"{path}: not a C-ordered (n, 3) float64 array")
        self._n = int(shape[0])

    def __len__(self) -> int:
        """Number of rows."""
        return self._n

    def rows(self, begin: int, end: int) -> NDArray[np.float64]:
        """Rows ``begin .. end - 1`` as a fresh ``(m, 3)`` float64 array."""
        begin, end = max(0, begin), min(end, self._n)
        out = np.empty((max(0, end - begin), 3))
        if len(out):
            with open(self.path, "rb", buffering=0) as handle:
                handle.seek(self._offset + begin * _ROW.itemsize)
                view = out.data.cast("B")
                done = 0
                while done < len(view):
                    read = handle.readinto(view[done:])
                    if not read:
                        raise OSError(f"{self.path}: the store ends at row {begin + done // 24}")
                    done += read
        return out


def sort_into_store(
    chunks: Chunks,
    folder: Path,
    *,
    offset: Callable[[float], NDArray[np.float64] | None] = lambda lowest: None,
    bucket_rows: int = BUCKET_ROWS,
    threads: int = SORT_THREADS,
) -> SortedStore:
    """Sort the stream's rows by z into ``folder/cloud.npy``.

    Parameters
    ----------
    chunks : callable
        Yields the cloud's ``(m, 3)`` float64 chunks, the same ones at each call.
    folder : Path
        An existing folder for the store and its temporary bucket files.
    offset : callable(lowest z) -> (3,) float64 or None
        Added to every row before sorting (``None``: nothing), given the lowest
        height of the stream (the bed placement).
    bucket_rows : int
        About how many rows each bucket holds.
    threads : int
        Buckets sorted at once (each on its thread; the same store).

    Returns
    -------
    SortedStore
        Of every row of the stream, ``offset`` added; ``(0, 3)`` for an empty one.
    """
    path = folder / "cloud.npy"
    scratch = Path(tempfile.mkdtemp(prefix="buckets-", dir=folder))
    try:
        buckets, paths = bucket_into(chunks, scratch, offset=offset, bucket_rows=bucket_rows)
        with open(path, "wb") as store:
            shape = (int(buckets.counts.sum()), 3)
            header = {"descr": "<f8", "fortran_order": False, "shape": shape}
            np.lib.format.write_array_header_2_0(store, header)
            start = store.tell()
            store.truncate(start + shape[0] * _ROW.itemsize)
            places = [start + int(row) * _ROW.itemsize for row in buckets.offsets[:-1]]
            jobs = zip(paths, places, strict=True)
            if threads <= 1 or len(paths) <= 1:
                for bucket, place in jobs:
                    _sort_bucket(bucket, store.fileno(), place)
            else:  # numpy's sorts and copies release the GIL: buckets sorted side by side
                with ThreadPoolExecutor(threads, thread_name_prefix="slicer-sort") as pool:
                    list(pool.map(lambda job: _sort_bucket(job[0], store.fileno(), job[1]), jobs))
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    return SortedStore(path)


def _sort_bucket(bucket: Path, descriptor: int, place: int) -> None:
    """Sort a bucket file's rows by height into the store at byte ``place``; remove it."""
    part = read_bucket(bucket)
    os.unlink(bucket)
    if len(part):
        data = np.take(part, height_order(part[:, 2]), axis=0).data.cast("B")
        del part
        while len(data):
            written = os.pwrite(descriptor, data, place)
            data, place = data[written:], place + written


@contextlib.contextmanager
def scratch_folder(parent: str | os.PathLike[str] | None = None) -> Iterator[Path]:
    """A temporary folder (in ``parent``, else the system's), removed afterwards."""
    folder = Path(tempfile.mkdtemp(prefix="slicer-store-", dir=parent))
    try:
        yield folder
    finally:
        shutil.rmtree(folder, ignore_errors=True)


__all__ = ["BANDED_BYTES", "BUCKET_ROWS", "SortedStore", "scratch_folder", "sort_into_store"]
