"""Issue 9's ground-truth benchmark: sections at real layer thicknesses, patchy scans, validity.

Run from the repository root (5 to 10 minutes; ``--quick`` about 1)::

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
samples (seeds N, N+1, ...): cases nobody tuned on. ``--validity-all`` checks every layer
of the big plans too, not only the scored subset.

Columns: layers scored / in the plan, mean IoU, share of layers with the true ring count,
share of valid layers, mean distance of our closed rings to the true boundary (in s),
open curves per layer, seconds to plan and slice the scored layers.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path

if __package__ in (None, ""):  # run as a file: make ``tests`` importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import numpy as np
from shapely.geometry.base import BaseGeometry

from slicer_core.parameters import SliceParameters
from slicer_core.pipeline import slice_point_cloud
from slicer_core.result import Layer
from tests.bench_cases import (
    CLEAN_COUNT,
    CLEAN_IOU,
    PATCHY_COUNT,
    PATCHY_IOU,
    PATCHY_RATIOS,
    RATIOS,
    REAL_LAYERS,
    REAL_UP,
    SLOW_FACTOR,
    CaseFigures,
    Config,
    RealFigures,
    case_clouds,
    log,
    run_case,
    run_real,
    slice_seconds,
)
from tests.procedural import GENERATORS
from tests.validity import LayerValidity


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
        f"{100 * f.valid:6.1f}% {f.boundary:7.3f} {f.open_per_layer:5.2f} {f.seconds:8.2f}"
    )


CASE_HEADER = (
    f"{'case':<28} {'layers':>10} {'IoU':>7} {'count':>7} {'valid':>7} {'dist/s':>7} "
    f"{'open':>5} {'seconds':>8}"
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
            f"{'closed':>7} {'open':>6} {'sliver':>6} {'seconds':>8}  invalid"
        )
        for r in real:
            print(
                f"{r.name:<34} {r.points:7d} {100 * r.valid:6.1f}% {r.closed:7d} "
                f"{r.open:6d} {r.slivers:6d} {r.seconds:8.2f}  {r.invalid or ''}"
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
    sinks = {"clean": clean, "patchy": patchy}
    for case in case_clouds(config, folder):
        for ratio in case.ratios:
            log(f"{case.name}/{case.variant}/t{ratio:g} ...")
            figures, layers, truths, checks, ious = run_case(
                case.cloud, case.variant, ratio, config
            )
            log(f"   {case_line(figures)}")
            sinks[case.variant].append(figures)
            draw_case(config, figures.name, layers, truths, checks, ious)
        if case.timed:
            timing.append((f"{case.name}/{case.variant}", slice_seconds(case.cloud, config)))
            log(f"   {case.name}/{case.variant} 40 layers: {timing[-1][1]:.2f} s")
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
    parser.add_argument(
        "--validity-all",
        action="store_true",
        help="check the validity of every layer of the big plans too (slices them all)",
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
        validity_all=args.validity_all,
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
