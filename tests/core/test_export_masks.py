"""The PNG masks' raster (even-odd at pixel centres) and PNG writer, against independent ones."""

from __future__ import annotations

import io
import math
import struct
import zlib

import numpy as np
import pytest
from numpy.typing import NDArray
from PIL import Image

from slicer_core.export.png import png_rows
from slicer_core.export.raster import MaskFrame, Rasteriser


def even_odd(rings: list[NDArray[np.float64]], frame: MaskFrame) -> NDArray[np.bool_]:
    """Pixel centres inside ``rings`` by the even-odd rule: the crossing-number test (PNPOLY),
    point by point, as a reference written apart from the raster's running parity."""
    columns, rows = np.meshgrid(np.arange(frame.width), np.arange(frame.height))
    x = frame.x0 + (columns + 0.5) * frame.pixel_size
    y = frame.y1 - (rows + 0.5) * frame.pixel_size
    inside = np.zeros(x.shape, dtype=bool)
    for ring in rings:
        for (x0, y0), (x1, y1) in zip(ring, np.roll(ring, -1, axis=0), strict=True):
            straddles = (y0 > y) != (y1 > y)
            with np.errstate(divide="ignore", invalid="ignore"):
                crossing = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
            inside ^= straddles & (x < crossing)
    return inside


def tight_frame(rings: list[NDArray[np.float64]], pixel_size: float) -> MaskFrame:
    """A frame with no blank margin: the rings reach into the last column and row."""
    stacked = np.concatenate(rings)
    x0, y0 = stacked.min(axis=0) - 1e-9
    width = max(1, math.ceil((stacked[:, 0].max() - x0) / pixel_size))
    height = max(1, math.ceil((stacked[:, 1].max() - y0) / pixel_size))
    return MaskFrame(x0, y0, y0 + height * pixel_size, pixel_size, width, height)


def raster(rings: list[NDArray[np.float64]], frame: MaskFrame) -> NDArray[np.bool_]:
    top, rows = Rasteriser(frame).rows(tuple(rings))
    mask = np.zeros((frame.height, frame.width), dtype=bool)
    bits = np.unpackbits(rows[:, 1:], axis=1)
    mask[top : top + len(rows)] = bits[:, : frame.width]
    assert not bits[:, frame.width :].any(), "bits past the width must be 0"
    assert not rows[:, 0].any(), "every row starts with filter byte 0"
    return mask


@pytest.mark.parametrize("seed", range(40))
def test_raster_is_the_even_odd_rule_at_every_pixel_centre(seed: int) -> None:
    """Random rings, self-crossing and overlapping ones too, on frames of every width mod 8."""
    rng = np.random.default_rng(seed)
    rings = []
    for _ in range(int(rng.integers(1, 4))):
        count = int(rng.integers(3, 12))
        if rng.random() < 0.5:  # a star-shaped ring, or a random (self-crossing) one
            angle = np.sort(rng.uniform(0, 2 * np.pi, count))
            radius = rng.uniform(0.3, 1.0, count)
            ring = np.column_stack([np.cos(angle) * radius, np.sin(angle) * radius])
        else:
            ring = rng.uniform(-1, 1, (count, 2))
        rings.append(ring + rng.uniform(-2, 2, 2))
    frame = tight_frame(rings, float(rng.uniform(0.01, 0.12)))
    expected = even_odd(rings, frame)
    assert expected.any()
    np.testing.assert_array_equal(raster(rings, frame), expected)
    rasteriser = Rasteriser(frame)  # buffers reused from layer to layer leave nothing behind
    rasteriser.rows((rings[0] * 0.5 + rings[0].mean(axis=0) * 0.5,))
    top, rows = rasteriser.rows(tuple(rings))
    np.testing.assert_array_equal(
        np.unpackbits(rows[:, 1:], axis=1)[:, : frame.width], expected[top : top + len(rows)]
    )


def test_raster_of_no_ring_is_empty() -> None:
    frame = MaskFrame(0.0, 0.0, 1.0, 0.1, 10, 10)
    top, rows = Rasteriser(frame).rows(())
    assert top == frame.height and rows.shape == (0, frame.row_bytes)


def read_png(data: bytes) -> tuple[bytes, bytes]:
    """IHDR and the decompressed IDAT of a PNG, every chunk's CRC and zlib's Adler-32 checked."""
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    position, header, stream, kinds = 8, b"", b"", []
    while position < len(data):
        (length,) = struct.unpack(">I", data[position : position + 4])
        kind, body = data[position + 4 : position + 8], data[position + 8 : position + 8 + length]
        (crc,) = struct.unpack(">I", data[position + 8 + length : position + 12 + length])
        assert zlib.crc32(kind + body) == crc, kind
        kinds.append(kind)
        header = body if kind == b"IHDR" else header
        stream += body if kind == b"IDAT" else b""
        position += 12 + length
    assert kinds[0] == b"IHDR" and kinds[-1] == b"IEND"
    return header, zlib.decompress(stream)  # raises on a wrong Adler-32


@pytest.mark.parametrize(
    ("width", "height", "top", "count"),
    [(1, 1, 0, 1), (1, 1, 1, 0), (9, 5, 0, 5), (16, 7, 3, 2), (17, 300, 299, 1), (2000, 933, 0, 0),
     (1682, 3669, 1000, 1700), (13, 64, 0, 63), (13, 65, 1, 64)],
)  # fmt: skip
def test_png_rows_is_the_whole_image_blank_rows_included(
    width: int, height: int, top: int, count: int
) -> None:
    rng = np.random.default_rng(width * height + top)
    row = 1 + (width + 7) // 8
    bits = rng.integers(0, 256, (count, row - 1), dtype=np.uint8)
    bits[:, -1] &= (0xFF << (-width % 8)) & 0xFF  # bits past the width are 0
    rows = np.zeros((count, row), dtype=np.uint8)
    rows[:, 1:] = bits
    data = png_rows(width, height, top, rows)
    header, raw = read_png(data)
    assert struct.unpack(">IIBBBBB", header) == (width, height, 1, 0, 0, 0, 0)
    image = np.zeros((height, row), dtype=np.uint8)
    image[top : top + count] = rows
    assert raw == image.tobytes()
    pillow = np.asarray(Image.open(io.BytesIO(data)))
    assert pillow.shape == (height, width)
    np.testing.assert_array_equal(pillow, np.unpackbits(image[:, 1:], axis=1)[:, :width] == 1)
