"""Nest and validate a layer's rings: holes by the even-odd rule, a valid polygon set."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import shapely
from numpy.typing import NDArray

from slicer_core import _ring_kernel


def _kernel_array(values: NDArray[np.float64]) -> NDArray[np.float64]:
    """``values`` as a writeable C-contiguous float64 array, copied only when needed.

    numba compiles one machine code per argument type, and a read-only array (a
    frozen contour's points) is another type: one layout keeps one specialisation,
    the one the warm-up compiles.
    """
    array = np.ascontiguousarray(values, dtype=np.float64)
    return array if array.flags.writeable else array.copy()


def signed_area(ring: NDArray[np.float64]) -> float:
    """Shoelace area of an implicitly closed ring, ``(L, 2)``: positive when counter-clockwise."""
    return float(_ring_kernel.ring_area(_kernel_array(ring)))


def points_in_ring(points: NDArray[np.float64], ring: NDArray[np.float64]) -> NDArray[np.bool_]:
    """True where a point ``(n, 2)`` lies inside the implicitly closed ring ``(L, 2)``.

    Points on the ring may come out either way.
    """
    inside: NDArray[np.bool_] = _ring_kernel.points_inside(
        _kernel_array(points), _kernel_array(ring)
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
    polygons = shapely.polygons(_linear_rings(rings))
    areas = np.array([abs(signed_area(r)) for r in rings])
    depth = np.zeros(len(rings), dtype=np.int64)
    tree = shapely.STRtree(polygons)
    probes = shapely.points(np.array([r[0] for r in rings], dtype=np.float64))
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


@dataclass(frozen=True)
class ValidRings:
    """A layer's closed rings made a valid polygon set (see :func:`valid_rings`).

    Attributes
    ----------
    kept : list of int
        Indices (into the input) of the rings that stay sections.
    oriented : list of (L_i, 2) float64
        Those rings, outer ones counter-clockwise, holes clockwise.
    holes : list of bool
    dropped : list of (int, str)
        The other rings, each with the reason it is not a section.
    """

    kept: list[int]
    oriented: list[NDArray[np.float64]]
    holes: list[bool]
    dropped: list[tuple[int, str]]


def valid_rings(rings: Sequence[NDArray[np.float64]]) -> ValidRings:
    """Keep the closed rings that form a valid polygon set; say why the others do not.

    Every kept ring is simple with a non-zero area, no two kept rings cross or touch,
    and by the even-odd rule each hole lies strictly inside its outer ring and the
    outer rings are disjoint: ``shapely.is_valid`` of the layer's MultiPolygon holds.
    Of two rings that meet, the smaller one is dropped (the larger one carries more
    of the section).

    Parameters
    ----------
    rings : sequence of (L_i, 2) float64
        Closed rings, implicitly closed, any orientation.

    Returns
    -------
    ValidRings
    """
    dropped: list[tuple[int, str]] = []
    shaped: list[int] = []
    for i, ring in enumerate(rings):
        reason = _ring_fault(ring)
        if reason is None:
            shaped.append(i)
        else:
            dropped.append((i, reason))
    # the last test, for all the rings at once (one GEOS call)
    lines = _linear_rings([rings[i] for i in shaped])
    simple = shapely.is_simple(lines)
    candidates = [i for i, ok in zip(shaped, simple.tolist(), strict=True) if ok]
    dropped.extend(
        (i, "the ring crosses itself") for i, ok in zip(shaped, simple, strict=True) if not ok
    )
    kept = _disjoint(rings, candidates, lines[simple], dropped)
    oriented, holes = nest_rings([rings[i] for i in kept])
    kept, oriented, holes = _valid_polygons(kept, oriented, holes, dropped)
    return ValidRings(kept, oriented, holes, sorted(dropped))


def _ring_fault(ring: NDArray[np.float64]) -> str | None:
    """Why ``(L, 2)`` cannot bound a section on its own (but for crossing itself,
    which `valid_rings` tests for all rings at once), or None."""
    # a ring with an area has 3 distinct points: the costly count only for flat ones
    if len(ring) < 3 or (signed_area(ring) == 0.0 and len(np.unique(ring, axis=0)) < 3):
        return "the ring has fewer than 3 distinct points"
    if abs(signed_area(ring)) <= 0.0:
        return "the ring encloses no area"
    return None


def _linear_rings(rings: Sequence[NDArray[np.float64]]) -> NDArray[np.object_]:
    """``shapely.LinearRing`` of each ring ``(L_i, 2)``, L_i >= 3, made in one call."""
    if not rings:
        return np.empty(0, dtype=object)
    coordinates = np.concatenate([np.asarray(r, dtype=np.float64) for r in rings])
    owners = np.repeat(np.arange(len(rings)), [len(r) for r in rings])
    lines: NDArray[np.object_] = shapely.linearrings(coordinates, indices=owners)
    return lines


def _disjoint(
    rings: Sequence[NDArray[np.float64]],
    candidates: list[int],
    lines: NDArray[np.object_],
    dropped: list[tuple[int, str]],
) -> list[int]:
    """The candidates (their ``lines``) less the smaller ring of every pair that
    crosses or touches."""
    if len(lines) < 2:
        return candidates
    areas = np.array([abs(signed_area(rings[i])) for i in candidates])
    tree = shapely.STRtree(lines)
    left, right = tree.query(lines, predicate="intersects")
    pairs = [(a, b) for a, b in zip(left.tolist(), right.tolist(), strict=True) if a < b]
    alive = np.ones(len(candidates), dtype=bool)
    # Largest first: a large ring crossed by many small ones keeps its place.
    for a, b in sorted(pairs, key=lambda p: -max(areas[p[0]], areas[p[1]])):
        if alive[a] and alive[b]:
            loser = b if areas[b] < areas[a] or (areas[b] == areas[a] and b > a) else a
            alive[loser] = False
            dropped.append((candidates[loser], "the ring crosses or touches a larger section"))
    return [c for c, keep in zip(candidates, alive, strict=True) if keep]


def _valid_polygons(
    kept: list[int],
    oriented: list[NDArray[np.float64]],
    holes: list[bool],
    dropped: list[tuple[int, str]],
) -> tuple[list[int], list[NDArray[np.float64]], list[bool]]:
    """Drop what still makes the assembled layer invalid (a floating-point edge case)."""
    while kept and not shapely.is_valid(layer_polygons(oriented, holes)):
        # The last resort: drop the smallest ring and nest again.
        smallest = int(np.argmin([abs(signed_area(r)) for r in oriented]))
        dropped.append((kept[smallest], "the ring makes the layer an invalid polygon set"))
        del kept[smallest]
        oriented, holes = nest_rings([oriented[i] for i in range(len(oriented)) if i != smallest])
    return kept, oriented, holes


def layer_polygons(
    oriented: Sequence[NDArray[np.float64]], holes: Sequence[bool]
) -> shapely.MultiPolygon:
    """The layer's region as a MultiPolygon: each hole put into the smallest outer
    ring that contains it (rings as :func:`nest_rings` returns them)."""
    outers = [i for i, hole in enumerate(holes) if not hole]
    shells = [shapely.Polygon(oriented[i]) for i in outers]
    inner: list[list[NDArray[np.float64]]] = [[] for _ in outers]
    areas = [abs(signed_area(oriented[i])) for i in outers]
    for i, hole in enumerate(holes):
        if not hole:
            continue
        probe = shapely.Point(oriented[i][0])
        around = [k for k, shell in enumerate(shells) if shell.contains(probe)]
        if around:
            inner[min(around, key=lambda k: areas[k])].append(oriented[i])
    return shapely.MultiPolygon(
        [shapely.Polygon(oriented[i], inner[k]) for k, i in enumerate(outers)]
    )
