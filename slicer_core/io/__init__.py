"""Input: `load_point_cloud` reads every format into a `PointCloud`, `load_input` a mesh too."""

from __future__ import annotations

import importlib
import os
from collections.abc import Callable
from typing import BinaryIO, cast

import numpy as np
from numpy.typing import NDArray

from slicer_core.cloud import PointCloud
from slicer_core.errors import PointCloudError
from slicer_core.io._source import RawCloud, RawMesh, Source, open_source
from slicer_core.io.detect import FORMATS, MESH_FORMATS, TEXT_FORMATS, detect_format
from slicer_core.mesh import Mesh

__all__ = ["FORMATS", "MESH_FORMATS", "input_kind", "load_input", "load_point_cloud"]

# The reader of each format as (module of slicer_core.io, function): a module is imported
# when a file of its format is first read, so that reading a PLY file never pays for
# laspy or the other formats' parsers.
_READERS: dict[str, tuple[str, str]] = {name: ("text", "read_text") for name in TEXT_FORMATS}
_READERS |= {
    "ply": ("ply", "read_ply"),
    "pcd": ("pcd", "read_pcd"),
    "las": ("las", "read_las"),
    "laz": ("las", "read_las"),
    "obj": ("mesh", "read_obj"),
    "off": ("mesh", "read_off"),
    "stl": ("mesh", "read_stl"),
    "npy": ("numpy_file", "read_npy"),
}
# Per mesh format: (module, function telling whether the file holds faces, mesh reader).
_MESH_READERS: dict[str, tuple[str, str, str]] = {
    "ply": ("ply", "ply_face_count", "read_ply_mesh"),
    "obj": ("mesh", "obj_has_faces", "read_obj_mesh"),
    "off": ("mesh", "off_face_count", "read_off_mesh"),
    "stl": ("mesh", "", "read_stl_mesh"),
}
_CHUNK_ROWS = 1 << 20


def reader_modules() -> list[str]:
    """Every format's reader module (what a process that may read any format imports
    ahead, e.g. the service's preloaded job processes)."""
    return sorted({f"{__name__}.{module}" for module, _ in _READERS.values()})


def _reader(format: str) -> Callable[[Source], RawCloud]:
    """The function that reads ``format`` (one of `FORMATS`), its module imported now."""
    module, function = _READERS[format]
    reader = getattr(importlib.import_module(f"{__name__}.{module}"), function)
    return cast(Callable[[Source], RawCloud], reader)


def _finite_rows(points: NDArray[np.float64]) -> tuple[NDArray[np.bool_] | None, int, int]:
    """Mask of fully finite rows (None when all are), and the rows with a NaN / an inf only."""
    keep: NDArray[np.bool_] | None = None  # allocated at the first non-finite chunk
    for start in range(0, len(points), _CHUNK_ROWS):  # bounded temporaries for big clouds
        finite = np.isfinite(points[start : start + _CHUNK_ROWS])
        if finite.all():  # a flat reduction: ten times faster than .all(axis=1)
            continue
        if keep is None:
            keep = np.ones(len(points), dtype=np.bool_)
        keep[start : start + _CHUNK_ROWS] = finite[:, 0] & finite[:, 1] & finite[:, 2]
    if keep is None:
        return None, 0, 0
    nan = int(np.isnan(points[~keep]).any(axis=1).sum())
    return keep, nan, int((~keep).sum()) - nan


def _choose_format(source: Source, format: str | None) -> str:
    if format is not None:
        chosen = format.lower().lstrip(".")
        if chosen not in FORMATS:
            raise PointCloudError(
                f"{source.name}: unknown format {format!r}; valid choices are {', '.join(FORMATS)}."
            )
        return chosen
    detected = detect_format(source.data, source.extension)
    if detected is None:
        raise PointCloudError(
            f"{source.name}: the format is not recognised from the content or the extension;"
            f" valid choices are {', '.join(FORMATS)}."
        )
    return detected


def load_input(
    source: str | os.PathLike[str] | BinaryIO,
    *,
    format: str | None = None,
    as_points: bool = False,
) -> PointCloud | Mesh:
    """Read a mesh (a file with faces) as a `Mesh`, anything else as a `PointCloud`.

    Parameters
    ----------
    source, format
        As for `load_point_cloud`.
    as_points : bool
        Read a mesh file's vertices as a cloud (exactly what `load_point_cloud` gives).

    Returns
    -------
    Mesh or PointCloud
        A `Mesh` for an STL file, and for an OBJ, OFF or PLY file that holds faces.

    Raises
    ------
    PointCloudError
        As `load_point_cloud`; for a mesh also a face index outside the vertex list,
        a face on a NaN or infinite vertex, or no face with three distinct vertices.
    OSError
        When the path cannot be opened.
    """
    with open_source(source) as opened, np.errstate(all="ignore"):
        chosen = _choose_format(opened, format)
        if not as_points and chosen in MESH_FORMATS and _has_faces(opened, chosen):
            from slicer_core.io.faces import finished_mesh

            return finished_mesh(opened, _mesh_reader(chosen)(opened), chosen)
        return _cloud(opened, chosen)


def input_kind(
    source: str | os.PathLike[str] | BinaryIO,
    *,
    format: str | None = None,
    as_points: bool = False,
) -> str:
    """``"mesh"`` when `load_input` would read a Mesh, else ``"points"`` (headers only).

    Raises as `load_input` does when the format is not recognised.
    """
    with open_source(source) as opened:
        chosen = _choose_format(opened, format)
        mesh = not as_points and chosen in MESH_FORMATS and _has_faces(opened, chosen)
    return "mesh" if mesh else "points"


def _has_faces(source: Source, format: str) -> bool:
    module, probe, _ = _MESH_READERS[format]
    if not probe:
        return True
    return bool(getattr(importlib.import_module(f"{__name__}.{module}"), probe)(source))


def _mesh_reader(format: str) -> Callable[[Source], RawMesh]:
    module, _, function = _MESH_READERS[format]
    reader = getattr(importlib.import_module(f"{__name__}.{module}"), function)
    return cast(Callable[[Source], RawMesh], reader)


def load_point_cloud(
    source: str | os.PathLike[str] | BinaryIO, *, format: str | None = None
) -> PointCloud:
    """Read a point cloud from a file or a binary stream.

    Parameters
    ----------
    source : str, os.PathLike or binary file object
        A path (memory-mapped while it is read) or a stream (read from its position).
    format : str, optional
        Force one of `FORMATS`; by default the format is detected from the content
        (magic bytes, header) and then from the file extension.

    Returns
    -------
    PointCloud
        ``points`` (n, 3) float64, n >= 1, every row finite; rows with a NaN are
        counted in ``dropped["nan"]``, rows with an infinity in ``dropped["inf"]``, a
        cut last line in ``dropped["truncated"]``.

    Raises
    ------
    PointCloudError
        When the content is not a readable cloud of the format or holds no finite point;
        the message names the source and the problem in one sentence.
    OSError
        When the path cannot be opened.
    """
    # errstate: converting arbitrary bytes (signalling NaNs, huge scaled integers) may
    # raise floating-point flags; such rows are dropped and counted, never warned about
    with open_source(source) as opened, np.errstate(all="ignore"):
        return _cloud(opened, _choose_format(opened, format))


def _cloud(opened: Source, chosen: str) -> PointCloud:
    """The cloud of an opened source of a known format (see `load_point_cloud`)."""
    raw = _reader(chosen)(opened)
    name = opened.name
    keep, nan, inf = _finite_rows(raw.points)
    points, dropped = raw.points, dict(raw.dropped)
    if keep is not None:
        points = points[keep]
        dropped.update({reason: n for reason, n in (("nan", nan), ("inf", inf)) if n})
    if len(points) == 0:
        detail = f" ({nan + inf} rows with NaN or infinite coordinates)" if nan or inf else ""
        raise PointCloudError(f"{name}: the {chosen.upper()} file holds no points{detail}.")
    return PointCloud(points, format=chosen, name=name, dropped=dropped)
