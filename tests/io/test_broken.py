"""A corpus of broken inputs: each raises PointCloudError naming the file and the problem."""

from __future__ import annotations

import io
import struct
import tracemalloc
from pathlib import Path

import laspy
import numpy as np
import pytest

from slicer_core.errors import PointCloudError
from slicer_core.io import load_point_cloud
from tests.io.writers import cloud, pcd_bytes, ply_bytes

POINTS = cloud(60, seed=11)
PLY_LE = ply_bytes(POINTS)
PLY_ASCII = ply_bytes(POINTS, encoding="ascii")
PCD_COMPRESSED = pcd_bytes(POINTS, data="binary_compressed")
HEADER_END = PLY_LE.index(b"end_header\n") + len(b"end_header\n")


def _las() -> bytes:
    las = laspy.LasData(laspy.LasHeader(point_format=3, version="1.2"))
    las.x, las.y, las.z = POINTS[:, 0], POINTS[:, 1], POINTS[:, 2]
    stream = io.BytesIO()
    las.write(stream)
    return stream.getvalue()


def _stl(triangles: int, declared: int) -> bytes:
    return b"\0" * 80 + struct.pack("<I", declared) + b"\0" * (50 * triangles)


def _npy(array: np.ndarray) -> bytes:
    stream = io.BytesIO()
    np.save(stream, array, allow_pickle=True)
    return stream.getvalue()


# (case id, file name, content, a fragment the message must hold)
BROKEN = [
    ("empty file", "c.ply", b"", "empty"),
    ("whitespace only", "c.xyz", b"  \n\t\n   \r\n", "no rows of numbers"),
    ("header only", "c.csv", b"x,y,z\n", "no rows of numbers"),
    ("two columns", "c.xyz", b"1 2\n3 4\n", "2 column"),
    ("a short row", "c.xyz", b"1 2 3\n4 5\n6 7 8\n", "cannot be read as numbers"),
    ("letters in numbers", "c.txt", b"1 2 3\n4 5x 6\n", "cannot be read as numbers"),
    ("more than five header lines", "c.xyz", b"a\nb\nc\nd\ne\nf\ng\n1 2 3\n", "not a row"),
    (
        "PLY claiming 10^11 vertices",
        "c.ply",
        PLY_LE.replace(b"element vertex 60", b"element vertex 100000000000"),
        "declares 100000000000 vertices",
    ),
    (
        "ascii PLY claiming 10^11 vertices",
        "c.ply",
        PLY_ASCII.replace(b"element vertex 60", b"element vertex 100000000000"),
        "declares 100000000000 vertices",
    ),
    ("PLY truncated binary body", "c.ply", PLY_LE[: HEADER_END + 100], "only"),
    ("ascii PLY with missing rows", "c.ply", PLY_ASCII[: PLY_ASCII.index(b"\n", 900)], "rows"),
    ("PLY bad format line", "c.ply", PLY_LE.replace(b"binary_little_endian", b"binary"), "format"),
    (
        "PLY without format line",
        "c.ply",
        PLY_LE.replace(b"format binary_little_endian 1.0\n", b""),
        "no format line",
    ),
    ("PLY without z", "c.ply", PLY_LE.replace(b"property float z", b"property float w"), "no z"),
    ("PLY without vertex element", "c.ply", b"ply\nformat ascii 1.0\nend_header\n", "no vertex"),
    ("PLY without end_header", "c.ply", PLY_LE[: PLY_LE.index(b"end_header")], "end_header"),
    ("PLY unknown type", "c.ply", PLY_LE.replace(b"float z", b"float128 z"), "unknown property"),
    (
        "PLY element count not a number",
        "c.ply",
        PLY_LE.replace(b"vertex 60", b"vertex -6"),
        "element",
    ),
    (
        "PLY faces before vertices truncated",
        "c.ply",
        ply_bytes(POINTS, before=True)[: HEADER_END + 300],
        "face",
    ),
    ("PLY with no vertices", "c.ply", ply_bytes(POINTS[:0], faces=False), "no points"),
    (
        "PCD lying POINTS",
        "c.pcd",
        pcd_bytes(POINTS, data="binary")
        .replace(b"POINTS 60", b"POINTS 100000000000")
        .replace(b"WIDTH 60", b"WIDTH 100000000000"),
        "declares 100000000000 points",
    ),
    ("PCD lying WIDTH", "c.pcd", pcd_bytes(POINTS).replace(b"WIDTH 60", b"WIDTH 6"), "WIDTH"),
    ("PCD truncated compressed body", "c.pcd", PCD_COMPRESSED[:-40], "truncated"),
    (
        "PCD corrupt compressed body",
        "c.pcd",
        PCD_COMPRESSED[: PCD_COMPRESSED.index(b"DATA") + 30] + b"\xff" * 200,
        "",
    ),
    (
        "PCD lying expanded size",
        "c.pcd",
        PCD_COMPRESSED.replace(b"POINTS 60", b"POINTS 61").replace(b"WIDTH 60", b"WIDTH 61"),
        "expands",
    ),
    ("PCD without DATA", "c.pcd", pcd_bytes(POINTS).split(b"DATA")[0], "no DATA"),
    ("PCD without x", "c.pcd", pcd_bytes(POINTS).replace(b"FIELDS x", b"FIELDS q"), "no x"),
    ("PCD ascii short", "c.pcd", pcd_bytes(POINTS, data="ascii")[:-200], "rows"),
    ("random bytes", "c.bin", np.random.default_rng(5).bytes(4096), "not recognised"),
    ("random bytes as PLY", "c.ply", np.random.default_rng(6).bytes(4096), "magic"),
    ("random bytes as XYZ", "c.xyz", b"\x93" + np.random.default_rng(7).bytes(4096), ""),
    ("unknown extension garbage", "c.foo", b"hello world\nthis is text\n", "valid choices"),
    ("STL lying triangle count", "c.stl", _stl(10, 1_000_000), "declares 1000000 triangles"),
    ("STL shorter than its header", "c.stl", b"\0" * 40, "84-byte"),
    (
        "ascii STL incomplete",
        "c.stl",
        b"solid s\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\n"
        b"vertex 1 0\nendloop\nendfacet\nendsolid\n",
        "incomplete",
    ),
    ("LAS truncated", "c.las", _las()[:-50], "only 1990 bytes of point data"),
    ("LAS header only", "c.las", _las()[:120], "fewer than its header"),
    ("LAS lying VLR count", "c.las", _las()[:100] + b"\xff\xff\xff\x7f" + _las()[104:], "VLRs"),
    ("LAS unknown point format", "c.las", _las()[:104] + b"\x1f" + _las()[105:], "cannot be read"),
    ("NPY wrong shape", "c.npy", _npy(POINTS[:, :2]), "shape"),
    ("NPY pickled objects", "c.npy", _npy(np.array([None, 1], dtype=object)), "cannot be read"),
    ("NPY strings", "c.npy", _npy(np.array([["a", "b", "c"]])), "dtype"),
    ("NPY lying shape", "c.npy", _npy(POINTS).replace(b"(60, 3)", b"(60000000000, 3)"), "declares"),
    (
        "NPY mangled header",
        "c.npy",
        _npy(POINTS).replace(b"'shape'", b"'sh\nape"),
        "cannot be read",
    ),
    ("NPY truncated", "c.npy", _npy(POINTS)[:-17], "bytes follow"),
    ("OBJ with no v lines", "c.obj", b"# nothing\nvn 0 0 1\nf 1 2 3\n", "no vertex"),
    ("OBJ with a short v line", "c.obj", b"v 1 2 3\nv 4 5\nv 6 7 8\n", "fewer than 3"),
    ("OBJ with letters", "c.obj", b"v 1 2 3\nv 4 five 6\n", "cannot be read"),
    ("OFF lying vertex count", "c.off", b"OFF\n1000000 0 0\n1 2 3\n", "declares 1000000"),
    ("OFF without counts", "c.off", b"OFF\n", "counts"),
    ("all-NaN file", "c.xyz", b"nan nan nan\nnan 1 2\n", "no points"),
    ("all-inf PLY", "c.ply", ply_bytes(np.full((5, 3), np.inf), encoding="ascii"), "no points"),
]


@pytest.mark.parametrize(
    ("name", "content", "fragment"),
    [case[1:] for case in BROKEN],
    ids=[case[0] for case in BROKEN],
)
def test_broken_input_raises_point_cloud_error_naming_the_file(
    tmp_path: Path, name: str, content: bytes, fragment: str
) -> None:
    path = tmp_path / name
    path.write_bytes(content)
    with pytest.raises(PointCloudError) as caught:
        load_point_cloud(path)
    message = str(caught.value)
    assert message.startswith(f"{path}: ")
    assert fragment in message
    assert "\n" not in message and message.endswith(".")


def test_corpus_covers_at_least_fifteen_kinds() -> None:
    assert len({case[0] for case in BROKEN}) == len(BROKEN) >= 15


def test_broken_stream_is_named_stream() -> None:
    with pytest.raises(PointCloudError, match=r"^<stream>: .*declares"):
        load_point_cloud(io.BytesIO(PLY_LE.replace(b"vertex 60", b"vertex 99999999")))


def test_ply_claiming_10_to_the_11_vertices_fails_without_allocating(tmp_path: Path) -> None:
    path = tmp_path / "liar.ply"
    path.write_bytes(PLY_LE.replace(b"element vertex 60", b"element vertex 100000000000"))
    tracemalloc.start()
    try:
        with pytest.raises(PointCloudError):
            load_point_cloud(path)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 1_000_000


def test_missing_file_is_an_os_error(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError):
        load_point_cloud(tmp_path / "absent.ply")


def test_text_mode_stream_is_a_type_error(tmp_path: Path) -> None:
    with pytest.raises(TypeError, match="binary mode"):
        load_point_cloud(io.StringIO("1 2 3\n"))  # type: ignore[arg-type]
