"""The paper's accuracy metric: contour_segments and distances_to_segments."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from slicer_core.accuracy import contour_segments, distances_to_segments

SQUARE = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])


def _brute(points: np.ndarray, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """Shapely's distance from every point to every segment, the minimum per point."""
    lines = shapely.linestrings(np.stack([starts, ends], axis=1))
    return np.asarray(shapely.distance(shapely.points(points)[:, None], lines[None, :]).min(axis=1))


def _ring(rng: np.random.Generator, vertices: int, center: float = 5.0) -> np.ndarray:
    """A random star-shaped (simple) ring."""
    angles = np.sort(rng.uniform(0.0, 2.0 * np.pi, vertices))
    radii = rng.uniform(1.0, 5.0, vertices)
    return np.c_[radii * np.cos(angles), radii * np.sin(angles)] + center


def test_closed_ring_includes_its_closing_edge() -> None:
    starts, ends = contour_segments([SQUARE], [True])
    assert starts.tolist() == SQUARE.tolist()
    assert ends.tolist() == [[1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.0, 0.0]]


def test_open_ring_has_no_closing_edge() -> None:
    starts, ends = contour_segments([SQUARE], [False])
    assert starts.tolist() == SQUARE[:-1].tolist()
    assert ends.tolist() == SQUARE[1:].tolist()


@pytest.mark.parametrize(
    ("rings", "closed", "count"),
    [
        ([], [], 0),
        ([np.zeros((0, 2))], [False], 0),
        ([np.array([[2.0, 3.0]])], [False], 1),  # one point: a zero-length segment
        ([np.array([[2.0, 3.0]])], [True], 1),
        ([np.array([[0.0, 0.0], [1.0, 0.0]])], [False], 1),
        ([np.array([[0.0, 0.0], [1.0, 0.0]])], [True], 2),
        ([SQUARE, SQUARE + 5.0, np.zeros((0, 2))], [True, False, True], 7),
    ],
    ids=[
        "none",
        "empty ring",
        "one point open",
        "one point closed",
        "two open",
        "two closed",
        "mixed",
    ],
)
def test_segment_counts(rings: list[np.ndarray], closed: list[bool], count: int) -> None:
    starts, ends = contour_segments(rings, closed)
    assert starts.shape == (count, 2)
    assert ends.shape == (count, 2)


def test_segments_keep_ring_order() -> None:
    starts, ends = contour_segments([SQUARE, SQUARE + 5.0], [True, True])
    np.testing.assert_array_equal(starts[4:], SQUARE + 5.0)
    np.testing.assert_array_equal(ends[:4], np.roll(SQUARE, -1, axis=0))


def test_rings_and_flags_must_pair_up() -> None:
    with pytest.raises(ValueError, match="zip"):
        contour_segments([SQUARE, SQUARE], [True])


def test_no_points_give_no_distances() -> None:
    starts, ends = contour_segments([SQUARE], [True])
    assert distances_to_segments(np.zeros((0, 2)), starts, ends).shape == (0,)


@pytest.mark.parametrize(
    ("point", "distance"),
    [
        ((0.5, 0.0), 0.0),  # on the segment
        ((0.0, 0.0), 0.0),  # on an end
        ((0.25, 2.0), 2.0),  # above the middle
        ((0.75, -0.5), 0.5),  # below
        ((-3.0, 4.0), 5.0),  # beyond the start: distance to the start
        ((4.0, -4.0), 5.0),  # beyond the end: distance to the end
    ],
)
def test_one_segment(point: tuple[float, float], distance: float) -> None:
    starts, ends = np.array([[0.0, 0.0]]), np.array([[1.0, 0.0]])
    got = distances_to_segments(np.array([point]), starts, ends)
    assert got.tolist() == pytest.approx([distance], abs=1e-15)


def test_zero_length_segments_are_points() -> None:
    rng = np.random.default_rng(91)
    centres = rng.uniform(0.0, 10.0, (6, 2))
    points = rng.uniform(0.0, 10.0, (50, 2))
    got = distances_to_segments(points, centres, centres.copy())
    expected = np.linalg.norm(points[:, None] - centres[None], axis=2).min(axis=1)
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)


def test_ring_vertices_are_at_distance_zero() -> None:
    ring = _ring(np.random.default_rng(92), 40)
    starts, ends = contour_segments([ring], [True])
    assert distances_to_segments(ring, starts, ends).max() < 1e-12


@pytest.mark.parametrize("seed", range(25))
def test_matches_shapely_on_a_layer_of_rings(seed: int) -> None:
    rng = np.random.default_rng(seed)
    rings = [_ring(rng, int(rng.integers(3, 40)), center) for center in (5.0, 20.0)]
    polyline = np.cumsum(rng.normal(0.0, 1.0, (int(rng.integers(2, 20)), 2)), axis=0) + 12.0
    starts, ends = contour_segments([*rings, polyline], [True, True, False])
    points = rng.uniform(-2.0, 27.0, (int(rng.integers(1, 60)), 2))
    got = distances_to_segments(points, starts, ends)
    np.testing.assert_allclose(got, _brute(points, starts, ends), rtol=0, atol=1e-9)


@pytest.mark.parametrize("seed", range(10))
def test_matches_shapely_near_a_densely_traced_ring(seed: int) -> None:
    # Contours as the tracer makes them: many short, uneven segments, points close by.
    rng = np.random.default_rng(200 + seed)
    angles = np.sort(rng.uniform(0.0, 2.0 * np.pi, 300))
    radii = 1.0 + rng.normal(0.0, 0.01, 300)
    ring = np.c_[radii * np.cos(angles), radii * np.sin(angles)]
    starts, ends = contour_segments([ring], [True])
    theta = rng.uniform(0.0, 2.0 * np.pi, 200)
    rho = 1.0 + rng.normal(0.0, 0.05, 200)
    points = np.c_[rho * np.cos(theta), rho * np.sin(theta)]
    got = distances_to_segments(points, starts, ends)
    np.testing.assert_allclose(got, _brute(points, starts, ends), rtol=0, atol=1e-9)


@pytest.mark.parametrize("seed", range(25))
def test_never_under_estimates_on_any_segments(seed: int) -> None:
    # Arbitrary (crossing) segments: the candidates may miss the nearest segment, but
    # every value is the distance to some segment, so it is never below the minimum.
    rng = np.random.default_rng(300 + seed)
    count = int(rng.integers(1, 20))
    starts = rng.uniform(0.0, 10.0, (count, 2))
    ends = rng.uniform(0.0, 10.0, (count, 2))
    points = rng.uniform(-2.0, 12.0, (30, 2))
    got = distances_to_segments(points, starts, ends)
    assert np.all(got >= _brute(points, starts, ends) - 1e-12)


def test_point_between_a_long_wall_and_a_small_hole() -> None:
    outer = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]])
    hole = np.array([[1.15, 0.4], [1.15, 0.6], [1.35, 0.6], [1.35, 0.4]])
    starts, ends = contour_segments([outer, hole], [True, True])
    point = np.array([[1.25, 0.1]])  # 0.1 above the bottom wall, 0.3 below the hole
    assert distances_to_segments(point, starts, ends)[0] == pytest.approx(0.1)
