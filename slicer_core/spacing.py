"""Point spacing: the median nearest-neighbour distance of a cloud."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from slicer_core.errors import PointCloudError

DEFAULT_SAMPLE = 200_000


def point_spacing(
    points: NDArray[np.float64], *, sample: int = DEFAULT_SAMPLE, seed: int = 0
) -> float:
    """Median distance from a point to its nearest distinct neighbour.

    Parameters
    ----------
    points : (n, d) float64
        The cloud (``d`` is 2 or 3).
    sample : int
        At most this many query points, drawn with a seeded generator, so that big
        clouds cost a bounded time; every point is still a candidate neighbour.
    seed : int
        Seed of the sample (the same cloud gives the same spacing).

    Returns
    -------
    float
        The spacing, > 0.

    Raises
    ------
    PointCloudError
        With fewer than two distinct points.
    """
    points = np.asarray(points, dtype=np.float64)
    unique = np.unique(points, axis=0) if len(points) <= 2 * sample else points
    if len(unique) < 2:
        raise PointCloudError("the point spacing needs at least two distinct points")
    tree = cKDTree(unique)
    if len(unique) > sample:
        rng = np.random.default_rng(seed)
        queries = unique[rng.choice(len(unique), size=sample, replace=False)]
    else:
        queries = unique
    # k=3: the nearest hit is the point itself; a second copy of a duplicate (only
    # possible for big un-deduplicated clouds) is skipped by taking the first d > 0.
    distances, _ = tree.query(queries, k=3)
    positive = np.where(distances[:, 1] > 0, distances[:, 1], distances[:, 2])
    positive = positive[np.isfinite(positive) & (positive > 0)]
    if len(positive) == 0:
        raise PointCloudError("the point spacing needs at least two distinct points")
    return float(np.median(positive))
