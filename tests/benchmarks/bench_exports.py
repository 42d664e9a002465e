"""Speed of every export of a 1M-point / 200-layer result (a script, not a test).

Slices seeded surface samples (horse.ply from ``../shared/data`` when present, else a
synthetic torus) once, or reads a result JSON saved by an earlier run (``--result``), then
times each entry of the export table and the service's gzip of the JSON, best of
``--repeat`` runs, and prints the machine and its load. Run from the repository root::

    nice .venv/bin/python -m tests.benchmarks.bench_exports [--result saved.json] [--cli-run]

Target (issue 10): every export <= 0.5 s. On a shared machine the load changes every
wall-clock figure, so each export is also given in CPU seconds of this process (every
export runs on one thread: on an idle core its wall-clock time) and as a multiple of a
baseline timed in the same run (the JSON gzipped at level 1, in CPU seconds): at 54 ms
for the baseline (load 5), 0.5 s is 9.3 times the baseline. The verdict is on CPU seconds.

``--cli-run`` also times the whole CLI path (issue 10: "the whole CLI run stays within the
speed targets of the pipeline", issue 3's <= 3 s and < 1.5 GB for 1M points / 200 layers):
``slicer slice`` of the same samples as a binary PLY, with every printable export and
without any (the baseline, in the same run), its wall-clock and CPU seconds and peak memory.
"""

from __future__ import annotations

import argparse
import gzip
import os
import platform
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

if __package__ in (None, ""):  # run as a file: make ``tests`` importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from slicer_core.export import result_from_json, result_to_json
from slicer_core.result import SliceResult
from tests.benchmarks.bench_speed import TARGET_BYTES, cloud, write_binary_ply

#: ``slicer slice`` options of the whole CLI run: every printable export (and the JSON)
CLI_EXPORTS = ("--svg", "out.svg", "--cli", "out.cli", "--3mf", "out.3mf", "--png-zip", "out.zip")
CLI_TARGET_SECONDS = 3.0  # issue 3's pipeline target, which the whole CLI run must stay in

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


def run(command: list[str], folder: Path) -> tuple[float, float, int]:
    """Wall-clock and CPU seconds (user + system) and peak memory (bytes) of ``command``."""
    started = time.perf_counter()
    process = subprocess.Popen(command, cwd=folder, stdout=subprocess.DEVNULL)
    _, status, usage = os.wait4(process.pid, 0)
    wall = time.perf_counter() - started
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"failed: {' '.join(command)}")
    return wall, usage.ru_utime + usage.ru_stime, usage.ru_maxrss * 1024  # KiB on Linux


def cli_run(points: int, layers: int, seed: int, repeat: int) -> None:
    """Print the whole CLI path's seconds and memory, with every printable export and without."""
    slicer = Path(sys.executable).with_name("slicer")
    with tempfile.TemporaryDirectory(prefix="slicer-bench-") as scratch:
        folder = Path(scratch)
        source, samples = cloud(points, seed)
        write_binary_ply(folder / "big.ply", samples)
        size = ["--units", "m"] if source == "horse.ply" else ["--scale", "40"]
        plain = [str(slicer), "slice", "big.ply", "-o", "out.json", "--layers", str(layers)]
        plain += [*size, "--quiet"]
        print(f"whole CLI run: {points} samples of {source}, {' '.join(plain[1:])}")
        run(plain, folder)  # warm: the numba cache, the page cache
        rows = {"no export (baseline)": plain, "every printable export": [*plain, *CLI_EXPORTS]}
        measured = {}
        for name, command in rows.items():
            wall, cpu, peak = min((run(command, folder) for _ in range(repeat)), key=lambda r: r[1])
            measured[name] = cpu
            print(f"  {name:24s} wall {wall:6.2f} s  CPU {cpu:6.2f} s  peak {peak / 1e6:6.0f} MB")
        added = measured["every printable export"] - measured["no export (baseline)"]
        print(
            f"  the exports add {added:.2f} s CPU ({added / measured['no export (baseline)']:.0%} "
            f"of the baseline); pipeline target <= {CLI_TARGET_SECONDS:g} s wall on 2 idle cores "
            f"and < {TARGET_BYTES / 1e9:g} GB (the slicing runs on both cores: its CPU seconds "
            "exceed its wall-clock ones on an idle machine)"
        )
        outputs = ", ".join(
            f"{name} {(folder / name).stat().st_size / 1e6:.2f} MB" for name in CLI_EXPORTS[1::2]
        )
        print(f"  outputs: {outputs}")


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
    parser.add_argument("--cli-run", action="store_true", help="time the whole CLI path too")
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
    if args.cli_run:
        cli_run(args.points, args.layers, args.seed, args.repeat)
    print(f"load average after {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
