"""The point count a file's header declares, read before anything is decoded.

A compressed body (a PCD's LZF blocks, a LAZ file) expands far beyond its upload size,
so ``max_points`` must be checked against what the header says before the reader
allocates it (the reader then also checks the count against the bytes present).

Formats that declare a count: PLY (``element vertex N``), PCD (``POINTS``/``WIDTH``×
``HEIGHT``), LAS/LAZ (the header's point count), OFF (the vertex count) and NPY (the
array's shape). Text tables and OBJ declare none; a binary STL declares triangles, whose
decoded size is bounded by the upload's own size. Only the header bytes are read; a
header that cannot be parsed gives ``None`` and the reader reports the real problem.
"""

from __future__ import annotations

import math
import mmap
import struct
from collections.abc import Callable
from pathlib import Path

import numpy as np

from slicer_core.io.detect import detect_format

_HEAD = 1 << 16  # a header longer than this is left to the reader


def declared_points(path: str | Path) -> int | None:
    """The number of points the header of ``path`` declares, or None when it declares none."""
    with open(path, "rb") as handle:
        size = handle.seek(0, 2)
        if size == 0:
            return None
        with mmap.mmap(handle.fileno(), 0, access=mmap.ACCESS_READ) as data:
            extension = Path(path).suffix.lower().lstrip(".")
            try:
                kind = detect_format(data, extension)
            except Exception:
                return None
            parse = _PARSERS.get(kind or "")
            if parse is None:
                return None
            try:
                return parse(bytes(data[:_HEAD]))
            except (ValueError, IndexError, struct.error, SyntaxError):
                return None


def _ply(head: bytes) -> int | None:
    end = head.find(b"end_header")
    lines = (head if end < 0 else head[:end]).decode("latin-1").splitlines()
    for line in lines[1:]:
        words = line.split()
        if len(words) == 3 and words[0] == "element" and words[1] == "vertex":
            return int(words[2])
    return None


def _pcd(head: bytes) -> int | None:
    values: dict[str, list[str]] = {}
    for line in head.decode("latin-1").splitlines()[:64]:
        words = line.split()
        if not words or words[0].startswith("#"):
            continue
        key = words[0].upper()
        if key == "DATA":
            break
        values[key] = words[1:]
    if "POINTS" in values:
        return int(values["POINTS"][0])
    if "WIDTH" in values and "HEIGHT" in values:
        return int(values["WIDTH"][0]) * int(values["HEIGHT"][0])
    return None


def _las(head: bytes) -> int | None:
    if len(head) < 111 or head[:4] != b"LASF":
        return None
    major, minor = head[24], head[25]
    (count,) = struct.unpack_from("<I", head, 107)
    if (major, minor) >= (1, 4) and len(head) >= 255:
        (count_64,) = struct.unpack_from("<Q", head, 247)
        count = count_64 or count
    return int(count)


def _off(head: bytes) -> int | None:
    words: list[bytes] = []
    for line in head.split(b"\n"):
        words += line.split(b"#")[0].split()
        if len(words) >= 2:
            break
    if len(words) >= 2 and words[0].endswith(b"OFF") and words[1].isdigit():
        return int(words[1])
    return None


def _npy(head: bytes) -> int | None:
    import io

    stream = io.BytesIO(head)
    version = np.lib.format.read_magic(stream)
    if version == (1, 0):
        shape, _, dtype = np.lib.format.read_array_header_1_0(stream)
    else:
        shape, _, dtype = np.lib.format.read_array_header_2_0(stream)
    if dtype.names is not None:  # structured: one point per element
        return math.prod(shape)
    return int(shape[0]) if shape else None


_PARSERS: dict[str, Callable[[bytes], int | None]] = {
    "ply": _ply,
    "pcd": _pcd,
    "las": _las,
    "laz": _las,
    "off": _off,
    "npy": _npy,
}
