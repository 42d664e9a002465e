"""Even-odd rasterisation of a layer's rings at pixel centres, into packed 1-bit PNG rows."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

_BYTES = np.uint64(0x0101010101010101)  # a byte's value times this repeats it 8 times
_EIGHT, _TOP_BYTE = np.uint64(8), np.uint64(56)


@dataclass(frozen=True)
class MaskFrame:
    """The pixel grid shared by every layer: column 0 at ``x0``, row 0 at the top (``y1``).

    ``(x0, y0)`` is the grid's lower-left corner.

    Pixel ``(row, col)`` covers x in ``[x0 + col p, x0 + (col + 1) p]`` and y in
    ``[y1 - (row + 1) p, y1 - row p]`` (mm); it is solid when its centre is inside.
    """

    x0: float
    y0: float
    y1: float
    pixel_size: float
    width: int
    height: int

    @property
    def row_bytes(self) -> int:
        """Bytes of one PNG row: the filter byte, then 8 pixels a byte."""
        return 1 + (self.width + 7) // 8


class Rasteriser:
    """Fills layers on one frame, reusing its buffers from layer to layer.

    Fresh arrays per layer cost more than the arithmetic (each new page is a fault), so
    the buffers are allocated once, at the frame's size, and every step writes in place.

    Parameters
    ----------
    frame : MaskFrame
    scale : float
        Millimetres per unit of the rings' coordinates.
    """

    def __init__(self, frame: MaskFrame, scale: float = 1.0) -> None:
        self.frame = frame
        self.scale = float(scale)
        words = -(-frame.height * frame.row_bytes // 8)
        self._words = np.zeros(words, dtype="<u8")  # little-endian: byte 0 is the lowest
        self._bytes = self._words.view(np.uint8)
        self._shifted = np.zeros(words, dtype="<u8")
        self._carry = np.zeros(words, dtype="<u8")
        self._rows = np.zeros((frame.height, frame.row_bytes), dtype=np.uint8)

    def rows(self, rings: tuple[NDArray[np.float64], ...]) -> tuple[int, NDArray[np.uint8]]:
        """The PNG rows (filter byte 0, then the packed pixels) that the rings span.

        Even-odd rule by crossing parity: along each pixel row's centre line, every ring
        edge crossing it toggles the pixels whose centres lie to its right. A crossing at
        column ``c`` gives its byte the partial mask ``0xFF >> c % 8`` and every later byte
        of its row a whole ``0xFF``. So a byte is the xor of its own crossings' masks and
        ``0xFF`` times the parity of the crossings in the bytes before it: a running xor,
        taken over the whole band of rows at once (a row holds an even number of
        crossings, so each starts at parity 0), 8 bytes a word.

        Parameters
        ----------
        rings : tuple of (m, 2) float64 arrays
            Closed rings (the first point not repeated), in the frame's units / ``scale``.

        Returns
        -------
        top : int
            The first row spanned (``height`` when none is).
        rows : (k, row_bytes) uint8
            A view of the rows ``top`` to ``top + k``, valid until the next call; bits
            past ``width`` are 0.
        """
        crossing_rows, columns = self._crossings(rings)
        if not len(crossing_rows):
            return self.frame.height, self._rows[:0]
        top = int(crossing_rows.min())
        count = int(crossing_rows.max()) - top + 1
        left = int(columns.min()) // 8  # a crossing at column width may sit one byte past
        span = int(columns.max()) // 8 - left + 1
        at = (crossing_rows - top) * span + (columns >> 3) - left  # byte in the band
        order = np.argsort(at)
        at = at[order]
        starts = np.flatnonzero(np.concatenate([[True], at[1:] != at[:-1]]))
        crossed, counts = at[starts], np.diff(np.append(starts, len(at)))
        band = self._parity(crossed[counts & 1 == 1], count * span)
        masks = (0xFF >> (columns[order] & 7)).astype(np.uint8)
        band[crossed] ^= np.bitwise_xor.reduceat(masks, starts)  # the partial masks
        right = min(left + span, self.frame.row_bytes - 1)
        rows = self._rows[:count]
        rows[:, : 1 + left] = 0
        rows[:, 1 + right :] = 0
        rows[:, 1 + left : 1 + right] = band[: count * span].reshape(count, span)[:, : right - left]
        return top, rows

    def _parity(self, odd: NDArray[np.int64], size: int) -> NDArray[np.uint8]:
        """``0xFF`` on each of ``size`` bytes after an odd number of crossings, else 0.

        ``odd`` lists the bytes that hold an odd number of crossings.
        """
        words = -(-size // 8)
        band = self._bytes[: words * 8]
        band[:] = 0
        band[odd] = 0xFF
        word, shifted = self._words[:words], self._shifted[:words]
        for bits in (8, 16, 32):  # running xor within each word, toward its higher bytes
            np.left_shift(word, np.uint64(bits), out=shifted)
            np.bitwise_xor(word, shifted, out=word)
        carry = np.right_shift(word, _TOP_BYTE, out=self._carry[:words])  # each word's parity
        np.left_shift(word, _EIGHT, out=word)  # within the word: the bytes before, only
        np.bitwise_xor.accumulate(carry, out=shifted)
        np.bitwise_xor(shifted, carry, out=carry)  # the parity of the words before
        np.multiply(carry, _BYTES, out=carry)
        np.bitwise_xor(word, carry, out=word)
        return band

    def _crossings(
        self, rings: tuple[NDArray[np.float64], ...]
    ) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """Row and toggle column (0 to ``width``) of every ring edge crossing a row's centre."""
        frame = self.frame
        if not rings:
            empty = np.zeros(0, dtype=np.int64)
            return empty, empty
        points = np.concatenate(rings) * self.scale
        following = np.arange(1, len(points) + 1)
        ends = np.cumsum([len(ring) for ring in rings])
        following[ends - 1] = np.concatenate([[0], ends[:-1]])  # each ring closes on its start
        u = (points[:, 0] - frame.x0) / frame.pixel_size  # columns, from the left edge
        v = (frame.y1 - points[:, 1]) / frame.pixel_size  # rows, from the top edge
        u0, v0, u1, v1 = u, v, u[following], v[following]
        first = np.ceil(np.minimum(v0, v1) - 0.5).astype(np.int64)  # rows whose centre r + 0.5
        last = np.ceil(np.maximum(v0, v1) - 0.5).astype(np.int64)  # lies in [min v, max v)
        count = np.maximum(last - first, 0)
        edge = np.repeat(np.arange(len(points)), count)
        rows = np.repeat(first, count) + (
            np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
        )
        centre = rows + 0.5
        at = u0[edge] + (centre - v0[edge]) * (u1[edge] - u0[edge]) / (v1[edge] - v0[edge])
        columns = np.clip(np.floor(at + 0.5).astype(np.int64), 0, frame.width)
        return rows, columns
