"""One minimum-angle contour per class (paper III, Algorithm 1, made robust)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import shapely
from numpy.typing import NDArray

from slicer_core import _opening_kernel, _trace_kernel
from slicer_core.accuracy import distances_to_segments
from slicer_core.topology import points_in_ring, ring_edges, ring_perimeter, signed_area

_GROWTH = 4  # the widest walk looks at this many times K neighbours first
_ATTEMPTS = 3  # walks per class, K doubling each time
_MIN_TURN = np.deg2rad(30.0)  # sharper right hairpins are tried last
_STRAY_FRACTION = 0.01  # a ring may leave at most this share of its class outside
_HOLE_BACKTRACKS = 16  # ... plus one per 16 points: then the walk around a hole gives up
# An outer walk that backs out of more dead ends than this plus one per 8 points is
# wandering through a filled patch (a flat face lying in the band): it gives up, which
# bounds its cost (a plate's top face took 134 s for one layer before).
_OUTER_BACKTRACKS = 32
# A closed walk whose two sides run along the same points (its polygon thinner than
# min_width) over more than this share of its length went out along an open curve and
# back: around the free end of a one-sided scan's arm before a chord closed it
# (bunny-scan.ply, 40 layers: 0.26 and 0.45 of such rings), or all the way round a
# closed curve with a gap it could not step across (horse patchy t6 layer 40: a
# doubled outline of IoU 0.05). Rings of sections measured in the patchy benchmark:
# under 0.1 but for a few thin ones (0.15 to 0.68).
_DOUBLED_SHARE = 0.2
_DOUBLED_REACH = 2.5


@dataclass(frozen=True)
class TracedRing:
    """A traced ring: vertices in walking order (counter-clockwise for an outer boundary).

    Attributes
    ----------
    points : (L, 2) float64
        Vertices, the first not repeated at the end.
    closed : bool
    reason : str or None
        Why the ring is open, None when closed.
    inside : (m,) bool or None
        For a ring closed by ``trace_contour``: which class points lie inside it
        (``points_in_ring``), as its judge found them, so that they need not be
        found again.
    outside_depth : (m - inside.sum(),) float64 or None
        ... and the distances of the others to the ring (``distances_to_segments``).
    """

    points: NDArray[np.float64]
    closed: bool
    reason: str | None
    inside: NDArray[np.bool_] | None = field(default=None, repr=False, compare=False)
    outside_depth: NDArray[np.float64] | None = field(default=None, repr=False, compare=False)


def trace_contour(
    points: NDArray[np.float64],
    *,
    neighbors: int,
    max_step: float | NDArray[np.float64],
    stop_distance: float,
    min_width: float = 0.0,
    attempts: int | None = None,
) -> TracedRing:
    """Trace the outer boundary of one class of projected points.

    Algorithm 1 of the paper: the seed is the point of minimum x; from each point the
    next is, among its K nearest, the one of minimum angle measured from ``-e1``
    through ``e2 = e1 x Z`` (formulas 8, 9), with a virtual previous point that makes
    the first heading ``-y``, so an outer boundary is walked counter-clockwise. The
    walk stops within ``stop_distance`` of the seed (or on reaching it). Beyond the
    paper, so that it terminates with a simple ring: no point is used twice, a step
    whose edge would cross the ring built so far is rejected, K grows (then all points
    are tried) when no candidate is left, a dead end is backed out of, and the number
    of steps is bounded by twice the number of points.

    Parameters
    ----------
    points : (m, 2) float64
        The class's unique projected points.
    neighbors : int
        K, neighbours tried first.
    max_step : float or (m,) float64
        Longest step of the first try (the class threshold r: the class is connected
        by steps shorter than r, so a step that long always exists), or each point's
        own r (local radii: a step joins two points within both their radii, as the
        classes are joined, so a sparse stretch is walked with long steps and a dense
        one with short ones). The wider tries after a dead end reach 2, 4 and 8 times
        the shortest r (at least the point's own).
    stop_distance : float
        epsilon of Algorithm 1.
    min_width : float
        A closed ring thinner than this on average (twice its area over its
        perimeter) is a sliver around an open arc or a stray clump, returned open;
        so is one thinner than this along more than a fifth of its length (a walk out
        along an open curve and back).
    attempts : int, optional
        Walks at most (default 3), K doubling after a walk that gives no acceptable
        ring.

    Returns
    -------
    TracedRing
        Closed rings are simple polygons with at least three vertices.
    """
    points = np.ascontiguousarray(points, dtype=np.float64)
    m = len(points)
    if m < 3:
        return TracedRing(points.copy(), False, f"class has {m} point(s), a ring needs 3")
    k_max = min(m - 1, max(neighbors * _GROWTH, neighbors + 1))
    k = int(min(neighbors, k_max))
    steps = _steps(max_step, m)
    attempt = TracedRing(points[:0], False, "not traced")
    for _ in range(_ATTEMPTS if attempts is None else max(1, attempts)):
        path, status = _walk(
            points, k, steps, stop_distance, max_backtracks=_OUTER_BACKTRACKS + m // 8
        )
        attempt = _judge(points, points[path], status, steps, min_width)
        if attempt.closed or k >= k_max:
            return attempt
        k = min(k_max, 2 * k)  # a wrong ring or a stall: look wider and walk again
    return attempt


def trace_hole(
    points: NDArray[np.float64],
    seed: int,
    *,
    neighbors: int,
    max_step: float,
    stop_distance: float,
    far: float,
) -> TracedRing:
    """Trace the boundary of an empty region (a hole) inside a class, from its west side.

    The walk of :func:`trace_contour` mirrored: it starts at ``seed``, a class point
    with the hole to its east, heading ``+y``, so the hole stays on its right, the side
    an outer walk keeps outside; the minimum-angle rule then hugs the hole's edge and
    the walk goes round it clockwise. Accepted only as a simple ring with (almost) no
    class point deeper inside than ``max_step``.

    Parameters
    ----------
    points : (m, 2) float64
        The class's points.
    seed : int
        Index of the first point.
    neighbors, max_step, stop_distance
        As for :func:`trace_contour`.
    far : float
        The walk may close only after getting this far from the seed (about half the
        hole's extent).

    Returns
    -------
    TracedRing
        Walked clockwise when closed.
    """
    points = np.ascontiguousarray(points, dtype=np.float64)
    m = len(points)
    if m < 3:
        return TracedRing(points.copy(), False, f"class has {m} point(s), a ring needs 3")
    # A walk around a real hole follows its wall; one that keeps backing out of dead
    # ends is wandering through a filled region (and costs as much as all its points).
    path, status = _walk(
        points,
        int(min(neighbors, m - 1)),
        _steps(max_step, m),
        stop_distance,
        seed=seed,
        far=far,
        max_backtracks=_HOLE_BACKTRACKS + m // 16,
    )
    ring = points[path]
    if status != _trace_kernel.CLOSED or len(ring) < 3 or signed_area(ring) == 0.0:
        return TracedRing(ring, False, "the walk around the hole did not close")
    if not shapely.LinearRing(ring).is_simple:
        return TracedRing(ring, False, "the walk around the hole closed into a non-simple ring")
    inside = points_in_ring(points, ring)
    if inside.any():
        deep = distances_to_segments(points[inside], *ring_edges(ring)) > max_step
        if int(deep.sum()) > _STRAY_FRACTION * m:
            return TracedRing(ring, False, "the ring around the hole encloses class points")
    return TracedRing(ring, True, None)


def _steps(max_step: float | NDArray[np.float64], m: int) -> NDArray[np.float64]:
    """Each point's step limit r as the kernel takes it: (m,) C-contiguous float64."""
    steps = np.empty(m, dtype=np.float64)
    steps[:] = max_step
    return steps


def _median(values: NDArray[np.float64]) -> float:
    """``np.median`` of ``(m,)`` float64 values, m >= 1 (the same value, from the same
    partition), without its overhead (0.1 ms a call, 5 % of a thin-layer slice)."""
    middle = len(values) // 2
    if len(values) % 2:
        return float(np.partition(values, middle)[middle])
    low, high = np.partition(values, (middle - 1, middle))[middle - 1 : middle + 1]
    return float((low + high) / 2.0)


def _walk(
    points: NDArray[np.float64],
    k: int,
    steps: NDArray[np.float64],
    stop_distance: float,
    *,
    seed: int = -1,
    far: float = -1.0,
    max_backtracks: int = -1,
) -> tuple[NDArray[np.int64], int]:
    """One walk of the kernel: ``(path, status)``; -1 picks the outer walk's defaults."""
    extent = float((points.max(axis=0) - points.min(axis=0)).max())  # np.ptp's value
    # The kernel's grids: cells of the typical r (a query spans ceil(r / cell) cells).
    cell = max(_median(steps), extent / 2048.0, 1e-12)
    path: NDArray[np.int64]
    path, status = _trace_kernel.trace(
        points,
        k,
        steps,
        float(steps.min()),
        float(stop_distance),
        cell,
        _MIN_TURN,
        int(seed),
        float(far),
        int(max_backtracks),
    )
    return path, int(status)


def _judge(
    points: NDArray[np.float64],
    ring: NDArray[np.float64],
    status: int,
    steps: NDArray[np.float64],
    min_width: float,
) -> TracedRing:
    """Accept a closed walk only if it is a simple ring that encloses its class."""
    if status == _trace_kernel.STALLED:
        return TracedRing(ring, False, "the walk found no admissible next point")
    if status != _trace_kernel.CLOSED:
        return TracedRing(ring, False, "the walk did not return to its seed within the step limit")
    area = signed_area(ring) if len(ring) >= 3 else 0.0
    if area == 0.0:
        return TracedRing(ring, False, "the ring closed with fewer than 3 points")
    if not shapely.LinearRing(ring).is_simple:
        return TracedRing(ring, False, "the walk closed on itself into a non-simple ring")
    width = 2.0 * abs(area) / ring_perimeter(ring)
    if width < min_width:
        return TracedRing(ring, False, f"the ring is a sliver {width:.3g} wide, not a section")
    doubled = _doubled_over(ring, min_width / 2.0) if min_width > 0.0 else 0.0
    if doubled > _DOUBLED_SHARE:
        return TracedRing(
            ring, False, f"the ring doubles back along its points over {doubled:.0%} of its length"
        )
    inside = points_in_ring(points, ring)
    outside = ~inside
    depth = np.zeros(0)
    if outside.any():
        depth = distances_to_segments(points[outside], *ring_edges(ring))
        stray = int((depth > steps[outside]).sum())
        if stray > _STRAY_FRACTION * len(points):
            return TracedRing(
                ring, False, f"the ring left {stray} of {len(points)} class points outside"
            )
    return TracedRing(ring, True, None, inside, depth)


def _doubled_over(ring: NDArray[np.float64], half: float) -> float:
    """``_doubled_share`` where it may exceed ``_DOUBLED_SHARE``, else a bound under it.

    The numba bound (``_opening_kernel.uncertain_share``: the share of edges whose
    midpoints are not certainly inside the opening) settles most rings without the two
    GEOS buffers (about 1 ms a ring); only a ring it leaves above the threshold is
    measured exactly, which gives the same decision and, for a rejected ring, the
    same share in its reason.
    """
    bound = float(_opening_kernel.uncertain_share(ring, half, _DOUBLED_REACH))
    # (a bound within rounding of the threshold is measured too: sums of lengths in
    # another order may differ in their last bits)
    return bound if bound < _DOUBLED_SHARE - 1e-9 else _doubled_share(ring, half)


def _doubled_share(ring: NDArray[np.float64], half: float) -> float:
    """Share of a simple ring's length ``(L, 2)`` along stretches where its polygon is
    thinner than ``2 half``: the ring's two sides run along the same points there.

    An edge counts when its midpoint lies outside the polygon's opening (shrunk by
    ``half``, then grown by ``_DOUBLED_REACH * half``): a part thinner than ``2 half``
    vanishes when shrunk, a thicker one grows back over its boundary.
    """
    following = np.roll(ring, -1, axis=0)
    lengths = np.hypot(*(following - ring).T)
    core = shapely.Polygon(ring).buffer(-half, quad_segs=1, join_style="mitre")
    if core.is_empty:
        return 1.0
    opening = core.buffer(_DOUBLED_REACH * half, quad_segs=1)
    shapely.prepare(opening)
    middle = (ring + following) / 2.0
    far = ~shapely.contains_xy(opening, middle[:, 0], middle[:, 1])
    return float(lengths[far].sum() / lengths.sum())
