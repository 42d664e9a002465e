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


def local_spacing(points: NDArray[np.float64], *, neighbors: int = 6) -> NDArray[np.float64]:
    """Each point's own spacing, on the scale of :func:`point_spacing`.

    The distance to the ``neighbors``-th nearest point (steadier than the nearest
    alone), rescaled so that its median over the cloud equals the median
    nearest-neighbour distance: in a uniform cloud every value is about the spacing,
    where the cloud is 10 times sparser about 3 times that.

    Parameters
    ----------
    points : (n, 3) float64
    neighbors : int

    Returns
    -------
    (n,) float64, > 0
    """
    points = np.asarray(points, dtype=np.float64)
    k = min(neighbors, len(points) - 1)
    if k < 1:
        return np.ones(len(points))
    distances, _ = cKDTree(points).query(points, k=k + 1, workers=-1)
    nearest = distances[:, 1]
    kth = distances[:, k]
    positive = nearest[nearest > 0]
    scale = float(np.median(positive)) / float(np.median(kth)) if len(positive) else 1.0
    local = kth * scale
    floor = float(np.median(positive)) * 1e-3 if len(positive) else 1.0
    result: NDArray[np.float64] = np.maximum(local, floor)
    return result
