"""PLY reader (ascii, binary little and big endian): vertex x, y, z and face index lists."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from slicer_core.io._source import RawCloud, RawMesh, Source
from slicer_core.io.faces import counted_rows, fans
from slicer_core.io.text import parse_table

# Hand-written rather than plyfile/trimesh: the vertex count is checked against the bytes
# present before anything is allocated (a header claiming 10^11 vertices fails at once),
# binary bodies are a numpy structured view over the mapped file (10M points in well under
# a second), and only the vertex element is read (faces and range grids are skipped).

_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}  # fmt: skip
_ENCODINGS = {"ascii": "", "binary_little_endian": "<", "binary_big_endian": ">"}
_MAX_HEADER = 1 << 20
_CHUNK_ROWS = 1 << 20


@dataclass
class _Property:
    name: str
    type: str  # numpy type code, e.g. "f4"
    count_type: str | None = None  # numpy type of the length prefix of a list property


@dataclass
class _Element:
    name: str
    count: int
    properties: list[_Property] = field(default_factory=list)


@dataclass
class _Header:
    encoding: str  # "" for ascii, else the numpy byte-order character
    elements: list[_Element]
    body: int  # offset of the first byte after end_header


def _type(source: Source, word: str) -> str:
    if word not in _TYPES:
        raise source.error(f"the PLY header names an unknown property type {word!r}")
    return _TYPES[word]


def _parse_header(source: Source) -> _Header:
    data = source.data
    end = data.find(b"end_header", 0, _MAX_HEADER)
    newline = data.find(b"\n", end) if end >= 0 else -1
    if newline < 0:
        raise source.error("the PLY header has no end_header line")
    lines = bytes(data[:end]).decode("latin-1").splitlines()
    encoding: str | None = None
    elements: list[_Element] = []
    for line in lines[1:]:
        words = line.split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        if words[0] == "format":
            if len(words) != 3 or words[1] not in _ENCODINGS:
                raise source.error(f"the PLY format line {line.strip()!r} is not valid")
            encoding = _ENCODINGS[words[1]]
        elif words[0] == "element":
            if len(words) != 3 or not words[2].isdigit():
                raise source.error(f"the PLY element line {line.strip()!r} is not valid")
            elements.append(_Element(words[1], int(words[2])))
        elif words[0] == "property":
            if not elements:
                raise source.error("the PLY header declares a property before any element")
            if len(words) == 5 and words[1] == "list":
                prop = _Property(words[4], _type(source, words[3]), _type(source, words[2]))
            elif len(words) == 3:
                prop = _Property(words[2], _type(source, words[1]))
            else:
                raise source.error(f"the PLY property line {line.strip()!r} is not valid")
            elements[-1].properties.append(prop)
        else:
            raise source.error(f"the PLY header line {line.strip()!r} is not valid")
    if encoding is None:
        raise source.error("the PLY header has no format line")
    return _Header(encoding, elements, newline + 1)


def _xyz_columns(source: Source, vertex: _Element) -> list[int]:
    names = [prop.name for prop in vertex.properties]
    missing = [axis for axis in "xyz" if axis not in names]
    if missing:
        raise source.error(f"the PLY vertex element has no {' '.join(missing)} property")
    return [names.index(axis) for axis in "xyz"]


def _walk_row(
    source: Source, offset: int, element: _Element, order: str
) -> tuple[int, list[tuple[int, np.dtype[np.generic], int]]]:
    """The end of the row at ``offset`` and its lists as (offset in row, length type, length)."""
    data, position, lists = source.data, offset, []
    for prop in element.properties:
        if prop.count_type is None:
            position += np.dtype(prop.type).itemsize
            continue
        length_type = np.dtype(order + prop.count_type)
        if position + length_type.itemsize > len(data):
            raise source.error(f"the PLY body ends inside the {element.name!r} element")
        length = int(np.frombuffer(data, length_type, count=1, offset=position)[0])
        lists.append((position - offset, length_type, length))
        position += length_type.itemsize + max(length, 0) * np.dtype(prop.type).itemsize
    return position, lists


def _skip_binary(source: Source, offset: int, element: _Element, order: str) -> int:
    """The offset just past ``element`` in a binary body."""
    data, remaining = source.data, len(source.data) - offset
    if all(prop.count_type is None for prop in element.properties):
        size = element.count * sum(np.dtype(prop.type).itemsize for prop in element.properties)
        if size > remaining:
            raise source.error(f"the PLY body ends inside the {element.name!r} element")
        return offset + size
    if element.count > remaining:  # every row holds at least one byte
        raise source.error(f"the PLY body ends inside the {element.name!r} element")
    if element.count == 0:
        return offset
    # fast path: every row has the lists of the first one (all triangles, say), checked
    # with one strided view per list instead of a Python loop over the rows
    end, lists = _walk_row(source, offset, element, order)
    stride = end - offset
    if stride > 0 and offset + stride * element.count <= len(data):
        uniform = all(
            bool((np.ndarray((element.count,), kind, data, offset + at, (stride,)) == length).all())
            for at, kind, length in lists
        )
        if uniform:
            return offset + stride * element.count
    for _ in range(element.count):  # rows of varying size: walk them (rare before vertex)
        offset, _lists = _walk_row(source, offset, element, order)
        if offset > len(data):
            break
    if offset > len(data):
        raise source.error(f"the PLY body ends inside the {element.name!r} element")
    return offset


def _read_binary(
    source: Source, header: _Header, index: int, columns: list[int]
) -> NDArray[np.float64]:
    count, fill = _binary_rows(source, header, index, columns)
    points = np.empty((count, 3), dtype=np.float64)
    for start in range(0, count, _CHUNK_ROWS):
        fill(start, min(start + _CHUNK_ROWS, count), points[start : start + _CHUNK_ROWS])
    return points


def _binary_rows(
    source: Source, header: _Header, index: int, columns: list[int]
) -> tuple[int, Callable[[int, int, NDArray[np.float64]], None]]:
    """The vertex count and ``fill(start, stop, out)``, which converts vertices
    ``start .. stop - 1`` into ``out`` ``(stop - start, 3)`` float64 and releases their
    mapped pages."""
    offset = header.body
    for element in header.elements[:index]:
        offset = _skip_binary(source, offset, element, header.encoding)
    vertex = header.elements[index]
    if any(prop.count_type is not None for prop in vertex.properties):
        raise source.error("the binary PLY vertex element has a list property")
    dtype = np.dtype(
        [(f"p{i}", header.encoding + prop.type) for i, prop in enumerate(vertex.properties)]
    )
    available = len(source.data) - offset
    if vertex.count * dtype.itemsize > available:
        raise source.error(
            f"the PLY header declares {vertex.count} vertices ({vertex.count * dtype.itemsize}"
            f" bytes) but only {available} bytes follow it"
        )
    if vertex.count == 0:
        return 0, lambda start, stop, out: None
    kinds = [np.dtype(header.encoding + prop.type) for prop in vertex.properties]
    starts = np.concatenate([[0], np.cumsum([kind.itemsize for kind in kinds])])
    kind, first = kinds[columns[0]], int(starts[columns[0]])
    adjacent = all(
        kinds[c] == kind and starts[c] == first + axis * kind.itemsize
        for axis, c in enumerate(columns)
    )
    rows = np.frombuffer(source.data, dtype=dtype, count=vertex.count, offset=offset)
    # x y z adjacent and of one type (the usual case): one strided (n, 3) view, copied in
    # 2-D blocks, three times faster than field by field
    xyz = (
        np.ndarray(
            (vertex.count, 3), kind, source.data, offset + first, (dtype.itemsize, kind.itemsize)
        )
        if adjacent
        else None
    )

    def fill(start: int, stop: int, out: NDArray[np.float64]) -> None:
        if xyz is not None:
            out[:] = xyz[start:stop]
        else:
            for axis, column in enumerate(columns):
                out[:, axis] = rows[f"p{column}"][start:stop]
        source.release(offset + start * dtype.itemsize, offset + stop * dtype.itemsize)

    return vertex.count, fill


def ply_chunks(source: Source) -> Iterator[NDArray[np.float64]] | None:
    """The vertices of a binary PLY file as ``(m, 3)`` float64 chunks, read lazily (the
    rows `read_ply` gives); None for an ascii file (read it whole)."""
    if not (source.data[:4] == b"ply\n" or source.data[:5] == b"ply\r\n"):
        raise source.error("the file does not start with the PLY magic line 'ply'")
    header = _parse_header(source)
    names = [element.name for element in header.elements]
    if "vertex" not in names or not header.encoding:
        return None
    index = names.index("vertex")
    columns = _xyz_columns(source, header.elements[index])
    count, fill = _binary_rows(source, header, index, columns)

    def chunks() -> Iterator[NDArray[np.float64]]:
        for start in range(0, count, _CHUNK_ROWS):
            stop = min(start + _CHUNK_ROWS, count)
            out = np.empty((stop - start, 3), dtype=np.float64)
            fill(start, stop, out)
            yield out

    return chunks()


def _read_ascii(
    source: Source, header: _Header, index: int, columns: list[int]
) -> NDArray[np.float64]:
    vertex = header.elements[index]
    lists = [i for i, prop in enumerate(vertex.properties) if prop.count_type is not None]
    if lists and min(lists) < max(columns):
        raise source.error("the ascii PLY vertex element has a list property before x y z")
    available = len(source.data) - header.body
    if vertex.count * 2 * (max(columns) + 1) > available:  # a number and a separator each
        raise source.error(
            f"the PLY header declares {vertex.count} vertices but only {available} bytes follow it"
        )
    skip = sum(element.count for element in header.elements[:index])
    body = bytes(source.data[header.body :])
    points = parse_table(
        source,
        body,
        columns=columns,
        rows=vertex.count,
        skip_rows=skip,
        comments=None,
        what="the PLY vertex rows",
    )
    if len(points) < vertex.count:
        raise source.error(
            f"the PLY header declares {vertex.count} vertices but only {len(points)} rows follow"
        )
    return points


def read_ply(source: Source) -> RawCloud:
    """Read the x, y, z properties of a PLY file's ``vertex`` element.

    Any numeric property type and byte order; other properties and elements (faces,
    range grids, ...) are skipped, also when they come before the vertices.

    Returns
    -------
    RawCloud
        ``points`` (n, 3) float64, one row per vertex as stored.
    """
    if not (source.data[:4] == b"ply\n" or source.data[:5] == b"ply\r\n"):
        raise source.error("the file does not start with the PLY magic line 'ply'")
    header = _parse_header(source)
    names = [element.name for element in header.elements]
    if "vertex" not in names:
        raise source.error("the PLY header declares no vertex element")
    index = names.index("vertex")
    columns = _xyz_columns(source, header.elements[index])
    if header.encoding:
        return RawCloud(_read_binary(source, header, index, columns))
    return RawCloud(_read_ascii(source, header, index, columns))


_INDEX_NAMES = ("vertex_indices", "vertex_index")


def ply_face_count(source: Source) -> int:
    """The number of faces a PLY header declares (0 without a face element)."""
    face = _face_element(_parse_header(source))
    return 0 if face is None else face.count


def _face_element(header: _Header) -> _Element | None:
    names = [element.name for element in header.elements]
    return header.elements[names.index("face")] if "face" in names else None


def read_ply_mesh(source: Source) -> RawMesh:
    """Read a PLY file's vertices and its ``face`` element's vertex index lists
    (polygons split into fans; other face properties skipped)."""
    vertices = read_ply(source).points
    header = _parse_header(source)
    face = _face_element(header)
    if face is None or face.count == 0:
        return RawMesh(vertices, np.empty((0, 3), dtype=np.int64))
    names = [prop.name for prop in face.properties]
    position = next((names.index(n) for n in _INDEX_NAMES if n in names), None)
    if position is None or face.properties[position].count_type is None:
        raise source.error("the PLY face element has no vertex_indices list property")
    index = header.elements.index(face)
    if header.encoding:
        return RawMesh(vertices, _binary_faces(source, header, index, position))
    skip = sum(element.count for element in header.elements[:index])
    body = bytes(source.data[header.body :]).split(b"\n")
    rows = [line for line in body[skip:] if line.strip()][: face.count]
    if len(rows) < face.count:
        raise source.error(
            f"the PLY header declares {face.count} faces but only {len(rows)} rows follow"
        )
    before = face.properties[:position]
    if any(prop.count_type is not None for prop in before):
        raise source.error("the ascii PLY face element has a list before vertex_indices")
    if before:
        rows = [b" ".join(row.split()[len(before) :]) for row in rows]
    return RawMesh(vertices, counted_rows(source, rows, "the PLY face rows"))


def _binary_faces(source: Source, header: _Header, index: int, position: int) -> NDArray[np.int64]:
    """Triangles of a binary PLY face element (strided views when every row is a triangle)."""
    offset = header.body
    for element in header.elements[:index]:
        offset = _skip_binary(source, offset, element, header.encoding)
    face, order = header.elements[index], header.encoding
    end = _skip_binary(source, offset, face, order)  # checks the element fits the file
    prop = face.properties[position]
    kind = np.dtype(order + prop.type)
    row_end, lists = _walk_row(source, offset, face, order)
    stride = row_end - offset
    at, length_type, length = lists[
        [p.count_type is not None for p in face.properties][:position].count(True)
    ]
    if stride * face.count == end - offset and length == 3:  # uniform rows: triangles only
        start = offset + at + length_type.itemsize
        rows = np.ndarray((face.count, 3), kind, source.data, start, (stride, kind.itemsize))
        counts = np.ndarray((face.count,), length_type, source.data, offset + at, (stride,))
        if bool((counts == 3).all()):
            return rows.astype(np.int64)
    polygons = []
    for _ in range(face.count):
        row_end, lists = _walk_row(source, offset, face, order)
        at, length_type, length = lists[
            [p.count_type is not None for p in face.properties][:position].count(True)
        ]
        start = offset + at + length_type.itemsize
        polygons.append(np.frombuffer(source.data, kind, count=length, offset=start).tolist())
        offset = row_end
    return fans(polygons)
