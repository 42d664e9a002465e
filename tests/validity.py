"""Strict validity of a layer's closed sections as a printable polygon set (shapely)."""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np
import shapely
from numpy.typing import NDArray
from shapely.geometry import LinearRing, MultiPolygon, Polygon

from slicer_core.result import Contour, Layer


@dataclass(frozen=True)
class LayerValidity:
    """Whether a layer's closed contours form a valid polygon set.

    Attributes
    ----------
    valid : bool
        Every strict rule holds (see :func:`check_layer`).
    shapely_valid : bool
        ``shapely.is_valid`` of the assembled MultiPolygon alone (OGC rules, which
        let rings touch at isolated points).
    reason : str
        ``"Valid Geometry"`` or the first broken rule, with the offending rings.
    shapely_reason : str
        ``shapely.is_valid_reason`` of the assembled MultiPolygon.
    geometry : MultiPolygon
        The outers with their holes assigned by containment.
    """

    valid: bool
    shapely_valid: bool
    reason: str
    shapely_reason: str
    geometry: MultiPolygon

    @property
    def kind(self) -> str:
        """The reason without coordinates, numbers or details, to count reasons by kind."""
        head = re.sub(r"\[.*?\]|\(.*?\)|[0-9]+", "", self.reason.split(":", 1)[0])
        return " ".join(head.split())


VALID = "Valid Geometry"


def check_layer(layer: Layer) -> LayerValidity:
    """Assemble a layer's closed contours and check them strictly.

    The outers are the closed contours with ``hole=False``, the holes those with
    ``hole=True``, as the layer reports them; each hole is given to the smallest
    outer that contains it (or, when none does, to the outer it overlaps most).
    The rules, checked in this order:

    1. every ring has at least 3 distinct vertices and is simple;
    2. outers are counter-clockwise and holes clockwise, and each reported ``area``
       is the ring's signed shoelace area (the result's contract);
    3. every hole lies strictly inside an outer;
    4. no two rings cross or touch, not even at one point;
    5. the MultiPolygon is valid for shapely (no nested shells or holes, outers
       disjoint).

    Open contours are not sections and are not checked.
    """
    closed = [c for c in layer.contours if c.closed]
    rings = [np.asarray(c.points, dtype=np.float64).reshape(-1, 2) for c in closed]
    outers = [k for k, c in enumerate(closed) if not c.hole]
    holes = [k for k, c in enumerate(closed) if c.hole]
    owner, stray = _assign_holes(rings, outers, holes)
    geometry = MultiPolygon(
        [
            Polygon(rings[k], [rings[h] for h in holes if owner.get(h) == k])
            for k in outers
            if _usable(rings[k])
        ]
    )
    shapely_valid = bool(shapely.is_valid(geometry))
    shapely_reason = str(shapely.is_valid_reason(geometry))
    reason = (
        _ring_problem(rings)
        or _orientation_problem(closed, rings)
        or _stray_problem(stray)
        or _contact_problem(rings)
        or (None if shapely_valid else shapely_reason)
        or VALID
    )
    return LayerValidity(reason == VALID, shapely_valid, reason, shapely_reason, geometry)


def _usable(ring: NDArray[np.float64]) -> bool:
    return len(np.unique(ring, axis=0)) >= 3


def _ring_problem(rings: list[NDArray[np.float64]]) -> str | None:
    for k, ring in enumerate(rings):
        if not _usable(ring):
            return f"ring {k} has fewer than 3 distinct points"
        if not np.isfinite(ring).all():
            return f"ring {k} has non-finite points"
        reason = shapely.is_valid_reason(Polygon(ring))
        if reason != VALID or not LinearRing(ring).is_simple:
            return f"ring {k} is not simple: {reason}"
    return None


def _orientation_problem(closed: list[Contour], rings: list[NDArray[np.float64]]) -> str | None:
    for k, (contour, ring) in enumerate(zip(closed, rings, strict=True)):
        counter_clockwise = LinearRing(ring).is_ccw
        if contour.hole == counter_clockwise:
            kind, turn = ("hole", "counter-clockwise") if contour.hole else ("outer", "clockwise")
            return f"{kind} ring {k} is {turn}"
        shoelace = Polygon(ring).area * (1.0 if counter_clockwise else -1.0)
        if not np.isclose(contour.area, shoelace, rtol=1e-6, atol=0.0):
            return f"ring {k} reports area {contour.area:.6g}, its shoelace area is {shoelace:.6g}"
    return None


def _stray_problem(stray: dict[int, float]) -> str | None:
    for h, outside in stray.items():
        if outside <= 1e-9:
            return f"hole {h} touches the boundary of its outer ring"
        return f"hole {h} is not strictly inside an outer ring ({100 * outside:.3g}% outside)"
    return None


def _assign_holes(
    rings: list[NDArray[np.float64]], outers: list[int], holes: list[int]
) -> tuple[dict[int, int], dict[int, float]]:
    """Each hole's outer (smallest containing, else most overlapped), and the strays.

    A stray is a hole that no outer contains strictly, with the share of its area
    that lies outside every outer.
    """
    shells = {k: Polygon(rings[k]) for k in outers if _usable(rings[k])}
    shells = {k: p if p.is_valid else shapely.make_valid(p) for k, p in shells.items()}
    owner: dict[int, int] = {}
    stray: dict[int, float] = {}
    for h in holes:
        if not _usable(rings[h]):
            continue
        ring = LinearRing(rings[h])
        inside = [k for k, shell in shells.items() if shell.contains_properly(ring)]
        if inside:
            owner[h] = min(inside, key=lambda k: shells[k].area)
            continue
        hole = shapely.make_valid(Polygon(rings[h]))
        overlaps = {k: shell.intersection(hole).area for k, shell in shells.items()}
        covered = shapely.union_all(list(shells.values())).intersection(hole).area
        stray[h] = 1.0 - covered / hole.area if hole.area > 0.0 else 1.0
        best = max(overlaps, key=lambda k: overlaps[k], default=None)
        if best is not None and overlaps[best] > 0.0:
            owner[h] = best
    return owner, stray


def _contact_problem(rings: list[NDArray[np.float64]]) -> str | None:
    """The first two rings that cross or touch, with where."""
    lines = [LinearRing(r) for r in rings]
    if len(lines) < 2:
        return None
    tree = shapely.STRtree(lines)
    pairs = tree.query(lines, predicate="intersects")
    for a, b in zip(*pairs, strict=True):
        if a < b:
            where = shapely.intersection(lines[a], lines[b]).representative_point()
            return f"rings {a} and {b} cross or touch[{where.x:.6g} {where.y:.6g}]"
    return None


def layer_summary(checks: list[LayerValidity]) -> tuple[float, dict[str, int]]:
    """Share of valid layers (1.0 for none) and the invalid ones counted by reason kind."""
    kinds: dict[str, int] = {}
    for check in checks:
        if not check.valid:
            kinds[check.kind] = kinds.get(check.kind, 0) + 1
    share = 1.0 if not checks else sum(c.valid for c in checks) / len(checks)
    return share, kinds
