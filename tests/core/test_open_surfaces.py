"""Open data stays open: one-sided scans give open polylines, never chords or slivers."""

from __future__ import annotations

import numpy as np
import pytest

from slicer_core.parameters import SliceParameters
from slicer_core.pipeline import slice_point_cloud
from slicer_core.spacing import point_spacing


def _half_cylinder(n: int, seed: int, noise: float = 0.0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    angle, z = rng.uniform(0.0, np.pi, n), rng.uniform(0.0, 1.0, n)
    cloud = np.column_stack([np.cos(angle), np.sin(angle), z])
    return cloud + rng.normal(scale=noise, size=cloud.shape) if noise else cloud


@pytest.mark.parametrize("noise", [0.0, 0.15])
@pytest.mark.parametrize("ratio", [0.3, 1.0, 8.0])
def test_a_one_sided_scan_gives_open_polylines_along_the_points(ratio: float, noise: float) -> None:
    # Regression (pcl-milk.pcd, a one-sided scan): layers closed by a chord across the
    # side the scanner never saw, and sliver rings that would print as solid walls.
    cloud = _half_cylinder(6000, seed=21)
    spacing = point_spacing(cloud)
    if noise:
        cloud = cloud + np.random.default_rng(22).normal(scale=noise * spacing, size=cloud.shape)
    result = slice_point_cloud(
        cloud, SliceParameters(layer_thickness=ratio * spacing, z_origin="source")
    )
    inner = [layer for layer in result.layers if 0.1 < layer.z < 0.9]
    closed = [f"z={layer.z:.3f}" for layer in inner if layer.sections]
    # Noise-free: never a ring. With noise of 0.15 s, measured: 1 layer of 250 (t = 0.3 s)
    # and of 75 (t = s) keeps a ring around a noisy stretch of the arc.
    assert len(closed) <= (0.02 * len(inner) if noise else 0), closed
    for layer in inner:
        assert layer.open_curves >= 1
        assert all(c.reason for c in layer.contours if not c.closed), "open curves say why"
        for contour in layer.contours:
            if contour.closed or not (contour.reason or "").startswith("open surface"):
                continue
            steps = np.hypot(*np.diff(np.asarray(contour.points), axis=0).T)
            assert steps.max() < 0.5, "a polyline step across missing data"
            # along the data: every vertex on the unit half circle
            radius = np.hypot(*np.asarray(contour.points).T)
            assert np.abs(radius - 1.0).max() < 0.05
    covered = [sum(len(c.points) for c in layer.contours) for layer in inner]
    assert np.mean(np.array(covered) >= 20) >= 0.95, sorted(covered)[:10]
    assert any("open curves" in warning for warning in result.warnings)


def _v_scan(n: int, seed: int, *, arm: float = 0.4, strays: int = 30) -> np.ndarray:
    """Two walls meeting at a right angle, seen from outside only, and stray points."""
    rng = np.random.default_rng(seed)
    along, z, left = rng.uniform(0.0, arm, n), rng.uniform(0.0, 1.0, n), rng.random(n) < 0.5
    walls = np.column_stack([np.where(left, -along, along), along, z]) / [np.sqrt(2), np.sqrt(2), 1]
    stray = np.column_stack(
        [rng.uniform(-0.4, 0.4, strays), rng.uniform(-0.1, 0.5, strays), rng.uniform(0, 1, strays)]
    )
    return np.vstack([walls, stray])


def test_regression_stray_points_do_not_let_a_one_sided_corner_close() -> None:
    # pcl-milk.pcd (a carton's corner seen from one side, with stray points) and
    # bunny-scan.ply: a stray point's own radius is large, and a class's reach was its
    # largest radius, so a V of open data was taken for a small compact section and
    # closed across the unseen side (12 layers of these 3 x 40; now 1).
    closed = []
    for seed in range(3):
        result = slice_point_cloud(_v_scan(8000, seed), SliceParameters(layers=40))
        closed += [(seed, layer.index) for layer in result.layers if layer.sections]
    assert len(closed) <= 2, closed
