"""Writers of synthetic clouds in every supported format, for the io tests."""

from __future__ import annotations

import struct
from pathlib import Path

import lzf
import numpy as np
from numpy.typing import NDArray

_PLY_TYPES = {
    "f4": "float",
    "f8": "double",
    "i4": "int",
    "i2": "short",
    "u1": "uchar",
    "u4": "uint",
}


def cloud(n: int = 200, *, seed: int = 0) -> NDArray[np.float64]:
    """``(n, 3)`` float64 points from a seeded generator, spread over a few units."""
    return np.random.default_rng(seed).normal(scale=3.0, size=(n, 3))


def ply_bytes(
    points: NDArray[np.float64],
    *,
    encoding: str = "binary_little_endian",
    dtype: str = "f4",
    extra: bool = True,
    faces: bool = True,
    before: bool = False,
) -> bytes:
    """A PLY file of ``points`` stored as ``dtype``, with extra vertex properties
    (``nx`` before x, a uchar ``red`` after z) and a face element (after the vertices,
    or before them when ``before``)."""
    n = len(points)
    order = {"binary_little_endian": "<", "binary_big_endian": ">"}.get(encoding, "<")
    fields = (
        ([("nx", order + "f4")] if extra else [])
        + [(axis, order + dtype) for axis in "xyz"]
        + ([("red", "u1")] if extra else [])
    )
    rows = np.zeros(n, dtype=fields)
    for i, axis in enumerate("xyz"):
        rows[axis] = points[:, i]
    if extra:
        rows["nx"] = 0.5
        rows["red"] = np.arange(n) % 256
    tri = np.stack([np.arange(n - 2), np.arange(1, n - 1), np.arange(2, n)], axis=1)
    header = ["ply", f"format {encoding} 1.0", "comment synthetic"]
    vertex_lines = [f"element vertex {n}"] + [
        f"property {_PLY_TYPES[t.lstrip('<>')]} {name}" for name, t in fields
    ]
    face_lines = [f"element face {len(tri)}", "property list uchar int vertex_indices"]
    if faces and before:
        header += face_lines + vertex_lines
    else:
        header += vertex_lines + (face_lines if faces else [])
    head = ("\n".join([*header, "end_header"]) + "\n").encode()
    if encoding == "ascii":
        body_v = "".join(" ".join(repr(v.item()) for v in row) + "\n" for row in rows).encode()
        body_f = "".join(f"3 {a} {b} {c}\n" for a, b, c in tri).encode()
    else:
        body_v = rows.tobytes()
        face_dtype = np.dtype([("k", "u1"), ("i", order + "i4", (3,))])
        face_rows = np.zeros(len(tri), dtype=face_dtype)
        face_rows["k"], face_rows["i"] = 3, tri
        body_f = face_rows.tobytes()
    if not faces:
        return head + body_v
    return head + (body_f + body_v if before else body_v + body_f)


def pcd_bytes(
    points: NDArray[np.float64], *, data: str = "binary", width: int | None = None
) -> bytes:
    """A PCD v0.7 file with float32 x y z and a uint32 rgb field; ``width`` makes it
    organized (``HEIGHT = n / width``)."""
    n = len(points)
    width = width or n
    header = (
        "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z rgb\n"
        "SIZE 4 4 4 4\nTYPE F F F U\nCOUNT 1 1 1 1\n"
        f"WIDTH {width}\nHEIGHT {n // width}\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {data}\n"
    ).encode()
    xyz = points.astype("<f4")
    rgb = (np.arange(n) * 7919 % 2**24).astype("<u4")
    if data == "ascii":
        body = "".join(
            f"{x!r} {y!r} {z!r} {c}\n"
            for (x, y, z), c in zip(xyz.tolist(), rgb.tolist(), strict=True)
        ).encode()
        return header + body
    if data == "binary":
        rows = np.zeros(n, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("rgb", "<u4")])
        rows["x"], rows["y"], rows["z"], rows["rgb"] = xyz[:, 0], xyz[:, 1], xyz[:, 2], rgb
        return header + rows.tobytes()
    raw = b"".join([np.ascontiguousarray(xyz[:, i]).tobytes() for i in range(3)] + [rgb.tobytes()])
    packed = lzf.compress(raw, len(raw) + len(raw) // 16 + 64)  # None if it does not fit
    return header + struct.pack("<II", len(packed), len(raw)) + packed


def write(path: Path, content: bytes) -> Path:
    """Write ``content`` to ``path`` and return the path."""
    path.write_bytes(content)
    return path
