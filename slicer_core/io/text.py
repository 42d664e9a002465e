"""Delimited number tables (XYZ, TXT, CSV, PTS) and the numeric-table parser text formats share."""

from __future__ import annotations

import io
import warnings
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from slicer_core.io._source import RawCloud, Source

# np.loadtxt is numpy's C parser (about 2M rows of x y z per second here) and reports
# the row and column of a bad value; separators are normalised to spaces beforehand
# with one bytes.translate, so no Python code runs per line.
_SEPARATORS = bytes.maketrans(b",;\t", b"   ")
# with semicolons between values, a comma is a decimal mark ("1,5;2,25;3"), as Excel
# writes CSV in locales with a decimal comma
_DECIMAL_COMMA = bytes.maketrans(b",;\t", b".  ")
_SAMPLE = 1 << 16
_MAX_HEADER_LINES = 5


def parse_table(
    source: Source,
    body: bytes,
    *,
    columns: Sequence[int],
    rows: int | None = None,
    skip_rows: int = 0,
    comments: str | None = "#",
    what: str = "the data rows",
) -> NDArray[np.float64]:
    """Parse whitespace-separated numbers, keeping some columns.

    Parameters
    ----------
    source : Source
        Names the input in error messages.
    body : bytes
        The table; separators already spaces, one row per line.
    columns : sequence of int
        The 0-based columns to keep (x, y, z); a row may hold more.
    rows : int, optional
        Read at most this many rows (blank and comment lines not counted).
    skip_rows : int
        Lines to skip first.
    comments : str or None
        The comment marker, or None when the format has none.
    what : str
        Names the rows in error messages.

    Returns
    -------
    (m, len(columns)) float64
        The kept columns; ``m`` may be smaller than ``rows`` when the body ends early.

    Raises
    ------
    PointCloudError
        When a value is not a number or a row has too few columns.
    """
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # "input contained no data"
            table = np.loadtxt(
                io.BytesIO(body),
                dtype=np.float64,
                usecols=tuple(columns),
                max_rows=rows,
                skiprows=skip_rows,
                comments=comments,
                ndmin=2,
                encoding="latin-1",
            )
    except ValueError as error:
        raise source.error(f"{what} cannot be read as numbers ({error})") from None
    return np.asarray(table, dtype=np.float64).reshape(-1, len(columns))


def _numbers(tokens: list[bytes]) -> bool:
    try:
        for token in tokens:
            float(token)
    except ValueError:
        return False
    return True


def _first_row(source: Source, data: bytes) -> tuple[int, int]:
    """The offset of the first data row and its number of columns, past header lines."""
    offset, header_lines = 0, 0
    while offset < len(data):
        end = data.find(b"\n", offset)
        end = len(data) if end < 0 else end + 1
        tokens = data[offset:end].split()
        if not tokens or tokens[0].startswith(b"#"):
            offset = end
            continue
        pts_count = header_lines == 0 and len(tokens) == 1 and tokens[0].isdigit()
        if _numbers(tokens) and not pts_count:
            return offset, len(tokens)
        header_lines += 1
        if header_lines > _MAX_HEADER_LINES:
            shown = data[offset:end].strip()[:40].decode("latin-1")
            raise source.error(f"line {shown!r} is not a row of numbers")
        offset = end
    raise source.error("the file holds no rows of numbers")


def read_text(source: Source) -> RawCloud:
    """Read an XYZ / TXT / CSV / PTS table: x, y, z are the first three columns.

    Separators may be whitespace, commas, semicolons or tabs (with semicolons, a comma
    is read as a decimal mark: ``1,5;2,25;3``); up to five header lines
    (column titles, the PTS point count) and ``#`` comments are skipped; further columns
    (colour, intensity, normals) are ignored. A last line without a newline that has
    fewer columns than the first row (a cut download) is dropped as ``"truncated"``.

    Returns
    -------
    RawCloud
        ``points`` (n, 3) float64.
    """
    data = bytes(source.data)
    source.release(0, len(data))  # the copy is what is parsed: drop the mapped pages
    sample = data[:_SAMPLE]
    if b";" in sample and b"," in sample:
        data = data.translate(_DECIMAL_COMMA)
    elif b"," in data or b";" in data or b"\t" in data:  # else spare the copy
        data = data.translate(_SEPARATORS)
    start, width = _first_row(source, data)
    if width < 3:
        raise source.error(f"the first data row has {width} column(s), x y z need 3")
    dropped: dict[str, int] = {}
    body = data[start:]
    if not body.endswith(b"\n"):
        last_newline = body.rfind(b"\n")
        last = body[last_newline + 1 :].split()
        if last and last_newline >= 0 and (len(last) < width or not _numbers(last)):
            body = body[: last_newline + 1]
            dropped["truncated"] = 1
    points = parse_table(source, body, columns=(0, 1, 2))
    return RawCloud(points, dropped)
