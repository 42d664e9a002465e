"""The PointCloud value: read-only points plus where they came from."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np
from numpy.typing import NDArray


class ReadValue:
    """What a value read from a source says about it: the rows dropped, the coordinates' bounds.

    Shared by `PointCloud` and `Mesh`, which hold ``dropped`` and name their coordinates.
    """

    dropped: Mapping[str, int]

    def _coordinates(self) -> NDArray[np.float64]:
        """The ``(n, 3)`` coordinates the bounds are of (points, or a mesh's vertices)."""
        raise NotImplementedError

    def _freeze_dropped(self) -> None:
        """Make ``dropped`` a read-only copy (from ``__post_init__`` of a frozen dataclass)."""
        object.__setattr__(self, "dropped", MappingProxyType(dict(self.dropped)))

    @property
    def dropped_total(self) -> int:
        """Number of rows (a mesh: faces) discarded, all reasons together."""
        return int(sum(self.dropped.values()))

    @property
    def bounds(self) -> NDArray[np.float64]:
        """``(2, 3)`` array: the minimum and maximum corner (zeros when there are none)."""
        coordinates = self._coordinates()
        if len(coordinates) == 0:
            return np.zeros((2, 3))
        return np.stack([coordinates.min(axis=0), coordinates.max(axis=0)])


@dataclass(frozen=True)
class PointCloud(ReadValue):
    """A cloud of 3D points read from one source.

    Attributes
    ----------
    points : (n, 3) float64, read-only
        The usable points, in file order.
    format : str
        The detected format (``"ply"``, ``"pcd"``, ``"xyz"``, ``"las"``, ...).
    name : str
        The source's name (a file name, or ``"<stream>"``).
    dropped : Mapping[str, int]
        Rows discarded while reading, counted by reason (``"nan"``, ``"truncated"``, ...).
    """

    points: NDArray[np.float64]
    format: str
    name: str = "<stream>"
    dropped: Mapping[str, int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        points = np.asarray(self.points, dtype=np.float64)
        if points.ndim != 2 or points.shape[1] != 3:
            raise ValueError(f"points must have shape (n, 3), got {points.shape}")
        if points.flags.writeable:
            points.flags.writeable = False  # no copy: readers hand over arrays they own
        object.__setattr__(self, "points", points)
        self._freeze_dropped()

    def _coordinates(self) -> NDArray[np.float64]:
        return self.points
