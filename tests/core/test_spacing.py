"""Point spacing: the numba grid kNN against scipy's cKDTree (the former implementation)."""

from __future__ import annotations

import ast
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.typing import NDArray
from scipy.spatial import cKDTree

import slicer_core.spacing
from slicer_core import _knn_kernel
from slicer_core._knn_kernel import knn_distances
from slicer_core.errors import PointCloudError
from slicer_core.spacing import local_spacing, point_spacing, spacing_profile

Cloud = NDArray[np.float64]


def reference_distances(points: Cloud, k: int) -> Cloud:
    """cKDTree's k nearest other points (the query's first hit is a zero: dropped)."""
    distances: Cloud = cKDTree(points).query(points, k=k + 1)[0][:, 1:]
    return distances


def reference_profile(points: Cloud, neighbors: int = 6) -> tuple[float, Cloud]:
    """spacing_profile as it was, on cKDTree."""
    k = min(neighbors, len(points) - 1)
    distances = reference_distances(points, k)
    first = np.argmax(distances > 0, axis=1)
    nearest = distances[np.arange(len(points)), first]
    spacing = float(np.median(nearest[nearest > 0]))
    kth = distances[:, -1]
    return spacing, np.maximum(kth * (spacing / float(np.median(kth))), spacing * 1e-3)


def reference_point_spacing(points: Cloud, sample: int = 200_000, seed: int = 0) -> float:
    """point_spacing as it was, on cKDTree."""
    unique = np.unique(points, axis=0) if len(points) <= 2 * sample else points
    tree = cKDTree(unique)
    queries = unique
    if len(unique) > sample:
        rng = np.random.default_rng(seed)
        queries = unique[rng.choice(len(unique), size=sample, replace=False)]
    distances = tree.query(queries, k=3)[0]
    positive = np.where(distances[:, 1] > 0, distances[:, 1], distances[:, 2])
    return float(np.median(positive[np.isfinite(positive) & (positive > 0)]))


def _sphere(n: int, seed: int) -> Cloud:
    v = np.random.default_rng(seed).normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1)[:, None]


def _clouds() -> dict[str, Callable[[], Cloud]]:
    rng = np.random.default_rng(7)
    return {
        "random": lambda: rng.random((4000, 3)),
        "sphere surface": lambda: _sphere(6000, 1),
        "sphere sorted by z": lambda: (s := _sphere(6000, 2))[np.argsort(s[:, 2], kind="stable")],
        "duplicates": lambda: np.repeat(rng.random((700, 3)), [1, 2, 3, 9, 1, 4, 2] * 100, axis=0),
        "flat z": lambda: np.c_[rng.random((3000, 2)), np.full(3000, 0.25)],
        "line": lambda: np.c_[np.linspace(0, 1, 500) ** 2, np.zeros(500), np.ones(500)],
        "integer lattice (ties)": lambda: np.indices((12, 11, 10)).reshape(3, -1).T.astype(float),
        "offset 1e6": lambda: 1e6 + rng.random((3000, 3)),
        "two points": lambda: np.array([[0.0, 0.0, 0.0], [1.0, 2.0, 3.0]]),
        "three points": lambda: rng.random((3, 3)),
        "seven points": lambda: rng.random((7, 3)),
        "far outlier": lambda: np.r_[rng.random((3000, 3)) * 1e-3, [[1e3, 5.0, -7.0]]],
        "dense blob and sparse cloud": lambda: np.r_[
            rng.random((3000, 3)) * 1e-3, rng.random((300, 3)) * 10.0
        ],
        "two far clusters": lambda: np.r_[rng.random((1000, 3)), 1e5 + rng.random((1000, 3))],
    }


CLOUDS = _clouds()


@pytest.mark.parametrize("name", list(CLOUDS))
@pytest.mark.parametrize("k", [1, 2, 6, 11])
def test_knn_distances_equal_ckdtree(name: str, k: int) -> None:
    points = CLOUDS[name]()
    k = min(k, len(points) - 1)
    np.testing.assert_array_equal(knn_distances(points, k), reference_distances(points, k))


@pytest.mark.parametrize("name", list(CLOUDS))
def test_spacing_profile_equals_the_ckdtree_one(name: str) -> None:
    points = CLOUDS[name]()
    spacing, local = spacing_profile(points)
    expected_spacing, expected_local = reference_profile(points)
    assert np.isclose(spacing, expected_spacing, rtol=1e-12, atol=0)
    assert np.allclose(local, expected_local, rtol=1e-12, atol=0)
    assert np.allclose(local_spacing(points), expected_local, rtol=1e-12, atol=0)


@pytest.mark.parametrize("name", list(CLOUDS))
def test_point_spacing_equals_the_ckdtree_one(name: str) -> None:
    points = CLOUDS[name]()
    assert np.isclose(point_spacing(points), reference_point_spacing(points), rtol=1e-12, atol=0)


@pytest.mark.parametrize("sample", [50, 400, 1500])
def test_point_spacing_sample_is_the_same_seeded_draw(sample: int) -> None:
    # 1,000 points with duplicates: sample 50 and 400 skip deduplication (n > 2 * sample)
    base = np.random.default_rng(3).random((500, 3))
    points = np.r_[base, base[:500:2], base[:500:3]][:1000]
    for seed in (0, 5):
        got = point_spacing(points, sample=sample, seed=seed)
        want = reference_point_spacing(points, sample=sample, seed=seed)
        assert np.isclose(got, want, rtol=1e-12, atol=0)


def test_point_spacing_of_2d_points() -> None:
    points = np.random.default_rng(4).random((2000, 2))
    padded = np.c_[points, np.zeros(len(points))]
    assert np.isclose(point_spacing(points), reference_point_spacing(points), rtol=1e-12, atol=0)
    assert point_spacing(points) == point_spacing(padded)


def test_queries_pick_rows() -> None:
    points = _sphere(3000, 5)
    queries = np.array([2999, 0, 17, 1500])
    np.testing.assert_array_equal(
        knn_distances(points, 4, queries), reference_distances(points, 4)[queries]
    )


def test_fewer_points_than_neighbours_pad_with_inf() -> None:
    points = np.array([[0.0, 0.0, 0.0], [3.0, 4.0, 0.0]])
    np.testing.assert_array_equal(knn_distances(points, 3), [[5.0, np.inf, np.inf]] * 2)


def test_far_outliers_are_exact() -> None:
    # an outlier's shells would reach ~1000 cells out: it scans the occupied cells
    # instead (the pass over all cells), and stays exact
    rng = np.random.default_rng(8)
    points = np.r_[rng.random((20000, 3)) * 1e-2, [[10.0, 10.0, 10.0], [-10.0, 10.0, 0.0]]]
    np.testing.assert_array_equal(knn_distances(points, 6), reference_distances(points, 6))


def test_a_sparse_trail_off_a_dense_blob_is_exact() -> None:
    # trail points are left by the blob's fine grid and searched to the end in it: their
    # neighbours lie at all distances, in the shells and beyond, where the search
    # turns to the pass over all cells
    rng = np.random.default_rng(10)
    blob = rng.random((20000, 3)) * 1e-2
    steps = 1e-3 * 1.15 ** np.arange(60)
    directions = rng.normal(size=(60, 3))
    directions /= np.linalg.norm(directions, axis=1)[:, None]
    trail = 0.02 + np.cumsum(steps[:, None] * directions, axis=0)
    points = np.r_[blob, trail]
    for k in (2, 6, 10):
        np.testing.assert_array_equal(knn_distances(points, k), reference_distances(points, k))


def test_a_huge_bounding_box_keeps_keys_in_int64() -> None:
    rng = np.random.default_rng(9)
    points = np.r_[rng.random((2000, 3)) * 1e-3, [[1e15, -1e15, 1e15]]]
    np.testing.assert_array_equal(knn_distances(points, 3), reference_distances(points, 3))


@settings(max_examples=60, deadline=None)
@given(
    st.integers(2, 400),
    st.integers(1, 8),
    st.integers(0, 2**32 - 1),
    st.sampled_from([1.0, 1e-3, 1e4]),
    st.sampled_from([0.0, 1e6, -3e5]),
    st.sampled_from([0, 2, 3]),
)
def test_hypothesis_clouds_equal_ckdtree(
    n: int, k: int, seed: int, size: float, offset: float, flat: int
) -> None:
    rng = np.random.default_rng(seed)
    # coarse integer coordinates give duplicates and ties
    points = rng.integers(0, 12, size=(n, 3)).astype(float) * size / 12 + offset
    if flat < 3:
        points[:, flat] = offset
    k = min(k, n - 1)
    np.testing.assert_array_equal(knn_distances(points, k), reference_distances(points, k))
    if len(np.unique(points, axis=0)) >= 2:
        assert np.isclose(point_spacing(points), reference_point_spacing(points), rtol=1e-12)


def test_errors_are_point_cloud_errors() -> None:
    with pytest.raises(PointCloudError):
        spacing_profile(np.zeros((1, 3)))
    with pytest.raises(PointCloudError):
        spacing_profile(np.ones((5, 3)))  # no distinct points
    with pytest.raises(PointCloudError):
        point_spacing(np.ones((5, 3)))
    with pytest.raises(PointCloudError):
        point_spacing(np.zeros((0, 3)))
    with pytest.raises(PointCloudError, match="NaN"):
        spacing_profile(np.array([[0.0, 0.0, np.nan], [1.0, 1.0, 1.0]]))
    with pytest.raises(PointCloudError, match="shape"):
        point_spacing(np.zeros((4, 4)))


def test_the_cell_size_aims_at_a_few_points_per_cell() -> None:
    points = _sphere(200_000, 6)
    lo, hi = _knn_kernel._bounding_box(points)
    _, keys = _knn_kernel._cell_size(points, lo, hi - lo, 3.3)
    per_cell = len(points) / len(np.unique(keys))
    assert 3.3 / 1.3 < per_cell < 3.3 * 1.3


@pytest.mark.parametrize("module", [slicer_core.spacing, _knn_kernel])
def test_no_scipy_import(module: object) -> None:
    tree = ast.parse(Path(str(getattr(module, "__file__", ""))).read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            assert not any(alias.name.split(".")[0] == "scipy" for alias in node.names)
        if isinstance(node, ast.ImportFrom):
            assert (node.module or "").split(".")[0] != "scipy"


def test_mostly_repeated_points_give_a_positive_profile() -> None:
    # Every point repeated 10 times: its 6 nearest are its own copies.
    rng = np.random.default_rng(3)
    base = rng.uniform(0.0, 1.0, (50, 3))
    cloud = np.repeat(base, 10, axis=0)
    spacing, local = spacing_profile(cloud)
    assert spacing > 0
    assert np.all(local > 0) and np.all(np.isfinite(local))
    distinct, distinct_local = spacing_profile(base)
    assert spacing == distinct
    np.testing.assert_array_equal(local, np.repeat(distinct_local, 10))


def test_big_cloud_of_repeated_points_has_the_spacing_of_its_distinct_points() -> None:
    rng = np.random.default_rng(4)
    base = rng.uniform(0.0, 1.0, (300, 3))
    cloud = np.repeat(base, 5, axis=0)  # 1500 rows: more than 2 x the sample below
    assert point_spacing(cloud, sample=100) == point_spacing(base)


def test_a_search_split_over_two_threads_equals_the_tree() -> None:
    # More queries than SPLIT_QUERIES: the kNN search runs on two threads.
    rng = np.random.default_rng(8)
    n = _knn_kernel.SPLIT_QUERIES + 10_000
    theta, phi = rng.uniform(0, 2 * np.pi, n), np.arccos(rng.uniform(-1, 1, n))
    cloud = np.c_[np.sin(phi) * np.cos(theta), np.sin(phi) * np.sin(theta), np.cos(phi)]
    expected, _ = cKDTree(cloud).query(cloud, k=7)
    np.testing.assert_array_equal(knn_distances(cloud, 6), expected[:, 1:])
