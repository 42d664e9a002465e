"""1-bit greyscale PNG files written with zlib, their blank rows spliced in precompressed."""

from __future__ import annotations

import functools
import struct
import zlib

import numpy as np
from numpy.typing import NDArray

_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_ZLIB_HEADER = b"\x78\x01"  # deflate, 32 KiB window, fastest (RFC 1950)
_FINAL_BLOCK = b"\x03\x00"  # an empty last block with fixed codes (RFC 1951)
_ADLER = 65521  # Adler-32's modulus: the largest prime below 2**16


def png_rows(width: int, height: int, top: int, rows: NDArray[np.uint8]) -> bytes:
    """A ``width`` x ``height`` 1-bit PNG, white where set, blank but for ``rows``.

    Each row of ``rows`` is a PNG row: the filter byte 0 and the row's bits packed most
    significant first (ISO/IEC 15948: colour type 0, bit depth 1); they are rows ``top``
    onward. Only they are compressed: the blank rows above and below are deflate blocks
    made once per image size (blocks that end on a byte boundary concatenate), and
    Adler-32 over zeros is arithmetic. zlib reads every byte at about 1.5 ns; on 200
    layers of 1682 x 3669 pixels (horse.ply at 0.05 mm) this leaves out 44% of them.

    Parameters
    ----------
    width, height : int
        The image's size in pixels.
    top : int
        The first row of ``rows``.
    rows : (k, 1 + ceil(width / 8)) uint8, C-contiguous
        Rows ``top`` to ``top + k``; ``top + k <= height``.

    Returns
    -------
    bytes
        The PNG file: signature, IHDR, one IDAT, IEND.
    """
    row = 1 + (width + 7) // 8
    below = height - top - len(rows)
    blank = _blank_rows(row, height)
    compressor = zlib.compressobj(1, zlib.DEFLATED, -15, 8, zlib.Z_RLE)  # raw deflate
    data = np.ascontiguousarray(rows).data
    checksum = _adler32_zeros(zlib.adler32(data, _adler32_zeros(1, top * row)), below * row)
    stream = b"".join(
        [
            _ZLIB_HEADER,
            blank(top),
            compressor.compress(data) + compressor.flush(zlib.Z_SYNC_FLUSH),
            blank(below),
            _FINAL_BLOCK,
            struct.pack(">I", checksum),
        ]
    )
    header = struct.pack(">IIBBBBB", width, height, 1, 0, 0, 0, 0)
    return b"".join(
        [_SIGNATURE, _chunk(b"IHDR", header), _chunk(b"IDAT", stream), _chunk(b"IEND", b"")]
    )


def _adler32_zeros(checksum: int, count: int) -> int:
    """Adler-32 ``checksum`` carried on over ``count`` zero bytes: b grows by count * a."""
    a, b = checksum & 0xFFFF, checksum >> 16
    return ((b + count * a) % _ADLER) << 16 | a


class _BlankRows:
    """Raw deflate blocks of ``2**k`` blank rows, each ending on a byte boundary."""

    def __init__(self, row: int, height: int) -> None:
        pieces = []
        for k in range(height.bit_length()):  # all of them: two images' worth of zeros
            compressor = zlib.compressobj(1, zlib.DEFLATED, -15, 8, zlib.Z_RLE)
            zeros = bytes(row << k)
            pieces.append(compressor.compress(zeros) + compressor.flush(zlib.Z_SYNC_FLUSH))
        self._pieces = tuple(pieces)

    def __call__(self, count: int) -> bytes:
        """``count`` blank rows: the pieces of count's binary digits."""
        return b"".join(piece for k, piece in enumerate(self._pieces) if count >> k & 1)


@functools.lru_cache(maxsize=4)
def _blank_rows(row: int, height: int) -> _BlankRows:
    return _BlankRows(row, height)


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
