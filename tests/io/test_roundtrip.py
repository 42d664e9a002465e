"""Synthetic clouds written in every format and encoding read back to the same array."""

from __future__ import annotations

import io
import struct
from pathlib import Path

import laspy
import numpy as np
import pytest
import trimesh
from pypcd4 import Encoding
from pypcd4 import PointCloud as PcdCloud

from slicer_core.errors import PointCloudError
from slicer_core.io import FORMATS, load_point_cloud
from tests.io.writers import cloud, pcd_bytes, ply_bytes, write

POINTS = cloud(300, seed=7)
AS_FLOAT32 = POINTS.astype(np.float32).astype(np.float64)


@pytest.mark.parametrize("encoding", ["ascii", "binary_little_endian", "binary_big_endian"])
@pytest.mark.parametrize("dtype", ["f4", "f8", "i4", "i2"])
def test_ply_encodings_and_types_round_trip(tmp_path: Path, encoding: str, dtype: str) -> None:
    expected = {"f4": AS_FLOAT32, "f8": POINTS}.get(dtype, np.round(POINTS * 100))
    path = write(tmp_path / "c.ply", ply_bytes(expected, encoding=encoding, dtype=dtype))
    result = load_point_cloud(path)
    assert result.format == "ply"
    np.testing.assert_array_equal(result.points, expected)


@pytest.mark.parametrize("encoding", ["ascii", "binary_little_endian", "binary_big_endian"])
def test_ply_faces_before_vertices_are_skipped(tmp_path: Path, encoding: str) -> None:
    path = write(tmp_path / "c.ply", ply_bytes(AS_FLOAT32, encoding=encoding, before=True))
    np.testing.assert_array_equal(load_point_cloud(path).points, AS_FLOAT32)


def test_ply_unsigned_char_coordinates_without_extras(tmp_path: Path) -> None:
    grid = np.random.default_rng(1).integers(0, 256, size=(50, 3)).astype(np.float64)
    path = write(tmp_path / "c.ply", ply_bytes(grid, dtype="u1", extra=False, faces=False))
    np.testing.assert_array_equal(load_point_cloud(path).points, grid)


@pytest.mark.parametrize("data", ["ascii", "binary", "binary_compressed"])
def test_pcd_encodings_round_trip(tmp_path: Path, data: str) -> None:
    path = write(tmp_path / "c.pcd", pcd_bytes(POINTS, data=data))
    result = load_point_cloud(path)
    assert result.format == "pcd"
    np.testing.assert_array_equal(result.points, AS_FLOAT32)


@pytest.mark.parametrize("data", ["ascii", "binary", "binary_compressed"])
def test_pcd_organized_with_nan_points_drops_and_counts_them(tmp_path: Path, data: str) -> None:
    points = POINTS.copy()  # 300 = 20 x 15
    holes = np.random.default_rng(3).choice(len(points), size=40, replace=False)
    points[holes] = np.nan
    path = write(tmp_path / "c.pcd", pcd_bytes(points, data=data, width=20))
    result = load_point_cloud(path)
    assert result.dropped == {"nan": 40}
    np.testing.assert_array_equal(result.points, np.delete(AS_FLOAT32, holes, axis=0))


@pytest.mark.parametrize("encoding", [Encoding.ASCII, Encoding.BINARY, Encoding.BINARY_COMPRESSED])
def test_pcd_written_by_pypcd4_reads(tmp_path: Path, encoding: Encoding) -> None:
    path = tmp_path / "c.pcd"
    PcdCloud.from_xyz_points(POINTS.astype(np.float32)).save(path, encoding=encoding)
    # pypcd4 writes ascii with 10 decimals, so that one is not bit-exact
    np.testing.assert_allclose(load_point_cloud(path).points, AS_FLOAT32, rtol=0, atol=1e-9)


def _table(points: np.ndarray, separator: str, *, extra: bool = True) -> str:
    rows = (
        separator.join([*(repr(v) for v in row), *(["7", "0.25"] if extra else [])])
        for row in points.tolist()
    )
    return "\n".join(rows) + "\n"


@pytest.mark.parametrize("separator", [" ", "  ", "\t", ",", ";", ", "])
@pytest.mark.parametrize("header", ["", "x y z intensity value\n", "# scan\n"])
def test_xyz_separators_and_headers_round_trip(tmp_path: Path, separator: str, header: str) -> None:
    path = write(tmp_path / "c.xyz", (header + _table(POINTS, separator)).encode())
    result = load_point_cloud(path)
    assert (result.format, result.dropped_total) == ("xyz", 0)
    np.testing.assert_array_equal(result.points, POINTS)


def test_csv_with_quoted_header_and_crlf(tmp_path: Path) -> None:
    text = '"x","y","z"\r\n' + _table(POINTS, ",", extra=False).replace("\n", "\r\n")
    result = load_point_cloud(write(tmp_path / "c.csv", text.encode()))
    assert result.format == "csv"
    np.testing.assert_array_equal(result.points, POINTS)


def test_pts_with_count_line(tmp_path: Path) -> None:
    text = f"{len(POINTS)}\n" + _table(POINTS, " ")
    result = load_point_cloud(write(tmp_path / "c.pts", text.encode()))
    assert (result.format, len(result.points)) == ("pts", len(POINTS))
    np.testing.assert_array_equal(result.points, POINTS)


def test_txt_without_trailing_newline_keeps_the_complete_last_row(tmp_path: Path) -> None:
    path = write(tmp_path / "c.txt", _table(POINTS, " ").rstrip("\n").encode())
    result = load_point_cloud(path)
    assert (result.format, result.dropped_total) == ("txt", 0)
    np.testing.assert_array_equal(result.points, POINTS)


def test_xyz_truncated_last_line_is_dropped_and_counted(tmp_path: Path) -> None:
    path = write(tmp_path / "c.xyz", (_table(POINTS, " ", extra=False) + "1.5 -0.19").encode())
    result = load_point_cloud(path)
    assert result.dropped == {"truncated": 1}
    np.testing.assert_array_equal(result.points, POINTS)


def test_xyz_nan_and_inf_rows_are_dropped_by_reason(tmp_path: Path) -> None:
    text = "1 2 3\nnan 0 0\n4 inf 6\n7 8 9\n0 -inf NaN\n"
    result = load_point_cloud(write(tmp_path / "c.xyz", text.encode()))
    assert dict(result.dropped) == {"nan": 2, "inf": 1}
    np.testing.assert_array_equal(result.points, [[1, 2, 3], [7, 8, 9]])


@pytest.mark.parametrize("suffix", ["las", "laz"])
def test_las_and_laz_apply_scale_and_offset(tmp_path: Path, suffix: str) -> None:
    header = laspy.LasHeader(point_format=3, version="1.2")
    header.scales = np.array([0.001, 0.001, 0.01])
    header.offsets = np.array([635000.0, 848000.0, 400.0])
    las = laspy.LasData(header)
    expected = POINTS * [100, 100, 10] + header.offsets
    las.x, las.y, las.z = expected[:, 0], expected[:, 1], expected[:, 2]
    path = tmp_path / f"c.{suffix}"
    las.write(str(path))
    result = load_point_cloud(path)
    assert result.format == suffix
    np.testing.assert_allclose(result.points, expected, rtol=0, atol=0.006)


def test_obj_vertex_lines(tmp_path: Path) -> None:
    lines = ["# synthetic", "o thing"] + [f"v {x!r} {y!r} {z!r}" for x, y, z in POINTS.tolist()]
    lines += ["vn 0 0 1", "vt 0.5 0.5", "f 1 2 3", "f 2 3 4"]
    result = load_point_cloud(write(tmp_path / "c.obj", ("\n".join(lines) + "\n").encode()))
    assert result.format == "obj"
    np.testing.assert_array_equal(result.points, POINTS)


def test_off_vertex_block_with_comments_and_colours(tmp_path: Path) -> None:
    body = "".join(f"{x!r} {y!r} {z!r} 255 0 0\n" for x, y, z in POINTS.tolist())
    text = f"COFF\n# comment\n{len(POINTS)} 2 0\n" + body + "3 0 1 2\n3 1 2 3\n"
    result = load_point_cloud(write(tmp_path / "c.off", text.encode()))
    assert result.format == "off"
    np.testing.assert_array_equal(result.points, POINTS)


@pytest.mark.parametrize("file_type", ["stl", "stl_ascii"])
def test_stl_corners_are_merged_in_first_appearance_order(tmp_path: Path, file_type: str) -> None:
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=2.0)
    path = tmp_path / "c.stl"
    exported = mesh.export(file_type=file_type)
    path.write_bytes(exported.encode() if isinstance(exported, str) else exported)
    result = load_point_cloud(path)
    corners = mesh.vertices[mesh.faces].reshape(-1, 3).astype(np.float32).astype(np.float64)
    _, first = np.unique(corners, axis=0, return_index=True)
    assert (result.format, len(result.points)) == ("stl", len(mesh.vertices))
    np.testing.assert_allclose(result.points, corners[np.sort(first)], rtol=0, atol=1e-6)


def test_npy_plain_and_structured(tmp_path: Path) -> None:
    np.save(tmp_path / "plain.npy", POINTS.astype(np.float32))
    structured = np.zeros(
        len(POINTS), dtype=[("x", "<f8"), ("y", "<f8"), ("z", ">f8"), ("i", "u2")]
    )
    for i, axis in enumerate("xyz"):
        structured[axis] = POINTS[:, i]
    np.save(tmp_path / "structured.npy", structured)
    np.testing.assert_array_equal(load_point_cloud(tmp_path / "plain.npy").points, AS_FLOAT32)
    np.testing.assert_array_equal(load_point_cloud(tmp_path / "structured.npy").points, POINTS)


def test_binary_stream_source_names_itself_and_reads(tmp_path: Path) -> None:
    stream = io.BytesIO(ply_bytes(AS_FLOAT32))
    result = load_point_cloud(stream)
    assert result.name == "<stream>"
    np.testing.assert_array_equal(result.points, AS_FLOAT32)
    with (tmp_path / "c.bin").open("wb") as handle:
        handle.write(pcd_bytes(POINTS))
    with (tmp_path / "c.bin").open("rb") as handle:
        assert load_point_cloud(handle).name.endswith("c.bin")


def test_content_wins_over_a_wrong_extension(tmp_path: Path) -> None:
    path = write(tmp_path / "mislabelled.xyz", ply_bytes(AS_FLOAT32))
    assert load_point_cloud(path).format == "ply"


def test_forced_format_reads_a_file_without_extension(tmp_path: Path) -> None:
    path = write(tmp_path / "cloud", _table(POINTS, ";").encode())
    assert load_point_cloud(path, format="csv").format == "csv"
    with pytest.raises(PointCloudError, match="valid choices are ply, pcd"):
        load_point_cloud(path, format="vrml")


def test_points_are_read_only_float64(tmp_path: Path) -> None:
    points = load_point_cloud(write(tmp_path / "c.ply", ply_bytes(AS_FLOAT32))).points
    assert points.dtype == np.float64 and points.flags.c_contiguous and not points.flags.writeable
    assert set(FORMATS) >= {"ply", "pcd", "xyz", "csv", "pts", "las", "laz", "obj", "off", "stl"}


@pytest.mark.parametrize("order", ["<", ">"])
def test_ply_with_interleaved_mixed_type_coordinates(tmp_path: Path, order: str) -> None:
    kinds = [
        ("z", "i2", "short"),
        ("w", "f4", "float"),
        ("x", "f8", "double"),
        ("y", "u1", "uchar"),
    ]
    rows = np.zeros(40, dtype=[(name, order + kind) for name, kind, _ in kinds])
    expected = np.random.default_rng(4).integers(0, 200, size=(40, 3)).astype(np.float64)
    for axis, name in enumerate("xyz"):
        rows[name] = expected[:, axis]
    encoding = {"<": "binary_little_endian", ">": "binary_big_endian"}[order]
    header = f"ply\nformat {encoding} 1.0\nelement vertex 40\n" + "".join(
        f"property {word} {name}\n" for name, _, word in kinds
    )
    path = write(tmp_path / "mixed.ply", (header + "end_header\n").encode() + rows.tobytes())
    np.testing.assert_array_equal(load_point_cloud(path).points, expected)


def test_obj_cut_inside_its_last_vertex_line_drops_it(tmp_path: Path) -> None:
    path = write(tmp_path / "cut.obj", b"v 1 2 3\nvn 0 0 1\nv 4 5 6\nv 7 8")
    result = load_point_cloud(path)
    assert result.dropped == {"truncated": 1}
    np.testing.assert_array_equal(result.points, [[1, 2, 3], [4, 5, 6]])


@pytest.mark.parametrize("order", ["<", ">"])
def test_ply_with_mixed_polygons_before_the_vertices(tmp_path: Path, order: str) -> None:
    faces = [[0, 1, 2], [0, 1, 2, 3], [3, 2, 1], [0, 1, 2, 3, 4]]
    encoding = {"<": "binary_little_endian", ">": "binary_big_endian"}[order]
    header = (
        f"ply\nformat {encoding} 1.0\nelement face {len(faces)}\nproperty uchar n\n"
        "property list uchar int vertex_indices\nproperty short tag\n"
        f"element vertex {len(AS_FLOAT32)}\n"
        "property float x\nproperty float y\nproperty float z\nend_header\n"
    )
    # the list comes first in the row, the scalar after: write rows in that order
    body = b"".join(
        struct.pack(f"{order}B", 9)
        + struct.pack(f"{order}B{len(face)}i", len(face), *face)
        + struct.pack(f"{order}h", 7)
        for face in faces
    )
    vertices = AS_FLOAT32.astype(order + "f4").tobytes()
    path = write(tmp_path / "polygons.ply", header.encode() + body + vertices)
    np.testing.assert_array_equal(load_point_cloud(path).points, AS_FLOAT32)


def test_semicolon_table_with_decimal_commas(tmp_path: Path) -> None:
    path = write(tmp_path / "excel.csv", b"x;y;z\n1,5;-2,25;3\n0,125;4;-1e-3\n")
    np.testing.assert_array_equal(
        load_point_cloud(path).points, [[1.5, -2.25, 3], [0.125, 4, -1e-3]]
    )
