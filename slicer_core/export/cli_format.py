"""Common Layer Interface (CLI) ASCII text of a result, version 2.0: sections only."""

from __future__ import annotations

import datetime as dt

import numpy as np
import orjson
from numpy.typing import NDArray

from slicer_core.export.printable import (
    PrintLayer,
    bounds,
    decimals,
    millimetres_per_unit,
    number,
    printable_layers,
)
from slicer_core.result import SliceResult

PART_ID = 1  # the CLI's part identifier: one sliced cloud is one part
DIR_HOLE = 0  # closed, clockwise: an internal boundary
DIR_OUTER = 1  # closed, counter-clockwise: an external boundary


def cli_text(result: SliceResult, *, date: dt.date | None = None) -> str:
    """The result's closed sections as Common Layer Interface ASCII.

    The header holds ``$$ASCII``, ``$$UNITS/u`` (millimetres per coordinate unit, so
    that ``x * u`` is in mm), ``$$VERSION/200``, the part label, ``$$DATE/ddmmyy``,
    ``$$DIMENSION/x1,y1,z1,x2,y2,z2`` (the box of every section, z from the bottom of the
    first slab to the top of the last) and ``$$LAYERS/n``. Layers follow in increasing
    height, each as ``$$LAYER/z`` with ``z`` its upper surface (the slicing height plus
    half the layer thickness), empty layers included. Every closed section is one
    ``$$POLYLINE/id,dir,n,x1,y1,...,xn,yn`` with ``id`` the part (1), ``dir`` 1 for an
    outer ring (written counter-clockwise) or 0 for a hole (written clockwise); the ring
    repeats its first point at the end and ``n`` counts the points written. Open curves
    are not written (they stay in the JSON, with their reasons).

    Parameters
    ----------
    result : SliceResult
    date : datetime.date, optional
        The creation date written in ``$$DATE``; today (UTC) when not given.

    Returns
    -------
    str
        ASCII text, one command a line, ending with ``$$GEOMETRYEND`` and a newline.
    """
    layers = printable_layers(result)
    places = decimals(layers)
    day = date if date is not None else dt.datetime.now(dt.UTC).date()
    lines = [
        "$$HEADERSTART",
        "$$ASCII",
        f"$$UNITS/{number(millimetres_per_unit(result), 12)}",
        "$$VERSION/200",
        f"$$LABEL/{PART_ID},slicer",
        f"$$DATE/{day:%d%m%y}",
        f"$$DIMENSION/{_dimension(layers, result, places)}",
        f"$$LAYERS/{len(layers)}",
        "$$HEADEREND",
        "$$GEOMETRYSTART",
    ]
    directions, counts, coordinates = _polylines(layers, places)
    written = 0
    polyline = 0
    for layer in layers:
        lines.append(f"$$LAYER/{number(layer.top, places)}")
        for _ in layer.rings:
            count = counts[polyline]
            values = coordinates[2 * written : 2 * (written + count)]
            head = f"$$POLYLINE/{PART_ID},{directions[polyline]},{count},"
            lines.append(head + _fixed_point(values, places))
            written += count
            polyline += 1
    lines.append("$$GEOMETRYEND")
    return "\n".join(lines) + "\n"


def _fixed_point(values: NDArray[np.float64], places: int) -> str:
    """``values`` as ``v1,v2,...`` in fixed point, at most ``places`` decimals.

    orjson writes each value rounded to ``places`` decimals (its shortest round trip);
    where that takes an exponent (tiny or huge values), ``%f`` writes them instead:
    CLI readers expect none.
    """
    text = orjson.dumps(values, option=orjson.OPT_SERIALIZE_NUMPY)[1:-1].decode("ascii")
    if "e" in text:
        return ",".join([f"%.{places}f"] * len(values)) % tuple(values.tolist())
    return text


def _dimension(layers: tuple[PrintLayer, ...], result: SliceResult, places: int) -> str:
    """``x1,y1,z1,x2,y2,z2``: the sections' box, z over the slabs (zeros without any)."""
    box = bounds(layers)
    low = box[0] if box is not None else np.zeros(2)
    high = box[1] if box is not None else np.zeros(2)
    half = float(result.parameters.layer_thickness) / 2.0
    z_low = layers[0].z - half if layers else 0.0
    z_high = layers[-1].top if layers else 0.0
    values = [low[0], low[1], z_low, high[0], high[1], z_high]
    return ",".join(number(float(value), places) for value in values)


def _polylines(
    layers: tuple[PrintLayer, ...], places: int
) -> tuple[list[int], list[int], NDArray[np.float64]]:
    """Direction code and point count of every ring, and all coordinates flat, rounded.

    The rings are already oriented (`printable_layers`); each repeats its first point.
    Vectorised over all rings at once, so that results with many small rings stay fast.
    """
    rings = [ring for layer in layers for ring in layer.rings]
    if not rings:
        return [], [], np.zeros(0)
    holes = np.array([hole for layer in layers for hole in layer.holes])
    sizes = np.array([len(ring) for ring in rings])
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    points: NDArray[np.float64] = np.concatenate(rings)
    counts = sizes + 1  # a closed ring repeats its first point
    owner = np.repeat(np.arange(len(rings)), counts)
    step = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
    ordered = points[starts[owner] + step % sizes[owner]]
    directions = np.where(holes, DIR_HOLE, DIR_OUTER)
    coordinates = np.round(ordered.ravel(), places) + 0.0  # no -0
    return directions.tolist(), counts.tolist(), coordinates
