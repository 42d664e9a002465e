"""Point spacing: the median nearest-neighbour distance of a cloud."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from slicer_core._knn_kernel import knn_distances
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
        With fewer than two distinct points, or points that are not a finite (n, d)
        array with ``d`` in 1..3.
    """
    points = _cloud(points)
    unique = np.unique(points, axis=0) if len(points) <= 2 * sample else points
    if len(unique) < 2:
        raise PointCloudError("the point spacing needs at least two distinct points")
    queries = None
    if len(unique) > sample:
        rng = np.random.default_rng(seed)
        queries = rng.choice(len(unique), size=sample, replace=False)
    # The 2 nearest other points: a second copy of a duplicate (only possible for big
    # un-deduplicated clouds) is skipped by taking the first d > 0.
    distances = knn_distances(unique, 2, queries)
    positive = np.where(distances[:, 0] > 0, distances[:, 0], distances[:, 1])
    positive = positive[np.isfinite(positive) & (positive > 0)]
    if len(positive) < len(distances) / 2 and len(unique) == len(points) > 2 * sample:
        # A big cloud of mostly repeated points: measure its distinct points.
        return point_spacing(np.unique(points, axis=0), sample=len(points), seed=seed)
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
        With fewer than two distinct points, or points that are not a finite (n, d)
        array with ``d`` in 1..3.
    """
    points = _cloud(points)
    k = min(neighbors, len(points) - 1)
    if k < 1:
        raise PointCloudError("the point spacing needs at least two distinct points")
    # (n, k): the distances to the k nearest other points, nearest first
    distances = knn_distances(points, k)
    # The nearest distinct neighbour: skip exact duplicates (distance 0).
    first = np.argmax(distances > 0, axis=1)
    nearest = distances[np.arange(len(points)), first]
    nearest = nearest[nearest > 0]
    kth = distances[:, -1]
    if len(nearest) < len(points) / 2 or float(np.median(kth)) == 0.0:
        # Mostly repeated points: their neighbours are copies. Measure the distinct ones.
        unique, inverse = np.unique(points, axis=0, return_inverse=True)
        if len(unique) < 2:
            raise PointCloudError("the point spacing needs at least two distinct points")
        spacing, distinct = spacing_profile(unique, neighbors=neighbors)
        return spacing, distinct[inverse.ravel()]
    spacing = float(np.median(nearest))
    scale = spacing / float(np.median(kth))
    local: NDArray[np.float64] = np.maximum(kth * scale, spacing * 1e-3)
    return spacing, local


def _cloud(points: NDArray[np.float64]) -> NDArray[np.float64]:
    """``points`` as a finite (n, 3) float64 array; 1D and 2D points get zero columns."""
    array = np.asarray(points, dtype=np.float64)
    if array.ndim != 2 or not 1 <= array.shape[1] <= 3:
        raise PointCloudError(f"points must have shape (n, d) with d in 1..3, got {array.shape}")
    if not np.isfinite(array).all():
        raise PointCloudError("points contain NaN or infinite values")
    if array.shape[1] < 3:
        # a zero coordinate adds exactly 0 to every squared distance
        array = np.hstack([array, np.zeros((len(array), 3 - array.shape[1]))])
    return array
