"""Draw one layer to PNG: exact section grey, our outers blue, holes red, open curves dashed."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from PIL import Image, ImageDraw
from shapely.geometry.base import BaseGeometry

from slicer_core.result import Layer
from tests.groundtruth import polygons_of

SIZE = 800
MARGIN = 20
TITLE = 40
OUTER, HOLE, OPEN, TRUTH = (30, 80, 220), (220, 30, 30), (20, 140, 60), (200, 200, 200)


def render_layer(
    layer: Layer, truth: BaseGeometry | None, path: str | Path, *, title: str = ""
) -> None:
    """Write ``layer`` (and the exact section ``truth``, if any) as a PNG at ``path``.

    Closed outer contours are blue, holes red, open curves green dashed; every vertex
    of ours is a dot. The exact section is filled grey (holes white).
    """
    ours = [np.asarray(c.points, dtype=np.float64).reshape(-1, 2) for c in layer.contours]
    exact = polygons_of(truth) if truth is not None else []
    rings = [np.asarray(r.coords) for p in exact for r in (p.exterior, *p.interiors)]
    everything = [a for a in (*ours, *rings) if len(a)]
    cloud = np.concatenate(everything) if everything else np.zeros((1, 2))
    low, high = cloud.min(axis=0), cloud.max(axis=0)
    scale = (SIZE - 2 * MARGIN) / (float(np.max(high - low)) or 1.0)

    def pixels(points: NDArray[np.float64]) -> list[tuple[float, float]]:
        xy = (points - low) * scale + MARGIN
        return [(float(x), float(SIZE - y)) for x, y in xy]  # y up

    image = Image.new("RGB", (SIZE, SIZE + TITLE), "white")
    draw = ImageDraw.Draw(image)
    for polygon in sorted(exact, key=lambda p: -p.area):  # islands drawn over holes
        draw.polygon(pixels(np.asarray(polygon.exterior.coords)), fill=TRUTH)
        for interior in polygon.interiors:
            draw.polygon(pixels(np.asarray(interior.coords)), fill="white")
    for contour, points in zip(layer.contours, ours, strict=True):
        if len(points) == 0:
            continue
        xy = pixels(points)
        if contour.closed:
            draw.line([*xy, xy[0]], fill=HOLE if contour.hole else OUTER, width=2)
        else:
            _dashed(draw, xy, OPEN)
        colour = OPEN if not contour.closed else (HOLE if contour.hole else OUTER)
        for x, y in xy:
            draw.ellipse((x - 1.5, y - 1.5, x + 1.5, y + 1.5), fill=colour)
    draw.text((8, SIZE + 6), title[:140], fill="black")
    draw.text((8, SIZE + 22), title[140:280], fill="black")
    image.save(path)


def _dashed(
    draw: ImageDraw.ImageDraw, xy: list[tuple[float, float]], colour: tuple[int, int, int]
) -> None:
    """A dashed polyline: 6 px on, 4 px off, along the whole path."""
    on, off, phase = 6.0, 4.0, 0.0
    for (x0, y0), (x1, y1) in itertools.pairwise(xy):
        length = float(np.hypot(x1 - x0, y1 - y0))
        at = 0.0
        while at < length:
            period = phase % (on + off)
            step = min((on if period < on else on + off) - period, length - at)
            if period < on:
                a, b = at / length, (at + step) / length
                draw.line(
                    [
                        (x0 + a * (x1 - x0), y0 + a * (y1 - y0)),
                        (x0 + b * (x1 - x0), y0 + b * (y1 - y0)),
                    ],
                    fill=colour,
                    width=2,
                )
            at += step
            phase += step
