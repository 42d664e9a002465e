"""The judge's shortcuts against what they replace: the doubled-ring bound
(``_opening_kernel``) against GEOS's buffers, the walk's median, the inner-wall check's
reuse of the judge's distances."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator

import numpy as np
import pytest
import shapely

from slicer_core import contour
from slicer_core._opening_kernel import sure_edges, uncertain_share
from slicer_core.accuracy import distances_to_segments
from slicer_core.contour import _median, trace_contour
from slicer_core.sections import _inside_and_depth
from slicer_core.topology import points_in_ring, ring_edges

Ring = tuple[np.ndarray, float]


def _opening(ring: np.ndarray, half: float) -> shapely.Geometry | None:
    """The oracle: the ring's polygon shrunk by ``half`` (mitre) and grown by 2.5 half
    (round, one segment a quarter), as contour's GEOS check builds it; None if empty."""
    core = shapely.Polygon(ring).buffer(-half, quad_segs=1, join_style="mitre")
    return None if core.is_empty else core.buffer(contour._DOUBLED_REACH * half, quad_segs=1)


def _noisy_ellipse(rng: np.random.Generator) -> np.ndarray:
    n = int(rng.integers(6, 300))
    angles = np.sort(rng.uniform(0.0, 2.0 * math.pi, n))
    radius = 1.0 + rng.uniform(0.0, 0.08) * rng.standard_normal(n)
    return np.c_[radius * np.cos(angles), rng.uniform(0.05, 1.0) * radius * np.sin(angles)]


def _star(rng: np.random.Generator) -> np.ndarray:
    """Spikes and notches: sharp corners on both sides (mitres, cut corners)."""
    n = int(rng.integers(5, 120))
    angles = np.sort(rng.uniform(0.0, 2.0 * math.pi, n))
    return np.c_[np.cos(angles), np.sin(angles)] * rng.uniform(0.4, 1.6, n)[:, None]


def _armed(rng: np.random.Generator) -> np.ndarray:
    """A disc with a thin arm out and back (two sides closer than a few halves)."""
    n = int(rng.integers(10, 200))
    gap = rng.uniform(0.05, 0.5)
    angles = np.linspace(gap, 2.0 * math.pi - gap, n)
    k = int(rng.integers(2, 60))
    x = np.linspace(math.cos(gap), 1.0 + rng.uniform(0.3, 3.0), k)
    y = math.sin(gap) * rng.uniform(0.1, 1.0)
    arm = np.vstack([np.c_[x, np.full(k, -y)], np.c_[x[::-1], np.full(k, y)]])
    ring = np.vstack([np.c_[np.cos(angles), np.sin(angles)], arm])
    return ring + rng.normal(0.0, 0.003, ring.shape)


def _traced(rng: np.random.Generator) -> np.ndarray:
    """A ring walked by trace_contour around seeded samples of a wobbly annulus' outside."""
    n = int(rng.integers(40, 400))
    angles = rng.uniform(0.0, 2.0 * math.pi, n)
    wobble = 1.0 + 0.2 * np.sin(int(rng.integers(2, 7)) * angles + rng.uniform(0, 6))
    radius = wobble * rng.uniform(0.9, 1.0, n)
    points = np.c_[radius * np.cos(angles), radius * np.sin(angles)]
    traced = trace_contour(points, neighbors=8, max_step=0.5, stop_distance=0.05)
    return traced.points if traced.closed else _noisy_ellipse(rng)


SHAPES: tuple[Callable[[np.random.Generator], np.ndarray], ...] = (
    _noisy_ellipse,
    _star,
    _armed,
    _traced,
)


def _rings(
    count: int,
    seed: int,
    shapes: tuple[Callable[[np.random.Generator], np.ndarray], ...] = SHAPES,
    halves: tuple[float, float] = (0.1, 2.0),
) -> Iterator[Ring]:
    """Seeded simple rings of the shapes in turn, either orientation, with half from
    ``halves[0]`` to ``halves[1]`` times their median edge length."""
    rng = np.random.default_rng(seed)
    made = 0
    while made < count:
        ring = np.ascontiguousarray(shapes[made % len(shapes)](rng), dtype=np.float64)
        if len(ring) < 3 or not shapely.LinearRing(ring).is_simple:
            continue
        if rng.random() < 0.5:
            ring = np.ascontiguousarray(ring[::-1])
        edges = np.hypot(*(np.roll(ring, -1, axis=0) - ring).T)
        made += 1
        yield ring, float(np.median(edges) * rng.uniform(*halves))


def test_sure_midpoints_lie_well_inside_the_geos_opening() -> None:
    # Every edge the kernel calls sure has its midpoint inside GEOS's opening, by a
    # clear margin (a quarter of half; GEOS moves its input by at most 1 % of the
    # buffer distance when it simplifies it).
    for ring, half in _rings(1200, seed=7):
        sure = sure_edges(ring, half, contour._DOUBLED_REACH)
        if not sure.any():
            continue
        opening = _opening(ring, half)
        assert opening is not None, "a sure edge on a ring whose core is empty"
        middle = (ring[sure] + np.roll(ring, -1, axis=0)[sure]) / 2.0
        assert shapely.contains_xy(opening, middle[:, 0], middle[:, 1]).all()
        depth = shapely.distance(opening.boundary, shapely.points(middle))
        assert depth.min() > 0.25 * half


@pytest.mark.parametrize("seed", [1, 2])
def test_the_judge_decides_as_the_geos_share(seed: int) -> None:
    # contour's check (the kernel's bound, GEOS only above the threshold) rejects
    # exactly the rings the GEOS share rejects, with the same share in the reason.
    for ring, half in _rings(600, seed=seed):
        exact = contour._doubled_share(ring, half)
        bound = uncertain_share(ring, half, contour._DOUBLED_REACH)
        assert bound >= exact - 1e-12
        checked = contour._doubled_over(ring, half)
        assert (checked > contour._DOUBLED_SHARE) == (exact > contour._DOUBLED_SHARE)
        if exact > contour._DOUBLED_SHARE:
            assert checked == exact


def test_most_traced_rings_are_settled_without_geos() -> None:
    # Rings as the walks make them (edges 2.5 to 20 halves long, as measured on the
    # rings of horse, dragon, bunny and the scans): the kernel's bound alone settles
    # them, so the judge runs no GEOS buffer for them.
    rings = _rings(300, seed=3, shapes=(_traced,), halves=(0.05, 0.4))
    reach, share = contour._DOUBLED_REACH, contour._DOUBLED_SHARE
    settled = [uncertain_share(ring, half, reach) <= share for ring, half in rings]
    assert np.mean(settled) > 0.85


def test_a_wide_ring_is_settled_without_geos_and_a_thin_arm_is_not() -> None:
    # A circle of 60 points (edges 0.105), half 0.02: every edge sure; a 6-radius
    # arm thinner than 2 half out of its side: at least its length uncertain.
    angles = np.linspace(0.0, 2.0 * math.pi, 60, endpoint=False)
    circle = np.c_[np.cos(angles), np.sin(angles)]
    assert uncertain_share(circle, 0.02, contour._DOUBLED_REACH) == 0.0
    x = np.linspace(1.0, 7.0, 60)
    arm = np.vstack([np.c_[x, np.full(60, -0.015)], np.c_[x[::-1], np.full(60, 0.015)]])
    keep = (np.abs(circle[:, 1]) > 0.06) | (circle[:, 0] < 0.0)
    start = int(np.flatnonzero(~keep)[-1]) + 1  # after the gap around angle 0
    body = np.roll(circle, -start, axis=0)[np.roll(keep, -start)]
    ring = np.ascontiguousarray(np.vstack([body, arm]))
    assert shapely.LinearRing(ring).is_simple
    share = contour._doubled_share(ring, 0.02)
    assert share > 0.5
    assert uncertain_share(ring, 0.02, contour._DOUBLED_REACH) >= share - 1e-12


def test_the_walks_median_is_numpys() -> None:
    rng = np.random.default_rng(5)
    for size in [*range(1, 40), 365, 366, 3201]:
        values = rng.random(size) * 10.0 ** rng.uniform(-6, 3)
        if size % 3 == 0:
            values = np.round(values, 2)  # ties
        assert _median(values) == float(np.median(values))


def test_the_inner_wall_check_gets_the_judges_inside_and_depths() -> None:
    # A ring closed by trace_contour carries its class points' inside flags and the
    # outside ones' distances: with the inside ones' added, the same arrays as
    # computed afresh (bit for bit).
    rng = np.random.default_rng(9)
    angles = rng.uniform(0.0, 2.0 * math.pi, 400)
    radius = np.where(rng.random(400) < 0.7, 1.0, 0.8) + rng.normal(0.0, 0.01, 400)
    points = np.c_[radius * np.cos(angles), radius * np.sin(angles)]
    traced = trace_contour(points, neighbors=8, max_step=0.3, stop_distance=0.05, min_width=0.02)
    assert traced.closed and traced.inside is not None
    inside, depth = _inside_and_depth(points, traced)
    assert inside.any() and not inside.all()
    assert np.array_equal(inside, points_in_ring(points, traced.points))
    assert np.array_equal(depth, distances_to_segments(points, *ring_edges(traced.points)))
