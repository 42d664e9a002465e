"""PNG layer masks of a result for resin and DLP machines, in a zip with a JSON manifest."""

from __future__ import annotations

import io
import math
import zipfile

import numpy as np
import orjson
from numpy.typing import NDArray

from slicer_core.errors import ParameterError
from slicer_core.export.png import png_rows
from slicer_core.export.printable import (
    PrintLayer,
    bounds,
    millimetres_per_unit,
    printable_layers,
)
from slicer_core.export.raster import MaskFrame, Rasteriser
from slicer_core.export.table import DEFAULT_PIXEL_SIZE
from slicer_core.result import SliceResult

MAX_PIXELS = 100_000_000  # per layer image: 10k x 10k, 12.5 MB as bits
MANIFEST = "manifest.json"
MANIFEST_SCHEMA = "slicer-masks/1"
_ZIP_TIME = (1980, 1, 1, 0, 0, 0)  # fixed: the same result gives the same bytes


def png_zip_bytes(result: SliceResult, *, pixel_size: float = DEFAULT_PIXEL_SIZE) -> bytes:
    """One 1-bit PNG per layer (white: solid), all on one pixel grid, zipped with a manifest.

    Each mask is filled from the layer's closed sections by the even-odd rule, sampled at
    pixel centres; open curves are not drawn. The grid covers every section of the
    result with one blank pixel around it. ``manifest.json`` holds the pixel size (mm),
    the image size, the origin (the grid's lower-left corner, mm) and per layer its
    file, height, top of slab and the sections' area.

    Parameters
    ----------
    result : SliceResult
    pixel_size : float, optional
        Side of a square pixel in mm (default 0.05).

    Returns
    -------
    bytes
        A zip holding ``manifest.json`` and ``layer-00000.png`` ... in layer order.

    Raises
    ------
    ParameterError
        When ``pixel_size`` is not a positive finite number, or the images would hold
        more than `MAX_PIXELS` pixels each (the message gives the smallest pixel size
        that fits).
    """
    layers = printable_layers(result)
    scale = millimetres_per_unit(result)
    frame = mask_frame(layers, pixel_size, scale)
    buffer = io.BytesIO()
    entries = []
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_STORED) as package:
        rasteriser = Rasteriser(frame, scale)
        for position, layer in enumerate(layers):
            name = f"layer-{position:05d}.png"
            image = png_rows(frame.width, frame.height, *rasteriser.rows(layer.rings))
            package.writestr(zipfile.ZipInfo(name, _ZIP_TIME), image)
            area = sum(layer.areas) * scale * scale
            entries.append(
                {
                    "file": name,
                    "index": layer.index,
                    "z": layer.z * scale,
                    "z_top": layer.top * scale,
                    "area": area,
                }
            )
        manifest = {
            "schema": MANIFEST_SCHEMA,
            "units": "mm",
            "pixel_size": frame.pixel_size,
            "width": frame.width,
            "height": frame.height,
            "origin": [frame.x0, frame.y0],
            "row_0": "top (largest y)",
            "fill": "white is solid: pixel centres inside the sections (even-odd)",
            "layer_thickness": float(result.parameters.layer_thickness) * scale,
            "layers": entries,
        }
        info = zipfile.ZipInfo(MANIFEST, _ZIP_TIME)
        package.writestr(info, orjson.dumps(manifest, option=orjson.OPT_INDENT_2) + b"\n")
    return buffer.getvalue()


def mask_frame(layers: tuple[PrintLayer, ...], pixel_size: float, scale: float = 1.0) -> MaskFrame:
    """The grid of `png_zip_bytes`: every section inside, one blank pixel around."""
    if not (isinstance(pixel_size, int | float) and math.isfinite(pixel_size) and pixel_size > 0):
        raise ParameterError(f"pixel_size must be a positive number of mm, got {pixel_size!r}")
    size = float(pixel_size)
    box = bounds(layers)
    low, high = (np.zeros(2), np.zeros(2)) if box is None else (box[0] * scale, box[1] * scale)
    x0 = (math.floor(low[0] / size) - 1) * size
    y0 = (math.floor(low[1] / size) - 1) * size
    width = math.ceil((high[0] - x0) / size) + 1
    height = math.ceil((high[1] - y0) / size) + 1
    if width * height > MAX_PIXELS:
        smallest = size * math.sqrt(width * height / MAX_PIXELS)
        raise ParameterError(
            f"at pixel_size {size:g} mm the {high[0] - low[0]:.4g} x {high[1] - low[1]:.4g} mm "
            f"part needs {width} x {height} pixels a layer, more than {MAX_PIXELS:,}; "
            f"choose a pixel_size of at least {smallest:.3g} mm"
        )
    return MaskFrame(
        x0=x0, y0=y0, y1=y0 + height * size, pixel_size=size, width=width, height=height
    )


def layer_mask(layer: PrintLayer, frame: MaskFrame, scale: float = 1.0) -> NDArray[np.bool_]:
    """The ``(height, width)`` mask of one layer: True where a pixel centre is inside."""
    top, rows = Rasteriser(frame, scale).rows(layer.rings)
    mask = np.zeros((frame.height, frame.width), dtype=bool)
    mask[top : top + len(rows)] = np.unpackbits(rows[:, 1:], axis=1)[:, : frame.width]
    return mask
