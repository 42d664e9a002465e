"""Classes of a layer's points under the distance threshold r: classify_points."""

from __future__ import annotations

import numpy as np
import pytest

from slicer_core.classify import classify_points
from slicer_core.tangents import curve_tangents


def _partition(labels: np.ndarray) -> set[frozenset[int]]:
    return {frozenset(np.flatnonzero(labels == label).tolist()) for label in np.unique(labels)}


def _brute_classes(points: np.ndarray, r: float) -> np.ndarray:
    """Union-find over every pair at most r apart."""
    parent = list(range(len(points)))

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    distances = np.linalg.norm(points[:, None] - points[None], axis=2)
    for i, j in zip(*np.nonzero(np.triu(distances <= r, k=1)), strict=True):
        parent[root(int(i))] = root(int(j))
    return np.array([root(i) for i in range(len(points))])


def _circle(center: tuple[float, float], radius: float, n: int) -> np.ndarray:
    angles = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    return np.c_[center[0] + radius * np.cos(angles), center[1] + radius * np.sin(angles)]


CASES = {
    "one point": (np.array([[0.0, 0.0]]), 1.0, 1),
    "two points closer than r": (np.array([[0.0, 0.0], [0.5, 0.0]]), 1.0, 1),
    "two points farther than r": (np.array([[0.0, 0.0], [1.5, 0.0]]), 1.0, 2),
    # Condition (1): two classes are farther apart than r, so a gap of exactly r joins.
    "gap of exactly r": (np.array([[0.0, 0.0], [1.0, 0.0]]), 1.0, 1),
    "duplicates": (np.array([[2.0, 2.0], [2.0, 2.0], [2.0, 2.0]]), 0.1, 1),
    "chain of short steps": (np.c_[np.arange(50) * 0.9, np.zeros(50)], 1.0, 1),
    "chain broken once": (np.c_[np.r_[np.arange(10), np.arange(10) + 10.5], np.zeros(20)], 1.0, 2),
    "two clusters": (
        np.vstack([_circle((0, 0), 1.0, 40), _circle((5, 0), 1.0, 40)]),
        0.5,
        2,
    ),
    "ring inside ring": (
        np.vstack([_circle((0, 0), 3.0, 120), _circle((0, 0), 1.0, 40)]),
        0.5,
        2,
    ),
    "isolated points": (np.c_[np.arange(7) * 3.0, np.arange(7) * 3.0], 1.0, 7),
}


@pytest.mark.parametrize(("points", "r", "classes"), CASES.values(), ids=CASES.keys())
def test_number_of_classes(points: np.ndarray, r: float, classes: int) -> None:
    labels = classify_points(points, cluster_distance=r)
    assert labels.shape == (len(points),)
    assert labels.dtype == np.intp
    assert sorted(set(labels.tolist())) == list(range(classes))


def test_empty_input_gives_no_labels() -> None:
    labels = classify_points(np.zeros((0, 2)), cluster_distance=1.0)
    assert labels.shape == (0,)
    assert labels.dtype == np.intp


def test_two_clusters_are_split_along_their_members() -> None:
    rng = np.random.default_rng(41)
    left = rng.uniform(0.0, 1.0, (60, 2))
    right = rng.uniform(0.0, 1.0, (60, 2)) + np.array([3.0, 0.0])
    order = rng.permutation(120)
    points = np.vstack([left, right])[order]
    labels = classify_points(points, cluster_distance=0.5)
    assert _partition(labels) == {
        frozenset(np.flatnonzero(order < 60).tolist()),
        frozenset(np.flatnonzero(order >= 60).tolist()),
    }


def test_labels_are_numbered_by_first_appearance() -> None:
    points = np.array([[10.0, 0.0], [0.0, 0.0], [10.1, 0.0], [20.0, 0.0], [0.1, 0.0]])
    labels = classify_points(points, cluster_distance=0.5)
    assert labels.tolist() == [0, 1, 0, 2, 1]


@pytest.mark.parametrize("seed", range(12))
def test_classes_match_brute_force_connected_components(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 150))
    points = rng.uniform(0.0, 10.0, (n, 2))
    r = float(rng.uniform(0.3, 1.5))
    labels = classify_points(points, cluster_distance=r)
    assert _partition(labels) == _partition(_brute_classes(points, r))
    # First appearance numbering: the first point of class c comes before that of c + 1.
    _, first = np.unique(labels, return_index=True)
    assert np.all(np.diff(first) > 0)


@pytest.mark.parametrize("seed", range(4))
def test_conditions_of_the_paper_hold(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    points = rng.uniform(0.0, 10.0, (200, 2))
    r = 0.6
    labels = classify_points(points, cluster_distance=r)
    distances = np.linalg.norm(points[:, None] - points[None], axis=2)
    # (1) any two points of different classes are farther apart than r.
    different = labels[:, None] != labels[None, :]
    assert np.all(distances[different] > r)
    # (2) within a class, every point has a neighbour of its class within r
    # (connectivity itself is checked against brute force above).
    for label in np.unique(labels):
        members = np.flatnonzero(labels == label)
        if len(members) > 1:
            inner = distances[np.ix_(members, members)]
            np.fill_diagonal(inner, np.inf)
            assert np.all(inner.min(axis=1) <= r)


def test_partition_does_not_depend_on_input_order() -> None:
    rng = np.random.default_rng(51)
    points = rng.uniform(0.0, 5.0, (300, 2))
    labels = classify_points(points, cluster_distance=0.35)
    order = rng.permutation(len(points))
    shuffled = classify_points(points[order], cluster_distance=0.35)
    unshuffled = np.empty_like(shuffled)
    unshuffled[order] = shuffled
    assert _partition(unshuffled) == _partition(labels)
    assert len(np.unique(labels)) > 1


def _dashed(y: float, rng: np.random.Generator) -> np.ndarray:
    """Samples along the line at height y, 0.3 apart with a gap of 6 every 10 units."""
    x = np.arange(0.0, 60.0, 0.3)
    x = x[(x % 10.0) < 4.0]
    return np.c_[x, y + rng.normal(scale=0.05, size=len(x))]


def test_walls_closer_than_their_gaps_stay_apart_along_their_tangents() -> None:
    # Two parallel walls 3 apart whose samples leave gaps of 6: r = 7 holds each wall
    # together, and joins the two walls unless steps across the curve are refused.
    rng = np.random.default_rng(5)
    points = np.vstack([_dashed(0.0, rng), _dashed(3.0, rng)])
    radii = np.full(len(points), 7.0)
    assert len(np.unique(classify_points(points, cluster_distance=7.0, radii=radii))) == 1
    tangents = curve_tangents(points, np.full(len(points), 0.5))
    assert np.all(np.abs(tangents[:, 0]) > 0.99)  # every sample sees a horizontal line
    labels = classify_points(
        points,
        cluster_distance=7.0,
        radii=radii,
        tangents=tangents,
        lateral=np.full(len(points), 0.75),
    )
    half = len(points) // 2
    assert len(np.unique(labels)) == 2
    assert len(np.unique(labels[:half])) == 1 and len(np.unique(labels[half:])) == 1


def test_a_corner_stays_one_class_with_tangents() -> None:
    # An L of two perpendicular sides, the corner missing from the samples.
    side = np.arange(1.5, 20.0, 0.3)
    points = np.vstack([np.c_[side, np.zeros(len(side))], np.c_[np.zeros(len(side)), side]])
    radii = np.full(len(points), 7.0)
    tangents = curve_tangents(points, np.full(len(points), 0.5))
    labels = classify_points(
        points,
        cluster_distance=7.0,
        radii=radii,
        tangents=tangents,
        lateral=np.full(len(points), 0.75),
    )
    assert len(np.unique(labels)) == 1


def _circle(cx: float, radius: float, rng: np.random.Generator) -> np.ndarray:
    """Samples of a circle about 0.4 apart, with gaps of about 5 every 8 along it."""
    s = np.arange(0.0, 2 * np.pi * radius, 0.4)
    s = s[(s % 8.0) < 3.0]
    angles = s / radius
    xy = np.c_[cx + radius * np.cos(angles), radius * np.sin(angles)]
    return xy + rng.normal(scale=0.03, size=xy.shape)


def test_two_nearly_touching_circles_are_two_classes_with_tangents() -> None:
    # Two tubes' walls 4 apart at their nearest, samples with gaps of 5: r = 7 joins
    # them; a step from one to the other where each circle goes on is refused (before
    # 1 class: steps across the gap at 30 to 60 degrees to both tangents were taken).
    rng = np.random.default_rng(3)
    points = np.vstack([_circle(0.0, 20.0, rng), _circle(34.0, 10.0, rng)])
    radii = np.full(len(points), 7.0)
    assert len(np.unique(classify_points(points, cluster_distance=7.0, radii=radii))) == 1
    labels = classify_points(
        points,
        cluster_distance=7.0,
        radii=radii,
        tangents=curve_tangents(points, np.full(len(points), 0.5)),
        lateral=np.full(len(points), 0.75),
    )
    first = len(_circle(0.0, 20.0, np.random.default_rng(3)))
    assert len(np.unique(labels)) == 2
    assert len(np.unique(labels[:first])) == 1 and len(np.unique(labels[first:])) == 1
