"""Issue 9's ground-truth benchmark: sections at real layer thicknesses, patchy scans, validity.

Run from the repository root (about 10 minutes; ``--quick`` about 2)::

    .venv/bin/python -m tests.benchmarks.bench_sections
    .venv/bin/python -m tests.benchmarks.bench_sections --quick
    .venv/bin/python -m tests.benchmarks.bench_sections --case horse --case plate-0 --png /tmp/png

Cases (every cloud has 100k seeded points; ``s = sqrt(area / n)`` of the mesh, the unit
of issue 9's t/s figures; the build direction is +z after turning each model's up axis):

- ``MODEL/clean/tR``: horse, fertility and the procedural shapes (tests/procedural.py),
  layer thickness ``t = R s`` for R in {6, 1, 0.3, 0.1}. Plans of more than ``--full``
  layers are scored on a seeded subset of ``--sample`` layer indices, each sliced alone
  with ``slice_layers(plan, i, i + 1)``; exact sections are cut at ``plan.heights``.
- ``MODEL/patchy/tR``: the same shapes sampled with Voronoi patches 8x sparser (areal
  density) than their neighbours, Gaussian noise 0.15 s, R in {1, 3, 6}.
- ``real/FILE/N``: every file of ../shared/data sliced along its true up axis into N
  layers (40 and 200): the share of valid layers and the reasons of the others.
- a timing table: seconds to slice each 100k-point cloud into the default 40 layers,
  flagged when more than 3x the median.

``--case NAME`` keeps the cases whose name contains NAME (repeatable). ``--json FILE``
writes every figure; ``--png DIR`` draws the worst and the invalid layers of each case.
``--param contour=crust`` (repeatable) sets a ``SliceParameters`` field for every slice;
a value ending in ``sp`` is in spacings (``cluster_distance=2sp``; on real files the unit
is their median nearest-neighbour distance). ``--first-seed N`` draws other shapes and
samples (seeds N, N+1, ...): cases nobody tuned on.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
import zlib
from collections.abc import Iterator, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

if __package__ in (None, ""):  # run as a file: make ``tests`` importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import numpy as np
import trimesh
from numpy.typing import NDArray
from shapely.geometry.base import BaseGeometry

from slicer_core.parameters import SliceParameters
from slicer_core.pipeline import plan_slice, slice_layers, slice_point_cloud
from slicer_core.result import Layer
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
    first_seed: int = 0

    def parameters(self, spacing: float, **fixed: object) -> SliceParameters:
        """``SliceParameters(**fixed)`` with the ``--param`` overrides (``sp`` = spacing)."""
        values = dict(fixed)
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
    """The figures of one case."""

    name: str
    model: str
    variant: str
    ratio: float
    layers: int
    scored: int
    mean_iou: float
    count_match: float
    valid: float
    boundary: float
    seconds: float
    invalid: dict[str, int] = field(default_factory=dict)
    worst: list[str] = field(default_factory=list)


@dataclass
class RealFigures:
    """Validity of one real file at one layer count."""

    name: str
    points: int
    layers: int
    valid: float
    closed: int
    open: int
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


def log(message: str) -> None:
    """Progress, on stderr."""
    print(message, file=sys.stderr, flush=True)


def machine() -> str:
    """One line naming the machine."""
    model = ""
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.is_file():
        for line in cpuinfo.read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    load = " ".join(f"{x:.2f}" for x in os.getloadavg()) if hasattr(os, "getloadavg") else "?"
    return (
        f"machine: {platform.platform()} | {model or platform.processor()} | "
        f"cpus={os.cpu_count()} | load {load} | python {platform.python_version()} "
        f"numpy {np.__version__}"
    )


def data_dir() -> Path | None:
    """``$SLICER_TEST_DATA`` or ``../shared/data`` beside the repository, if present."""
    env = os.environ.get("SLICER_TEST_DATA")
    found = Path(env) if env else Path(__file__).resolve().parents[3] / "shared" / "data"
    return found if (found / "MANIFEST.md").is_file() else None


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
    spacing = median_spacing(np.asarray(cloud.points)) if config.overrides else 1.0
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
        seconds=seconds,
        invalid=kinds,
        examples=examples,
    )
    return figures, list(result.layers), checks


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


# --------------------------------------------------------------------------- pictures


def draw_case(
    config: Config,
    name: str,
    layers: Sequence[Layer],
    truths: Sequence[BaseGeometry | None],
    checks: Sequence[LayerValidity],
    ious: Sequence[float] | None,
    *,
    every: bool = False,
) -> None:
    """PNG of the worst ``png_worst`` layers (by IoU) and up to 5 invalid ones."""
    if config.png is None:
        return
    from tests.render import render_layer

    picked = set(range(len(layers))) if every else set()
    if ious is not None:
        picked |= set(sorted(range(len(layers)), key=lambda k: ious[k])[: config.png_worst])
    picked |= set([k for k, c in enumerate(checks) if not c.valid][:5])
    folder = config.png / name.replace("/", "_")
    folder.mkdir(parents=True, exist_ok=True)
    for k in sorted(picked):
        layer = layers[k]
        iou = f" IoU={ious[k]:.3f}" if ious is not None else ""
        title = f"{name} layer {layer.index} z={layer.z:.5g}{iou} | {checks[k].reason}"
        render_layer(layer, truths[k], folder / f"layer{layer.index:05d}.png", title=title)


# --------------------------------------------------------------------------- report


def case_line(f: CaseFigures) -> str:
    """One row of the case table."""
    scored = f"{f.scored}/{f.layers}"
    return (
        f"{f.name:<28} {scored:>10} {f.mean_iou:7.4f} {100 * f.count_match:6.1f}% "
        f"{100 * f.valid:6.1f}% {f.boundary:7.3f} {f.seconds:8.2f}"
    )


CASE_HEADER = (
    f"{'case':<28} {'layers':>10} {'IoU':>7} {'count':>7} {'valid':>7} {'dist/s':>7} {'seconds':>8}"
)


def verdict(ok: bool) -> str:
    return "PASS" if ok else "FAIL"


def report(
    clean: list[CaseFigures],
    patchy: list[CaseFigures],
    real: list[RealFigures],
    timing: list[tuple[str, float]],
) -> bool:
    """Print the tables and the targets; True when every target is met."""
    results: list[tuple[str, bool]] = []
    for title, cases in (("clean sampling", clean), ("patchy density 8x + noise 0.15 s", patchy)):
        if not cases:
            continue
        print(f"\n== {title}\n{CASE_HEADER}")
        for figures in cases:
            print(case_line(figures))
            if figures.invalid:
                print(f"{'':<30}invalid: {figures.invalid}")
    if clean:
        failing = [f.name for f in clean if f.mean_iou < CLEAN_IOU or f.count_match < CLEAN_COUNT]
        print(
            f"\nclean: IoU >= {CLEAN_IOU} and count >= {100 * CLEAN_COUNT:.0f}% in "
            f"{len(clean) - len(failing)}/{len(clean)} cases"
        )
        for ratio in sorted({f.ratio for f in clean}, reverse=True):
            row = [f for f in clean if f.ratio == ratio]
            ok = sum(f.name not in failing for f in row)
            print(
                f"   t/s={ratio:<4g} mean IoU {np.mean([f.mean_iou for f in row]):.4f}  "
                f"count {100 * np.mean([f.count_match for f in row]):5.1f}%  "
                f"passing {ok}/{len(row)}"
            )
        results.append(("clean IoU and count, every model and t/s", not failing))
    if patchy:
        weights = np.array([f.scored for f in patchy], dtype=float)
        iou = float(np.average([f.mean_iou for f in patchy], weights=weights))
        count = float(np.average([f.count_match for f in patchy], weights=weights))
        print(
            f"\npatchy over all shapes: mean IoU {iou:.4f} (>= {PATCHY_IOU}), "
            f"count {100 * count:.1f}% (>= {100 * PATCHY_COUNT:.0f}%)"
        )
        results.append(
            ("patchy IoU and count over all shapes", iou >= PATCHY_IOU and count >= PATCHY_COUNT)
        )
    if real:
        print(
            f"\n== real files (along their up axis)\n{'case':<34} {'points':>7} {'valid':>7} "
            f"{'closed':>7} {'open':>6} {'seconds':>8}  invalid"
        )
        for r in real:
            print(
                f"{r.name:<34} {r.points:7d} {100 * r.valid:6.1f}% {r.closed:7d} "
                f"{r.open:6d} {r.seconds:8.2f}  {r.invalid or ''}"
            )
            for example in r.examples:
                print(f"{'':<36}{example}")
    cases = clean + patchy
    if cases or real:
        everywhere = all(f.valid == 1.0 for f in cases) and all(r.valid == 1.0 for r in real)
        results.append(("100% valid layers, every case and real file", everywhere))
    if timing:
        median = float(np.median([s for _, s in timing]))
        print(f"\n== timing: 100k points, default 40 layers (median {median:.2f} s)")
        slow = []
        for name, seconds in timing:
            flag = seconds > SLOW_FACTOR * median
            slow += [name] if flag else []
            print(
                f"{name:<28} {seconds:8.2f} s {seconds / median:6.1f}x"
                f"{'  SLOW (> 3x median)' if flag else ''}"
            )
        results.append(("no cloud slower than 3x the median", not slow))
    print("\n== targets (issue 9)")
    for label, ok in results:
        print(f"   {verdict(ok)}  {label}")
    overall = all(ok for _, ok in results)
    print(f"overall: {verdict(overall)}")
    return overall


# --------------------------------------------------------------------------- main


def run(
    config: Config,
) -> tuple[list[CaseFigures], list[CaseFigures], list[RealFigures], list[tuple[str, float]]]:
    """Every case the config asks for."""
    folder = data_dir()
    clean: list[CaseFigures] = []
    patchy: list[CaseFigures] = []
    timing: list[tuple[str, float]] = []
    slice_point_cloud(np.random.default_rng(0).random((5000, 3)), SliceParameters(layers=3))
    for name, mesh in meshes(config, folder):
        for variant, make, ratios, sink in (
            ("clean", clean_cloud, config.ratios, clean),
            ("patchy", patchy_cloud, config.patchy_ratios, patchy),
        ):
            wanted = [r for r in ratios if config.wants(f"{name}/{variant}/t{r:g}")]
            timed = config.wants(f"{name}/{variant}/time")
            if not wanted and not timed:
                continue
            cloud = make(name, mesh, config.first_seed)
            for ratio in wanted:
                log(f"{name}/{variant}/t{ratio:g} ...")
                figures, layers, truths, checks, ious = run_case(cloud, variant, ratio, config)
                log(f"   {case_line(figures)}")
                sink.append(figures)
                draw_case(config, figures.name, layers, truths, checks, ious)
            if timed:
                timing.append((f"{name}/{variant}", slice_seconds(cloud, config)))
                log(f"   {name}/{variant} 40 layers: {timing[-1][1]:.2f} s")
    real: list[RealFigures] = []
    if folder is not None:
        for file in sorted(REAL_UP):
            for count in REAL_LAYERS:
                name = f"real/{file}/{count}"
                if not config.wants(name) or not (folder / file).is_file():
                    continue
                log(f"{name} ...")
                figures, layers, checks = run_real(folder, file, count, config)
                real.append(figures)
                draw_case(
                    config,
                    name,
                    layers,
                    [None] * len(layers),
                    checks,
                    None,
                    every=config.png_real_all,
                )
    return clean, patchy, real, timing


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


def parse(argv: list[str] | None) -> tuple[Config, Path | None]:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument(
        "--quick", action="store_true", help="fewer shapes, seeds and layers (about 2 minutes)"
    )
    parser.add_argument(
        "--case",
        action="append",
        default=[],
        metavar="NAME",
        help="only cases whose name contains NAME (repeatable), e.g. "
        "horse, plate-1, /patchy/, t0.1, real/, /time",
    )
    parser.add_argument("--seeds", type=int, default=None, help="procedural seeds per family")
    parser.add_argument(
        "--first-seed", type=int, default=0, help="first procedural seed and sampling seed"
    )
    parser.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=VALUE[sp]",
        help="a SliceParameters field for every slice, e.g. contour=crust",
    )
    parser.add_argument(
        "--full", type=int, default=None, help="score every layer of plans up to this many layers"
    )
    parser.add_argument(
        "--sample", type=int, default=None, help="layers scored in bigger plans (seeded subset)"
    )
    parser.add_argument("--png", type=Path, default=None, metavar="DIR")
    parser.add_argument("--png-worst", type=int, default=2)
    parser.add_argument(
        "--png-real-all", action="store_true", help="with --png: draw every layer of the real files"
    )
    parser.add_argument("--json", type=Path, default=None, metavar="FILE")
    args = parser.parse_args(argv)
    quick = args.quick
    config = Config(
        models=("horse", "fertility"),
        seeds=args.seeds if args.seeds is not None else (1 if quick else 2),
        families=("plate", "spheres", "tubes") if quick else tuple(GENERATORS),
        ratios=RATIOS,
        patchy_ratios=(1.0, 6.0) if quick else PATCHY_RATIOS,
        full=args.full if args.full is not None else (40 if quick else 120),
        sample=args.sample if args.sample is not None else (12 if quick else 40),
        filters=tuple(args.case),
        png=args.png,
        png_worst=args.png_worst,
        png_real_all=args.png_real_all,
        overrides=tuple(_split(item) for item in args.param),
        first_seed=args.first_seed,
    )
    return config, args.json


def _split(item: str) -> tuple[str, str]:
    name, _, text = item.partition("=")
    return name.strip().replace("-", "_"), text.strip()


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; exit 0 when every target of issue 9 is met, 1 otherwise."""
    config, json_path = parse(argv)
    print(machine())
    if config.overrides or config.first_seed:
        shown = " ".join(f"{n}={v}" for n, v in config.overrides)
        print(f"parameters: {shown or 'defaults'}; first seed {config.first_seed}")
    started = time.perf_counter()
    clean, patchy, real, timing = run(config)
    ok = report(clean, patchy, real, timing)
    print(f"total {time.perf_counter() - started:.0f} s")
    if json_path is not None:
        json_path.write_text(
            json.dumps(
                {
                    "machine": machine(),
                    "clean": [asdict(f) for f in clean],
                    "patchy": [asdict(f) for f in patchy],
                    "real": [asdict(r) for r in real],
                    "timing": dict(timing),
                },
                indent=1,
            )
        )
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
