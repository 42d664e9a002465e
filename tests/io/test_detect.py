"""Format detection: magic bytes and headers first, the extension second."""

from __future__ import annotations

import struct

import pytest

from slicer_core.io.detect import FORMATS, detect_format

BINARY_STL_NAMED_SOLID = b"solid looks like ascii".ljust(80, b" ") + struct.pack("<I", 2)
BINARY_STL_NAMED_SOLID += b"\0" * 100

CASES = [
    ("ply ascii", b"ply\nformat ascii 1.0\n", "", "ply"),
    ("ply with CRLF", b"ply\r\nformat ascii 1.0\r\n", "txt", "ply"),
    ("pcd with comment", b"# .PCD v0.7 - Point Cloud Data\nVERSION 0.7\n", "", "pcd"),
    ("pcd without comment", b"VERSION .5\nFIELDS x y z\n", "", "pcd"),
    ("pcd starting at FIELDS", b"FIELDS x y z\nSIZE 4 4 4\n", "", "pcd"),
    ("las", b"LASF" + b"\0" * 300, "", "las"),
    ("laz by point format bit", b"LASF" + b"\0" * 100 + b"\x83" + b"\0" * 200, "", "laz"),
    ("npy", b"\x93NUMPY\x01\x00", "", "npy"),
    ("off", b"OFF\n8 6 0\n", "", "off"),
    ("coff after comment", b"# made by hand\nCOFF\n", "", "off"),
    ("binary stl named solid", BINARY_STL_NAMED_SOLID, "", "stl"),
    ("ascii stl", b"solid cube\n  facet normal 0 0 1\n", "", "stl"),
    ("obj", b"# obj\nmtllib a.mtl\nv 1 2 3\nf 1 2 3\n", "", "obj"),
    ("xyz", b"1 2 3\n4 5 6\n", "", "xyz"),
    ("csv by extension", b"x,y,z\n1,2,3\n", "csv", "csv"),
    ("pts count line", b"2\n1 2 3 4\n5 6 7 8\n", "pts", "pts"),
    ("table named txt", b"1;2;3\n", "txt", "txt"),
    ("table with a ply extension is still a table", b"1 2 3\n", "ply", "xyz"),
    ("garbage with a known extension", b"\x00\x01\x02garbage", "obj", "obj"),
    ("garbage without a known extension", b"\x00\x01\x02garbage", "bin", None),
    ("words", b"hello world\nthis is text\nand more\n", "", None),
]


@pytest.mark.parametrize(
    ("content", "extension", "expected"),
    [case[1:] for case in CASES],
    ids=[case[0] for case in CASES],
)
def test_detect_format(content: bytes, extension: str, expected: str | None) -> None:
    assert detect_format(content, extension) == expected


def test_every_detected_name_is_a_valid_choice() -> None:
    assert {case[3] for case in CASES} - {None} <= set(FORMATS)
