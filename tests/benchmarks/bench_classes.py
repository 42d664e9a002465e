"""Issue 9 item 2 at the class stage: do the automatic radii hold under 8x density jumps?

Run from the repository root (about 3 minutes with ``--quick``)::

    .venv/bin/python -m tests.benchmarks.bench_classes --quick
    .venv/bin/python -m tests.benchmarks.bench_classes --quick --case /patchy/

The cases, seeds and scored layers are those of ``bench_sections`` (same options). For
each scored layer the section's projected points are split into classes exactly as the
pipeline does (``layer_projection``, local radii ``cluster_radius``, ``classify_points``),
and each point is given to the nearest ring of the exact section (points farther than
``NEAR_SPACINGS`` s from every ring are strays and left out). Columns:

- ``rings``: true rings with at least ``MIN_POINTS`` points;
- ``held``: share of them whose points one class holds (at least ``HELD`` of them): a
  curve that fragments in its sparse part is not held;
- ``bridged``: share of classes that hold at least ``SHARE`` of their points from each
  of two separate true polygons (outer rings with their holes): walls bridged;
- ``need``: the largest step (in the local spacing of its ends) of the shortest tree
  that joins each ring's points, 90th percentile and maximum over the rings, split by
  dense and sparse steps (an end sparser than ``SPARSE`` point spacings): what a
  threshold must reach so that no curve fragments (the rule gives
  ``CLUSTER_DISTANCE_SPACINGS``);
- ``apart``: the distance from a ring's points to the nearest point of another ring, in
  local spacings, 10th percentile and minimum over the rings: what an isotropic
  threshold must stay under so that no two curves join.

Where ``need`` exceeds ``apart`` no isotropic radius separates the curves; only a test
along the curve (``classify_points``' tangents) can.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path

if __package__ in (None, ""):  # run as a file: make ``tests`` importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import numpy as np
import shapely
from numpy.typing import NDArray
from scipy.sparse.csgraph import minimum_spanning_tree
from scipy.spatial import cKDTree

from slicer_core.auto import CLUSTER_DISTANCE_SPACINGS, cluster_radius
from slicer_core.classify import classify_points
from slicer_core.parameters import ResolvedParameters
from slicer_core.pipeline import SlicePlan, plan_slice
from slicer_core.projection import layer_projection
from tests.bench_cases import (
    MAX_LAYERS,
    Cloud,
    Config,
    case_clouds,
    chosen_layers,
    log,
)
from tests.benchmarks.bench_sections import data_dir, machine, parse
from tests.groundtruth import mesh_sections, polygons_of

NEAR_SPACINGS = 1.0
MIN_POINTS = 5
HELD = 0.95
SHARE = 0.05
SPARSE = 1.5
TREE_SPACINGS = 40.0  # the trees join steps up to this many s (longer: a forest)


@dataclass(frozen=True)
class LayerClasses:
    """The class figures of one layer (see the module docstring)."""

    rings: int
    held: int
    classes: int
    bridged: int
    need_dense: tuple[float, ...]
    need_sparse: tuple[float, ...]
    apart: tuple[float, ...]


def layer_classes(
    plan: SlicePlan, index: int, truth: shapely.Geometry, unit: float
) -> LayerClasses | None:
    """The class figures of layer ``index`` of ``plan`` against its exact section ``truth``
    (None for a layer without points or section); ``unit`` is the benchmark's s."""
    params = plan.resolved
    b0, b1 = int(plan.band_starts[index]), int(plan.band_stops[index])
    slab = slice(int(plan.starts[index]) - b0, int(plan.stops[index]) - b0)
    if plan.local is None or not isinstance(plan.cloud, np.ndarray):
        raise ValueError("bench_classes needs an in-memory plan with automatic r")
    projected, _, spacing, _ = layer_projection(
        plan.cloud[b0:b1], slab, float(plan.heights[index]), plan.local[b0:b1], params
    )
    polygons = polygons_of(truth)
    rings = [(k, ring) for k, p in enumerate(polygons) for ring in (p.exterior, *p.interiors)]
    if len(projected) < 3 or not rings or spacing is None:
        return None
    radii = cluster_radius(spacing, params.section_band)
    labels = classify_points(projected, cluster_distance=params.cluster_distance, radii=radii)
    dots = shapely.points(projected)
    distance = np.array([shapely.distance(ring, dots) for _, ring in rings])
    owner = distance.argmin(axis=0)
    near = distance.min(axis=0) <= NEAR_SPACINGS * unit
    polygon = np.array([k for k, _ in rings])[owner]
    figures = _ring_figures(projected, spacing, owner, near, len(rings), labels, params, unit)
    counted = [c for c in np.unique(labels[near]) if np.count_nonzero(near & (labels == c))]
    bridged = sum(_spans_two(polygon[near & (labels == c)]) for c in counted)
    return LayerClasses(figures[0], figures[1], len(counted), bridged, *figures[2:])


def _spans_two(polygons: NDArray[np.intp]) -> bool:
    counts = np.bincount(polygons)
    return bool(np.count_nonzero(counts >= max(MIN_POINTS, SHARE * len(polygons))) > 1)


def _ring_figures(
    projected: NDArray[np.float64],
    spacing: NDArray[np.float64],
    owner: NDArray[np.intp],
    near: NDArray[np.bool_],
    count: int,
    labels: NDArray[np.intp],
    params: ResolvedParameters,
    unit: float,
) -> tuple[int, int, tuple[float, ...], tuple[float, ...], tuple[float, ...]]:
    sparse_from = SPARSE * params.point_spacing
    rings = held = 0
    need_dense: list[float] = []
    need_sparse: list[float] = []
    apart: list[float] = []
    for k in range(count):
        members = np.flatnonzero(near & (owner == k))
        if len(members) < MIN_POINTS:
            continue
        rings += 1
        held += int(np.bincount(labels[members]).max() >= HELD * len(members))
        grid = cKDTree(projected[members])
        tree = minimum_spanning_tree(
            grid.sparse_distance_matrix(grid, TREE_SPACINGS * unit)
        ).tocoo()
        if tree.nnz:
            ends = np.maximum(spacing[members][tree.row], spacing[members][tree.col])
            steps = tree.data / ends
            sparse = ends > sparse_from
            if (~sparse).any():
                need_dense.append(float(steps[~sparse].max()))
            if sparse.any():
                need_sparse.append(float(steps[sparse].max()))
        others = np.flatnonzero(near & (owner != k))
        if len(others):
            gaps, nearest = cKDTree(projected[others]).query(projected[members])
            scale = np.maximum(spacing[members], spacing[others][nearest])
            apart.append(float((gaps / scale).min()))
    return rings, held, tuple(need_dense), tuple(need_sparse), tuple(apart)


@dataclass(frozen=True)
class CaseClasses:
    """The class figures of one case, over its scored layers."""

    name: str
    layers: int
    rings: int
    held: float
    bridged: float
    need_dense: tuple[float, float]
    need_sparse: tuple[float, float]
    apart: tuple[float, float]


def run_case(cloud: Cloud, variant: str, ratio: float, config: Config) -> CaseClasses:
    """Plan ``cloud`` at ``t = ratio * s`` and measure the classes of the chosen layers."""
    name = f"{cloud.name}/{variant}/t{ratio:g}"
    parameters = config.parameters(
        cloud.spacing, layer_thickness=ratio * cloud.spacing, max_layers=MAX_LAYERS
    )
    plan = plan_slice(cloud.points, parameters)
    indices = chosen_layers(name, plan.layers, config)
    truths = mesh_sections(cloud.mesh, plan.heights[indices])
    found = [
        layer_classes(plan, int(i), truth, cloud.spacing)
        for i, truth in zip(indices, truths, strict=True)
    ]
    layers = [f for f in found if f is not None]
    rings = sum(f.rings for f in layers)
    classes = sum(f.classes for f in layers)
    return CaseClasses(
        name=name,
        layers=len(layers),
        rings=rings,
        held=sum(f.held for f in layers) / rings if rings else float("nan"),
        bridged=sum(f.bridged for f in layers) / classes if classes else float("nan"),
        need_dense=_upper([v for f in layers for v in f.need_dense]),
        need_sparse=_upper([v for f in layers for v in f.need_sparse]),
        apart=_lower([v for f in layers for v in f.apart]),
    )


def _upper(values: list[float]) -> tuple[float, float]:
    if not values:
        return (float("nan"), float("nan"))
    return (float(np.quantile(values, 0.9)), float(max(values)))


def _lower(values: list[float]) -> tuple[float, float]:
    if not values:
        return (float("inf"), float("inf"))
    return (float(np.quantile(values, 0.1)), float(min(values)))


def line(figures: CaseClasses) -> str:
    """One table row."""
    dense = "{:5.1f} {:5.1f}".format(*figures.need_dense)
    sparse = "{:5.1f} {:5.1f}".format(*figures.need_sparse)
    apart = "{:5.1f} {:5.1f}".format(*figures.apart)
    return (
        f"{figures.name:30s} {figures.layers:4d} {figures.rings:5d} {figures.held:6.1%} "
        f"{figures.bridged:8.1%}   {dense}   {sparse}   {apart}"
    )


HEADER = (
    f"{'case':30s} {'lay':>4s} {'rings':>5s} {'held':>6s} {'bridged':>8s}   "
    "need dense    need sparse    apart\n"
    f"{'':30s} {'':4s} {'':5s} {'':6s} {'':8s}   {'q90':>5s} {'max':>5s}   "
    f"{'q90':>5s} {'max':>5s}   {'q10':>5s} {'min':>5s}"
)


def main(argv: list[str] | None = None) -> int:
    """Print the class figures of every case ``bench_sections`` would run (no verdict)."""
    config, _ = parse(argv)
    print(machine())
    print(f"rule: r = {CLUSTER_DISTANCE_SPACINGS:g} local spacings (auto.cluster_radius)")
    started = time.perf_counter()
    rows = []
    for case in case_clouds(config, data_dir()):
        for ratio in case.ratios:
            rows.append(run_case(case.cloud, case.variant, ratio, config))
            log(f"   {line(rows[-1])}")
    print(HEADER)
    for row in rows:
        print(line(row))
    print(f"total {time.perf_counter() - started:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
