"""Hypothesis fuzzing: random and mutated input to the text and PLY readers.

Whatever the bytes, reading either returns a valid cloud or raises PointCloudError.
"""

from __future__ import annotations

import io

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from slicer_core.errors import PointCloudError
from slicer_core.io import load_point_cloud
from tests.io.writers import cloud, pcd_bytes, ply_bytes

POINTS = cloud(12, seed=3)
VALID = {
    "ply-ascii": ply_bytes(POINTS, encoding="ascii"),
    "ply-le": ply_bytes(POINTS),
    "ply-be": ply_bytes(POINTS, encoding="binary_big_endian", dtype="f8", before=True),
    "xyz": b"x y z i\n" + b"".join(b"%r %r %r 1\n" % tuple(row) for row in POINTS.tolist()),
    "csv": b"".join(b"%r,%r;%r\n" % tuple(row) for row in POINTS.tolist()),
    "pcd": pcd_bytes(POINTS, data="binary_compressed"),
}
FUZZ = settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _read(content: bytes, format: str | None = None) -> None:
    """Read, accepting a cloud or a PointCloudError and nothing else."""
    try:
        result = load_point_cloud(io.BytesIO(content), format=format)
    except PointCloudError as error:
        assert str(error).startswith("<stream>: ")
        return
    assert result.points.ndim == 2 and result.points.shape[1] == 3 and len(result.points) > 0
    assert np.isfinite(result.points).all()


@st.composite
def mutated(draw: st.DrawFn, names: list[str]) -> bytes:
    """A valid file with a few bytes replaced, inserted or deleted, and maybe cut short."""
    content = bytearray(VALID[draw(st.sampled_from(names))])
    for _ in range(draw(st.integers(0, 4))):
        position = draw(st.integers(0, len(content) - 1))
        kind = draw(st.sampled_from(["replace", "insert", "delete"]))
        byte = draw(st.sampled_from([0, 10, 32, 44, 45, 46, 48, 57, 101, 110, 255]))
        if kind == "replace":
            content[position] = byte
        elif kind == "insert":
            content.insert(position, byte)
        else:
            del content[position]
    if draw(st.booleans()):
        content = content[: draw(st.integers(1, len(content)))]
    return bytes(content)


@FUZZ
@given(st.binary(min_size=1, max_size=600))
def test_random_bytes_through_detection(content: bytes) -> None:
    _read(content)


@FUZZ
@given(st.binary(min_size=1, max_size=600))
def test_random_bytes_as_text(content: bytes) -> None:
    _read(content, "xyz")


@FUZZ
@given(st.text(alphabet="0123456789.-+eE naif,;\t\r\n#x", min_size=1, max_size=300))
def test_number_like_text(text: str) -> None:
    _read(text.encode(), "csv")


@FUZZ
@given(st.binary(min_size=1, max_size=400))
def test_random_bytes_after_a_ply_magic_line(content: bytes) -> None:
    _read(b"ply\n" + content, "ply")


@FUZZ
@given(mutated(["ply-ascii", "ply-le", "ply-be"]))
def test_mutated_ply(content: bytes) -> None:
    _read(content, "ply")


@FUZZ
@given(mutated(["xyz", "csv"]))
def test_mutated_text(content: bytes) -> None:
    _read(content, "xyz")


@FUZZ
@given(mutated(list(VALID)))
def test_mutated_files_through_detection(content: bytes) -> None:
    _read(content)
