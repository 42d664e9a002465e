"""A point cloud read as a stream of chunks: binary PLY lazily, other formats whole."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from slicer_core.errors import PointCloudError
from slicer_core.io._source import Source, open_source

CHUNK_ROWS = 1 << 20


@dataclass
class StreamedCloud:
    """A cloud whose finite rows are read in chunks, as often as asked.

    Attributes
    ----------
    format : str
    name : str
    points, dropped, bounds
        Counted during the first whole pass (see :meth:`source`).
    """

    format: str
    name: str
    _source: Source
    _whole: NDArray[np.float64] | None = None
    _dropped_whole: dict[str, int] = field(default_factory=dict)
    points: int = 0
    dropped: dict[str, int] = field(default_factory=dict)
    bounds: NDArray[np.float64] = field(default_factory=lambda: np.zeros((2, 3)))
    _counted: bool = False

    def chunks(self) -> Iterator[NDArray[np.float64]]:
        """The finite rows, ``(m, 3)`` float64 chunks in file order (the same each time)."""
        counting = not self._counted
        points, nan, inf = 0, 0, 0
        lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
        for chunk in self._raw():
            finite = np.isfinite(chunk)
            if not finite.all():
                keep = finite.all(axis=1)
                bad = chunk[~keep]
                n_nan = int(np.isnan(bad).any(axis=1).sum())
                nan, inf = nan + n_nan, inf + len(bad) - n_nan
                chunk = chunk[keep]
            if counting and len(chunk):
                points += len(chunk)
                lo, hi = np.minimum(lo, chunk.min(axis=0)), np.maximum(hi, chunk.max(axis=0))
            yield chunk
        if counting:
            self.points, self._counted = points, True
            self.dropped = dict(self._dropped_whole)
            self.dropped.update({reason: n for reason, n in (("nan", nan), ("inf", inf)) if n})
            self.bounds = np.stack([lo, hi]) if points else np.zeros((2, 3))
            if points == 0:
                detail = (
                    f" ({nan + inf} rows with NaN or infinite coordinates)" if nan or inf else ""
                )
                raise PointCloudError(
                    f"{self.name}: the {self.format.upper()} file holds no points{detail}."
                )

    def _raw(self) -> Iterator[NDArray[np.float64]]:
        if self._whole is not None:
            for start in range(0, len(self._whole), CHUNK_ROWS):
                yield self._whole[start : start + CHUNK_ROWS]
            return
        from slicer_core.io.ply import ply_chunks

        chunks = ply_chunks(self._source)
        assert chunks is not None
        with np.errstate(all="ignore"):
            yield from chunks

    def source(self) -> dict[str, Any]:
        """The result's ``source`` mapping (``export.source_of`` of the whole cloud)."""
        return {
            "format": self.format,
            "kind": "cloud",
            "points": self.points,
            "dropped": int(sum(self.dropped.values())),
            "bounds": self.bounds.tolist(),
        }


@contextlib.contextmanager
def open_stream(
    path: str | os.PathLike[str], *, format: str | None = None
) -> Iterator[StreamedCloud]:
    """Open a point cloud file as a `StreamedCloud` (a binary PLY is read lazily, chunk
    by chunk from the mapped file; other formats are read whole, then streamed).

    Raises as ``load_point_cloud`` does (an empty cloud when the first pass ends).
    """
    from slicer_core.io import _choose_format, _cloud
    from slicer_core.io.ply import ply_chunks

    with open_source(path) as opened:
        chosen = _choose_format(opened, format)
        if chosen == "ply" and ply_chunks(opened) is not None:
            yield StreamedCloud(chosen, opened.name, opened)
            return
        with np.errstate(all="ignore"):
            cloud = _cloud(opened, chosen)
        yield StreamedCloud(
            chosen, opened.name, opened, np.asarray(cloud.points), dict(cloud.dropped)
        )


__all__ = ["StreamedCloud", "open_stream"]
