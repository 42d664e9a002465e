"""Common Layer Interface (CLI) ASCII text of a result, version 2.0."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from slicer_core.result import Contour, SliceResult

PART_ID = 1  # the CLI's part identifier: one sliced cloud is one part
DIR_HOLE = 0  # closed, clockwise: an internal boundary
DIR_OUTER = 1  # closed, counter-clockwise: an external boundary
DIR_OPEN = 2  # an open line
_SIGNIFICANT = 10  # significant digits kept for the largest coordinate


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
    coordinate = f"{{:.{decimals}f}}".format  # fixed point: CLI readers expect no exponent
    for layer in layers:
        lines.append(f"$$LAYER/{_number(float(layer.z), decimals)}")
        for contour in layer.contours:
            points = np.asarray(contour.points, dtype=np.float64).reshape(-1, 2)
            if len(points) == 0:
                continue
            direction, points = _oriented(contour, points)
            coordinates = ",".join(map(coordinate, points.ravel().tolist()))
            lines.append(f"$$POLYLINE/{PART_ID},{direction},{len(points)},{coordinates}")
    lines.append("$$GEOMETRYEND")
    return "\n".join(lines) + "\n"


def _oriented(contour: Contour, points: NDArray[np.float64]) -> tuple[int, NDArray[np.float64]]:
    """The direction code and the points to write (closed rings oriented and repeated)."""
    if not contour.closed or len(points) < 3:
        return DIR_OPEN, points
    direction = DIR_HOLE if contour.hole else DIR_OUTER
    x, y = points[:, 0], points[:, 1]
    twice_area = float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))
    if (twice_area < 0.0) != (direction == DIR_HOLE):
        points = points[::-1]
    return direction, np.vstack([points, points[:1]])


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
