"""Common Layer Interface (CLI) ASCII text of a result, version 2.0."""

from __future__ import annotations

import math

import numpy as np

from slicer_core.result import Contour, SliceResult

PART_ID = 1  # the CLI's part identifier: one sliced cloud is one part
DIR_HOLE = 0  # closed, clockwise: an internal boundary
DIR_OUTER = 1  # closed, counter-clockwise: an external boundary
DIR_OPEN = 2  # an open line
_SIGNIFICANT = 12  # significant digits kept for the largest coordinate (or height)


def cli_text(result: SliceResult) -> str:
    """The result as Common Layer Interface ASCII.

    The header declares ``$$UNITS/1`` (coordinates are written as they are, in the
    cloud's units), ``$$VERSION/200``, the part label and the number of layers. Layers
    follow in increasing height (``$$LAYER/z``, ``z`` the slicing height). Every contour
    is one ``$$POLYLINE/id,dir,n,x1,y1,...,xn,yn`` with ``id`` the part (1), ``dir`` 1 for
    an outer ring (written counter-clockwise), 0 for a hole (written clockwise) and 2 for
    an open contour; a closed ring repeats its first point at the end and ``n`` counts
    the points written. A degenerate closed ring (fewer than 3 points) is written as an
    open line.

    Parameters
    ----------
    result : SliceResult

    Returns
    -------
    str
        ASCII text, one command a line, ending with ``$$GEOMETRYEND`` and a newline.
    """
    layers = sorted(result.layers, key=lambda layer: float(layer.z))
    decimals = _decimals(result)
    lines = [
        "$$HEADERSTART",
        "$$ASCII",
        "$$UNITS/1",
        "$$VERSION/200",
        f"$$LABEL/{PART_ID},slicer",
        f"$$LAYERS/{len(layers)}",
        "$$HEADEREND",
        "$$GEOMETRYSTART",
    ]
    contours = [c for layer in layers for c in layer.contours if len(c.points)]
    directions, counts, coordinates = _polylines(contours)
    pair = f",%.{decimals}f,%.{decimals}f"  # fixed point: CLI readers expect no exponent
    written = 0
    polyline = 0
    for layer in layers:
        lines.append(f"$$LAYER/{_number(float(layer.z), decimals)}")
        for _ in range(sum(1 for c in layer.contours if len(c.points))):
            count = counts[polyline]
            values = tuple(coordinates[2 * written : 2 * (written + count)])
            head = f"$$POLYLINE/{PART_ID},{directions[polyline]},{count}"
            lines.append(head + (pair * count) % values)
            written += count
            polyline += 1
    lines.append("$$GEOMETRYEND")
    return "\n".join(lines) + "\n"


def _polylines(contours: list[Contour]) -> tuple[list[int], list[int], list[float]]:
    """Direction code and point count of every polyline, and all coordinates flat.

    Closed rings (3 points or more) are oriented as CLI wants (outer counter-clockwise,
    holes clockwise) and repeat their first point; the work is vectorised over all
    contours at once, so that results with many small rings stay fast.
    """
    if not contours:
        return [], [], []
    rings = [np.asarray(c.points, dtype=np.float64).reshape(-1, 2) for c in contours]
    sizes = np.array([len(ring) for ring in rings])
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    points = np.concatenate(rings)
    following = np.arange(1, len(points) + 1)
    following[starts + sizes - 1] = starts  # the point after the last is the first
    cross = points[:, 0] * points[following, 1] - points[following, 0] * points[:, 1]
    twice_area = np.add.reduceat(cross, starts)
    closed = np.array([c.closed for c in contours]) & (sizes >= 3)
    hole = np.array([c.hole for c in contours])
    directions = np.where(closed, np.where(hole, DIR_HOLE, DIR_OUTER), DIR_OPEN)
    reverse = closed & ((twice_area < 0.0) != hole)
    counts = sizes + closed  # a closed ring repeats its first point
    owner = np.repeat(np.arange(len(rings)), counts)
    step = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
    local = step % sizes[owner]
    local = np.where(reverse[owner], sizes[owner] - 1 - local, local)
    ordered = points[starts[owner] + local]
    return directions.tolist(), counts.tolist(), ordered.ravel().tolist()


def _decimals(result: SliceResult) -> int:
    """Decimals that keep `_SIGNIFICANT` digits of the largest coordinate or height."""
    largest = max(
        (
            float(np.abs(contour.points).max())
            for layer in result.layers
            for contour in layer.contours
            if len(contour.points)
        ),
        default=0.0,
    )
    largest = max([largest, *(abs(float(layer.z)) for layer in result.layers)])
    if not largest > 0.0 or not math.isfinite(largest):
        return 6
    return min(15, max(0, _SIGNIFICANT - 1 - math.floor(math.log10(largest))))


def _number(value: float, decimals: int) -> str:
    text = f"{value:.{decimals}f}"
    if "." in text:
        text = text.rstrip("0").rstrip(".")
    return "0" if text == "-0" else text
