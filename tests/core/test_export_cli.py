"""Common Layer Interface export: header, one $$LAYER per layer, polylines that parse back."""

from __future__ import annotations

import re
from dataclasses import dataclass, replace

import numpy as np
import pytest
from hypothesis import given

from slicer_core.export import cli_text
from slicer_core.export.cli_format import DIR_HOLE, DIR_OUTER
from slicer_core.result import Contour, Layer, LayerError, SliceResult
from tests.core.test_export_cases import (
    EXPORT_SETTINGS,
    HOLE,
    OPEN,
    OUTER,
    PLAUSIBLE,
    SMALL,
    results,
    sample_result,
    shoelace,
)

ERROR = LayerError(mean=None, sum=None)


@dataclass
class Polyline:
    part: int
    direction: int
    points: np.ndarray


def parse(text: str) -> tuple[list[str], list[tuple[float, list[Polyline]]]]:
    """Header lines and, per layer, its height and polylines; checks the framing."""
    lines = text.splitlines()
    assert text.endswith("\n")
    end = lines.index("$$HEADEREND")
    header = lines[: end + 1]
    assert lines[end + 1] == "$$GEOMETRYSTART" and lines[-1] == "$$GEOMETRYEND"
    layers: list[tuple[float, list[Polyline]]] = []
    for line in lines[end + 2 : -1]:
        command, _, body = line.partition("/")
        if command == "$$LAYER":
            layers.append((float(body), []))
        else:
            assert command == "$$POLYLINE", line
            values = body.split(",")
            part, direction, count = (int(v) for v in values[:3])
            coordinates = np.array([float(v) for v in values[3:]])
            assert len(coordinates) == 2 * count, "n must count the points written"
            layers[-1][1].append(Polyline(part, direction, coordinates.reshape(-1, 2)))
    return header, layers


def test_header() -> None:
    header, _ = parse(cli_text(sample_result()))
    assert header[:4] == ["$$HEADERSTART", "$$ASCII", "$$UNITS/1", "$$VERSION/200"]
    assert "$$LAYERS/4" in header
    assert "$$LABEL/1,slicer" in header
    assert header[-1] == "$$HEADEREND"


def test_one_layer_command_per_layer_at_its_height() -> None:
    _, layers = parse(cli_text(sample_result()))
    assert [z for z, _ in layers] == [0.25, 0.75, 1.25, 1.75]
    assert [len(polylines) for _, polylines in layers] == [2, 2, 0, 0]


def test_direction_codes_and_closed_rings_repeat_their_first_point() -> None:
    _, layers = parse(cli_text(sample_result()))
    outer, hole = layers[0][1]
    open_line, small = layers[1][1]
    assert [outer.direction, hole.direction, open_line.direction, small.direction] == [1, 0, 2, 1]
    assert {p.part for p in (outer, hole, open_line, small)} == {1}
    np.testing.assert_allclose(outer.points, np.vstack([OUTER, OUTER[:1]]))
    np.testing.assert_allclose(hole.points, np.vstack([HOLE, HOLE[:1]]))
    np.testing.assert_allclose(small.points, np.vstack([SMALL, SMALL[:1]]))
    np.testing.assert_allclose(open_line.points, OPEN)  # open: written once, not repeated


def _with_first_ring(result: SliceResult, points: np.ndarray) -> SliceResult:
    layer = result.layers[0]
    contours = (replace(layer.contours[0], points=points), *layer.contours[1:])
    return replace(result, layers=(replace(layer, contours=contours), *result.layers[1:]))


def test_wrongly_oriented_rings_are_written_in_the_cli_orientation() -> None:
    result = _with_first_ring(sample_result(), OUTER[::-1].copy())
    _, layers = parse(cli_text(result))
    outer, hole = layers[0][1]
    assert shoelace(outer.points[:-1]) > 0 and outer.direction == 1
    assert shoelace(hole.points[:-1]) < 0 and hole.direction == 0


def test_many_rings_of_every_kind_each_written_as_its_own_polyline() -> None:
    rng = np.random.default_rng(11)
    layers = []
    expected = []
    for index in range(6):
        contours = []
        for _ in range(int(rng.integers(0, 8))):
            size = int(rng.integers(1, 9))
            angle = np.sort(rng.uniform(0, 2 * np.pi, size))
            points = np.column_stack([np.cos(angle), np.sin(angle)]) * rng.uniform(0.5, 2)
            if rng.random() < 0.5:
                points = points[::-1]
            closed, hole = bool(rng.random() < 0.8), bool(rng.random() < 0.4)
            contours.append(
                Contour(points=points, closed=closed, hole=hole, area=0.0, class_points=size)
            )
            if closed and size >= 3:
                ccw = points if shoelace(points) > 0 else points[::-1]
                ring = ccw[::-1] if hole else ccw
                expected.append((0 if hole else 1, np.vstack([ring, ring[:1]])))
            else:
                expected.append((2, points))
        layers.append(
            Layer(index=index, z=float(index), points=9, contours=tuple(contours), error=ERROR)
        )
    result = replace(sample_result(), layers=tuple(layers))
    _, parsed = parse(cli_text(result))
    written = [polyline for _, polylines in parsed for polyline in polylines]
    assert len(written) == len(expected) > 10
    for polyline, (direction, points) in zip(written, expected, strict=True):
        assert polyline.direction == direction
        np.testing.assert_allclose(polyline.points, points, atol=1e-9)


def test_layers_are_written_in_increasing_height() -> None:
    result = sample_result()
    reversed_layers = tuple(reversed(result.layers))
    _, layers = parse(cli_text(replace(result, layers=reversed_layers)))
    heights = [z for z, _ in layers]
    assert heights == sorted(heights) == [0.25, 0.75, 1.25, 1.75]
    assert [len(p) for _, p in layers] == [2, 2, 0, 0]


@pytest.mark.parametrize("offset", [0.0, 1e-4, 123456.789])
def test_coordinates_parse_back_with_their_precision(offset: float) -> None:
    rng = np.random.default_rng(3)
    points = rng.uniform(0, 1e-3, size=(25, 2)) + offset
    base = sample_result()
    layer = base.layers[1]
    line = replace(layer.contours[0], points=points)  # open: written as it is
    result = replace(base, layers=(replace(layer, contours=(line,)),))
    text = cli_text(result)
    assert "e-" not in text and "e+" not in text and "nan" not in text
    _, layers = parse(text)
    written = layers[0][1][0].points
    extent = max(np.abs(points).max(), 0.75)
    np.testing.assert_allclose(
        written, points, rtol=0, atol=extent * 1e-11
    )  # 12 significant digits


def test_result_without_layers() -> None:
    header, layers = parse(cli_text(replace(sample_result(), layers=())))
    assert "$$LAYERS/0" in header and layers == []


@EXPORT_SETTINGS
@given(results(PLAUSIBLE))
def test_any_result_writes_parseable_cli(result: SliceResult) -> None:
    text = cli_text(result)
    for line in text.splitlines()[8:-1]:  # geometry: fixed-point numbers only, no exponent
        values = line.partition("/")[2].split(",")
        assert all(re.fullmatch(r"-?\d+(\.\d+)?", value) for value in values), line
    header, layers = parse(text)
    assert f"$$LAYERS/{len(result.layers)}" in header
    heights = [z for z, _ in layers]
    assert heights == sorted(heights) and len(heights) == len(result.layers)
    rings = sum(1 for layer in result.layers for c in layer.contours if len(c.points))
    assert sum(len(polylines) for _, polylines in layers) == rings
    for _, polylines in layers:
        for polyline in polylines:
            if polyline.direction in (DIR_OUTER, DIR_HOLE):
                np.testing.assert_array_equal(polyline.points[0], polyline.points[-1])
