"""Ring nesting and orientation: signed_area, nest_rings, points_in_ring."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import shapely

from slicer_core.topology import (
    layer_polygons,
    nest_rings,
    points_in_ring,
    signed_area,
    valid_rings,
)


def _square(
    size: float, center: tuple[float, float] = (0.0, 0.0), *, ccw: bool = True
) -> np.ndarray:
    h = size / 2
    cx, cy = center
    ring = np.array([[cx - h, cy - h], [cx + h, cy - h], [cx + h, cy + h], [cx - h, cy + h]])
    return ring if ccw else ring[::-1].copy()


def _is_ccw(ring: np.ndarray) -> bool:
    return bool(shapely.LinearRing(ring).is_ccw)


def _same_cycle(a: np.ndarray, b: np.ndarray) -> bool:
    """True when ``a`` lists the vertices of ``b`` in the same or the reversed cyclic order."""
    if a.shape != b.shape:
        return False
    for candidate in (b, b[::-1]):
        for shift in range(len(b)):
            if np.array_equal(a, np.roll(candidate, shift, axis=0)):
                return True
    return False


@pytest.mark.parametrize(
    ("ring", "area"),
    [
        (_square(2.0), 4.0),
        (_square(2.0, ccw=False), -4.0),
        (np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]), 0.5),
        (np.array([[0.0, 0.0], [0.0, 1.0], [1.0, 0.0]]), -0.5),
        (np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]), 0.0),  # collinear
        (np.array([[0.0, 0.0], [1.0, 1.0]]), 0.0),
        (np.array([[5.0, 5.0]]), 0.0),
        (np.zeros((0, 2)), 0.0),
    ],
    ids=[
        "ccw square",
        "cw square",
        "ccw triangle",
        "cw triangle",
        "collinear",
        "two",
        "one",
        "none",
    ],
)
def test_signed_area(ring: np.ndarray, area: float) -> None:
    assert signed_area(ring) == pytest.approx(area, abs=1e-12)


def test_signed_area_matches_shapely_on_random_polygons() -> None:
    rng = np.random.default_rng(81)
    for _ in range(20):
        # A star-shaped polygon: sorted angles, random radii (simple, either orientation).
        angles = np.sort(rng.uniform(0.0, 2.0 * np.pi, 30))
        radii = rng.uniform(0.5, 2.0, 30)
        ring = np.c_[radii * np.cos(angles), radii * np.sin(angles)]
        if rng.random() < 0.5:
            ring = ring[::-1]
        expected = shapely.Polygon(ring).area * (1 if _is_ccw(ring) else -1)
        assert signed_area(ring) == pytest.approx(expected, rel=1e-12)


def test_signed_area_is_exact_far_from_the_origin() -> None:
    # Centred before the shoelace sum: a unit square at 1e8 keeps its area.
    assert signed_area(_square(1.0, (1e8, -1e8))) == pytest.approx(1.0, rel=1e-9)


def test_no_rings() -> None:
    assert nest_rings([]) == ([], [])


ORIENTATIONS = list(itertools.product([True, False], repeat=2))


@pytest.mark.parametrize(("outer_ccw", "inner_ccw"), ORIENTATIONS)
def test_square_inside_square_is_a_clockwise_hole(outer_ccw: bool, inner_ccw: bool) -> None:
    outer = _square(4.0, ccw=outer_ccw)
    inner = _square(1.0, ccw=inner_ccw)
    oriented, holes = nest_rings([outer, inner])
    assert holes == [False, True]
    assert _is_ccw(oriented[0])
    assert not _is_ccw(oriented[1])
    assert signed_area(oriented[0]) == pytest.approx(16.0)
    assert signed_area(oriented[1]) == pytest.approx(-1.0)
    assert _same_cycle(oriented[0], outer)
    assert _same_cycle(oriented[1], inner)


def test_input_order_does_not_matter() -> None:
    oriented, holes = nest_rings([_square(1.0), _square(4.0)])
    assert holes == [True, False]
    assert not _is_ccw(oriented[0])
    assert _is_ccw(oriented[1])


def test_third_nested_square_is_outer_again() -> None:
    rings = [_square(1.0, ccw=False), _square(9.0, ccw=False), _square(4.0)]
    oriented, holes = nest_rings(rings)
    assert holes == [False, False, True]
    assert [_is_ccw(r) for r in oriented] == [True, True, False]


def test_four_levels_alternate() -> None:
    rings = [_square(size) for size in (1.0, 3.0, 5.0, 7.0)]
    _, holes = nest_rings(rings)
    assert holes == [True, False, True, False]


def test_disjoint_rings_are_all_outer() -> None:
    rings = [_square(1.0, (3.0 * i, 0.0), ccw=bool(i % 2)) for i in range(4)]
    oriented, holes = nest_rings(rings)
    assert holes == [False] * 4
    assert all(_is_ccw(r) for r in oriented)


def test_several_holes_and_islands() -> None:
    rings = [
        _square(10.0),  # outer
        _square(2.0, (-2.5, 0.0)),  # hole
        _square(2.0, (2.5, 0.0), ccw=False),  # hole
        _square(1.0, (2.5, 0.0)),  # island in the second hole
        _square(1.0, (20.0, 0.0), ccw=False),  # a separate body
    ]
    oriented, holes = nest_rings(rings)
    assert holes == [False, True, True, False, False]
    assert [_is_ccw(r) for r in oriented] == [not h for h in holes]


def test_concave_outer_with_a_hole_in_its_arm() -> None:
    outer = np.array([[0, 0], [6, 0], [6, 2], [2, 2], [2, 6], [0, 6]], dtype=float)
    hole = _square(1.0, (1.0, 4.0))  # inside the vertical arm
    outside = _square(1.0, (4.0, 4.0))  # in the notch, outside the L
    _, holes = nest_rings([outer, hole, outside])
    assert holes == [False, True, False]


def test_input_rings_are_not_modified() -> None:
    outer, inner = _square(4.0, ccw=False), _square(1.0)
    copies = [outer.copy(), inner.copy()]
    nest_rings([outer, inner])
    assert np.array_equal(outer, copies[0])
    assert np.array_equal(inner, copies[1])


def test_random_nested_circles() -> None:
    rng = np.random.default_rng(82)
    angles = np.linspace(0.0, 2.0 * np.pi, 40, endpoint=False)
    radii = np.sort(rng.uniform(1.0, 10.0, 7))
    rings = []
    for radius in radii:
        ring = np.c_[radius * np.cos(angles), radius * np.sin(angles)]
        rings.append(ring if rng.random() < 0.5 else ring[::-1])
    order = rng.permutation(len(rings))
    oriented, holes = nest_rings([rings[i] for i in order])
    # Depth is the number of larger circles: the largest is outer, then alternating.
    depth = len(radii) - 1 - order
    assert holes == [bool(d % 2) for d in depth]
    assert [_is_ccw(r) for r in oriented] == [not h for h in holes]


@pytest.mark.parametrize("seed", range(6))
def test_points_in_ring_match_shapely_off_the_ring(seed: int) -> None:
    rng = np.random.default_rng(seed)
    for _ in range(40):
        size = int(rng.integers(3, 300))
        angles = np.sort(rng.uniform(0.0, 2.0 * np.pi, size))
        radius = rng.uniform(0.2, 1.0, size)  # star-shaped, so simple; concave in places
        scale, offset = rng.uniform(1e-3, 1e3), rng.uniform(-1e4, 1e4, 2)
        ring = np.c_[radius * np.cos(angles), radius * np.sin(angles)] * scale + offset
        if rng.random() < 0.5:
            ring = ring[::-1].copy()  # either orientation
        points = offset + rng.normal(size=(500, 2)) * scale
        expected = shapely.contains_xy(shapely.Polygon(ring), points[:, 0], points[:, 1])
        np.testing.assert_array_equal(points_in_ring(points, ring), expected)


def test_points_in_ring_of_a_square_with_a_notch() -> None:
    ring = np.array([[0, 0], [4, 0], [4, 4], [2, 4], [2, 1], [1, 1], [1, 4], [0, 4]], float)
    points = np.array([[0.5, 2.0], [1.5, 2.0], [3.0, 3.0], [5.0, 1.0], [1.5, 0.5], [2.0, -1]])
    assert points_in_ring(points, ring).tolist() == [True, False, True, False, True, False]


# -- valid_rings: a layer is a valid polygon set (issue 9 item 3) -------------------------


def _box(x: float, y: float, w: float) -> np.ndarray:
    return np.array([[x, y], [x + w, y], [x + w, y + w], [x, y + w]], dtype=np.float64)


@pytest.mark.parametrize(
    ("rings", "kept", "reasons"),
    [
        ([_box(0, 0, 10), _box(2, 2, 3)], [0, 1], []),
        # regression (bunny along y, layer 0): a "hole" partly outside its outer ring
        ([_box(0, 0, 10), _box(8, 2, 4)], [0], ["crosses or touches"]),
        # rings touching at a corner print as one wall of zero width
        ([_box(0, 0, 10), _box(10, 10, 2)], [0], ["crosses or touches"]),
        # a hole touching its outer ring from inside
        ([_box(0, 0, 10), _box(0, 2, 3)], [0], ["crosses or touches"]),
        ([np.array([[0, 0], [2, 2], [2, 0], [0, 2], [-1, 1]], dtype=float)], [], ["itself"]),
        ([np.array([[0, 0], [1, 1], [2, 2]], dtype=float)], [], ["no area"]),
        ([np.array([[0, 0], [1, 1], [1, 1], [0, 0]], dtype=float)], [], ["fewer than 3"]),
        # an island inside a hole is its own outer ring: valid
        ([_box(0, 0, 10), _box(2, 2, 6), _box(4, 4, 2)], [0, 1, 2], []),
        ([], [], []),
    ],
    ids=[
        "hole",
        "hole-crosses",
        "corner",
        "hole-touches",
        "bowtie",
        "flat",
        "dups",
        "island",
        "none",
    ],
)
def test_valid_rings_keeps_a_valid_polygon_set(
    rings: list[np.ndarray], kept: list[int], reasons: list[str]
) -> None:
    checked = valid_rings(rings)
    assert sorted(checked.kept) == kept
    assert len(checked.dropped) == len(reasons)
    for (_, why), expected in zip(checked.dropped, reasons, strict=True):
        assert expected in why
    region = layer_polygons(checked.oriented, checked.holes)
    assert shapely.is_valid(region), shapely.is_valid_reason(region)
    for ring, hole in zip(checked.oriented, checked.holes, strict=True):
        assert (signed_area(ring) < 0) == hole


def test_valid_rings_of_random_squares_always_valid() -> None:
    rng = np.random.default_rng(3)
    for _ in range(50):
        rings = [_box(*rng.uniform(0, 10, 2), w=float(rng.uniform(0.5, 6))) for _ in range(8)]
        checked = valid_rings(rings)
        assert len(checked.kept) + len(checked.dropped) == len(rings)
        assert shapely.is_valid(layer_polygons(checked.oriented, checked.holes))
