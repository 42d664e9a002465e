"""PCD reader (ascii, binary, binary_compressed LZF), organized clouds included."""

from __future__ import annotations

import struct
from dataclasses import dataclass

import lzf
import numpy as np
from numpy.typing import NDArray

from slicer_core.io._source import RawCloud, Source
from slicer_core.io.text import parse_table

# Hand-written header parsing around `lzf.decompress` rather than pypcd4: measured with
# pypcd4 1.5, a header claiming 10^11 POINTS makes it try to allocate 1.09 TiB
# (MemoryError) and a WIDTH that disagrees with POINTS is silently accepted. Here every
# declared size is checked against the bytes present before anything is allocated.

_KEYS = ("VERSION", "FIELDS", "SIZE", "TYPE", "COUNT", "WIDTH", "HEIGHT", "VIEWPOINT", "POINTS")
_TYPES = {("F", 4): "f4", ("F", 8): "f8"} | {
    (kind, size): f"{kind.lower()}{size}" for kind in "IU" for size in (1, 2, 4, 8)
}
_MAX_HEADER_LINES = 64


@dataclass
class _Header:
    fields: list[str]
    types: list[str]  # little-endian numpy type codes
    counts: list[int]
    points: int
    data: str  # ascii | binary | binary_compressed
    body: int  # offset of the first byte after the DATA line


def _integers(source: Source, key: str, words: list[str]) -> list[int]:
    if not words or not all(word.isdigit() for word in words):
        raise source.error(f"the PCD {key} line {' '.join(words)!r} is not a list of integers")
    return [int(word) for word in words]


def _parse_header(source: Source) -> _Header:
    data, offset, values = source.data, 0, {}
    for _ in range(_MAX_HEADER_LINES):
        end = data.find(b"\n", offset)
        if end < 0:
            break
        words = bytes(data[offset:end]).decode("latin-1").split()
        offset = end + 1
        if not words or words[0].startswith("#"):
            continue
        key = words[0].upper()
        if key == "DATA":
            values[key] = words[1:]
            break
        if key not in _KEYS:
            raise source.error(f"the PCD header has an unknown line starting {words[0]!r}")
        values[key] = words[1:]
    if "DATA" not in values:
        raise source.error("the PCD header has no DATA line")
    missing = [key for key in ("FIELDS", "SIZE", "TYPE", "WIDTH", "HEIGHT") if key not in values]
    if missing:
        raise source.error(f"the PCD header has no {' '.join(missing)} line")
    fields = values["FIELDS"]
    sizes = _integers(source, "SIZE", values["SIZE"])
    counts = _integers(source, "COUNT", values.get("COUNT", ["1"] * len(fields)))
    kinds = values["TYPE"]
    if not len(fields) == len(sizes) == len(kinds) == len(counts):
        raise source.error("the PCD FIELDS, SIZE, TYPE and COUNT lines differ in length")
    types = []
    for kind, size in zip(kinds, sizes, strict=True):
        if (kind.upper(), size) not in _TYPES:
            raise source.error(f"the PCD header has an unsupported TYPE {kind} of SIZE {size}")
        types.append("<" + _TYPES[kind.upper(), size])
    (width,) = _integers(source, "WIDTH", values["WIDTH"][:1])
    (height,) = _integers(source, "HEIGHT", values["HEIGHT"][:1])
    points = _integers(source, "POINTS", values.get("POINTS", [str(width * height)])[:1])[0]
    if points != width * height:
        raise source.error(
            f"the PCD header declares {points} POINTS but WIDTH×HEIGHT is {width}×{height}"
        )
    mode = " ".join(values["DATA"]).lower()
    if mode not in ("ascii", "binary", "binary_compressed"):
        raise source.error(f"the PCD DATA kind {mode!r} is not ascii, binary or binary_compressed")
    return _Header(fields, types, counts, points, mode, offset)


def _xyz(source: Source, header: _Header) -> list[int]:
    missing = [axis for axis in "xyz" if axis not in header.fields]
    if missing:
        raise source.error(f"the PCD file has no {' '.join(missing)} field")
    indices = [header.fields.index(axis) for axis in "xyz"]
    if any(header.counts[i] != 1 for i in indices):
        raise source.error("the PCD x, y and z fields must have COUNT 1")
    return indices


def _read_binary(source: Source, header: _Header, xyz: list[int]) -> NDArray[np.float64]:
    row_size = sum(
        np.dtype(kind).itemsize * n for kind, n in zip(header.types, header.counts, strict=True)
    )
    available = len(source.data) - header.body
    if header.points * row_size > available:  # before numpy sees a (maybe absurd) row type
        raise source.error(
            f"the PCD header declares {header.points} points ({header.points * row_size}"
            f" bytes) but only {available} bytes follow it"
        )
    dtype = np.dtype(
        [
            (f"f{i}", kind, (count,))
            for i, (kind, count) in enumerate(zip(header.types, header.counts, strict=True))
        ]
    )
    rows = np.frombuffer(source.data, dtype=dtype, count=header.points, offset=header.body)
    points = np.empty((header.points, 3), dtype=np.float64)
    for axis, index in enumerate(xyz):
        points[:, axis] = rows[f"f{index}"][:, 0]
    return points


def _read_compressed(source: Source, header: _Header, xyz: list[int]) -> NDArray[np.float64]:
    data, offset = source.data, header.body
    if len(data) - offset < 8:
        raise source.error("the compressed PCD body is missing its size fields")
    compressed, expanded = struct.unpack_from("<II", data, offset)
    sizes = [
        np.dtype(kind).itemsize * count
        for kind, count in zip(header.types, header.counts, strict=True)
    ]
    if expanded != header.points * sum(sizes):
        raise source.error(
            f"the compressed PCD body expands to {expanded} bytes, not the {header.points}"
            f" points × {sum(sizes)} bytes its header declares"
        )
    if offset + 8 + compressed > len(data):
        raise source.error(
            f"the compressed PCD body is truncated ({len(data) - offset - 8} of {compressed} bytes)"
        )
    if header.points == 0:
        return np.empty((0, 3))
    try:
        raw = lzf.decompress(bytes(data[offset + 8 : offset + 8 + compressed]), expanded)
    except ValueError:
        raw = None
    if raw is None or len(raw) != expanded:
        raise source.error("the compressed PCD body is corrupt (LZF decompression failed)")
    points = np.empty((header.points, 3), dtype=np.float64)
    starts = np.concatenate([[0], np.cumsum(sizes)]) * header.points  # field after field
    for axis, index in enumerate(xyz):
        points[:, axis] = np.frombuffer(
            raw, dtype=header.types[index], count=header.points, offset=int(starts[index])
        )
    return points


def read_pcd(source: Source) -> RawCloud:
    """Read the x, y, z fields of a PCD file (organized clouds are flattened row by row).

    NaN points (the holes of organized clouds) are left in; the caller drops and counts
    them.

    Returns
    -------
    RawCloud
        ``points`` (WIDTH × HEIGHT, 3) float64.
    """
    header = _parse_header(source)
    xyz = _xyz(source, header)
    if header.data == "binary":
        return RawCloud(_read_binary(source, header, xyz))
    if header.data == "binary_compressed":
        return RawCloud(_read_compressed(source, header, xyz))
    columns = np.concatenate([[0], np.cumsum(header.counts)])[xyz]
    available = len(source.data) - header.body
    if header.points * 2 * (int(max(columns)) + 1) > available:
        raise source.error(
            f"the PCD header declares {header.points} points but only {available} bytes follow it"
        )
    body = bytes(source.data[header.body :])
    points = parse_table(
        source,
        body,
        columns=[int(c) for c in columns],
        rows=header.points,
        what="the PCD rows",
    )
    if len(points) < header.points:
        raise source.error(
            f"the PCD header declares {header.points} points but only {len(points)} rows follow"
        )
    return RawCloud(points)
