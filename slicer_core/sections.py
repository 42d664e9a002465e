"""Turn a layer's projected points into closed sections and open curves, with reasons."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from functools import partial

import numpy as np
import shapely
from numpy.typing import NDArray

from slicer_core._sheet_kernel import second_sheets
from slicer_core._support_kernel import nearest_index, unsupported_stretches
from slicer_core.accuracy import distances_to_segments
from slicer_core.auto import cluster_radius
from slicer_core.classify import classify_points
from slicer_core.contour import TracedRing, trace_contour, trace_hole
from slicer_core.crust import SLIVER, reconstruct_curves
from slicer_core.parameters import ResolvedParameters
from slicer_core.result import Contour
from slicer_core.tangents import curve_tangents
from slicer_core.topology import (
    nest_rings,
    points_in_ring,
    ring_edges,
    ring_perimeter,
    signed_area,
    valid_rings,
)

# A hole whose class points lie deeper than this (median, in spacings) inside its ring
# is a filled patch, not a wall.
PATCH_DEPTH_SPACINGS = 2.0
# A class of local radii that makes no ring is split with radii this much smaller,
# at most this many times.
SPLIT_FACTOR = 0.6
SPLIT_DEPTH = 2
# A closed ring that leaves more than this share of its class deeper inside than this
# many spacings encloses a second, close wall: the inner points are traced apart.
INNER_WALL_SPACINGS = 2.0
INNER_WALL_SHARE = 0.1
# ... and a ring traced from those inner points counts if its class holds this share
# of them and lines its ring (median depth at most one spacing: a wall, not a patch).
INNER_WALL_HOLD = 0.5
INNER_WALL_EDGE_SHARE = 0.5  # ... and crosses the plane (virtual edges), unlike a floor
INNER_WALL_AREA = 0.05  # ... and encloses this share of the outer ring's area
# The walk around a hole looks at this many times K neighbours (the inner wall's points
# bunch, and its K nearest may all lie behind the walk).
HOLE_NEIGHBORS = 4
# ... and its ring counts if the points lining it are at least this dense (per length)
# relative to the outer ring's (measured: 0.84 to 1.09 on thin pipes, 0.40 for a ring
# strung between stray points inside a hoof of the noisy horse).
HOLE_DENSITY = 0.6
# A closed ring thinner on average than this (in spacings) is a sliver, not a section.
SLIVER_SPACINGS = 1.0
# ... and one with fewer virtual-edge points than this share bounds no section.
PATCH_EDGE_SHARE = 0.1
# A class whose walk fails is walked again with steps up to its largest radius when
# that is at least this much larger than r.
WIDER_STEP = 1.2
# A class's radius is this quantile of its points' own radii (see _reach).
REACH_QUANTILE = 0.9
# A ring edge longer than this many class radii r closes the ring across missing data.
CHORD_RADII = 1.5
# A ring edge longer than r is a chord across missing data where a stretch of it longer
# than CHORD_GAP_SPACINGS local spacings has no band point within SUPPORT_SPACINGS of
# it. Along a section the band's points lie within about a spacing of the curve; a
# one-sided scan closed across its unseen side, or a walk that cut across its
# section's empty inside, has none for tens of spacings. Measured at 1.5 spacings
# (the longest such stretch of an edge, in local spacings): pcl-milk 40 layers 5 to
# 21, bunny-scan 8 to 40, dragon 27; in the benchmark's rings at most 2.9 (horse t1),
# 3.7 (horse patchy t1), 5.9 (plate-0 t1), 4.4 (horse t0.1). Any band point counts:
# asking for one above and one below the plane also flags walks through a flat face
# lying just under it (plate-0 t1: 19 spacings, in rings the benchmark scores right).
CHORD_GAP_SPACINGS = 6.0
SUPPORT_SPACINGS = 1.5
# One view of a convex part sees at most half of its section, so the chord that closes
# it spans at least 0.39 of the ring's perimeter (0.20 to 0.35 measured on pcl-milk
# and bunny-scan, whose parts are not all convex); a stretch without data under this
# share of a ring that crust cannot close either is a gap in a closed curve (0.05 to
# 0.16 on tubes-0 at t = 6 s, the patchy plate and tubes): the walk's ring stands.
CLOSED_GAP_SHARE = 0.2
# A long edge over band points that do not cross the plane there (a one-sided scan's
# surface curving away within the band: the ear of bunny-scan.ply, layer 34 of 40,
# closed by an edge of 28 spacings, 0.34 of its ring; pcl-milk.pcd layer 0, 0.36)
# is a chord too when the layer's own section points (where the surface crosses the
# plane) nearer to it than to the ring's other edges leave a stretch of
# CROSSING_GAP_SPACINGS local spacings and CLOSED_GAP_SHARE of the ring's perimeter
# without one. The band's points alone left those edges 0.94 and 0.6 of
# CHORD_GAP_SPACINGS; their stretches without section points: 7.6 local spacings
# (pcl-milk, 40 layers, layer 0), 5.2 (200 layers, layer 1), ...
CROSSING_GAP_SPACINGS = 4.0
# ... and only an edge this many times longer than the ring's median edge is asked (a
# small section of a few samples, all its edges a fifth of its perimeter, is not).
CHORD_STEPS = 3.0
OPEN_SURFACE = "open surface"
# A point tolerates a class partner this many local spacings off its curve's tangent
# line (the scatter of a section's samples across the curve; walls 4 apart stay apart).
LATERAL_SPACINGS = 1.5
# ... and a class split along its curves stands when closed rings hold this share.
APART_CLOSED = 0.95
APART_WIDTH = 4.0
# ... and only where it gives two parts of at least this share of the class.
APART_PART = 0.05
# Virtual-edge points along a section are a clumpy 1-D sample: crust is given this many
# point spacings as their spacing (measured on horse.ply at t = 6 s / 0.3 s: mean IoU
# 0.24 / 0.16 at 2, 0.89 / 0.92 at 4, 0.93 / 0.88 at 6; the walk gives 0.98 / 0.97).
CRUST_SAMPLE_SPACINGS = 4.0
# A walk whose rings are all thinner on average than this many spacings is checked
# for an open curve (see _open_curves).
STRIP_SPACINGS = 12.0
# ... if the class spans at least this many class radii r.
OPEN_EXTENT = 3.0
COMPACT = 0.3
# ... unless its every ring is narrower on average than this many spacings (a sliver
# that would print as a solid wall): crust then says whether the points close. The
# left ear of bunny-scan.ply (200 layers, layer 179) was a V seen from the front,
# walked out and back: a ring 1.2 spacings wide of a class 40 across (its reach, 0.9
# of its points' radii, 16 spacings; r 8). The small sections of dragon.ply's claws,
# a few spacings across, stay rings.
STRIP_SLIVER_SPACINGS = 2.0
# A cloud is a height field over the layer plane (terrain seen from above, a relief)
# when its points have no second sheet above or below them: fewer than
# HEIGHT_FIELD_SHARE of them have, among their HEIGHT_FIELD_NEIGHBORS nearest in the
# plane, one more than HEIGHT_FIELD_SPACINGS spacings higher or lower. Measured (8
# neighbours, 2 spacings): lidar-simple.las 0.02, noisy synthetic terrains 0 to 0.001;
# closed ellipsoids as flat as their band 0.53 to 0.76, one-sided scans 0.32
# (bunny-scan) to 0.72 (pcl-colored-cloud) in bands holding the whole cloud; over the
# whole cloud (along their up axis) every other real file 0.22 (pcl-colored-cloud,
# a nearly flat patch seen at a slant) to 1.0. At most HEIGHT_FIELD_SAMPLE points are
# asked (every one is a neighbour).
HEIGHT_FIELD_NEIGHBORS = 8
HEIGHT_FIELD_SPACINGS = 2.0
HEIGHT_FIELD_SHARE = 0.1
HEIGHT_FIELD_SAMPLE = 20_000
# The test is a fact of the whole cloud, decided once in the plan (see one_sheet) from
# at most this many of its points: every k-th by height, their spacing sqrt(k) times
# the cloud's (a thinned surface sample).
SHEET_POINTS = 100_000
_HEIGHT_FIELD = (
    f"{OPEN_SURFACE}: the cloud is one sheet over the layer plane (a height field seen"
    " from one side, as terrain), which bounds no solid"
)
_FLAT = "a surface lying in the slab (no virtual edge): its outline, not a section"
_PATCH = "a filled patch (a surface lying in the slab), not a section of a wall"


def layer_sections(
    projected: NDArray[np.float64],
    on_edge: NDArray[np.bool_],
    spacing: NDArray[np.float64] | None,
    params: ResolvedParameters,
    *,
    support: NDArray[np.float64] | None = None,
    sheet: bool = False,
) -> tuple[Contour, ...]:
    """A layer's contours: closed sections forming a valid polygon set, then open curves.

    The points are split into classes (local radii from ``spacing`` when given), one
    ring is traced per class (looking again at classes that hide a second curve, see
    ``_trace_class``), rings that bound no section (a surface lying in the slab, a
    filled patch nested in a ring) are reported open, and of the rest only those that
    form a valid polygon set stay sections (:func:`slicer_core.topology.valid_rings`):
    each ring simple, no two crossing or touching, holes strictly inside their outer.
    Every other ring or walk is an open contour with its reason.

    Parameters
    ----------
    projected : (k, 2) float64
        The layer's projected points, near-coincident ones merged.
    on_edge : (k,) bool
        True where a point came from a virtual edge.
    spacing : (k,) float64 or None
        Each point's local spacing (automatic r); None for a fixed r.
    params : ResolvedParameters
    support : (m, 2) float64, optional
        The xy of every point of the band (projected or not): where the data is. A
        ring that closes across a long stretch with no such point near it is an open
        surface.
    sheet : bool
        The cloud is one sheet over the layer plane (:func:`one_sheet`, decided once
        for the whole cloud): every curve is an open surface.

    Returns
    -------
    tuple of Contour
        Closed sections (outer counter-clockwise, holes clockwise), then open ones.
    """
    if params.contour == "crust":
        return _crust_sections(projected, spacing, params)
    if len(projected) == 0:
        return ()
    where = projected if support is None else support
    radii = None if spacing is None else cluster_radius(spacing, params.section_band)
    if sheet:
        return _sheet_curves(projected, spacing, radii, params, where)
    rings: list[NDArray[np.float64]] = []
    members_of: list[NDArray[np.intp]] = []
    open_contours: list[Contour] = []
    labels = classify_points(projected, cluster_distance=params.cluster_distance, radii=radii)
    order = np.argsort(labels, kind="stable")
    for group in np.split(order, np.flatnonzero(np.diff(labels[order])) + 1):
        apart = partial(_curves_apart, projected, group, radii, spacing, on_edge, params)
        parts = _trace_class(projected, group, radii, on_edge, params, SPLIT_DEPTH, apart)
        curves = _open_curves(projected, group, spacing, radii, parts, params, where)
        if curves:
            open_contours.extend(curves)
            continue
        for members, traced in parts:
            if traced.closed:
                rings.append(traced.points)
                members_of.append(members)
            else:
                open_contours.append(_open(traced.points, len(members), traced.reason))
    rings, members_of = _without_chords(
        projected, rings, members_of, spacing, params, where, open_contours, crossing=projected
    )
    keep = _crossing(projected, rings, members_of, on_edge, params, open_contours)
    sizes = [len(members_of[i]) for i in keep]
    return _assembled([rings[i] for i in keep], sizes, open_contours)


def _misses_points(
    projected: NDArray[np.float64],
    group: NDArray[np.intp],
    parts: list[tuple[NDArray[np.intp], TracedRing]],
    params: ResolvedParameters,
) -> bool:
    """True when a class's closed rings miss a share of its points: more than
    ``INNER_WALL_SHARE`` lie farther than ``INNER_WALL_SPACINGS`` from every ring
    (a second curve the walks went around, or bridged to)."""
    rings = [traced.points for _, traced in parts if traced.closed]
    if not rings:
        return True
    edges = [ring_edges(ring) for ring in rings]
    starts = np.concatenate([a for a, _ in edges])
    ends = np.concatenate([b for _, b in edges])
    depth = distances_to_segments(projected[group], starts, ends)
    far = np.count_nonzero(depth > INNER_WALL_SPACINGS * params.point_spacing)
    return bool(far > INNER_WALL_SHARE * len(group))


def _curves_apart(
    projected: NDArray[np.float64],
    group: NDArray[np.intp],
    radii: NDArray[np.float64] | None,
    spacing: NDArray[np.float64] | None,
    on_edge: NDArray[np.bool_],
    params: ResolvedParameters,
) -> list[tuple[NDArray[np.intp], TracedRing]] | None:
    """A class of several curves side by side, split along them, or None.

    The radii r that hold a section's samples together (their gaps reach several
    spacings) also join two curves that run closer than that: a thin wall's two
    faces, neighbouring tubes. The class is classified again without the joins
    across a curve (see ``classify_points``' ``tangents``) and each part traced. The
    split stands only where it gives two parts of ``APART_PART`` of the class or
    more, and the parts' closed rings hold ``APART_CLOSED`` of its points, leave none
    far inside (``_misses_points``), are no strips (narrower on average than
    ``APART_WIDTH`` spacings), take no step longer than ``CHORD_RADII`` radii r and
    form a valid polygon set. Otherwise (one curve; or where the directions miss a
    corner, so that a part is an open piece of one curve) None: the class is traced
    whole as before.
    """
    if radii is None or spacing is None or len(group) < 6:
        return None
    local = spacing[group]
    labels = classify_points(
        projected[group],
        cluster_distance=params.cluster_distance,
        radii=radii[group],
        tangents=curve_tangents(projected[group], local),
        lateral=LATERAL_SPACINGS * local,
    )
    sizes = np.bincount(labels)
    if np.count_nonzero(sizes >= max(6, APART_PART * len(group))) < 2:
        return None  # one curve and some strays: the class stands as it is
    # Parts are traced largest first, and the split given up as soon as the open ones
    # hold more than the share it may leave open.
    order = np.argsort(labels, kind="stable")
    pieces = sorted(np.split(order, np.flatnonzero(np.diff(labels[order])) + 1), key=len)
    parts: list[tuple[NDArray[np.intp], TracedRing]] = []
    walls: list[bool] = []  # an inner wall found in a part (judged by _trace_class)
    left_open = 0
    for part in reversed(pieces):
        traced_part = _trace_class(projected, group[part], radii, on_edge, params, SPLIT_DEPTH)
        left_open += sum(len(m) for m, traced in traced_part if not traced.closed)
        parts.extend(traced_part)
        whole = traced_part[0][1].closed and len(traced_part[0][0]) == len(part)
        walls.extend(whole and k > 0 for k in range(len(traced_part)))
        if left_open > (1.0 - APART_CLOSED) * len(group):
            return None
    if _misses_points(projected, group, parts, params):
        return None
    checked = []
    for (members, traced), wall in zip(parts, walls, strict=True):
        judged = traced.closed and not wall
        fault = _apart_fault(traced, members, radii, params) if judged else None
        if fault is not None:
            # a strip or a cut across: the split is wrong where the part is large; a
            # small one (a bit of a clump) is left open, within the share left open
            if len(members) >= APART_PART * len(group):
                return None
            left_open += len(members)
            if left_open > (1.0 - APART_CLOSED) * len(group):
                return None
            traced = TracedRing(traced.points, False, fault)
        checked.append((members, traced))
    rings = [traced.points for _, traced in checked if traced.closed]
    return checked if not valid_rings(rings).dropped else None


def _apart_fault(
    traced: TracedRing,
    members: NDArray[np.intp],
    radii: NDArray[np.float64],
    params: ResolvedParameters,
) -> str | None:
    """Why the closed ring of a part of a split class is no section, or None: a strip
    around a piece of an open curve (narrower on average than ``APART_WIDTH``
    spacings), or a walk that cut across its curve (a step longer than
    ``CHORD_RADII`` radii r)."""
    ring = traced.points
    width = 2.0 * abs(signed_area(ring)) / ring_perimeter(ring)
    if width < APART_WIDTH * params.point_spacing:
        return f"a strip {width:.3g} wide beside the curves of its class, not a section"
    starts, ends = ring_edges(ring)
    if float(np.hypot(*(ends - starts).T).max()) > CHORD_RADII * _reach(radii, members, params):
        return "the walk cut across the curves of its class"
    return None


def _assembled(
    rings: list[NDArray[np.float64]], class_points: list[int], open_contours: list[Contour]
) -> tuple[Contour, ...]:
    """The rings that form a valid polygon set as sections, then every open contour
    (the rings that would break it appended to ``open_contours`` with their reason)."""
    checked = valid_rings(rings)
    for i, reason in checked.dropped:
        open_contours.append(_open(rings[i], class_points[i], reason))
    contours = [
        Contour(_frozen(ring), True, hole, signed_area(ring), class_points[i])
        for i, ring, hole in zip(checked.kept, checked.oriented, checked.holes, strict=True)
    ]
    return (*contours, *open_contours)


def _reach(
    radii: NDArray[np.float64] | None, members: NDArray[np.intp], params: ResolvedParameters
) -> float:
    """The class radius r of ``members``: the ``REACH_QUANTILE`` of their own radii
    (the fixed r without local radii), so that a few stray points, whose own radii are
    large, do not set it."""
    if radii is None:
        return params.cluster_distance
    return _quantile(radii[members], REACH_QUANTILE)


def _quantile(values: NDArray[np.float64], q: float) -> float:
    """``float(np.quantile(values, q))`` of finite ``values (n,)``, n >= 1, bit for bit
    (numpy's linear rule), without its overhead (a class's reach is asked for often)."""
    n = len(values)
    virtual = (n - 1) * q
    below = math.floor(virtual)
    if virtual >= n - 1:
        return float(values.max())
    a, b = np.partition(values, (below, below + 1))[below : below + 2]
    gamma = virtual - below
    diff = b - a
    return float(b - diff * (1 - gamma) if gamma >= 0.5 else a + diff * gamma)


def flat_outlines(
    flat: NDArray[np.float64],
    params: ResolvedParameters,
    *,
    sections: Sequence[Contour] = (),
) -> tuple[Contour, ...]:
    """Outlines of a surface lying in the slab, as open contours (never sections).

    The paper projects such points vertically; they do not cross the plane, so they
    bound no section, but they are correlated points of the layer: each class of them
    (threshold r) is reported by its convex outline, so the accuracy metric measures
    them against where they lie. An outline inside the layer's closed ``sections``
    (the flat top of a part above the plane, within its section) is not reported:
    the section already covers it, and an open curve there would only be drawn as a
    stray line inside a solid.

    Parameters
    ----------
    flat : (f, 2) float64
    params : ResolvedParameters
    sections : sequence of Contour
        The layer's contours; only the closed ones are read.
    """
    if len(flat) < 3:
        return ()
    labels = classify_points(flat, cluster_distance=params.cluster_distance)
    order = np.argsort(labels, kind="stable")
    rings = [np.asarray(c.points) for c in sections if c.closed]
    outlines = []
    for group in np.split(order, np.flatnonzero(np.diff(labels[order])) + 1):
        hull = shapely.convex_hull(shapely.multipoints(flat[group]))
        if isinstance(hull, shapely.Polygon) and len(group) >= 3:
            ring = shapely.get_coordinates(hull.exterior)[:-1]
            if not _covered(ring, rings):
                outlines.append(_open(ring, len(group), _FLAT))
    return tuple(outlines)


def _covered(points: NDArray[np.float64], rings: list[NDArray[np.float64]]) -> bool:
    """True when every point ``(m, 2)`` lies inside the region of ``rings`` (even-odd)."""
    if not rings:
        return False
    depth = np.zeros(len(points), dtype=np.intp)
    for ring in rings:
        depth += points_in_ring(points, ring)
    return bool(np.all(depth % 2 == 1))


def _open_curves(
    projected: NDArray[np.float64],
    group: NDArray[np.intp],
    spacing: NDArray[np.float64] | None,
    radii: NDArray[np.float64] | None,
    parts: list[tuple[NDArray[np.intp], TracedRing]],
    params: ResolvedParameters,
    support: NDArray[np.float64],
) -> list[Contour]:
    """A class that is an open curve (a surface seen from one side), as open polylines.

    The walk is judged only where it is doubtful: when none of its rings is wider on
    average than ``STRIP_SPACINGS`` (a walk around an open curve makes no ring or a
    thin one). The class's points are then rebuilt by crust, which never bridges a gap
    of more than a few spacings; if crust finds no closed curve, the class is open
    data and its polylines are returned (reason "open surface"). Otherwise ``[]``.
    """
    wide = STRIP_SPACINGS * params.point_spacing
    for _, traced in parts:
        if traced.closed and 2.0 * abs(signed_area(traced.points)) >= wide * ring_perimeter(
            traced.points
        ):
            return []
    reach = _reach(radii, group, params)
    if len(group) < 3:
        return []
    # A class too small to tell open from closed keeps its ring; where every ring is a
    # sliver (a walk out and back along an open curve, or a section as thin as the
    # data), "small" is against the walk's step r, not the class's reach.
    small = OPEN_EXTENT * (params.cluster_distance if _all_slivers(parts, params) else reach)
    if _is_small_and_compact(projected[group], small):
        return []
    local = params.point_spacing if spacing is None else spacing[group]
    curves = reconstruct_curves(projected[group], CRUST_SAMPLE_SPACINGS * local)
    if curves.rings or not curves.polylines:
        return []
    # Crust may also break a closed curve where its samples thin out: then its free
    # ends face each other across a short gap, which the walk was right to close.
    ends = np.concatenate([line[[0, -1]] for line in curves.polylines])
    gaps = np.hypot(*(ends[:, None, :] - ends[None, :, :]).transpose(2, 0, 1))
    np.fill_diagonal(gaps, np.inf)
    # A short, nearly straight piece's own two ends are near each other without facing
    # a gap: they count only where they lie closer than half the piece's extent.
    for k, line in enumerate(curves.polylines):
        extent = float(np.ptp(line, axis=0).max())
        if gaps[2 * k, 2 * k + 1] > 0.5 * extent:
            gaps[2 * k, 2 * k + 1] = gaps[2 * k + 1, 2 * k] = np.inf
    if float(gaps.min()) < CHORD_RADII * reach:
        return []
    # ... or across a stretch where the band has points but no virtual edge (a nearly
    # flat part of the surface): data, not a gap.
    nearest = np.argmin(gaps, axis=1)
    facing = [(i, j) for i, j in enumerate(nearest.tolist()) if np.isfinite(gaps[i, j])]
    if any(_longest_gap(ends[i], ends[j], support, reach) <= reach for i, j in facing):
        return []
    lines = [
        _one_side(line) if reason == SLIVER else line
        for line, reason in zip(curves.polylines, curves.reasons, strict=True)
    ]
    return _open_pieces(lines, projected[group], local, support, OPEN_SURFACE, len(group), reach)


def _all_slivers(
    parts: list[tuple[NDArray[np.intp], TracedRing]], params: ResolvedParameters
) -> bool:
    """True when the walk made a ring and every ring is narrower on average than
    ``STRIP_SLIVER_SPACINGS``."""
    rings = [traced.points for _, traced in parts if traced.closed]
    thin = STRIP_SLIVER_SPACINGS * params.point_spacing
    return bool(rings) and all(
        2.0 * abs(signed_area(ring)) < thin * ring_perimeter(ring) for ring in rings
    )


def _split_long(line: NDArray[np.float64], reach: float) -> list[NDArray[np.float64]]:
    """A polyline ``(m, 2)`` cut at every step longer than ``CHORD_RADII * reach``
    (an isolated sample joined across missing data); pieces of one point dropped."""
    steps = np.hypot(*np.diff(line, axis=0).T)
    cuts = np.flatnonzero(steps > CHORD_RADII * reach) + 1
    return [piece for piece in np.split(line, cuts) if len(piece) >= 2]


def _one_side(cycle: NDArray[np.float64]) -> NDArray[np.float64]:
    """One side of a sliver cycle ``(m, 2)`` walked around an open curve: the path from
    its first vertex to the vertex farthest from it, the longer way round."""
    far = int(np.argmax(np.hypot(*(cycle - cycle[0]).T)))
    there, back = cycle[: far + 1], np.vstack([cycle[far:], cycle[:1]])[::-1]
    return there if len(there) >= len(back) else back


def _is_small_and_compact(points: NDArray[np.float64], extent: float) -> bool:
    """True for a class ``(m, 2)`` narrower than ``extent`` and not elongated.

    Such a class (the tip of an ear, a few spacings across) is too small to tell an
    open curve from a closed one, and the walk's ring stands; a short piece of an open
    curve is elongated (its points' spread across is under ``COMPACT`` of along).
    """
    if float(np.ptp(points, axis=0).max()) >= extent:
        return False
    spread = np.linalg.eigvalsh(np.cov(points.T))
    return bool(spread[0] > COMPACT * COMPACT * spread[1])


def _crust_sections(
    projected: NDArray[np.float64],
    spacing: NDArray[np.float64] | None,
    params: ResolvedParameters,
) -> tuple[Contour, ...]:
    """``contour="crust"``: the layer's curves rebuilt by NN-crust (``slicer_core.crust``).

    Crust never bridges a gap of more than a few local spacings, so open data stays
    open; its rings are then nested and validated as the walk's are.
    """
    local = CRUST_SAMPLE_SPACINGS * (params.point_spacing if spacing is None else spacing)
    curves = reconstruct_curves(projected, local, planar=True) if len(projected) else None
    if curves is None:
        return ()
    open_contours = [
        _open(line, len(line), reason)
        for line, reason in zip(curves.polylines, curves.reasons, strict=True)
    ]
    rings = list(curves.rings)
    return _assembled(rings, [len(ring) for ring in rings], open_contours)


def _crossing(
    projected: NDArray[np.float64],
    rings: list[NDArray[np.float64]],
    members_of: list[NDArray[np.intp]],
    on_edge: NDArray[np.bool_],
    params: ResolvedParameters,
    open_contours: list[Contour],
) -> list[int]:
    """The rings that bound a section; the others are appended to ``open_contours``.

    A class with (almost) no virtual edge is a surface lying in the slab that does not
    cross the plane: no section. A filled patch nested in a ring bounds no hole.
    """
    _, holes = nest_rings(rings)
    keep = []
    for i, (ring, hole) in enumerate(zip(rings, holes, strict=True)):
        members = members_of[i]
        crossing = params.method == "vertical" or on_edge[members].mean() >= PATCH_EDGE_SHARE
        if not crossing or (hole and _is_patch(projected[members], ring, params.point_spacing)):
            open_contours.append(_open(ring, len(members), _PATCH))
        else:
            keep.append(i)
    return keep


def _without_chords(
    projected: NDArray[np.float64],
    rings: list[NDArray[np.float64]],
    members_of: list[NDArray[np.intp]],
    spacing: NDArray[np.float64] | None,
    params: ResolvedParameters,
    support: NDArray[np.float64],
    open_contours: list[Contour],
    *,
    crossing: NDArray[np.float64] | None = None,
) -> tuple[list[NDArray[np.float64]], list[NDArray[np.intp]]]:
    """The rings that close along their data; the others are rebuilt or opened.

    A ring with a chord (see :func:`_chord`: an edge across a stretch where the
    surface does not cross the plane) is either a walk that cut across its section
    or an open surface closed across missing data. Its class is rebuilt by crust,
    which never bridges more than a few spacings: crust's rings that have no chord
    themselves are kept (each with the class points nearest to it), its open curves
    and the other rings are reported open (reason "open surface"). Where crust finds
    no such ring and the stretch is shorter than ``CLOSED_GAP_SHARE`` of the ring's
    perimeter, the data is a closed curve with a gap, and the walk's ring stands.
    ``crossing``: the layer's section points (see :func:`_chord`).
    """
    kept_rings, kept_members = [], []
    for ring, members in zip(rings, members_of, strict=True):
        local = params.point_spacing if spacing is None else spacing[members]
        chord = _chord(ring, projected[members], local, params, support, crossing)
        if chord is None:
            kept_rings.append(ring)
            kept_members.append(members)
            continue
        gap, edge = chord
        reason = f"{OPEN_SURFACE}: closing it would cross a gap of {gap:.3g}"
        opened: list[Contour] = []
        rebuilt = _rebuilt(projected, members, local, params, support, reason, opened, crossing)
        if not rebuilt and gap < CLOSED_GAP_SHARE * ring_perimeter(ring):
            rebuilt = [(ring, members)]
        elif rebuilt is None:  # too few points for crust: the ring cut at its chord
            opened = [_open(np.roll(ring, -(edge + 1), axis=0), len(members), reason)]
            rebuilt = []
        open_contours.extend(opened)
        for closed, part in rebuilt:
            kept_rings.append(closed)
            kept_members.append(part)
    return kept_rings, kept_members


def sheet_stride(count: int) -> int:
    """The k of :func:`one_sheet`'s sample of a cloud of ``count`` points: every k-th
    point by height, at most ``SHEET_POINTS`` of them."""
    return max(1, -(-count // SHEET_POINTS))


def one_sheet(sample: NDArray[np.float64], spacing: float, stride: int) -> bool:
    """True when a cloud is one sheet over the layer plane (a height field seen from one
    side, as terrain): every layer's curves are then open surfaces, whatever the
    layer's band holds (a height field taller than the band has rings in its lower
    and upper layers otherwise).

    Parameters
    ----------
    sample : (m, 3) float64
        Every ``stride``-th point of the cloud sorted by height (see
        :func:`sheet_stride`).
    spacing : float
        The cloud's point spacing (the sample's is ``sqrt(stride)`` times it).
    stride : int

    A flat cloud (no extent across the plane) is not one: its points lie in the plane
    (an outline given as points), and the paper's rule applies.
    """
    if len(sample) < 2 or float(np.ptp(sample[:, 2])) <= 0.0:
        return False
    return is_height_field(sample, spacing * math.sqrt(stride))


def is_height_field(points: NDArray[np.float64], spacing: float) -> bool:
    """True when ``points`` ``(n, 3)`` are one sheet over the xy plane (see
    ``HEIGHT_FIELD_SHARE``): a surface seen from one side along z, with no closed
    section. ``spacing``: the cloud's point spacing."""
    n = len(points)
    k = min(HEIGHT_FIELD_NEIGHBORS, n - 1)
    if k < 1:
        return False
    asked = np.arange(0, n, -(-n // HEIGHT_FIELD_SAMPLE), dtype=np.intp)
    xyz = np.ascontiguousarray(points, dtype=np.float64)
    sheets = second_sheets(xyz, asked, k, HEIGHT_FIELD_SPACINGS * spacing)
    return bool(sheets < HEIGHT_FIELD_SHARE * len(asked))


def _sheet_curves(
    projected: NDArray[np.float64],
    spacing: NDArray[np.float64] | None,
    radii: NDArray[np.float64] | None,
    params: ResolvedParameters,
    support: NDArray[np.float64],
) -> tuple[Contour, ...]:
    """The layer of a height field (see ``HEIGHT_FIELD_SHARE``) as open curves: its
    points rebuilt by crust, every curve open (reason ``_HEIGHT_FIELD``; a closed one
    as a polyline back to its start), cut at its steps longer than ``CHORD_RADII``
    radii r or across missing data."""
    local = params.point_spacing if spacing is None else spacing
    curves = reconstruct_curves(projected, CRUST_SAMPLE_SPACINGS * np.asarray(local))
    lines = [np.vstack([loop, loop[:1]]) for loop in curves.rings] + list(curves.polylines)
    reach = _reach(radii, np.arange(len(projected)), params)
    count = len(projected)
    return tuple(_open_pieces(lines, projected, local, support, _HEIGHT_FIELD, count, reach))


def _open_pieces(
    lines: Sequence[NDArray[np.float64]],
    points: NDArray[np.float64],
    local: NDArray[np.float64] | float,
    support: NDArray[np.float64],
    reason: str,
    class_points: int,
    reach: float | None = None,
) -> list[Contour]:
    """Open contours (``reason``) of polylines ``(m, 2)`` rebuilt from a class's
    ``points``, each cut at its steps across missing data (:func:`_along_data`) and,
    with a class radius ``reach``, first at its steps longer than ``CHORD_RADII``
    radii (:func:`_split_long`)."""
    pieces = lines if reach is None else [cut for ln in lines for cut in _split_long(ln, reach)]
    return [
        _open(piece, class_points, reason)
        for line in pieces
        for piece in _along_data(line, points, local, support)
    ]


def _rebuilt(
    projected: NDArray[np.float64],
    members: NDArray[np.intp],
    local: NDArray[np.float64] | float,
    params: ResolvedParameters,
    support: NDArray[np.float64],
    reason: str,
    open_contours: list[Contour],
    crossing: NDArray[np.float64] | None = None,
) -> list[tuple[NDArray[np.float64], NDArray[np.intp]]] | None:
    """A class whose ring has a chord, rebuilt by crust: its rings without a chord,
    each with the class points nearest to it; its other curves appended to
    ``open_contours`` (open, ``reason``). None when crust finds no curve.

    Crust leaves a curve open where its samples thin out for a few spacings; such a
    polyline whose two ends face each other across a stretch the band supports (see
    :func:`_closes`) is a ring.
    """
    points = projected[members]
    curves = reconstruct_curves(points, CRUST_SAMPLE_SPACINGS * np.asarray(local))
    closes = [_closes(line, points, local, params, support, crossing) for line in curves.polylines]
    rings = [*curves.rings, *(line for line, c in zip(curves.polylines, closes, strict=True) if c)]
    lines = [line for line, c in zip(curves.polylines, closes, strict=True) if not c]
    if not rings and not lines:
        return None
    curves_edges = [ring_edges(ring) for ring in rings] + [(ln[:-1], ln[1:]) for ln in lines]
    distances = np.stack([distances_to_segments(points, *edges) for edges in curves_edges])
    nearest = np.argmin(distances, axis=0)
    kept = []
    for i, ring in enumerate(rings):
        mine = nearest == i
        part = members[mine]
        chord = None
        if len(part):
            chord = _chord(ring, projected[part], _part(local, mine), params, support, crossing)
            if chord is None:
                kept.append((ring, part))
                continue
        # open: cut at its chord (a polyline along the data), else back to its start
        line = np.vstack([ring, ring[:1]]) if chord is None else np.roll(ring, -(chord[1] + 1), 0)
        open_contours.append(_open(line, len(part), reason))
    open_contours.extend(_open_pieces(lines, points, local, support, reason, len(members)))
    return kept


def _along_data(
    line: NDArray[np.float64],
    points: NDArray[np.float64],
    local: NDArray[np.float64] | float,
    support: NDArray[np.float64],
) -> list[NDArray[np.float64]]:
    """An open polyline ``(m, 2)`` cut at every step across missing data (longer than
    ``CHORD_GAP_SPACINGS`` local spacings without support, as :func:`_chord` judges a
    ring's edges); pieces of one point dropped."""
    steps = np.hypot(*np.diff(line, axis=0).T)
    long = np.flatnonzero(steps > CHORD_GAP_SPACINGS * float(np.min(local)))
    gaps = _gaps(line[:-1], line[1:], long, points, local, support)
    cuts = [i + 1 for i, gap, s in gaps if gap > CHORD_GAP_SPACINGS * s]
    return [piece for piece in np.split(line, cuts) if len(piece) >= 2]


def _gaps(
    starts: NDArray[np.float64],
    ends: NDArray[np.float64],
    judged: NDArray[np.intp],
    points: NDArray[np.float64],
    local: NDArray[np.float64] | float,
    support: NDArray[np.float64],
) -> list[tuple[int, float, float]]:
    """For each judged segment ``i`` of ``starts``-``ends`` ``(q, 2)``: ``(i, gap, s)``,
    its longest stretch with no ``support`` point within ``SUPPORT_SPACINGS * s``
    (:func:`_unsupported_many`), where ``s`` is the larger local spacing of its ends (each
    that of the nearest of ``points``, see :func:`_local_at`). The one measure of a
    chord across missing data: :func:`_chord`, :func:`_closes`, :func:`_along_data`."""
    if len(judged) == 0:
        return []
    scale = _local_at(np.vstack([starts[judged], ends[judged]]), points, local)
    scale = np.maximum(scale[: len(judged)], scale[len(judged) :])
    gaps = _unsupported_many(starts[judged], ends[judged], support, SUPPORT_SPACINGS * scale)
    return list(zip(judged.tolist(), gaps.tolist(), scale.tolist(), strict=True))


def _missing(
    starts: NDArray[np.float64],
    ends: NDArray[np.float64],
    judged: NDArray[np.intp],
    points: NDArray[np.float64],
    local: NDArray[np.float64] | float,
    support: NDArray[np.float64],
    crossing: NDArray[np.float64] | None,
    perimeter: float,
) -> list[tuple[int, float, float, bool]]:
    """``(i, gap, s, chord)`` for each judged edge ``i`` of a ring (every edge
    ``starts``-``ends`` ``(L, 2)``, of ``perimeter``): its stretch across missing data,
    its local spacing ``s`` and whether it is a chord (:func:`_gaps`' stretch longer
    than ``CHORD_GAP_SPACINGS`` local spacings).

    An edge the band supports but that spans ``CLOSED_GAP_SHARE`` of the perimeter is
    measured again against the layer's section points ``crossing`` ``(k, 2)`` that lie
    nearer to it than to any other edge of the ring (:func:`_longest_gap` between
    their feet and its ends, the ring's own vertices): the band's points near it may
    be a surface curving away above or below the plane (one side of a scan), and the
    section points near its ends the ring's own sides meeting it at an acute corner,
    rather than a section along the edge. It is a chord where that stretch is longer
    than ``CROSSING_GAP_SPACINGS`` local spacings and ``CLOSED_GAP_SHARE`` of the
    perimeter.
    """
    lengths = np.hypot(*(ends - starts).T)
    # (the ring's usual step: a chord stands out among the steps along the data)
    usual = CHORD_STEPS * float(np.median(lengths)) if len(lengths) else 0.0
    judged_gaps = []
    for i, gap, s in _gaps(starts, ends, judged, points, local, support):
        chord = gap > CHORD_GAP_SPACINGS * s
        length = float(lengths[i])
        recheck = length >= max(CLOSED_GAP_SHARE * perimeter, usual)
        if not chord and crossing is not None and recheck:
            width = SUPPORT_SPACINGS * s
            own = _own_points(starts, ends, i, crossing, width)
            across = _longest_gap(starts[i], ends[i], own, width)
            if across > CROSSING_GAP_SPACINGS * s and across >= CLOSED_GAP_SHARE * perimeter:
                gap, chord = across, True
        judged_gaps.append((i, gap, s, chord))
    return judged_gaps


def _own_points(
    starts: NDArray[np.float64],
    ends: NDArray[np.float64],
    edge: int,
    points: NDArray[np.float64],
    width: float,
) -> NDArray[np.float64]:
    """The ``points`` ``(k, 2)`` within ``width`` of the box of edge ``edge`` of the
    segments ``starts``-``ends`` ``(L, 2)`` that lie nearer to it than to every other."""
    a, b = starts[edge], ends[edge]
    low, high = np.minimum(a, b) - width, np.maximum(a, b) + width
    near = points[np.all((points >= low) & (points <= high), axis=1)]
    if len(near) == 0:
        return near
    mine = distances_to_segments(near, a[None, :], b[None, :])
    others = np.arange(len(starts)) != edge
    theirs = distances_to_segments(near, starts[others], ends[others])
    return np.ascontiguousarray(near[mine < theirs])


def _closes(
    line: NDArray[np.float64],
    points: NDArray[np.float64],
    local: NDArray[np.float64] | float,
    params: ResolvedParameters,
    support: NDArray[np.float64],
    crossing: NDArray[np.float64] | None = None,
) -> bool:
    """True when a crust polyline ``(m, 2)`` closes into a ring: the band supports the
    segment between its ends (no stretch of ``CHORD_GAP_SPACINGS`` where the surface
    does not cross the plane, judged as :func:`_chord` judges a ring's edges) and the
    ring is simple and no sliver."""
    if len(line) < 3:
        return False
    starts, ends = ring_edges(line)
    closing = np.array([len(line) - 1], dtype=np.intp)
    perimeter = ring_perimeter(line)
    ((_, _, _, chord),) = _missing(
        starts, ends, closing, points, local, support, crossing, perimeter
    )
    if chord:
        return False
    if not shapely.LinearRing(line).is_simple:
        return False
    return 2.0 * abs(signed_area(line)) >= SLIVER_SPACINGS * params.point_spacing * ring_perimeter(
        line
    )


def _part(
    local: NDArray[np.float64] | float, mask: NDArray[np.bool_]
) -> NDArray[np.float64] | float:
    return local[mask] if isinstance(local, np.ndarray) and local.ndim else local


def _chord(
    ring: NDArray[np.float64],
    points: NDArray[np.float64],
    local: NDArray[np.float64] | float,
    params: ResolvedParameters,
    support: NDArray[np.float64],
    crossing: NDArray[np.float64] | None = None,
) -> tuple[float, int] | None:
    """The longest stretch of ``ring`` where the surface does not cross the plane and
    the index of its edge, or None when there is none of ``CHORD_GAP_SPACINGS`` local
    spacings.

    Only edges longer than the walk's step r are judged (shorter ones are ordinary
    steps between a section's samples). An edge's local spacing is the larger of its
    ends' (each the spacing of the class point ``points`` nearest to it); a stretch
    counts where the band has no point within ``SUPPORT_SPACINGS`` of it (see
    :func:`_unsupported`), or, on an edge of ``CLOSED_GAP_SHARE`` of the ring's
    perimeter, where the layer has no section point (``crossing``, see
    :func:`_missing`).
    """
    starts, ends = ring_edges(ring)
    lengths = np.hypot(*(ends - starts).T)
    long = np.flatnonzero(lengths > params.cluster_distance)
    worst, chord = 0.0, None
    perimeter = float(lengths.sum())
    for i, gap, s, is_chord in _missing(
        starts, ends, long, points, local, support, crossing, perimeter
    ):
        if is_chord and gap / s > worst:
            worst, chord = gap / s, (gap, i)
    return chord


def _local_at(
    where: NDArray[np.float64], points: NDArray[np.float64], local: NDArray[np.float64] | float
) -> NDArray[np.float64]:
    """The local spacing ``(q,)`` at each of ``where`` ``(q, 2)``: that of the nearest of
    ``points`` ``(m, 2)`` (``local`` per point, or one value)."""
    if not isinstance(local, np.ndarray) or local.ndim == 0:
        return np.full(len(where), float(local))
    if len(where) == 0:
        return np.zeros(0)
    nearest = nearest_index(_kernel_xy(where), _kernel_xy(points))
    return np.asarray(local[nearest], dtype=np.float64)


def _longest_gap(
    start: NDArray[np.float64], end: NDArray[np.float64], support: NDArray[np.float64], reach: float
) -> float:
    """Longest stretch of the segment ``start``-``end`` with no ``support`` point within
    ``reach`` of it (measured along the segment)."""
    direction = end - start
    length = float(np.hypot(*direction))
    if length == 0.0:
        return 0.0
    along = (support - start) @ direction / (length * length)
    foot = start + np.clip(along, 0.0, 1.0)[:, None] * direction
    near = np.hypot(*(support - foot).T) <= reach
    covered = np.sort(np.clip(along[near], 0.0, 1.0))
    stops = np.concatenate([[0.0], covered, [1.0]])
    return float(np.diff(stops).max()) * length


def _unsupported(
    start: NDArray[np.float64], end: NDArray[np.float64], support: NDArray[np.float64], width: float
) -> float:
    """Longest stretch of the segment ``start``-``end`` along which no ``support`` point
    ``(m, 2)`` lies within ``width`` of it.

    The segment is sampled every ``width / 2``; the stretch is measured between the
    supported samples around it (see :func:`_unsupported_many`).
    """
    edge = np.asarray([start], dtype=np.float64), np.asarray([end], dtype=np.float64)
    return float(_unsupported_many(*edge, support, np.array([width], dtype=np.float64))[0])


def _unsupported_many(
    starts: NDArray[np.float64],
    ends: NDArray[np.float64],
    support: NDArray[np.float64],
    widths: NDArray[np.float64],
) -> NDArray[np.float64]:
    """:func:`_unsupported` of each segment ``starts[i]``-``ends[i]`` ``(k, 2)`` with its
    width ``widths[i]`` ``(k,)``, in a numba kernel (``_support_kernel``): only the
    support points in a segment's box widened by its width count, each tested against
    the samples near its foot on the segment."""
    if not np.all(widths > 0.0):
        raise ValueError("the support widths must be positive")
    gaps: NDArray[np.float64] = unsupported_stretches(
        _kernel_xy(support), _kernel_xy(starts), _kernel_xy(ends), _kernel_xy(widths)
    )
    return gaps


def _kernel_xy(values: NDArray[np.float64]) -> NDArray[np.float64]:
    """Points ``(n, 2)`` or values ``(n,)`` as the chord-check kernels take them:
    writeable C-contiguous float64 (one specialisation, the warm-up's), copied only
    when needed."""
    array = np.ascontiguousarray(values, dtype=np.float64)
    return array if array.flags.writeable else array.copy()


def _open(points: NDArray[np.float64], class_points: int, reason: str | None) -> Contour:
    return Contour(_frozen(points), False, False, 0.0, class_points, reason)


def _frozen(array: NDArray[np.float64]) -> NDArray[np.float64]:
    array = np.ascontiguousarray(array, dtype=np.float64)
    array.flags.writeable = False
    return array


def _trace_class(
    projected: NDArray[np.float64],
    members: NDArray[np.intp],
    radii: NDArray[np.float64] | None,
    on_edge: NDArray[np.bool_],
    params: ResolvedParameters,
    depth: int,
    apart: Callable[[], list[tuple[NDArray[np.intp], TracedRing]] | None] | None = None,
) -> list[tuple[NDArray[np.intp], TracedRing]]:
    """Trace one class; with local radii, look again at classes that hide a second curve.

    Local radii hold a sparse curve together, but where two sections pass close by
    they can join them into one class. Two cases are looked at again, down to
    ``depth`` times:

    - the class makes no ring (two curves side by side): it is classified again with
      radii ``SPLIT_FACTOR`` times smaller and each part traced;
    - the ring leaves a share of its class deep inside (a second wall close inside,
      as in a thin-walled tube): those inner points are classified and traced on
      their own; the ring is kept, and an inner ring that holds most of them is
      added (nesting makes it a hole).
    """
    # A class without a single virtual edge lies in the slab without crossing the plane
    # (a flat base on the build plate, say): whatever ring it makes is reported as a
    # patch, so its walk is not retried with more neighbours (a walk through a filled
    # patch backs out of nearly every point, and a wider one does it again).
    patch = params.method != "vertical" and not on_edge[members].any()

    def walk(reach: float | NDArray[np.float64]) -> TracedRing:
        return trace_contour(
            projected[members],
            neighbors=params.neighbors,
            max_step=reach,
            stop_distance=params.stop_distance,
            min_width=SLIVER_SPACINGS * params.point_spacing,
            attempts=1 if patch else None,
        )

    # Each point steps within its own radius (a step joins two points within both, as
    # the classes are joined: a sparse stretch is walked with long steps, a dense one
    # with short ones, shorter than r where the points are denser than r assumes).
    traced = walk(params.cluster_distance if radii is None else radii[members])
    # Where the walk fails or leaves points deep inside, the class may be several
    # curves side by side: ``apart`` (the top class's ``_curves_apart``) splits it.
    if apart is not None and not traced.closed:
        split, apart = apart(), None  # (tried once)
        if split is not None:
            return split
    # The class holds together by its points' own radii: where the walk fails, it may
    # step as far as its sparsest point's radius (a sparse stretch beside a dense one).
    widest = _reach(radii, members, params)
    top = depth == SPLIT_DEPTH  # not for the parts of a split class or an inner wall
    if not traced.closed and top and not patch and widest > WIDER_STEP * params.cluster_distance:
        wider = walk(widest)
        traced = wider if wider.closed else traced
    if radii is None or depth == 0 or len(members) < 6:
        return [(members, traced)]
    if traced.closed:
        inside, d = _inside_and_depth(projected[members], traced)
        inner = members[inside & (d > INNER_WALL_SPACINGS * params.point_spacing)]
        if len(inner) <= INNER_WALL_SHARE * len(members):
            return [(members, traced)]
        split = apart() if apart is not None else None
        if split is not None:
            return split
        walls = [
            (part, ring)
            for part, ring in _trace_subclasses(projected, inner, radii, on_edge, params, depth)
            if ring.closed
            and len(part) >= INNER_WALL_HOLD * len(inner)
            and on_edge[part].mean() >= INNER_WALL_EDGE_SHARE
            and abs(signed_area(ring.points)) >= INNER_WALL_AREA * abs(signed_area(traced.points))
            and _median_depth(projected[part], ring.points) <= params.point_spacing
        ]
        if not walls:
            hole = _hole_wall(projected, members, traced.points, d, on_edge, inner, params)
            walls = [] if hole is None else [hole]
        # Only a coherent inner wall counts: scattered bits inside are left as they were.
        return [(members, traced), *walls] if walls else [(members, traced)]
    smaller = radii.copy()
    smaller[members] *= SPLIT_FACTOR
    parts = _trace_subclasses(projected, members, smaller, on_edge, params, depth)
    # Splitting helps only where it finds a ring: an open curve (a one-sided scan)
    # stays one open curve instead of a spray of fragments.
    if len(parts) > 1 and any(ring.closed for _, ring in parts):
        return parts
    return [(members, traced)]


def _inside_and_depth(
    points: NDArray[np.float64], traced: TracedRing
) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
    """Which of a class's points ``(m, 2)`` lie inside its closed ring, and every
    point's distance to it ``(m,)``; what the ring's judge found is not found again."""
    if traced.inside is None or traced.outside_depth is None:
        return points_in_ring(points, traced.points), distances_to_segments(
            points, *ring_edges(traced.points)
        )
    depth = np.empty(len(points))
    depth[~traced.inside] = traced.outside_depth
    if traced.inside.any():
        depth[traced.inside] = distances_to_segments(
            points[traced.inside], *ring_edges(traced.points)
        )
    return traced.inside, depth


def _trace_subclasses(
    projected: NDArray[np.float64],
    members: NDArray[np.intp],
    radii: NDArray[np.float64],
    on_edge: NDArray[np.bool_],
    params: ResolvedParameters,
    depth: int,
) -> list[tuple[NDArray[np.intp], TracedRing]]:
    labels = classify_points(
        projected[members], cluster_distance=params.cluster_distance, radii=radii[members]
    )
    order = np.argsort(labels, kind="stable")
    parts = []
    for part in np.split(order, np.flatnonzero(np.diff(labels[order])) + 1):
        parts.extend(_trace_class(projected, members[part], radii, on_edge, params, depth - 1))
    return parts


def _hole_wall(
    projected: NDArray[np.float64],
    members: NDArray[np.intp],
    ring: NDArray[np.float64],
    depth: NDArray[np.float64],
    on_edge: NDArray[np.bool_],
    inner: NDArray[np.intp],
    params: ResolvedParameters,
) -> tuple[NDArray[np.intp], TracedRing] | None:
    """An inner wall too close to the outer one to be a class of its own, as a hole.

    Walls a few spacings apart share one class, and the outer ring dips onto the inner
    wall where the outer one has a gap, which breaks the inner points into arcs. So
    the class (without the outer ring's vertices) is walked once more around the
    empty middle (see ``trace_hole``), from the first point met going west from the
    inner points' centre, if no class point lies within r of it. The ring counts
    if it lies inside the outer ring, on average a few spacings from it (a second
    wall, not the first one seen from inside), encloses a share of its area, and its
    points (the class points nearer to it than to the outer ring) cross the plane and
    line it about as densely as the outer ring's points line that one.

    Parameters
    ----------
    projected : (k, 2) float64
    members : (m,) intp, the class
    ring : (L, 2) float64, the class's outer ring
    depth : (m,) float64, each member's distance to ``ring``
    on_edge : (k,) bool
    inner : (j,) intp, the members inside ``ring``, deeper than a wall's thickness
    params : ResolvedParameters
    """
    points = projected[members]
    on_ring = np.isin(_rows(points), _rows(ring))
    keep = np.flatnonzero(~on_ring)
    # The seed: the first point met going west from the inner points' centre (the
    # middle of the hole when the inner points line it), within a band of r.
    cx, cy = projected[inner].mean(axis=0)
    if float(np.hypot(points[:, 0] - cx, points[:, 1] - cy).min()) < params.cluster_distance:
        return None  # the inner points fill the middle: no hole to walk around
    rest = points[keep]
    west = np.flatnonzero(
        (rest[:, 0] < cx) & (np.abs(rest[:, 1] - cy) <= params.cluster_distance / 2)
    )
    if len(keep) < 3 or len(west) == 0:
        return None
    seed = west[np.argmax(rest[west, 0])]
    far = 0.49 * float(np.ptp(projected[inner], axis=0).max())
    hole = trace_hole(
        rest,
        int(seed),
        neighbors=params.neighbors * HOLE_NEIGHBORS,
        max_step=params.cluster_distance,
        stop_distance=params.stop_distance,
        far=far,
    )
    if not hole.closed:
        return None
    spacing = params.point_spacing
    gap = distances_to_segments(hole.points, *ring_edges(ring))
    if float(np.median(gap)) < INNER_WALL_SPACINGS * spacing:
        return None  # the same wall seen from inside
    if abs(signed_area(hole.points)) < INNER_WALL_AREA * abs(signed_area(ring)):
        return None
    if not shapely.Polygon(ring).contains(shapely.Polygon(hole.points)):
        return None
    nearer = members[distances_to_segments(points, *ring_edges(hole.points)) < depth]
    if len(nearer) == 0 or on_edge[nearer].mean() < INNER_WALL_EDGE_SHARE:
        return None
    # A wall is sampled about as densely as the one around it; a ring strung between
    # stray points inside a sparse section is not.
    density = len(nearer) / ring_perimeter(hole.points)
    if density < HOLE_DENSITY * (len(members) - len(nearer)) / ring_perimeter(ring):
        return None
    return nearer, hole


def _rows(points: NDArray[np.float64]) -> NDArray[np.void]:
    """Each row of ``(n, 2)`` float64 as one opaque value (for exact row matching)."""
    contiguous = np.ascontiguousarray(points, dtype=np.float64)
    return contiguous.view(np.dtype((np.void, 16))).ravel()


def _is_patch(members: NDArray[np.float64], ring: NDArray[np.float64], spacing: float) -> bool:
    """True when a class fills its ring instead of lining it (median depth > a few s)."""
    return _median_depth(members, ring) > PATCH_DEPTH_SPACINGS * spacing


def _median_depth(members: NDArray[np.float64], ring: NDArray[np.float64]) -> float:
    """Median distance from a class's points ``(m, 2)`` to its ring ``(L, 2)``."""
    d = distances_to_segments(members, *ring_edges(ring))
    return float(np.median(d))
