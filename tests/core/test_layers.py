"""Layer planning: rotation_to_z, plan_heights and slab_bounds."""

from __future__ import annotations

import numpy as np
import pytest

from slicer_core.errors import ParameterError
from slicer_core.layers import height_order, plan_heights, rotation_to_z, slab_bounds

DIRECTIONS = {
    "+z": (0.0, 0.0, 1.0),
    "-z": (0.0, 0.0, -1.0),
    "near +z": (1e-9, -1e-9, 1.0),
    "near -z": (1e-9, 0.0, -1.0),
    "just off -z": (1e-7, 0.0, -1.0),
    "+x": (1.0, 0.0, 0.0),
    "-y": (0.0, -1.0, 0.0),
    "diagonal": (1.0, 1.0, 1.0),
    "not unit": (-3.0, 4.0, -12.0),
    "lower diagonal": (0.3, -0.2, -0.9),
}


@pytest.mark.parametrize("direction", DIRECTIONS.values(), ids=DIRECTIONS.keys())
def test_rotation_maps_direction_to_plus_z(direction: tuple[float, float, float]) -> None:
    rotation = rotation_to_z(direction)
    unit = np.asarray(direction) / np.linalg.norm(direction)
    # Near the poles the matrix snaps to the pole's one, which moves the direction
    # by at most its tiny tilt.
    np.testing.assert_allclose(rotation @ unit, [0.0, 0.0, 1.0], atol=1e-8)


@pytest.mark.parametrize("direction", DIRECTIONS.values(), ids=DIRECTIONS.keys())
def test_rotation_is_proper_and_orthonormal(direction: tuple[float, float, float]) -> None:
    rotation = rotation_to_z(direction)
    assert rotation.shape == (3, 3)
    assert rotation.dtype == np.float64
    np.testing.assert_allclose(rotation @ rotation.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(rotation) == pytest.approx(1.0, abs=1e-12)


def test_rotation_of_plus_z_is_exactly_the_identity() -> None:
    assert np.array_equal(rotation_to_z((0.0, 0.0, 1.0)), np.eye(3))


def test_rotation_random_directions() -> None:
    rng = np.random.default_rng(101)
    for direction in rng.normal(size=(200, 3)):
        rotation = rotation_to_z(tuple(direction))
        unit = direction / np.linalg.norm(direction)
        np.testing.assert_allclose(rotation @ unit, [0.0, 0.0, 1.0], atol=1e-12)
        np.testing.assert_allclose(rotation @ rotation.T, np.eye(3), atol=1e-12)


@pytest.mark.parametrize(
    ("z_min", "z_max", "layers"),
    [(0.0, 10.0, 1), (0.0, 10.0, 4), (-2.5, 7.5, 40), (100.0, 100.5, 7)],
)
def test_plan_with_layer_count_gives_slab_centres(z_min: float, z_max: float, layers: int) -> None:
    heights, thickness = plan_heights(
        z_min, z_max, layers=layers, layer_thickness=None, max_layers=10_000
    )
    assert len(heights) == layers
    assert thickness == pytest.approx((z_max - z_min) / layers)
    expected = z_min + (np.arange(layers) + 0.5) * (z_max - z_min) / layers
    np.testing.assert_allclose(heights, expected, rtol=0, atol=1e-12)
    assert np.all(np.diff(heights) > 0)


def test_plan_defaults_to_forty_layers() -> None:
    heights, thickness = plan_heights(0.0, 4.0, layers=None, layer_thickness=None, max_layers=100)
    assert len(heights) == 40
    assert thickness == pytest.approx(0.1)


@pytest.mark.parametrize(
    ("z_min", "z_max", "layer_thickness", "count"),
    [
        (0.0, 10.0, 2.5, 4),  # an exact multiple: no extra sliver layer
        (0.0, 1.0, 0.1, 10),  # 1.0 / 0.1 is 10.000000000000002 in floating point
        (0.0, 10.0, 3.0, 4),  # the last slab overhangs the top
        (0.0, 10.0, 25.0, 1),  # thicker than the cloud
        (-5.0, 5.0, 0.3, 34),
    ],
)
def test_plan_with_layer_thickness(
    z_min: float, z_max: float, layer_thickness: float, count: int
) -> None:
    heights, thickness = plan_heights(
        z_min, z_max, layers=None, layer_thickness=layer_thickness, max_layers=10_000
    )
    assert thickness == layer_thickness
    assert len(heights) == count
    np.testing.assert_allclose(heights, z_min + (np.arange(count) + 0.5) * layer_thickness)
    assert heights[-1] + thickness / 2 >= z_max - 1e-9 * layer_thickness


@pytest.mark.parametrize(
    ("layers", "layer_thickness"),
    [(11, None), (None, 0.09)],
    ids=["layers", "layer_thickness"],
)
def test_plan_refuses_more_than_max_layers(
    layers: int | None, layer_thickness: float | None
) -> None:
    with pytest.raises(ParameterError, match=r"limit of 10\b"):
        plan_heights(0.0, 1.0, layers=layers, layer_thickness=layer_thickness, max_layers=10)


def test_a_denormal_thickness_is_refused_not_an_overflow() -> None:
    # extent / 1e-310 is infinite: math.ceil raised OverflowError (a traceback in the CLI)
    with pytest.raises(ParameterError, match=r"layer_thickness=1e-310 .* limit of 10000"):
        plan_heights(0.0, 1.0, layers=None, layer_thickness=1e-310, max_layers=10_000)


@pytest.mark.parametrize(
    ("layers", "layer_thickness"),
    [(10, None), (None, 0.1)],
    ids=["layers", "layer_thickness"],
)
def test_plan_at_exactly_max_layers_is_accepted(
    layers: int | None, layer_thickness: float | None
) -> None:
    heights, _ = plan_heights(
        0.0, 1.0, layers=layers, layer_thickness=layer_thickness, max_layers=10
    )
    assert len(heights) == 10


@pytest.mark.parametrize(("layers", "layer_thickness"), [(None, None), (25, None), (None, 0.01)])
def test_flat_cloud_gives_one_layer_of_thickness_zero(
    layers: int | None, layer_thickness: float | None
) -> None:
    heights, thickness = plan_heights(
        3.25, 3.25, layers=layers, layer_thickness=layer_thickness, max_layers=10
    )
    assert heights.tolist() == [3.25]
    assert thickness == 0.0
    starts, stops = slab_bounds(np.full(5, 3.25), heights, thickness / 2)
    assert (starts.tolist(), stops.tolist()) == ([0], [5])


def test_slab_bounds_match_brute_force() -> None:
    rng = np.random.default_rng(7)
    z = rng.uniform(-1.0, 3.0, 500)
    z[100:110] = 0.5  # ties at a slab boundary
    z = np.sort(z)
    heights = np.array([-2.0, 0.0, 0.25, 1.0, 2.9, 5.0])
    half = 0.25
    starts, stops = slab_bounds(z, heights, half)
    for h, start, stop in zip(heights, starts, stops, strict=True):
        expected = np.flatnonzero(np.abs(z - h) <= half)
        assert np.array_equal(np.arange(start, stop), expected)


def test_slab_bounds_include_points_exactly_on_both_faces() -> None:
    z = np.array([0.0, 0.5, 1.0, 1.5, 2.0])
    starts, stops = slab_bounds(z, np.array([0.5, 1.5]), 0.5)
    assert starts.tolist() == [0, 2]
    assert stops.tolist() == [3, 5]


def test_slabs_of_a_plan_cover_every_interior_point() -> None:
    rng = np.random.default_rng(3)
    z = np.sort(rng.uniform(2.0, 9.0, 2000))
    z_min, z_max = 2.0, 9.0
    for layers in (1, 3, 17, 40):
        heights, thickness = plan_heights(
            z_min, z_max, layers=layers, layer_thickness=None, max_layers=100
        )
        starts, stops = slab_bounds(z, heights, thickness / 2)
        counts = np.zeros(len(z), dtype=int)
        for start, stop in zip(starts, stops, strict=True):
            counts[start:stop] += 1
        assert counts.min() >= 1


# Bug: the slab faces are computed as ``z_min + (i + 0.5) t -/+ t / 2`` and round to a
# value just inside the cloud, so the lowest or highest point of the cloud is in no slab
# (e.g. z in [0, 1] with 3 layers: the top face is 1 - 1.1e-16). The pipeline then counts
# that point in no layer's n_i and leaves it out of the accuracy metric.
EXTREME_CASES = {
    "top, 3 layers over [0, 1]": (0.0, 1.0, 3, None),
    "top, 175 layers": (-88.28639303896114, 247.83133138963865, 175, None),
    "bottom, 1 layer": (96.36566457435876, 940.1563831525232, 1, None),
    "bottom, layer_thickness": (14.406219994077503, 802.2381343956122, None, 20.901663035142757),
}


@pytest.mark.parametrize(
    ("z_min", "z_max", "layers", "layer_thickness"),
    EXTREME_CASES.values(),
    ids=EXTREME_CASES.keys(),
)
def test_slabs_of_a_plan_contain_the_lowest_and_highest_point(
    z_min: float, z_max: float, layers: int | None, layer_thickness: float | None
) -> None:
    heights, thickness = plan_heights(
        z_min, z_max, layers=layers, layer_thickness=layer_thickness, max_layers=10_000
    )
    starts, stops = slab_bounds(np.array([z_min, z_max]), heights, thickness / 2)
    assert starts[0] == 0, f"z_min is below the first slab by {heights[0] - thickness / 2 - z_min}"
    assert stops[-1] == 2, f"z_max is above the last slab by {z_max - heights[-1] - thickness / 2}"


def _some_ties(rng: np.random.Generator) -> np.ndarray:
    """3000 distinct heights and 300 repeats of some of them (three at most), shuffled."""
    distinct = rng.normal(size=3000)
    repeats = np.concatenate([distinct[:200], distinct[100:200]])
    return rng.permutation(np.concatenate([distinct, repeats]))


@pytest.mark.parametrize(
    "heights",
    [
        np.random.default_rng(0).normal(size=2000),  # no ties
        np.round(np.random.default_rng(1).normal(size=2000), 1),  # many ties
        _some_ties(np.random.default_rng(2)),
        np.random.default_rng(4).normal(size=200_000).astype(np.float32).astype(np.float64),
        np.array([0.0, -0.0, 1.0, -0.0, 0.0, -1e-300, 1e-300, -5.0, 5e-324, -5e-324]),
        np.zeros(0),
        np.ones(1),
    ],
    ids=["distinct", "ties", "some-ties", "float32", "signed-zeros", "empty", "one"],
)
def test_height_order_is_the_stable_argsort(heights: np.ndarray) -> None:
    np.testing.assert_array_equal(height_order(heights), np.argsort(heights, kind="stable"))
