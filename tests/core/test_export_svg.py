"""SVG export: valid XML, one cell per layer, evenodd holes, one scale, a round scale bar."""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given

from slicer_core.errors import ParameterError
from slicer_core.export import svg_layer, svg_sheet
from slicer_core.result import Contour, Layer, LayerError, SliceResult
from tests.core.test_export_cases import EXPORT_SETTINGS, PLAUSIBLE, results, sample_result

NS = {"svg": "http://www.w3.org/2000/svg"}


def parse(text: str) -> ET.Element:
    root = ET.fromstring(text.encode())
    assert root.tag == "{http://www.w3.org/2000/svg}svg"
    return root


def path_bounds(d: str) -> tuple[float, float, float, float]:
    numbers = np.array([float(v) for v in re.findall(r"-?\d+(?:\.\d+)?", d)]).reshape(-1, 2)
    return (*numbers.min(axis=0), *numbers.max(axis=0))


def test_sheet_is_valid_xml_with_a_viewbox_and_no_external_resources() -> None:
    text = svg_sheet(sample_result())
    root = parse(text)
    view = [float(v) for v in root.attrib["viewBox"].split()]
    assert view[:2] == [0.0, 0.0] and view[2] > 0 and view[3] > 0
    assert "href" not in text and "url(" not in text and "<image" not in text


def test_sheet_has_one_cell_per_layer_with_index_and_height() -> None:
    root = parse(svg_sheet(sample_result()))
    cells = root.findall("svg:g[@class='layer']", NS)
    assert [cell.attrib["id"] for cell in cells] == ["layer-0", "layer-1", "layer-2", "layer-3"]
    captions = [cell.find("svg:text", NS) for cell in cells]
    assert [c.text for c in captions if c is not None] == [
        "layer 0, z = 0.25",
        "layer 1, z = 0.75",
        "layer 2, z = 1.25",
        "layer 3, z = 1.75",
    ]


def test_closed_rings_are_one_evenodd_path_per_layer_and_open_ones_unfilled() -> None:
    root = parse(svg_sheet(sample_result()))
    cells = root.findall("svg:g[@class='layer']", NS)
    paths = [cell.findall("svg:path", NS) for cell in cells]
    assert [len(p) for p in paths] == [1, 1, 0, 0]
    square_with_hole = paths[0][0]
    assert square_with_hole.attrib["fill-rule"] == "evenodd"
    assert square_with_hole.attrib["d"].count("M") == 2
    assert square_with_hole.attrib["d"].count("Z") == 2
    polylines = cells[1].findall("svg:polyline", NS)
    assert len(polylines) == 1
    assert polylines[0].attrib["fill"] == "none"
    assert len(polylines[0].attrib["points"].split()) == 3
    title = polylines[0].find("svg:title", NS)
    assert title is not None and title.text is not None
    assert title.text.endswith("no candidate within K neighbours after 3 steps")
    assert cells[0].find("svg:polyline", NS) is None


def test_all_layers_are_drawn_at_one_scale_and_the_scale_bar_matches() -> None:
    root = parse(svg_sheet(sample_result()))
    cells = root.findall("svg:g[@class='layer']", NS)
    outer = path_bounds(cells[0].findall("svg:path", NS)[0].attrib["d"])
    small = path_bounds(cells[1].findall("svg:path", NS)[0].attrib["d"])
    outer_scale = (outer[2] - outer[0]) / 4.0  # OUTER is 4 wide
    small_scale = (small[2] - small[0]) / 1.0  # SMALL is 1 wide
    assert small_scale == pytest.approx(outer_scale, abs=0.15)  # drawn to 0.1 unit
    bar = root.find("svg:g[@class='scale-bar']", NS)
    assert bar is not None
    label = bar.find("svg:text", NS)
    assert label is not None and label.text is not None
    length = float(label.text)
    mantissa = length / 10 ** math.floor(math.log10(length))
    assert round(mantissa, 9) in (1.0, 2.0, 5.0)
    line = bar.find("svg:line", NS)
    assert line is not None
    pixels = float(line.attrib["x2"]) - float(line.attrib["x1"])
    assert pixels / length == pytest.approx(outer_scale, abs=0.15)


def test_y_axis_points_up() -> None:
    root = parse(svg_sheet(sample_result()))
    cell = root.findall("svg:g[@class='layer']", NS)[1]
    polyline = cell.findall("svg:polyline", NS)[0]
    ys = [float(p.split(",")[1]) for p in polyline.attrib["points"].split()]
    assert ys[1] < ys[2] < ys[0]  # OPEN's y: 0.5, 1.25, 0.75; a higher y is drawn higher


def test_single_layer_uses_the_frame_of_the_whole_result() -> None:
    result = sample_result()
    root = parse(svg_layer(result, 1))
    cells = root.findall("svg:g[@class='layer']", NS)
    assert len(cells) == 1 and cells[0].attrib["id"] == "layer-1"
    assert root.find("svg:title", NS) is not None
    assert root.find("svg:g[@class='scale-bar']", NS) is not None
    small = path_bounds(cells[0].findall("svg:path", NS)[0].attrib["d"])
    outer = path_bounds(parse(svg_layer(result, 0)).findall(".//svg:path", NS)[0].attrib["d"])
    assert small[0] - outer[0] == pytest.approx((small[2] - small[0]) * 1.5, abs=0.3)


@pytest.mark.parametrize("index", [-1, 4, 100])
def test_layer_index_out_of_range_names_the_range(index: int) -> None:
    with pytest.raises(ParameterError, match="between 0 and 3"):
        svg_layer(sample_result(), index)


@pytest.mark.parametrize("index", ["1", 1.0, True, None])
def test_layer_index_must_be_an_integer(index: object) -> None:
    with pytest.raises(ParameterError, match="layer index must be"):
        svg_layer(sample_result(), index)  # type: ignore[arg-type]


def test_layer_of_a_result_without_layers() -> None:
    with pytest.raises(ParameterError, match="no layers"):
        svg_layer(replace(sample_result(), layers=()), 0)


def test_sheet_without_layers_or_contours_is_still_valid() -> None:
    empty = replace(sample_result(), layers=())
    assert parse(svg_sheet(empty)).findall("svg:g[@class='layer']", NS) == []
    blank = replace(sample_result(), layers=sample_result().layers[2:])
    root = parse(svg_sheet(blank))
    assert len(root.findall("svg:g[@class='layer']", NS)) == 2
    assert root.findall(".//svg:path", NS) == []


def test_a_single_point_ring_does_not_break_the_scale() -> None:
    dot = np.array([[2.0, 3.0]])
    layer = Layer(
        index=0,
        z=0.0,
        points=1,
        contours=(Contour(points=dot, closed=False, hole=False, area=0.0, class_points=1),),
        error=LayerError(mean=0.0, sum=0.0),
    )
    text = svg_sheet(replace(sample_result(), layers=(layer,)))
    assert "nan" not in text.lower() and "inf" not in text.lower()
    parse(text)


def test_grid_holds_many_layers() -> None:
    base = sample_result().layers[0]
    layers = tuple(replace(base, index=i, z=0.5 * i) for i in range(10))
    root = parse(svg_sheet(replace(sample_result(), layers=layers)))
    cells = root.findall("svg:g[@class='layer']", NS)
    assert len(cells) == 10
    corners = {
        (float(rect.attrib["x"]), float(rect.attrib["y"]))
        for cell in cells
        for rect in cell.findall("svg:rect", NS)
    }
    assert len(corners) == 10  # no two cells share a place
    _, _, width, height = (float(v) for v in root.attrib["viewBox"].split())
    assert all(x + 200 <= width and y + 200 <= height for x, y in corners)


@EXPORT_SETTINGS
@given(results(PLAUSIBLE))
def test_any_result_draws_as_valid_svg(result: SliceResult) -> None:
    text = svg_sheet(result)
    assert "nan" not in text.lower() and "inf" not in text.lower()
    root = parse(text)
    cells = root.findall("svg:g[@class='layer']", NS)
    assert len(cells) == len(result.layers)
    for cell, layer in zip(cells, result.layers, strict=True):
        closed = [c for c in layer.contours if c.closed and len(c.points)]
        opened = [c for c in layer.contours if not c.closed and len(c.points)]
        assert len(cell.findall("svg:path", NS)) == (1 if closed else 0)
        assert len(cell.findall("svg:polyline", NS)) == len(opened)
    for position in range(len(result.layers)):
        parse(svg_layer(result, position))
