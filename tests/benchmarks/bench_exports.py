"""Speed of every export of a 1M-point / 200-layer result (a script, not a test).

Slices seeded surface samples (horse.ply from ``../shared/data`` when present, else a
synthetic torus) once, or reads a result JSON saved by an earlier run (``--result``), then
times each entry of the export table and the service's gzip of the JSON, best of
``--repeat`` runs, and prints the machine and its load. Run from the repository root::

    nice .venv/bin/python -m tests.benchmarks.bench_exports [--result saved.json]

Target (issue 10): every export <= 0.5 s. On a shared machine the load changes every
wall-clock figure, so each export is also given in CPU seconds of this process (every
export runs on one thread: on an idle core its wall-clock time) and as a multiple of a
baseline timed in the same run (the JSON gzipped at level 1, in CPU seconds): at 54 ms
for the baseline (load 5), 0.5 s is 9.3 times the baseline. The verdict is on CPU seconds.
"""

from __future__ import annotations

import argparse
import gzip
import os
import platform
import sys
import time
from collections.abc import Callable
from pathlib import Path

if __package__ in (None, ""):  # run as a file: make ``tests`` importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from slicer_core.export import result_from_json, result_to_json
from slicer_core.result import SliceResult
from tests.benchmarks.bench_speed import cloud

TARGET_SECONDS = 0.5


def best_of(repeat: int, make: Callable[[], bytes]) -> tuple[float, float, int]:
    """Best wall-clock and CPU seconds of ``repeat`` calls, and the size of what was made."""
    wall = cpu = float("inf")
    size = 0
    for _ in range(repeat):
        started, started_cpu = time.perf_counter(), time.process_time()
        size = len(make())
        cpu = min(cpu, time.process_time() - started_cpu)
        wall = min(wall, time.perf_counter() - started)
    return wall, cpu, size


def sliced(points: int, layers: int, seed: int) -> SliceResult:
    """The result of slicing ``points`` seeded samples into ``layers`` layers."""
    from slicer_core.parameters import SliceParameters
    from slicer_core.pipeline import slice_point_cloud

    source, cloud_points = cloud(points, seed)
    # at true size, so that the masks' default pixel is a printer's: the horse is in metres
    # (183 mm long), the torus 2.8 units across (112 mm at scale 40)
    size = {"units": "m"} if source == "horse.ply" else {"scale": 40.0}
    started = time.perf_counter()
    result = slice_point_cloud(cloud_points, SliceParameters(layers=layers, **size))
    print(f"sliced {points} samples of {source} in {time.perf_counter() - started:.1f} s")
    return result


def exports(result: SliceResult, pixels: int) -> dict[str, Callable[[], bytes]]:
    """What is timed: each export of the table, and the JSON gzipped as the service does.

    The PNG masks are timed at the default pixel size and at the one that makes the
    result's long side ``pixels`` pixels (a part of 100 mm at 0.05 mm is 2000).
    """
    from slicer_core.export import EXPORTS, ExportOptions
    from slicer_core.export.printable import bounds, printable_layers

    table: dict[str, Callable[[], bytes]] = {}
    options = ExportOptions()
    for entry in EXPORTS:
        table[entry.name] = lambda entry=entry: entry.write(result, options)
    box = bounds(printable_layers(result))
    if box is not None:
        size = float((box[1] - box[0]).max()) / pixels
        sized = ExportOptions(pixel_size=size)
        png = next(entry for entry in EXPORTS if entry.name == "png-zip")
        table[f"png-zip at {size:.3g} mm ({pixels} px)"] = lambda: png.write(result, sized)
    document = table["json"]()
    table["json gzip level 1 (service)"] = lambda: gzip.compress(document, 1, mtime=0)
    table["json gzip level 6 (before)"] = lambda: gzip.compress(document, 6, mtime=0)
    return table


def main(argv: list[str] | None = None) -> int:
    """Print the seconds and size of each export, and whether it meets the target."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=1_000_000)
    parser.add_argument("--layers", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--result", type=Path, help="a result JSON to read (written if absent)")
    parser.add_argument("--pixels", type=int, default=2000, help="long side of sized masks")
    args = parser.parse_args(argv)

    print(f"machine: {platform.platform()} {platform.processor() or ''} cpus={os.cpu_count()}")
    print(f"python {platform.python_version()}, load average {os.getloadavg()}")
    if args.result is not None and args.result.is_file():
        result = result_from_json(args.result.read_bytes())
        print(f"read {args.result}")
    else:
        result = sliced(args.points, args.layers, args.seed)
        if args.result is not None:
            args.result.write_text(result_to_json(result))
    vertices = sum(len(c.points) for layer in result.layers for c in layer.contours)
    contours = sum(len(layer.contours) for layer in result.layers)
    print(f"result: {len(result.layers)} layers, {contours} contours, {vertices} vertices")
    missed = 0
    table = exports(result, args.pixels)
    baseline_name = "json gzip level 1 (service)"
    table[baseline_name]()
    _, baseline, _ = best_of(args.repeat, table[baseline_name])
    print(f"baseline in this run: {baseline_name} {baseline * 1000:.1f} ms CPU (54 ms at load 5)")
    print(f"  {'export':36s} {'wall ms':>8s} {'CPU ms':>8s} {'x baseline':>10s} {'MB':>8s}")
    for name, make in table.items():
        make()  # warm: imports, numba compilation
        wall, cpu, size = best_of(args.repeat, make)
        verdict = ""
        if "gzip" not in name:
            verdict = "met" if cpu <= TARGET_SECONDS else "MISSED"
            missed += cpu > TARGET_SECONDS
        print(
            f"  {name:36s} {wall * 1000:8.1f} {cpu * 1000:8.1f} {cpu / baseline:10.2f} "
            f"{size / 1e6:8.2f}  {verdict}"
        )
    verdict = "met" if not missed else "MISSED"
    print(f"target <= {TARGET_SECONDS:g} s (CPU) per export: {verdict}")
    print(f"load average after {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
