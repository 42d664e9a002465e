"""The minimum-angle contour walk: trace_contour and its numba kernel."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely

from slicer_core.contour import TracedRing, trace_contour
from slicer_core.topology import signed_area

AREA_TOLERANCE = 0.02


def _circle(
    n: int, radius: float = 1.0, center: tuple[float, float] = (0.0, 0.0)
) -> tuple[np.ndarray, float]:
    """``n`` evenly spaced points on a circle, and their spacing."""
    angles = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    points = np.c_[center[0] + radius * np.cos(angles), center[1] + radius * np.sin(angles)]
    return points, 2.0 * radius * math.sin(math.pi / n)


def _boundary(vertices: list[tuple[float, float]], step: float) -> np.ndarray:
    """Points every ``step`` along a polygon's boundary, its corners included."""
    pieces = []
    for (x0, y0), (x1, y1) in zip(vertices, vertices[1:] + vertices[:1], strict=True):
        count = max(1, round(math.hypot(x1 - x0, y1 - y0) / step))
        t = np.arange(count) / count
        pieces.append(np.c_[x0 + t * (x1 - x0), y0 + t * (y1 - y0)])
    return np.vstack(pieces)


def _trace(points: np.ndarray, spacing: float, *, steps: float = 3.0) -> TracedRing:
    return trace_contour(points, neighbors=12, max_step=steps * spacing, stop_distance=spacing / 2)


def _assert_valid_closed_ring(ring: TracedRing, points: np.ndarray) -> None:
    assert ring.closed, ring.reason
    assert ring.reason is None
    assert len(ring.points) >= 3
    assert shapely.LinearRing(ring.points).is_simple
    assert signed_area(ring.points) > 0, "an outer boundary is walked counter-clockwise"
    # Vertices are class points, none used twice, the first one not repeated at the end.
    assert {tuple(p) for p in ring.points} <= {tuple(p) for p in points}
    assert len(np.unique(ring.points, axis=0)) == len(ring.points)
    # The walk starts at the seed, a point of minimum x.
    assert ring.points[0, 0] == points[:, 0].min()


CIRCLES = {
    "unit, 400 points": (400, 1.0, (0.0, 0.0)),
    "unit, 64 points": (64, 1.0, (0.0, 0.0)),
    "radius 5, far from the origin": (300, 5.0, (100.0, -50.0)),
    "radius 0.01": (200, 0.01, (0.3, 0.3)),
}


@pytest.mark.parametrize(("n", "radius", "center"), CIRCLES.values(), ids=CIRCLES.keys())
def test_dense_circle_gives_a_closed_simple_ccw_ring(
    n: int, radius: float, center: tuple[float, float]
) -> None:
    points, spacing = _circle(n, radius, center)
    ring = _trace(points, spacing)
    _assert_valid_closed_ring(ring, points)
    assert signed_area(ring.points) == pytest.approx(math.pi * radius**2, rel=AREA_TOLERANCE)
    # Every point of the class is on or inside the ring.
    polygon = shapely.Polygon(ring.points)
    assert shapely.distance(polygon, shapely.points(points)).max() < 1e-9 * radius


def test_circle_ring_does_not_depend_on_input_order() -> None:
    points, spacing = _circle(300)
    reference = _trace(points, spacing)
    rng = np.random.default_rng(61)
    for _ in range(3):
        shuffled = _trace(points[rng.permutation(len(points))], spacing)
        _assert_valid_closed_ring(shuffled, points)
        assert np.array_equal(shuffled.points, reference.points)


def test_square_with_collinear_points() -> None:
    corners = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]
    points = _boundary(corners, 0.04)
    rng = np.random.default_rng(62)
    points = points[rng.permutation(len(points))]
    ring = _trace(points, 0.04)
    _assert_valid_closed_ring(ring, points)
    assert signed_area(ring.points) == pytest.approx(1.0, abs=1e-12)
    assert len(ring.points) == len(points)  # every collinear point lies on the boundary


def test_three_points_in_clockwise_order_give_a_ccw_triangle() -> None:
    points = np.array([[0.0, 0.0], [0.0, 1.0], [1.0, 0.0]])
    ring = trace_contour(points, neighbors=3, max_step=2.0, stop_distance=0.25)
    _assert_valid_closed_ring(ring, points)
    assert signed_area(ring.points) == pytest.approx(0.5)


POLYGONS = {
    "L": [(0.0, 0.0), (2.0, 0.0), (2.0, 1.0), (1.0, 1.0), (1.0, 2.0), (0.0, 2.0)],
    "C": [(0, 0), (3, 0), (3, 1), (1, 1), (1, 2), (3, 2), (3, 3), (0, 3)],
    "star": [
        (r * math.cos(a), r * math.sin(a))
        for i, a in enumerate(np.linspace(0.0, 2.0 * math.pi, 10, endpoint=False))
        for r in [1.0 if i % 2 == 0 else 0.5]
    ],
}


@pytest.mark.parametrize("vertices", POLYGONS.values(), ids=POLYGONS.keys())
def test_concave_polygon_boundary(vertices: list[tuple[float, float]]) -> None:
    step = 0.02
    points = _boundary([(float(x), float(y)) for x, y in vertices], step)
    ring = _trace(points, step)
    _assert_valid_closed_ring(ring, points)
    expected = shapely.Polygon(vertices).area
    assert signed_area(ring.points) == pytest.approx(expected, rel=AREA_TOLERANCE)
    # The ring follows the boundary: IoU with the true polygon near 1.
    traced = shapely.Polygon(ring.points)
    truth = shapely.Polygon(vertices)
    assert traced.intersection(truth).area / traced.union(truth).area > 0.98


def test_translation_moves_the_ring_only() -> None:
    points, spacing = _circle(200, 2.0)
    shift = np.array([512.0, -256.0])
    ring = _trace(points, spacing)
    moved = _trace(points + shift, spacing)
    _assert_valid_closed_ring(moved, points + shift)
    assert len(moved.points) == len(ring.points)
    np.testing.assert_allclose(moved.points - shift, ring.points, atol=1e-9)


@pytest.mark.parametrize("m", [0, 1, 2])
def test_fewer_than_three_points_is_open_with_a_reason(m: int) -> None:
    points, _ = _circle(max(m, 1))
    points = points[:m]
    ring = trace_contour(points, neighbors=12, max_step=1.0, stop_distance=0.1)
    assert not ring.closed
    assert ring.reason is not None and "3" in ring.reason
    assert ring.points.shape == (m, 2)
    np.testing.assert_array_equal(ring.points, points)


@pytest.mark.parametrize(
    "points",
    [
        np.c_[np.linspace(0.0, 1.0, 20), np.zeros(20)],
        np.c_[np.zeros(20), np.linspace(0.0, 1.0, 20)],
        np.c_[np.linspace(0.0, 1.0, 20), np.linspace(0.0, 2.0, 20)],
    ],
    ids=["horizontal", "vertical", "slanted"],
)
def test_collinear_points_enclose_nothing(points: np.ndarray) -> None:
    ring = trace_contour(points, neighbors=12, max_step=0.2, stop_distance=0.02)
    assert not ring.closed
    assert ring.reason


def test_class_that_is_not_connected_under_max_step_is_open() -> None:
    left, spacing = _circle(200)
    right = left + np.array([5.0, 0.0])
    ring = _trace(np.vstack([left, right]), spacing)
    assert not ring.closed
    assert ring.reason


@pytest.mark.parametrize("seed", range(6))
def test_noisy_ring_terminates(seed: int) -> None:
    rng = np.random.default_rng(seed)
    angles = rng.uniform(0.0, 2.0 * math.pi, 800)
    radii = 1.0 + rng.normal(0.0, 0.03, 800)
    points = np.c_[radii * np.cos(angles), radii * np.sin(angles)]
    ring = trace_contour(points, neighbors=12, max_step=0.05, stop_distance=0.004)
    assert len(ring.points) <= len(points)
    if ring.closed:
        _assert_valid_closed_ring(ring, points)
        assert signed_area(ring.points) == pytest.approx(math.pi, rel=0.1)
    else:
        assert ring.reason


@pytest.mark.parametrize("seed", range(3))
def test_random_blob_gives_a_ring_around_it(seed: int) -> None:
    rng = np.random.default_rng(70 + seed)
    points = rng.uniform(-1.0, 1.0, (400, 2))
    ring = trace_contour(points, neighbors=12, max_step=0.3, stop_distance=0.01)
    _assert_valid_closed_ring(ring, points)
    # A uniform square blob: the boundary walk encloses nearly all of the square.
    assert signed_area(ring.points) == pytest.approx(4.0, rel=0.15)


@pytest.mark.parametrize(("length", "closes"), [(0.2, True), (0.4, True), (1.5, False)])
def test_a_walk_out_along_an_open_curve_and_back_is_no_section(length: float, closes: bool) -> None:
    # A square's outline with an open curve sticking out of its right side (two rows
    # of points 0.02 apart, thinner than min_width): the walk goes out along one row
    # and back along the other, so its ring's two sides run on the same points there.
    # bunny-scan.ply (one-sided) gave such rings: out along an ear's arm and back, then
    # a chord across the unseen side (0.26 and 0.45 of their length doubled).
    square = _boundary([(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)], 0.05)
    x = np.arange(1.05, 1.0 + length + 1e-9, 0.05)
    stick = np.vstack([np.c_[x, np.full_like(x, 0.49)], np.c_[x + 0.025, np.full_like(x, 0.51)]])
    points = np.vstack([square, stick])
    ring = trace_contour(points, neighbors=12, max_step=0.15, stop_distance=0.025, min_width=0.05)
    if closes:  # a short stub: the ring stands, the stub's outline with it
        _assert_valid_closed_ring(ring, points)
        assert signed_area(ring.points) == pytest.approx(1.0, rel=0.05)
    else:
        assert not ring.closed
        assert ring.reason is not None and "doubles back along its points" in ring.reason
