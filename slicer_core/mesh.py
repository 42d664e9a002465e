"""The Mesh value: read-only vertices and triangles plus where they came from."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from slicer_core.cloud import ReadValue


@dataclass(frozen=True)
class Mesh(ReadValue):
    """A triangle mesh read from one source (an STL, OBJ, OFF or PLY file with faces).

    Attributes
    ----------
    vertices : (n, 3) float64, read-only
        Every vertex a face uses, finite; identical vertices merged once each.
    faces : (m, 3) intp, read-only
        Triangles as vertex indices, m >= 1, none with a repeated index (polygons of
        the file are split into triangle fans).
    format : str
        The detected format (``"stl"``, ``"obj"``, ``"off"``, ``"ply"``).
    name : str
        The source's name.
    dropped : Mapping[str, int]
        Faces discarded while reading, counted by reason (``"degenerate"``: a face
        whose corners are not three distinct vertices).
    """

    vertices: NDArray[np.float64]
    faces: NDArray[np.intp]
    format: str
    name: str = "<stream>"
    dropped: Mapping[str, int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        vertices = np.asarray(self.vertices, dtype=np.float64)
        faces = np.asarray(self.faces, dtype=np.intp)
        if vertices.ndim != 2 or vertices.shape[1] != 3:
            raise ValueError(f"vertices must have shape (n, 3), got {vertices.shape}")
        if faces.ndim != 2 or faces.shape[1] != 3:
            raise ValueError(f"faces must have shape (m, 3), got {faces.shape}")
        for array in (vertices, faces):
            array.flags.writeable = False
        object.__setattr__(self, "vertices", vertices)
        object.__setattr__(self, "faces", faces)
        self._freeze_dropped()

    def _coordinates(self) -> NDArray[np.float64]:
        return self.vertices

    @cached_property
    def boundary_edges(self) -> int:
        """Number of edges not shared by exactly two faces (0: the mesh is watertight)."""
        return int(np.count_nonzero(edge_uses(self.faces) != 2))  # computed once per mesh

    @property
    def watertight(self) -> bool:
        """True when every edge is shared by exactly two faces."""
        return self.boundary_edges == 0


def edge_uses(faces: NDArray[np.intp]) -> NDArray[np.intp]:
    """How many faces ``(m, 3)`` use each distinct undirected edge, ``(e,)``."""
    return edges_of(faces)[1]


def edges_of(faces: NDArray[np.intp]) -> tuple[NDArray[np.int64], NDArray[np.intp]]:
    """The distinct undirected edges of faces ``(m, 3)``.

    Returns
    -------
    ids : (m, 3) int64
        The id of each face's edge ``(v_k, v_k+1)``; neighbouring faces share it.
    uses : (e,) intp
        How many faces use each edge (2 everywhere on a watertight mesh).
    """
    edges = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1).astype(np.int64)
    keys = edges[:, 0] * (int(faces.max(initial=0)) + 1) + edges[:, 1]
    _, ids, uses = np.unique(keys, return_inverse=True, return_counts=True)
    return ids.reshape(-1, 3).astype(np.int64), uses.astype(np.intp)
