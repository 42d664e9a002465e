"""The paper's accuracy metric (IV.A): xy distance from each correlated point to the contours."""

from __future__ import annotations

from collections.abc import Sequence
from itertools import chain

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

_CANDIDATES = 4


def contour_segments(
    rings: Sequence[NDArray[np.float64]], closed: Sequence[bool]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The segments of a layer's contours, closing edge included for closed rings.

    Returns
    -------
    starts, ends : (s, 2) float64
    exact : bool
        False skips the ball check: the result may then exceed the true distance,
        by at most half a sample step when the point is near the segments (enough
        for thresholds, not for the accuracy metric).
    """
    starts, ends = [], []
    for ring, is_closed in zip(rings, closed, strict=True):
        if len(ring) == 0:
            continue
        if len(ring) == 1:
            starts.append(ring)
            ends.append(ring)
            continue
        following = np.roll(ring, -1, axis=0) if is_closed else ring[1:]
        starts.append(ring if is_closed else ring[:-1])
        ends.append(following)
    if not starts:
        return np.zeros((0, 2)), np.zeros((0, 2))
    return np.concatenate(starts), np.concatenate(ends)


def distances_to_segments(
    points: NDArray[np.float64],
    starts: NDArray[np.float64],
    ends: NDArray[np.float64],
    *,
    exact: bool = True,
) -> NDArray[np.float64]:
    """Distance from each point to the nearest of the segments (formula 10), exactly.

    Segments are densified into samples at most ``step`` apart; a KD-tree over the
    samples names a few candidate segments per point, and the exact point-to-segment
    distance is taken over those. The nearest segment has a sample within
    ``best + step / 2`` of the point, so where the candidates do not cover that
    ball, every sample inside it is checked too: the result is exact.

    Parameters
    ----------
    points : (n, 2) float64
    starts, ends : (s, 2) float64

    Returns
    -------
    (n,) float64
    """
    if len(points) == 0:
        return np.zeros(0)
    lengths = np.linalg.norm(ends - starts, axis=1)
    step = float(np.median(lengths[lengths > 0])) / 2 if np.any(lengths > 0) else 1.0
    pieces = np.maximum(1, np.ceil(lengths / step)).astype(np.int64)
    owner = np.repeat(np.arange(len(starts)), pieces + 1)
    offsets = np.arange(len(owner)) - np.repeat(np.cumsum(pieces + 1) - (pieces + 1), pieces + 1)
    t = offsets / np.repeat(pieces, pieces + 1)
    samples = starts[owner] + t[:, None] * (ends[owner] - starts[owner])
    k = min(_CANDIDATES, len(samples))
    tree = cKDTree(samples)
    sample_distance, nearest = tree.query(points, k=k)
    sample_distance = sample_distance.reshape(len(points), k)
    nearest = nearest.reshape(len(points), k)
    best = np.full(len(points), np.inf)
    for column in range(k):
        segment = owner[nearest[:, column]]
        best = np.minimum(best, _point_segment(points, starts[segment], ends[segment]))
    # Samples longer than step / 2 apart along a segment: the exact nearest segment
    # has a sample within best + step / 2 (half the longest piece, to be safe).
    reach = best + float((lengths / pieces).max()) / 2
    if not exact:
        return best
    uncovered = np.flatnonzero((sample_distance[:, -1] < reach) & (len(samples) > k))
    if len(uncovered):
        balls = tree.query_ball_point(points[uncovered], r=reach[uncovered])
        sizes = np.fromiter((len(b) for b in balls), dtype=np.intp, count=len(balls))
        rows = np.repeat(uncovered, sizes)
        segment = owner[np.fromiter(chain.from_iterable(balls), dtype=np.intp)]
        checked = _point_segment(points[rows], starts[segment], ends[segment])
        np.minimum.at(best, rows, checked)
    return best


def _point_segment(
    p: NDArray[np.float64], a: NDArray[np.float64], b: NDArray[np.float64]
) -> NDArray[np.float64]:
    ab = b - a
    denom = (ab * ab).sum(axis=1)
    t = np.where(denom > 0, ((p - a) * ab).sum(axis=1) / np.where(denom > 0, denom, 1), 0.0)
    t = np.clip(t, 0.0, 1.0)
    closest = a + t[:, None] * ab
    return np.asarray(np.linalg.norm(p - closest, axis=1))
