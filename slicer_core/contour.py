"""One minimum-angle contour per class (paper III, Algorithm 1, made robust)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from slicer_core import _trace_kernel

_GROWTH = 4  # the second try looks at this many times K neighbours


@dataclass(frozen=True)
class TracedRing:
    """A traced ring: vertices in walking order (counter-clockwise for an outer boundary).

    Attributes
    ----------
    points : (L, 2) float64
        Vertices, the first not repeated at the end.
    closed : bool
    reason : str or None
        Why the ring is open, None when closed.
    """

    points: NDArray[np.float64]
    closed: bool
    reason: str | None


def trace_contour(
    points: NDArray[np.float64],
    *,
    neighbors: int,
    max_step: float,
    stop_distance: float,
) -> TracedRing:
    """Trace the outer boundary of one class of projected points.

    Algorithm 1 of the paper: the seed is the point of minimum x; from each point the
    next is, among its K nearest, the one of minimum angle measured from ``-e1``
    through ``e2 = e1 x Z`` (formulas 8, 9), with a virtual previous point that makes
    the first heading ``-y``, so an outer boundary is walked counter-clockwise. The
    walk stops within ``stop_distance`` of the seed (or on reaching it). Beyond the
    paper, so that it terminates with a simple ring: no point is used twice, a step
    whose edge would cross the ring built so far is rejected, K grows (then all points
    are tried) when no candidate is left, a dead end is backed out of, and the number
    of steps is bounded by twice the number of points.

    Parameters
    ----------
    points : (m, 2) float64
        The class's unique projected points.
    neighbors : int
        K, neighbours tried first.
    max_step : float
        Longest step of the first try (the class threshold r: the class is connected
        by steps shorter than r, so a step that long always exists).
    stop_distance : float
        epsilon of Algorithm 1.

    Returns
    -------
    TracedRing
        Closed rings are simple polygons with at least three vertices.
    """
    points = np.ascontiguousarray(points, dtype=np.float64)
    m = len(points)
    if m < 3:
        return TracedRing(points.copy(), False, f"class has {m} point(s), a ring needs 3")
    k_max = min(m - 1, max(neighbors * _GROWTH, neighbors + 1))
    _, idx = cKDTree(points).query(points, k=k_max + 1)
    table = np.where(idx[:, 1:] < m, idx[:, 1:], -1).astype(np.int64)
    extent = float(np.ptp(points, axis=0).max())
    cell = max(max_step, extent / 2048.0, 1e-12)
    path, status = _trace_kernel.trace(
        points, table, int(min(neighbors, k_max)), float(max_step), float(stop_distance), cell
    )
    ring = points[path]
    if status == _trace_kernel.CLOSED and len(ring) >= 3:
        if shapely.LinearRing(ring).is_simple and _signed_area(ring) != 0.0:
            return TracedRing(ring, True, None)
        return TracedRing(ring, False, "the walk closed on itself into a non-simple ring")
    if status == _trace_kernel.STALLED:
        return TracedRing(ring, False, "the walk found no admissible next point")
    if status == _trace_kernel.CLOSED:
        return TracedRing(ring, False, "the ring closed with fewer than 3 points")
    return TracedRing(ring, False, "the walk did not return to its seed within the step limit")


def _signed_area(ring: NDArray[np.float64]) -> float:
    x, y = ring[:, 0], ring[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
