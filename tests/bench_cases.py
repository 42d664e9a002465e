"""The section benchmark's cases (issue 9): clouds, one config, slicing and scoring a case."""

from __future__ import annotations

import sys
import time
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh
from numpy.typing import NDArray
from shapely.geometry.base import BaseGeometry

from slicer_core.parameters import SliceParameters
from slicer_core.pipeline import plan_slice, slice_layers, slice_point_cloud
from slicer_core.result import Contour, Layer
from tests.groundtruth import (
    area_spacing,
    compare_layer,
    load_model,
    median_spacing,
    mesh_sections,
    sample_patchy,
    sample_surface,
)
from tests.procedural import GENERATORS
from tests.validity import LayerValidity, check_layer, layer_summary

POINTS = 100_000
RATIOS = (6.0, 1.0, 0.3, 0.1)
PATCHY_RATIOS = (1.0, 3.0, 6.0)
PATCHY_DENSITY = 8.0
PATCHY_NOISE = 0.15
REAL_LAYERS = (40, 200)
SLOW_FACTOR = 3.0
MAX_LAYERS = 1_000_000
SLIVER_SPACINGS = 2.0

#: issue 9's targets
CLEAN_IOU, CLEAN_COUNT = 0.97, 0.95
PATCHY_IOU, PATCHY_COUNT = 0.95, 0.90

#: Each real file's up axis (MANIFEST.md): the build direction it is sliced along.
#: pcl-milk and pcl-colored-cloud are in a camera frame (y down); gymball is ARKit (y up).
REAL_UP: dict[str, tuple[float, float, float]] = {
    "bunny.ply": (0, 1, 0),
    "bunny-scan.ply": (0, 1, 0),
    "pcl-bunny.pcd": (0, 1, 0),
    "pcl-milk.pcd": (0, -1, 0),
    "pcl-colored-cloud.pcd": (0, -1, 0),
    "cat.off": (0, 0, 1),
    "teapot.obj": (0, 1, 0),
    "horse.ply": (0, 0, 1),
    "fertility.off": (0, 1, 0),
    "dragon.ply": (0, 1, 0),
    "featuretype.stl": (0, 0, 1),
    "lidar-simple.las": (0, 0, 1),
    "gymball.xyz": (0, 1, 0),
}


@dataclass(frozen=True)
class Config:
    """What one run does."""

    models: tuple[str, ...]
    seeds: int
    families: tuple[str, ...]
    ratios: tuple[float, ...]
    patchy_ratios: tuple[float, ...]
    full: int
    sample: int
    filters: tuple[str, ...]
    png: Path | None
    png_worst: int
    png_real_all: bool
    overrides: tuple[tuple[str, str], ...] = ()
    validity_all: bool = False
    first_seed: int = 0

    def parameters(self, spacing: float, **fixed: object) -> SliceParameters:
        """``SliceParameters(**fixed)`` with the ``--param`` overrides (``sp`` = spacing)."""
        values = {"z_origin": "source", **fixed}  # truths are in the input frame
        for name, text in self.overrides:
            values[name] = override_value(name, text, spacing)
        return SliceParameters(**values)  # type: ignore[arg-type]

    def wants(self, name: str) -> bool:
        """True when case ``name`` passes the ``--case`` filters."""
        return not self.filters or any(f in name for f in self.filters)


@dataclass(frozen=True)
class Cloud:
    """A 100k-point cloud sampled from a watertight mesh (+z up)."""

    name: str
    mesh: trimesh.Trimesh
    points: NDArray[np.float64]
    spacing: float


@dataclass
class CaseFigures:
    """The figures of one case.

    ``layers`` in the plan, ``scored`` against exact sections (all, or a seeded
    subset), ``checked`` for validity (the scored ones, or all with
    ``Config.validity_all``); ``open_per_layer`` open curves per scored layer;
    ``mean_iou``, ``count_match`` (share of layers with the truth's ring count),
    ``valid`` (share of checked layers), ``boundary`` (pooled mean distance from our
    closed rings to the true boundary, in s); ``seconds`` to plan and slice the scored
    layers; ``invalid`` counts the invalid layers by reason; ``worst`` describes the
    three layers of lowest IoU.
    """

    name: str
    model: str
    variant: str
    ratio: float
    layers: int
    scored: int
    checked: int
    open_per_layer: float
    mean_iou: float
    count_match: float
    valid: float
    boundary: float
    seconds: float
    invalid: dict[str, int] = field(default_factory=dict)
    worst: list[str] = field(default_factory=list)


@dataclass
class RealFigures:
    """Validity of one real file at one layer count.

    ``closed`` and ``open`` count contours over all layers; ``slivers`` the closed
    rings narrower on average than ``SLIVER_SPACINGS`` nearest-neighbour spacings
    (they would print as solid walls: issue 9 saw them on one-sided scans).
    """

    name: str
    points: int
    layers: int
    valid: float
    closed: int
    open: int
    slivers: int
    seconds: float
    invalid: dict[str, int] = field(default_factory=dict)
    examples: list[str] = field(default_factory=list)


_INT_FIELDS = {"neighbors", "layers", "max_layers"}


def override_value(name: str, text: str, spacing: float) -> object:
    """The value of ``--param name=text``: an int, a float, ``N sp`` or a string."""
    if name in _INT_FIELDS:
        return int(text)
    if text.endswith("sp"):
        return float(text[:-2]) * spacing
    try:
        return float(text)
    except ValueError:
        return text


# --------------------------------------------------------------------------- clouds


def meshes(config: Config, folder: Path | None) -> Iterator[tuple[str, trimesh.Trimesh]]:
    """The benchmark's watertight meshes, +z up: real models, then procedural shapes."""
    for model in config.models:
        if folder is None:
            log(f"skip {model}: real models not found (set SLICER_TEST_DATA)")
            continue
        yield model, load_model(folder, model)
    for family in config.families:
        for seed in range(config.first_seed, config.first_seed + config.seeds):
            yield f"{family}-{seed}", GENERATORS[family](seed)


def clean_cloud(name: str, mesh: trimesh.Trimesh, seed: int = 0) -> Cloud:
    """``POINTS`` area-weighted samples."""
    points = sample_surface(mesh, POINTS, seed=seed)
    return Cloud(name, mesh, points, area_spacing(mesh, POINTS))


def patchy_cloud(name: str, mesh: trimesh.Trimesh, seed: int = 0) -> Cloud:
    """Patches ``PATCHY_DENSITY`` times sparser, plus noise ``PATCHY_NOISE`` s."""
    points, _ = sample_patchy(mesh, POINTS, seed=seed, ratio=PATCHY_DENSITY)
    spacing = area_spacing(mesh, POINTS)
    rng = np.random.default_rng([seed, 3])
    noisy = points + rng.normal(scale=PATCHY_NOISE * spacing, size=points.shape)
    return Cloud(name, mesh, noisy, spacing)


# --------------------------------------------------------------------------- cases


@dataclass(frozen=True)
class CaseCloud:
    """One cloud of the benchmark: its ratios asked for and whether its time is."""

    name: str
    variant: str
    cloud: Cloud
    ratios: list[float]
    timed: bool


def case_clouds(config: Config, folder: Path | None) -> Iterator[CaseCloud]:
    """Every (shape, variant) cloud the config asks for, made only when it is asked for."""
    for name, mesh in meshes(config, folder):
        for variant, make, ratios in (
            ("clean", clean_cloud, config.ratios),
            ("patchy", patchy_cloud, config.patchy_ratios),
        ):
            wanted = [r for r in ratios if config.wants(f"{name}/{variant}/t{r:g}")]
            timed = config.wants(f"{name}/{variant}/time")
            if wanted or timed:
                yield CaseCloud(name, variant, make(name, mesh, config.first_seed), wanted, timed)


def chosen_layers(name: str, total: int, config: Config) -> NDArray[np.intp]:
    """Every layer index, or a subset of ``config.sample`` seeded by the case name."""
    if total <= config.full:
        return np.arange(total)
    rng = np.random.default_rng(zlib.crc32(name.encode()))
    return np.sort(rng.choice(total, size=min(config.sample, total), replace=False))


def run_case(
    cloud: Cloud, variant: str, ratio: float, config: Config
) -> tuple[CaseFigures, list[Layer], list[BaseGeometry], list[LayerValidity], list[float]]:
    """Slice ``cloud`` with ``t = ratio * s`` and score the chosen layers (and their IoU)."""
    name = f"{cloud.name}/{variant}/t{ratio:g}"
    parameters = config.parameters(
        cloud.spacing, layer_thickness=ratio * cloud.spacing, max_layers=MAX_LAYERS
    )
    started = time.perf_counter()
    plan = plan_slice(cloud.points, parameters)
    indices = chosen_layers(name, plan.layers, config)
    if len(indices) == plan.layers:
        layers = slice_layers(plan, 0, plan.layers)
    else:
        layers = [slice_layers(plan, int(i), int(i) + 1)[0] for i in indices]
    seconds = time.perf_counter() - started
    truths = mesh_sections(cloud.mesh, plan.heights[indices])
    scores = [compare_layer(a, b, cloud.spacing) for a, b in zip(layers, truths, strict=True)]
    checks = [check_layer(layer) for layer in layers]
    share, kinds = layer_summary(checks)
    checked = len(checks)
    if config.validity_all and len(indices) < plan.layers:
        every = [check_layer(layer) for layer in slice_layers(plan, 0, plan.layers)]
        share, kinds = layer_summary(every)
        checked = len(every)
    samples = sum(s.boundary_samples for s in scores)
    pooled = sum(s.boundary_distance * s.boundary_samples for s in scores if s.boundary_samples)
    worst = sorted(scores, key=lambda s: (s.iou, s.index))[:3]
    figures = CaseFigures(
        name=name,
        model=cloud.name,
        variant=variant,
        ratio=ratio,
        layers=plan.layers,
        scored=len(indices),
        checked=checked,
        open_per_layer=float(np.mean([s.open_contours for s in scores])),
        mean_iou=float(np.mean([s.iou for s in scores])),
        count_match=float(np.mean([s.count_match for s in scores])),
        valid=share,
        boundary=pooled / samples if samples else float("nan"),
        seconds=seconds,
        invalid=kinds,
        worst=[s.describe() for s in worst],
    )
    return figures, layers, truths, checks, [s.iou for s in scores]


def run_real(
    folder: Path, file: str, layers: int, config: Config
) -> tuple[RealFigures, list[Layer], list[LayerValidity]]:
    """Slice one real file along its up axis and check every layer."""
    from slicer_core.io import load_point_cloud

    cloud = load_point_cloud(folder / file)
    spacing = median_spacing(np.asarray(cloud.points))
    parameters = config.parameters(spacing, layers=layers, build_direction=REAL_UP[file])
    started = time.perf_counter()
    result = slice_point_cloud(np.asarray(cloud.points), parameters)
    seconds = time.perf_counter() - started
    checks = [check_layer(layer) for layer in result.layers]
    share, kinds = layer_summary(checks)
    examples = [
        f"layer {layer.index}: {check.reason}"
        for layer, check in zip(result.layers, checks, strict=True)
        if not check.valid
    ][:3]
    figures = RealFigures(
        name=f"real/{file}/{layers}",
        points=len(cloud.points),
        layers=layers,
        valid=share,
        closed=sum(c.closed for layer in result.layers for c in layer.contours),
        open=sum(not c.closed for layer in result.layers for c in layer.contours),
        slivers=sum(
            _is_sliver(c, spacing) for layer in result.layers for c in layer.contours if c.closed
        ),
        seconds=seconds,
        invalid=kinds,
        examples=examples,
    )
    return figures, list(result.layers), checks


def _is_sliver(contour: Contour, spacing: float) -> bool:
    """A closed ring narrower on average (2 area / perimeter) than ``SLIVER_SPACINGS``."""
    points = np.asarray(contour.points, dtype=np.float64)
    perimeter = float(np.sum(np.linalg.norm(points - np.roll(points, 1, axis=0), axis=1)))
    width = 2.0 * abs(contour.area) / perimeter if perimeter > 0.0 else 0.0
    return width < SLIVER_SPACINGS * spacing


def slice_seconds(cloud: Cloud, config: Config) -> float:
    """Seconds to slice into the default 40 layers (best of 3 when under 2 s: less noise)."""
    best = float("inf")
    parameters = config.parameters(cloud.spacing)
    for _ in range(3):
        started = time.perf_counter()
        slice_point_cloud(cloud.points, parameters)
        best = min(best, time.perf_counter() - started)
        if best >= 2.0:
            break
    return best


def reduced_config(*, sample: int, full: int = 0) -> Config:
    """A config for scoring single cases (tests): ``sample`` layers per plan above ``full``."""
    return Config(
        models=(),
        seeds=1,
        families=(),
        ratios=(),
        patchy_ratios=(),
        full=full,
        sample=sample,
        filters=(),
        png=None,
        png_worst=0,
        png_real_all=False,
    )


def log(message: str) -> None:
    """Progress, on stderr."""
    print(message, file=sys.stderr, flush=True)
