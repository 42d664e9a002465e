"""A result's layer points: exactly the slice plan's slabs, placed; evenly sampled above a cap."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.typing import NDArray

from slicer_core.errors import PointCloudError
from slicer_core.export import result_from_json, result_to_json
from slicer_core.layer_points import even_sample, layer_points
from slicer_core.parameters import SliceParameters
from slicer_core.pipeline import plan_slice, slice_point_cloud


def blob(seed: int = 0, points: int = 3000) -> NDArray[np.float64]:
    """A seeded lumpy ellipsoid shell, off the origin (so that placement moves it)."""
    rng = np.random.default_rng(seed)
    directions = rng.normal(size=(points, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    radii = np.array([3.0, 2.0, 4.0]) * (1 + 0.05 * np.sin(5 * directions[:, :1]))
    return directions * radii + np.array([10.0, -4.0, 7.0])


CASES = {
    "defaults": SliceParameters(layers=7),
    "cm-scaled": SliceParameters(layers=5, units="cm", scale=2.5),
    "tilted-source": SliceParameters(
        layer_thickness=0.9, build_direction=(0.3, 1.0, 0.2), z_origin="source"
    ),
    "inches-upside-down": SliceParameters(layers=6, units="in", build_direction=(0, 0, -1)),
}


@pytest.mark.parametrize("name", list(CASES))
def test_each_layer_is_the_plans_slab_placed(name: str) -> None:
    cloud = blob()
    plan = plan_slice(cloud, CASES[name])
    found = layer_points(cloud, plan.resolved, plan.heights)
    assert found.layers == plan.layers
    np.testing.assert_array_equal(found.cloud, plan.cloud)  # bit for bit
    for index in range(plan.layers):
        expected = plan.cloud[plan.starts[index] : plan.stops[index], :2]
        assert found.count(index) == len(expected) > 0
        np.testing.assert_array_equal(found.layer(index), expected)


def test_layers_match_the_input_transformed_by_hand() -> None:
    """Independent of the library's placement: metres, scale 2, y up, on the bed."""
    cloud = blob(seed=3)
    parameters = SliceParameters(layers=4, units="m", scale=2.0, build_direction=(0, 1, 0))
    plan = plan_slice(cloud, parameters)
    found = layer_points(cloud, plan.resolved, plan.heights)
    # +y onto +z: x stays, y becomes z, z becomes -y (a right-handed quarter turn about x)
    placed = 2000.0 * np.column_stack([cloud[:, 0], -cloud[:, 2], cloud[:, 1]])
    placed[:, 2] -= placed[:, 2].min()
    half = plan.resolved.layer_thickness / 2
    for index, height in enumerate(plan.heights):
        inside = placed[np.abs(placed[:, 2] - height) <= half * (1 + 1e-9)]
        got = found.layer(index)
        assert len(got) == len(inside)
        np.testing.assert_allclose(_rows(got), _rows(inside[:, :2]), rtol=0, atol=1e-9)


def _rows(points: NDArray[np.float64]) -> NDArray[np.float64]:
    return points[np.lexsort(points.T[::-1])]


def test_counts_are_the_results_point_counts_after_a_json_round_trip() -> None:
    cloud = blob(seed=1, points=2000)
    result = result_from_json(result_to_json(slice_point_cloud(cloud, CASES["cm-scaled"])))
    heights = np.array([layer.z for layer in result.layers])
    found = layer_points(cloud, result.parameters, heights)
    assert [found.count(i) for i in range(found.layers)] == [
        layer.points for layer in result.layers
    ]


def test_above_the_limit_an_even_sample() -> None:
    cloud = blob(seed=2)
    plan = plan_slice(cloud, SliceParameters(layers=3))
    found = layer_points(cloud, plan.resolved, plan.heights)
    full = found.layer(1)
    assert len(full) > 500
    sampled = found.layer(1, limit=100)
    np.testing.assert_array_equal(sampled, full[(np.arange(100) * len(full)) // 100])
    np.testing.assert_array_equal(found.layer(1, limit=len(full)), full)
    assert len(found.layer(1, limit=1)) == 1


@pytest.mark.parametrize(
    ("count", "limit", "expected"),
    [(0, 5, []), (3, 5, [0, 1, 2]), (5, 5, [0, 1, 2, 3, 4]), (10, 4, [0, 2, 5, 7]), (7, 1, [0])],
)
def test_even_sample(count: int, limit: int, expected: list[int]) -> None:
    assert even_sample(count, limit).tolist() == expected


def test_bad_input_is_refused() -> None:
    plan = plan_slice(blob(), SliceParameters(layers=2))
    with pytest.raises(PointCloudError, match="shape"):
        layer_points(np.zeros((4, 2)), plan.resolved, plan.heights)
    with pytest.raises(PointCloudError, match="finite"):
        layer_points(np.array([[0.0, 0.0, np.nan]]), plan.resolved, plan.heights)
    found = layer_points(blob(), plan.resolved, plan.heights)
    with pytest.raises(IndexError, match="2 layers"):
        found.layer(2)
    with pytest.raises(ValueError, match="at least 1"):
        even_sample(3, 0)
