"""A cloud bucketed by height reads back as the stable height sort, range by range."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from slicer_core.io.buckets import BucketRows, bucket_into, read_bucket


def test_any_range_of_the_buckets_is_that_range_of_the_stable_sort(tmp_path: Path) -> None:
    rng = np.random.default_rng(4)
    points = rng.normal(size=(20_000, 3))
    points[::5, 2] = np.round(points[::5, 2], 1)  # many equal heights, across buckets too
    chunks = [points[i : i + 1_700] for i in range(0, len(points), 1_700)]
    buckets, paths = bucket_into(lambda: iter(chunks), tmp_path, bucket_rows=900)
    expected = points[np.argsort(points[:, 2], kind="stable")]
    assert buckets.counts.sum() == len(points) and len(paths) >= 20
    assert (buckets.z_first, buckets.z_last) == (expected[0, 2], expected[-1, 2])
    for b, path in enumerate(paths):  # unsorted, in stream order, disjoint heights
        rows = read_bucket(path)
        z = rows[:, 2]
        low = -np.inf if b == 0 else buckets.edges[b - 1]
        high = np.inf if b == len(paths) - 1 else buckets.edges[b]
        assert np.all((z >= low) & (z < high))
        mine = points[(points[:, 2] >= low) & (points[:, 2] < high)]
        assert np.array_equal(rows, mine)
    rows = BucketRows(buckets, lambda b: read_bucket(paths[b]), held=3)
    assert len(rows) == len(points)
    for begin, end in [(0, 1), (19_999, 20_000), (123, 4_567), (850, 960), (5, 6), (0, 20_000)]:
        assert np.array_equal(rows.rows(begin, end), expected[begin:end]), (begin, end)
    for begin in rng.integers(0, len(points), 40):  # short reads: selected, not sorted
        end = begin + int(rng.integers(1, 400))
        assert np.array_equal(rows.rows(begin, end), expected[begin:end])
    faces = np.concatenate([rng.normal(size=50), expected[::997, 2], [-9.0, 9.0]])
    for side in ("left", "right"):
        got = rows.bounds(faces, side)
        assert np.array_equal(got, np.searchsorted(expected[:, 2], faces, side=side))  # type: ignore[call-overload]


def test_the_placement_offset_is_added_before_bucketing(tmp_path: Path) -> None:
    points = np.random.default_rng(1).uniform(size=(3_000, 3)) + 5.0
    seen: list[float] = []

    def offset(lowest: float) -> np.ndarray:
        seen.append(lowest)
        return np.array([0.0, 0.0, -lowest])

    buckets, paths = bucket_into(lambda: iter([points]), tmp_path, offset=offset, bucket_rows=500)
    assert seen == [points[:, 2].min()]
    assert buckets.z_first == 0.0
    moved = points + np.array([0.0, 0.0, -seen[0]])
    expected = moved[np.argsort(moved[:, 2], kind="stable")]
    rows = BucketRows(buckets, lambda b: read_bucket(paths[b]))
    assert np.array_equal(rows.rows(0, len(points)), expected)
