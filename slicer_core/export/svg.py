"""SVG drawings of a result: the debug sheet and layer views (open curves too), the print view."""

from __future__ import annotations

import math
import operator
import re
from dataclasses import dataclass

import numpy as np
import orjson
from numpy.typing import NDArray

from slicer_core.errors import ParameterError
from slicer_core.export.printable import (
    bounds,
    decimals,
    millimetres_per_unit,
    number,
    printable_layers,
)
from slicer_core.result import Contour, Layer, SliceResult

SHEET_CELL = 200.0  # side of one layer's square cell on the sheet, in SVG user units
LAYER_CELL = 600.0  # side of the drawing of a single layer
_MARGIN = 8.0  # blank border inside a cell
_GAP = 12.0  # space between cells and around the grid
_LABEL = 18.0  # height of the caption under a cell
_SCALE_BAR = 34.0  # height of the band that holds the scale bar
_FONT = 'font-family="sans-serif" font-size="12"'
_FILL = 'fill="#4a90d9" fill-opacity="0.35" stroke="#1f4e79" stroke-width="1"'
_OPEN = 'fill="none" stroke="#d0021b" stroke-width="1" stroke-dasharray="4 2"'
_NOT_XML = re.compile("[^\t\n\r\x20-\ud7ff\ue000-\ufffd\U00010000-\U0010ffff]")


@dataclass(frozen=True)
class _Frame:
    """Maps slicing-plane xy to SVG user units: one scale, y pointing up."""

    x_min: float
    y_max: float
    width: float
    height: float
    extent: float
    scale: float


def svg_sheet(result: SliceResult) -> str:
    """Every layer of a result in a grid of cells, all at one common scale.

    Each cell shows its layer's closed rings as one ``<path>`` with
    ``fill-rule="evenodd"`` (so holes stay empty), open contours as unfilled
    ``<polyline>`` elements (their ``<title>``, shown on hover, says why they are open),
    and the layer index and height underneath. A scale bar of a
    round length, labelled with its value in the cloud's units, runs under the grid.

    Parameters
    ----------
    result : SliceResult

    Returns
    -------
    str
        A standalone SVG document (no external resources) with a ``viewBox``; one
        ``<g class="layer">`` per layer, in layer order.
    """
    layers = result.layers
    columns = max(1, math.ceil(math.sqrt(len(layers))))
    rows = max(1, math.ceil(len(layers) / columns))
    frame = _frame(result, SHEET_CELL)
    width = _GAP + columns * (SHEET_CELL + _GAP)
    grid_height = _GAP + rows * (SHEET_CELL + _LABEL + _GAP)
    parts = []
    for position, layer in enumerate(layers):
        x0 = _GAP + (position % columns) * (SHEET_CELL + _GAP)
        y0 = _GAP + (position // columns) * (SHEET_CELL + _LABEL + _GAP)
        parts.append(_cell(layer, frame, x0, y0, SHEET_CELL))
    if not layers:
        parts.append(f'<text x="{_GAP}" y="{_GAP + 12}" {_FONT}>no layers</text>')
    parts.append(_scale_bar(frame, _GAP, grid_height))
    return _document(width, grid_height + _SCALE_BAR, f"slicer result: {len(layers)} layers", parts)


def svg_layer(result: SliceResult, index: int) -> str:
    """One layer of a result, drawn like a cell of `svg_sheet` but larger.

    The frame is that of the whole result, so the drawings of all layers of one result
    share their scale and position and can be flipped through.

    Parameters
    ----------
    result : SliceResult
    index : int
        Position of the layer in ``result.layers`` (0 is the lowest).

    Returns
    -------
    str
        A standalone SVG document with a ``viewBox``.

    Raises
    ------
    ParameterError
        When ``index`` is not a valid layer position; the message names the range.
    """
    count = len(result.layers)
    try:
        position = operator.index(index)
    except TypeError:
        raise ParameterError(f"layer index must be an integer, got {index!r}") from None
    if isinstance(index, bool) or not 0 <= position < count:
        valid = f"between 0 and {count - 1}" if count else "unavailable: the result has no layers"
        raise ParameterError(f"layer index must be {valid}, got {index!r}")
    layer = result.layers[position]
    frame = _frame(result, LAYER_CELL)
    width = 2 * _GAP + LAYER_CELL
    grid_height = 2 * _GAP + LAYER_CELL + _LABEL
    title = f"slicer result, layer {layer.index} of {count}, z = {_label(layer.z)}"
    parts = [
        _cell(layer, frame, _GAP, _GAP, LAYER_CELL),
        _scale_bar(frame, _GAP, grid_height),
    ]
    return _document(width, grid_height + _SCALE_BAR, title, parts)


def _document(width: float, height: float, title: str, parts: list[str]) -> str:
    head = (
        f'<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {width:g} {height:g}" '
        f'width="{width:g}" height="{height:g}">'
    )
    background = f'<rect width="{width:g}" height="{height:g}" fill="white"/>'
    lines = ['<?xml version="1.0" encoding="UTF-8"?>', head, f"<title>{_xml_text(title)}</title>"]
    return "\n".join([*lines, background, *parts, "</svg>"]) + "\n"


def _frame(result: SliceResult, cell: float) -> _Frame:
    rings = [
        np.asarray(c.points, dtype=np.float64).reshape(-1, 2)
        for layer in result.layers
        for c in layer.contours
        if len(c.points)
    ]
    if rings:
        stacked = np.concatenate(rings)
        low, high = stacked.min(axis=0), stacked.max(axis=0)
    else:
        low, high = np.zeros(2), np.ones(2)
    extent = float(max(high[0] - low[0], high[1] - low[1]))
    if not extent > 0.0:
        extent = 1.0
    return _Frame(
        x_min=float(low[0]),
        y_max=float(high[1]),
        width=float(high[0] - low[0]),
        height=float(high[1] - low[1]),
        extent=extent,
        scale=(cell - 2 * _MARGIN) / extent,
    )


def _cell(layer: Layer, frame: _Frame, x0: float, y0: float, cell: float) -> str:
    inner = cell - 2 * _MARGIN
    left = x0 + _MARGIN + (inner - frame.width * frame.scale) / 2
    top = y0 + _MARGIN + (inner - frame.height * frame.scale) / 2
    contours = [c for c in layer.contours if len(c.points)]
    rings = []
    polylines = []
    for contour, xy in zip(contours, _to_svg(contours, frame, left, top), strict=True):
        if contour.closed:
            rings.append(f"M{xy}Z")
        else:
            why = _xml_text(f"open contour: {contour.reason or 'no reason given'}")
            polylines.append(
                f'<polyline class="open" {_OPEN} points="{xy}"><title>{why}</title></polyline>'
            )
    caption = f"layer {layer.index}, z = {_label(layer.z)}"
    parts = [
        f'<g class="layer" id="layer-{layer.index}" data-z="{float(layer.z)!r}">',
        f'<rect class="cell" x="{x0:g}" y="{y0:g}" width="{cell:g}" height="{cell:g}" '
        'fill="none" stroke="#cccccc"/>',
    ]
    if rings:
        parts.append(f'<path class="rings" fill-rule="evenodd" {_FILL} d="{" ".join(rings)}"/>')
    parts.extend(polylines)
    parts.append(
        f'<text class="caption" x="{x0 + cell / 2:g}" y="{y0 + cell + 13:g}" '
        f'text-anchor="middle" {_FONT}>{_xml_text(caption)}</text>'
    )
    parts.append("</g>")
    return "\n".join(parts)


def _to_svg(contours: list[Contour], frame: _Frame, left: float, top: float) -> list[str]:
    """Each contour's points as ``"x,y x,y ..."`` in user units, to 0.1 unit.

    Points that round onto their predecessor are dropped (the first point of a
    contour is always kept). One vectorised pass over all contours of a layer.
    """
    if not contours:
        return []
    rings = [np.asarray(c.points, dtype=np.float64).reshape(-1, 2) for c in contours]
    sizes = np.array([len(ring) for ring in rings])
    points = np.concatenate(rings)
    xy = np.empty_like(points)
    xy[:, 0] = left + (points[:, 0] - frame.x_min) * frame.scale
    xy[:, 1] = top + (frame.y_max - points[:, 1]) * frame.scale
    xy = np.round(xy, 1)
    keep = np.ones(len(xy), dtype=np.bool_)
    keep[1:] = (xy[1:] != xy[:-1]).any(axis=1)
    keep[np.cumsum(sizes)[:-1]] = True  # every contour's first point
    owner = np.repeat(np.arange(len(rings)), sizes)[keep]
    kept = np.bincount(owner, minlength=len(rings)).tolist()
    flat = xy[keep].ravel().tolist()
    texts = []
    start = 0
    for count in kept:
        texts.append(("%.1f,%.1f " * count % tuple(flat[start : start + 2 * count])).rstrip())
        start += 2 * count
    return texts


def _scale_bar(frame: _Frame, x0: float, y0: float) -> str:
    length = _round_length(frame.extent / 4)
    pixels = length * frame.scale
    y = y0 + 8
    return "\n".join(
        [
            f'<g class="scale-bar" data-length="{length!r}" data-pixels="{pixels!r}">',
            f'<line x1="{x0:g}" y1="{y:g}" x2="{x0 + pixels:.2f}" y2="{y:g}" '
            'stroke="black" stroke-width="2"/>',
            f'<line x1="{x0:g}" y1="{y - 4:g}" x2="{x0:g}" y2="{y + 4:g}" stroke="black"/>',
            f'<line x1="{x0 + pixels:.2f}" y1="{y - 4:g}" x2="{x0 + pixels:.2f}" '
            f'y2="{y + 4:g}" stroke="black"/>',
            f'<text x="{x0 + pixels + 6:.2f}" y="{y + 4:g}" {_FONT}>{_label(length)}</text>',
            "</g>",
        ]
    )


def _round_length(target: float) -> float:
    """The largest 1, 2 or 5 times a power of ten not above ``target`` (> 0)."""
    exponent = math.floor(math.log10(target))
    for mantissa in (5, 2, 1):
        length = float(f"{mantissa}e{exponent}")
        if length <= target:
            return length
    return float(f"1e{exponent - 1}")  # pragma: no cover - log10 rounding only


def _label(value: float) -> str:
    return np.format_float_positional(value, precision=6, unique=True, fractional=False, trim="-")


def _xml_text(text: str) -> str:
    """``text`` escaped for XML, without the characters XML 1.0 cannot hold at all."""
    clean = _NOT_XML.sub("\ufffd", text)  # as xml.sax.saxutils.escape, which imports urllib
    return clean.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


def svg_print(result: SliceResult) -> str:
    """The result's sections at true size, one group per layer (as Slic3r's SVG export).

    ``width``, ``height`` and the ``viewBox`` are in millimetres (one user unit is 1 mm),
    y pointing up in the part as in the drawing. Each layer is one
    ``<g class="layer" id="layer-N" data-z="..." data-z-top="...">`` holding one black
    ``<path fill-rule="evenodd">`` of its closed sections; open curves are not drawn
    (the sheet of `svg_sheet` shows them). Layers are stacked at the same place, in
    increasing height, so a viewer shows their union and a DLP tool steps through them.

    Parameters
    ----------
    result : SliceResult

    Returns
    -------
    str
        A standalone SVG document.
    """
    layers = printable_layers(result)
    scale = millimetres_per_unit(result)
    box = bounds(layers)
    low, high = (np.zeros(2), np.ones(2)) if box is None else (box[0] * scale, box[1] * scale)
    places = min(decimals(layers), 6)
    width, height = float(high[0] - low[0]) or 1.0, float(high[1] - low[1]) or 1.0
    view = [number(v, places) for v in (low[0], -high[1], width, height)]
    size = f'width="{number(width, places)}mm" height="{number(height, places)}mm"'
    parts = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<svg xmlns="http://www.w3.org/2000/svg" {size} viewBox="{" ".join(view)}">',
        f"<title>slicer result at true size: {len(layers)} layers, mm</title>",
    ]
    for layer in layers:
        z, top = number(layer.z * scale, places), number(layer.top * scale, places)
        parts.append(f'<g class="layer" id="layer-{layer.index}" data-z="{z}" data-z-top="{top}">')
        if layer.rings:
            rings = [_path_data(ring * [scale, -scale], places) for ring in layer.rings]
            parts.append(f'<path fill-rule="evenodd" fill="black" d="{" ".join(rings)}"/>')
        parts.append("</g>")
    parts.append("</svg>")
    return "\n".join(parts) + "\n"


def _path_data(ring: NDArray[np.float64], places: int) -> str:
    """``Mx,y x,y ... Z`` of a closed ring, at most ``places`` decimals.

    orjson writes the values rounded to ``places`` decimals (shortest round trip; SVG path
    numbers may take an exponent) and the pairs are spliced by replacing its brackets.
    """
    xy = np.round(ring, places) + 0.0  # no -0
    pairs = orjson.dumps(xy, option=orjson.OPT_SERIALIZE_NUMPY)[2:-2]  # x,y],[x,y
    return "M" + pairs.replace(b"],[", b" ").decode("ascii") + "Z"
