"""Every real file in ../shared/data reads with the counts of its MANIFEST."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from slicer_core.io import load_point_cloud

# name: (format, points, dropped by reason, bbox min, bbox max) as in MANIFEST.md
MANIFEST = {
    "bunny.ply": ("ply", 35_947, {}, [-0.09469, 0.03299, -0.06187], [0.06101, 0.1873, 0.0588]),
    "bunny-scan.ply": ("ply", 40_256, {}, [-0.09475, 0.03574, -0.0587], [0.061, 0.1879, 0.05872]),
    "pcl-bunny.pcd": ("pcd", 397, {}, [-0.09394, 0.03742, -0.05503], [0.05956, 0.1845, 0.0578]),
    "pcl-milk.pcd": ("pcd", 13_704, {}, [-0.1401, -0.2638, 0.714], [0.01381, -0.01173, 0.891]),
    "pcl-colored-cloud.pcd": (
        "pcd",
        1_000,
        {},
        [-0.8871, -0.6507, 0.882],
        [0.4888, -0.3755, 1.532],
    ),
    "cat.off": ("off", 27_894, {}, [-16.74, -78.54, -0.968], [16.74, 121.5, 93.08]),
    "teapot.obj": ("obj", 3_644, {}, [-3, 0, -2], [3.434, 3.15, 2]),
    "horse.ply": ("ply", 48_485, {}, [-0.042, -0.09167, -0.07642], [0.042, 0.09167, 0.07642]),
    "fertility.off": ("off", 4_494, {}, [-75.66, -76.53, -36.81], [123.5, 67.78, 36.45]),
    "dragon.ply": ("ply", 50_002, {}, [-98.67, -41.3, -57.25], [103.1, 49.26, 76.86]),
    "featuretype.stl": ("stl", 1_722, {}, [-2.5, -1.25, 0], [2.5, 1.25, 1.375]),
    "lidar-simple.las": ("las", 1_065, {}, [6.356e5, 8.489e5, 406.6], [6.39e5, 8.535e5, 586.4]),
    "gymball.xyz": (
        "xyz",
        35_935,
        {"truncated": 1},
        [-1.296, -4.644, -0.6493],
        [1.806, -0.2275, 1.906],
    ),
}


@pytest.mark.data
def test_manifest_lists_exactly_the_files_checked_here(shared_data: Path) -> None:
    present = {path.name for path in shared_data.iterdir() if path.name != "MANIFEST.md"}
    assert present == set(MANIFEST)


@pytest.mark.data
@pytest.mark.parametrize("name", sorted(MANIFEST))
def test_real_file_reads_with_manifest_counts(shared_data: Path, name: str) -> None:
    fmt, points, dropped, low, high = MANIFEST[name]
    result = load_point_cloud(shared_data / name)
    assert (result.format, len(result.points), dict(result.dropped)) == (fmt, points, dropped)
    # the MANIFEST prints four significant digits
    np.testing.assert_allclose(result.bounds, [low, high], rtol=6e-4, atol=1e-3 * 1e-2)
    assert np.isfinite(result.points).all()


@pytest.mark.data
def test_gymball_truncated_last_line_value_is_not_a_point(shared_data: Path) -> None:
    result = load_point_cloud(shared_data / "gymball.xyz")
    assert not np.any(np.isclose(result.points[-1], -0.1959))
    assert len(result.points) + result.dropped_total == 35_936
