"""Nest a layer's rings: a ring inside an odd number of others is a hole."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import shapely
from numpy.typing import NDArray

from slicer_core import _ring_kernel


def signed_area(ring: NDArray[np.float64]) -> float:
    """Shoelace area of an implicitly closed ring, ``(L, 2)``: positive when counter-clockwise."""
    return float(_ring_kernel.ring_area(np.ascontiguousarray(ring, dtype=np.float64)))


def points_in_ring(points: NDArray[np.float64], ring: NDArray[np.float64]) -> NDArray[np.bool_]:
    """True where a point ``(n, 2)`` lies inside the implicitly closed ring ``(L, 2)``.

    Points on the ring may come out either way.
    """
    inside: NDArray[np.bool_] = _ring_kernel.points_inside(
        np.ascontiguousarray(points, dtype=np.float64), np.ascontiguousarray(ring, dtype=np.float64)
    )
    return inside


def ring_perimeter(ring: NDArray[np.float64]) -> float:
    """Length of an implicitly closed ring ``(L, 2)``, the closing edge included."""
    starts, ends = ring_edges(ring)
    return float(np.hypot(*(ends - starts).T).sum())


def ring_edges(ring: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Starts and ends ``(L, 2)`` of an implicitly closed ring's edges, the closing one last."""
    return ring, np.concatenate((ring[1:], ring[:1]))


def nest_rings(
    rings: Sequence[NDArray[np.float64]],
) -> tuple[list[NDArray[np.float64]], list[bool]]:
    """Orient closed rings by nesting depth.

    Parameters
    ----------
    rings : sequence of (L_i, 2) float64
        Simple, pairwise non-crossing closed rings, any orientation.

    Returns
    -------
    oriented : list of (L_i, 2) float64
        The rings, outer ones (even depth) counter-clockwise, holes (odd depth)
        clockwise.
    holes : list of bool
        True for the rings inside an odd number of other rings.
    """
    if not rings:
        return [], []
    polygons = [shapely.Polygon(r) for r in rings]
    areas = np.array([abs(signed_area(r)) for r in rings])
    depth = np.zeros(len(rings), dtype=np.int64)
    tree = shapely.STRtree(polygons)
    probes = [shapely.Point(r[0]) for r in rings]
    # containers[j] contains the first vertex of ring i; only larger rings can contain.
    inner, outer = tree.query(probes, predicate="within")
    for i, j in zip(inner, outer, strict=True):
        if i != j and areas[j] > areas[i]:
            depth[i] += 1
    holes = [bool(d % 2) for d in depth]
    oriented = []
    for ring, hole in zip(rings, holes, strict=True):
        ccw = signed_area(ring) > 0
        oriented.append(ring[::-1].copy() if ccw == hole else ring)
    return oriented, holes
