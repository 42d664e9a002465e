"""What a printer gets of a result: each layer's closed sections, oriented, in millimetres.

One owner of the rule "printable outputs hold only sections" (DESIGN §3): the CLI, 3MF,
PNG masks and the SVG print view all take their rings from `printable_layers`. Open
curves and their reasons stay in the JSON and in the SVG debug views.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from slicer_core.result import SliceResult

_SIGNIFICANT = 12  # significant digits kept for the largest coordinate (or height)
_FLAT = 1e-9  # a ring whose area is below this fraction of its extent squared is flat


@dataclass(frozen=True)
class PrintLayer:
    """One layer as a printer takes it.

    Attributes
    ----------
    index : int
        The layer's index in the result.
    z : float
        Its height (mm), the middle of its slab.
    top : float
        The top of its slab (mm): ``z`` plus half the layer thickness.
    rings : tuple of (m, 2) float64 arrays
        Its closed sections, m >= 3, the first point not repeated: outer rings
        counter-clockwise, holes clockwise (positive area for outers).
    holes : tuple of bool
        For each ring, whether it is a hole.
    areas : tuple of float
        For each ring, its `signed_area` (mm2 at scale 1): positive for outer rings,
        negative for holes.
    """

    index: int
    z: float
    top: float
    rings: tuple[NDArray[np.float64], ...]
    holes: tuple[bool, ...]
    areas: tuple[float, ...] = ()


def printable_layers(result: SliceResult) -> tuple[PrintLayer, ...]:
    """The result's layers in increasing height, holding only their closed sections.

    A contour is printed when it is closed and has at least 3 points and an area (more
    than ``1e-9`` of its extent squared: a flat ring is no section);
    open curves (with their reasons) are left out. Each ring is oriented by its signed
    area: counter-clockwise when it is an outer ring, clockwise when it is a hole.

    Parameters
    ----------
    result : SliceResult
        Coordinates in millimetres (see `millimetres_per_unit`).

    Returns
    -------
    tuple of PrintLayer
        One per layer of the result, empty layers included (a printer needs the void).
    """
    half = float(result.parameters.layer_thickness) / 2.0
    ordered = sorted(result.layers, key=lambda layer: float(layer.z))
    closed = [
        (position, np.asarray(contour.points, dtype=np.float64).reshape(-1, 2), contour.hole)
        for position, layer in enumerate(ordered)
        for contour in layer.contours
        if contour.closed and len(contour.points) >= 3
    ]
    rings: list[list[NDArray[np.float64]]] = [[] for _ in ordered]
    holes: list[list[bool]] = [[] for _ in ordered]
    areas: list[list[float]] = [[] for _ in ordered]
    if closed:
        sizes = np.array([len(points) for _, points, _ in closed])
        area, span = _areas_and_spans(np.concatenate([points for _, points, _ in closed]), sizes)
        printed = np.abs(area) > _FLAT * span * span  # a flat ring is no area a printer holds
        for (position, points, hole), ring_area, keep in zip(closed, area, printed, strict=True):
            if not keep:
                continue
            hole = bool(hole)
            if (ring_area < 0.0) != hole:  # outer clockwise, or hole counter-clockwise
                points, ring_area = points[::-1], -ring_area
            rings[position].append(np.ascontiguousarray(points))
            holes[position].append(hole)
            areas[position].append(float(ring_area))
    return tuple(
        PrintLayer(
            int(layer.index),
            float(layer.z),
            float(layer.z) + half,
            tuple(rings[position]),
            tuple(holes[position]),
            tuple(areas[position]),
        )
        for position, layer in enumerate(ordered)
    )


def _areas_and_spans(
    points: NDArray[np.float64], sizes: NDArray[np.int64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Shoelace area (as `signed_area`) and largest extent of each ring, all rings at once.

    ``points`` holds the rings one after another, ``sizes`` their lengths (each >= 3).
    """
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    local = points - np.repeat(points[starts], sizes, axis=0)  # about each ring's first point
    x, y = local[:, 0], local[:, 1]
    cross = np.zeros(len(points))
    cross[:-1] = x[:-1] * y[1:] - x[1:] * y[:-1]
    cross[starts[1:] - 1] = 0.0  # no edge from one ring to the next (the closing edge is 0)
    area = 0.5 * np.add.reduceat(cross, starts)
    span = np.maximum(
        np.maximum.reduceat(points[:, 0], starts) - np.minimum.reduceat(points[:, 0], starts),
        np.maximum.reduceat(points[:, 1], starts) - np.minimum.reduceat(points[:, 1], starts),
    )
    return area, span


def signed_area(ring: NDArray[np.float64]) -> float:
    """Shoelace area of an implicitly closed ``(m, 2)`` ring: positive when counter-clockwise."""
    local = ring - ring[0]  # about its first point: far from the origin, digits are kept
    x, y = local[:, 0], local[:, 1]  # the closing edge ends at (0, 0): it adds nothing
    return 0.5 * float(np.dot(x[:-1], y[1:]) - np.dot(x[1:], y[:-1]))


def millimetres_per_unit(result: SliceResult) -> float:
    """How many millimetres one unit of the result's coordinates is.

    The slicers place the input in millimetres before slicing (`slicer_core.placement`:
    ``units`` and ``scale``; the JSON's ``transform`` maps back), so this is 1; every
    printable writer asks here, so that it is said once.
    """
    del result
    return 1.0


def bounds(layers: tuple[PrintLayer, ...]) -> NDArray[np.float64] | None:
    """The ``(2, 2)`` minimum and maximum xy corners of every ring, or None if there is none."""
    rings = [ring for layer in layers for ring in layer.rings]
    if not rings:
        return None
    stacked = np.concatenate(rings)
    return np.array([stacked.min(axis=0), stacked.max(axis=0)])


def decimals(layers: tuple[PrintLayer, ...], significant: int = _SIGNIFICANT) -> int:
    """Fixed-point decimals that keep ``significant`` digits (12) of the largest coordinate.

    Printable text formats write fixed-point numbers (no exponent) with this many decimals;
    the largest coordinate or height sets the scale.
    """
    box = bounds(layers)
    largest = 0.0 if box is None else float(np.abs(box).max())
    largest = max([largest, *(abs(layer.top) for layer in layers)])
    if not largest > 0.0 or not math.isfinite(largest):
        return 6
    return min(15, max(0, significant - 1 - math.floor(math.log10(largest))))


def number(value: float, places: int) -> str:
    """``value`` in fixed point with at most ``places`` decimals, trailing zeros cut."""
    text = f"{value:.{places}f}"
    if "." in text:
        text = text.rstrip("0").rstrip(".")
    return "0" if text == "-0" else text
