"""The strict layer validity check (tests/validity.py) on hand-made valid and invalid layers."""

from __future__ import annotations

import numpy as np
import pytest

from slicer_core.result import Contour, Layer, LayerError
from tests.validity import VALID, check_layer, layer_summary


def _ring(points: list[tuple[float, float]], *, hole: bool = False) -> Contour:
    array = np.asarray(points, dtype=np.float64)
    x, y = array[:, 0], array[:, 1]
    area = 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
    return Contour(array, closed=True, hole=hole, area=area, class_points=len(array))


def _square(x0: float, y0: float, size: float, *, hole: bool = False) -> Contour:
    corners = [(x0, y0), (x0 + size, y0), (x0 + size, y0 + size), (x0, y0 + size)]
    return _ring(corners[::-1] if hole else corners, hole=hole)


def _open(points: list[tuple[float, float]]) -> Contour:
    array = np.asarray(points, dtype=np.float64)
    return Contour(array, closed=False, hole=False, area=0.0, class_points=2, reason="open")


def _layer(*contours: Contour) -> Layer:
    return Layer(0, 0.0, 10, tuple(contours), LayerError(None, None))


VALID_LAYERS = {
    "empty": _layer(),
    "one square": _layer(_square(0, 0, 1)),
    "square with hole": _layer(_square(0, 0, 4), _square(1, 1, 2, hole=True)),
    "two disjoint squares": _layer(_square(0, 0, 1), _square(2, 0, 1)),
    "island in a hole": _layer(_square(0, 0, 10), _square(2, 2, 6, hole=True), _square(4, 4, 2)),
    "hole in an island in a hole": _layer(
        _square(0, 0, 10),
        _square(1, 1, 8, hole=True),
        _square(2, 2, 6),
        _square(3, 3, 1, hole=True),
    ),
    "two holes": _layer(
        _square(0, 0, 10), _square(1, 1, 2, hole=True), _square(5, 5, 2, hole=True)
    ),
    "open curves are ignored": _layer(_square(0, 0, 1), _open([(0.5, -1), (0.5, 2)])),
}


INVALID_LAYERS = {
    "bowtie": (_layer(_ring([(0, 0), (1, 1), (1, 0), (0, 1)])), "not simple"),
    "two points": (_layer(_ring([(0, 0), (1, 1)])), "fewer than 3"),
    "collinear": (_layer(_ring([(0, 0), (1, 1), (2, 2)])), "not simple"),
    "outer clockwise": (_layer(_ring([(0, 0), (0, 1), (1, 1), (1, 0)])), "outer ring 0"),
    "hole counter-clockwise": (
        _layer(_square(0, 0, 4), _ring([(1, 1), (2, 1), (2, 2), (1, 2)], hole=True)),
        "hole ring 1",
    ),
    "hole outside every outer": (
        _layer(_square(0, 0, 1), _square(5, 5, 1, hole=True)),
        "100% outside",
    ),
    "hole crossing its outer": (
        _layer(_square(0, 0, 4), _square(3, 1, 2, hole=True)),
        "50% outside",
    ),
    "hole without outer": (_layer(_square(0, 0, 1, hole=True)), "100% outside"),
    "overlapping outers": (_layer(_square(0, 0, 2), _square(1, 1, 2)), "cross or touch"),
    "outers touching at a corner": (_layer(_square(0, 0, 1), _square(1, 1, 1)), "touch"),
    "outers sharing an edge": (_layer(_square(0, 0, 1), _square(1, 0, 1)), "touch"),
    "hole touching its outer at a vertex": (
        _layer(_square(0, 0, 4), _ring([(0, 2), (2, 3), (2, 1)], hole=True)),
        "touch",
    ),
    "nested outers": (_layer(_square(0, 0, 4), _square(1, 1, 1)), "Nested shells"),
    "nested holes": (
        _layer(_square(0, 0, 10), _square(1, 1, 8, hole=True), _square(2, 2, 2, hole=True)),
        "Holes are nested",
    ),
    "the same ring twice": (_layer(_square(0, 0, 1), _square(0, 0, 1)), "touch"),
    "area of the wrong sign": (
        _layer(
            Contour(_square(0, 0, 1).points, closed=True, hole=False, area=-1.0, class_points=4)
        ),
        "reports area",
    ),
    "area of another ring": (
        _layer(Contour(_square(0, 0, 1).points, closed=True, hole=False, area=2.0, class_points=4)),
        "reports area",
    ),
}


@pytest.mark.parametrize("name", sorted(VALID_LAYERS))
def test_valid_layers_pass(name: str) -> None:
    check = check_layer(VALID_LAYERS[name])
    assert check.valid, check.reason
    assert check.shapely_valid, check.shapely_reason
    assert check.reason == VALID


@pytest.mark.parametrize("name", sorted(INVALID_LAYERS))
def test_invalid_layers_fail_with_their_reason(name: str) -> None:
    layer, expected = INVALID_LAYERS[name]
    check = check_layer(layer)
    assert not check.valid
    assert expected in check.reason


def test_touching_at_a_point_is_valid_for_shapely_but_not_strictly() -> None:
    check = check_layer(INVALID_LAYERS["outers touching at a corner"][0])
    assert check.shapely_valid
    assert not check.valid


def test_geometry_assigns_holes_to_the_smallest_containing_outer() -> None:
    check = check_layer(VALID_LAYERS["hole in an island in a hole"])
    assert check.geometry.area == pytest.approx(100 - 64 + 36 - 1)
    assert sorted(len(p.interiors) for p in check.geometry.geoms) == [1, 1]


def test_summary_counts_invalid_layers_by_kind() -> None:
    checks = [
        check_layer(VALID_LAYERS["one square"]),
        check_layer(INVALID_LAYERS["bowtie"][0]),
        check_layer(_layer(_square(0, 0, 1), _ring([(3, 0), (4, 1), (4, 0), (3, 1)]))),
    ]
    share, kinds = layer_summary(checks)
    assert share == pytest.approx(1 / 3)
    assert kinds == {"ring is not simple": 2}
