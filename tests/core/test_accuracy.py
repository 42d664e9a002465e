"""The paper's accuracy metric: contour_segments and distances_to_segments."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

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


def _brute_formula(points: np.ndarray, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """Every point to every segment with numpy: |p - (a + t (b - a))|, t clipped to [0, 1]."""
    ab = (ends - starts)[None]
    w = points[:, None] - starts[None]
    denom = (ab * ab).sum(axis=2)
    dot = (w * ab).sum(axis=2)
    t = np.clip(np.divide(dot, denom, out=np.zeros_like(dot), where=denom > 0), 0.0, 1.0)
    closest = starts[None] + t[..., None] * ab
    return np.asarray(np.sqrt(((points[:, None] - closest) ** 2).sum(axis=2)).min(axis=1))


@dataclass(frozen=True)
class Layout:
    """Seeded segments and query points (the repr is the recipe of a failing example)."""

    seed: int
    kind: str
    segments: int
    points: int
    zero_share: float
    scale: float
    offset: float

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        rng = np.random.default_rng(self.seed)
        m = self.segments
        if self.kind == "single":
            starts = rng.uniform(-1.0, 1.0, (1, 2))
            ends = starts + rng.normal(0.0, 1.0, (1, 2))
        elif self.kind == "ring":
            angles = np.sort(rng.uniform(0.0, 2.0 * np.pi, m))
            radii = 1.0 + rng.normal(0.0, 0.02, m)
            starts, ends = contour_segments(
                [np.c_[radii * np.cos(angles), radii * np.sin(angles)]], [True]
            )
        elif self.kind == "uneven":
            # many short segments in a corner, a few long ones across: cells hold very
            # different counts, and the nearest segment is often a long one far from
            # the point's cell
            walk = np.cumsum(rng.normal(0.0, 0.01, (m, 2)), axis=0)
            long_a = rng.uniform(-5.0, 5.0, (3, 2))
            long_b = rng.uniform(-5.0, 5.0, (3, 2))
            starts = np.concatenate([walk[:-1], long_a])
            ends = np.concatenate([walk[1:], long_b])
        elif self.kind == "collinear":
            direction = rng.choice([[1.0, 0.0], [0.0, 1.0], [0.6, 0.8]])
            along = np.sort(rng.uniform(-3.0, 3.0, (m, 2)), axis=1)
            starts = along[:, :1] * direction
            ends = along[:, 1:] * direction
        else:  # "random": any lengths, crossing
            starts = rng.uniform(-3.0, 3.0, (m, 2))
            ends = starts + rng.normal(0.0, 1.0, (m, 2)) * rng.exponential(1.0, (m, 1))
        zero = rng.random(len(starts)) < self.zero_share
        ends = np.where(zero[:, None], starts, ends)
        k = self.points
        share = rng.integers(0, len(starts), k)
        t = rng.uniform(0.0, 1.0, (k, 1))
        on_segments = starts[share] + t * (ends[share] - starts[share])
        lo, hi = np.minimum(starts, ends).min(axis=0), np.maximum(starts, ends).max(axis=0)
        size = float((hi - lo).max()) or 1.0
        candidates = [
            on_segments,  # on a segment
            on_segments + rng.normal(0.0, 0.01 * size, (k, 2)),  # near one
            starts[share],  # on a vertex
            rng.uniform(lo - size, hi + size, (k, 2)),  # anywhere around
            lo + rng.normal(0.0, 100.0 * size, (k, 2)),  # far outside the box
        ]
        points = np.stack(candidates)[rng.integers(0, len(candidates), k), np.arange(k)]
        shift = np.array([self.offset, -0.5 * self.offset])
        return (
            points * self.scale + shift,
            starts * self.scale + shift,
            ends * self.scale + shift,
        )


layouts = st.builds(
    Layout,
    seed=st.integers(0, 2**32 - 1),
    kind=st.sampled_from(["single", "ring", "uneven", "collinear", "random"]),
    segments=st.integers(2, 300),
    points=st.integers(1, 150),
    zero_share=st.sampled_from([0.0, 0.1, 1.0]),
    scale=st.sampled_from([1e-6, 1.0, 1e4]),
    offset=st.sampled_from([0.0, 1e6, -3e6]),
)


@settings(max_examples=400, deadline=None, derandomize=True, database=None)
@given(layouts)
def test_matches_brute_force_on_any_layout(layout: Layout) -> None:
    points, starts, ends = layout.arrays()
    got = distances_to_segments(points, starts, ends)
    np.testing.assert_allclose(got, _brute_formula(points, starts, ends), rtol=1e-9, atol=0)


def test_a_far_point_goes_to_the_nearest_corner() -> None:
    starts, ends = contour_segments([SQUARE], [True])
    points = np.array([[-3e5, -4e5], [1.0 + 3e5, 1.0 + 4e5], [0.5, -1e9]])
    got = distances_to_segments(points, starts, ends)
    np.testing.assert_allclose(got, [5e5, 5e5, 1e9], rtol=1e-15)


def test_a_long_segment_far_from_the_points_cell_is_found() -> None:
    # Dense short segments make small cells; the nearest segment is a long one whose
    # cells are several cells away from the point's own.
    rng = np.random.default_rng(93)
    walk = np.cumsum(rng.normal(0.0, 0.001, (500, 2)), axis=0)
    starts = np.concatenate([walk[:-1], [[-10.0, 1.0]]])
    ends = np.concatenate([walk[1:], [[10.0, 1.0]]])
    points = np.array([[0.0, 0.6], [5.0, 0.7], [-9.0, 0.2]])
    got = distances_to_segments(points, starts, ends)
    np.testing.assert_allclose(got, _brute_formula(points, starts, ends), rtol=1e-12, atol=0)
    assert got[1] == pytest.approx(0.3)


def test_no_segments_give_infinite_distances() -> None:
    got = distances_to_segments(np.ones((3, 2)), np.zeros((0, 2)), np.zeros((0, 2)))
    assert got.tolist() == [np.inf] * 3


def test_exact_false_is_exact_too() -> None:
    ring = _ring(np.random.default_rng(94), 200)
    starts, ends = contour_segments([ring], [True])
    points = np.random.default_rng(95).uniform(-2.0, 12.0, (300, 2))
    np.testing.assert_array_equal(
        distances_to_segments(points, starts, ends, exact=False),
        distances_to_segments(points, starts, ends),
    )


def test_any_float_layout_is_accepted() -> None:
    # strided float32 views, as a slab's xyz columns
    xyz = np.random.default_rng(96).uniform(0.0, 1.0, (40, 3)).astype(np.float32)
    starts, ends = contour_segments([SQUARE], [True])
    got = distances_to_segments(xyz[:, :2], starts[::1].astype(np.float32), ends)
    expected = _brute_formula(xyz[:, :2].astype(np.float64), starts, ends)
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=0)


def test_a_nan_point_gets_nan() -> None:
    starts, ends = contour_segments([SQUARE], [True])
    got = distances_to_segments(np.array([[np.nan, 0.5], [0.5, 0.5]]), starts, ends)
    assert np.isnan(got[0])
    assert got[1] == 0.5


@pytest.mark.parametrize("seed", range(20))
def test_nearly_vertical_long_segments(seed: int) -> None:
    # A long segment barely leaning across a column boundary: its rows per column
    # come from a huge slope, and must still cover every cell it passes through.
    rng = np.random.default_rng(400 + seed)
    short = rng.uniform(-5.0, 5.0, (400, 2))
    x, lean = rng.uniform(-5.0, 5.0), 10.0 ** rng.uniform(-15.0, -9.0)
    starts = np.concatenate([short, [[x - lean, -5.0]]])
    ends = np.concatenate([short + rng.normal(0.0, 0.01, (400, 2)), [[x + lean, 5.0]]])
    points = np.c_[x + rng.normal(0.0, 1e-3, 200), rng.uniform(-5.0, 5.0, 200)]
    got = distances_to_segments(points, starts, ends)
    np.testing.assert_allclose(got, _brute_formula(points, starts, ends), rtol=1e-9, atol=0)
