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
    """Each point's own spacing, on the scale of :func:`point_spacing`."""
    return spacing_profile(points, neighbors=neighbors)[1]


def spacing_profile(
    points: NDArray[np.float64], *, neighbors: int = 6
) -> tuple[float, NDArray[np.float64]]:
    """The cloud's spacing and each point's own spacing, from one neighbour query.

    The local value is the distance to the ``neighbors``-th nearest point (steadier
    than the nearest alone), rescaled so that its median over the cloud equals the
    median nearest-neighbour distance: in a uniform cloud every value is about the
    spacing, where the cloud is 10 times sparser about 3 times that. The spacing is
    the median distance to the nearest distinct point, over every point.

    Parameters
    ----------
    points : (n, 3) float64
    neighbors : int

    Returns
    -------
    spacing : float
    local : (n,) float64, > 0

    Raises
    ------
    PointCloudError
        With fewer than two distinct points.
    """
    points = np.asarray(points, dtype=np.float64)
    k = min(neighbors, len(points) - 1)
    if k < 1:
        raise PointCloudError("the point spacing needs at least two distinct points")
    distances, _ = cKDTree(points).query(points, k=k + 1, workers=-1)
    distances = distances[:, 1:]
    # The nearest distinct neighbour: skip exact duplicates (distance 0).
    first = np.argmax(distances > 0, axis=1)
    nearest = distances[np.arange(len(points)), first]
    nearest = nearest[nearest > 0]
    if len(nearest) == 0:
        raise PointCloudError("the point spacing needs at least two distinct points")
    spacing = float(np.median(nearest))
    kth = distances[:, -1]
    scale = spacing / float(np.median(kth))
    local: NDArray[np.float64] = np.maximum(kth * scale, spacing * 1e-3)
    return spacing, local
