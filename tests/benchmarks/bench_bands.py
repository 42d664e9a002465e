"""Big clouds in bounded memory (issue 12 items 2 and 4): seconds and peak RSS of ``slicer slice``.

A script, not a test. Writes seeded surface samples of horse.ply (from ``../shared/data``,
else a torus) as a binary PLY in a scratch folder, in chunks (a 100M-point cloud is never
held whole here either), then runs the CLI once per case and reads its peak resident set
and CPU time from ``wait4``. The cloud is written by a process of its own: the peak that
``wait4`` gives counts the memory of the process that started the command, kept across
its fork and exec (10M points, 200 layers: 1.12 GB with the cloud written here, 0.59 GB).
A file of at least ``BANDED_BYTES`` is sliced band by band from a sorted store on disk;
``--baseline`` also runs the in-memory pipeline (``load_point_cloud`` +
``slice_point_cloud`` + the JSON, in a child) on the same file,
in the same run, for the ratio. Run from the repository root::

    nice .venv/bin/python -m tests.benchmarks.bench_bands --points 10000000 --layers 200 --baseline
    nice .venv/bin/python -m tests.benchmarks.bench_bands --points 100000000 --layers 500
    nice .venv/bin/python -m tests.benchmarks.bench_bands --points 1000000 --layers 200 1000 2000

Targets (issue 12): 10M / 200 layers <= 8 s and <= 1.0 GB; 1M / 2000 layers <= 4 s;
100M (float32, 1.2 GB) / 500 layers completes within 3 GB.
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import platform
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

if __package__ in (None, ""):  # run as a file: make ``tests`` importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from tests.benchmarks.bench_speed import cloud

CHUNK = 5_000_000
TARGETS = {(10_000_000, 200): (8.0, 1.0e9), (1_000_000, 2000): (4.0, None)}
BIG_PEAK = 3.0e9

_BASELINE = """
import sys, json
from slicer_core.io import load_point_cloud
from slicer_core.parameters import SliceParameters
from slicer_core.pipeline import slice_point_cloud
from slicer_core.export import ExportOptions, source_of
from slicer_core.export.table import export_named
cloud = load_point_cloud(sys.argv[1])
result = slice_point_cloud(cloud.points, SliceParameters(layers=int(sys.argv[2])))
text = export_named("json").write(result, ExportOptions(source=source_of(cloud)))
open(sys.argv[3], "w" if isinstance(text, str) else "wb").write(text)
"""


def write_ply(path: Path, points: int, seed: int, *, double: bool) -> str:
    """Seeded samples in chunks of ``CHUNK`` (each with its own seed); the source's name."""
    kind, dtype = ("double", "<f8") if double else ("float", "<f4")
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment slicer bench_bands, seeded samples\n"
        f"element vertex {points}\n"
        f"property {kind} x\nproperty {kind} y\nproperty {kind} z\nend_header\n"
    )
    name = ""
    with path.open("wb") as stream:
        stream.write(header.encode("ascii"))
        for number, start in enumerate(range(0, points, CHUNK)):
            name, chunk = cloud(min(CHUNK, points - start), seed + number)
            stream.write(np.ascontiguousarray(chunk, dtype=dtype).tobytes())
    return name


def run(command: list[str]) -> tuple[float, float, int, int]:
    """Run ``command``: (wall seconds, CPU seconds, peak RSS bytes, exit code)."""
    started = time.perf_counter()
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(process.pid, 0)
    wall = time.perf_counter() - started
    code = os.waitstatus_to_exitcode(status)
    if code != 0 and process.stderr is not None:
        print(f"  failed ({code}): {process.stderr.read().decode(errors='replace').strip()}")
    return wall, usage.ru_utime + usage.ru_stime, usage.ru_maxrss * 1024, code


def report(label: str, wall: float, cpu: float, peak: int) -> None:
    """One line of figures, with the load average at the end of the run."""
    load = " ".join(f"{value:.1f}" for value in os.getloadavg())
    print(
        f"  {label}: {wall:.1f} s wall, {cpu:.1f} s CPU, peak RSS {peak / 1e9:.2f} GB (load {load})"
    )


def main(argv: list[str] | None = None) -> int:
    """Write the cloud once, slice it at each layer count, print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=10_000_000)
    parser.add_argument("--layers", type=int, nargs="+", default=[200])
    parser.add_argument("--double", action="store_true", help="write doubles, not floats")
    parser.add_argument("--baseline", action="store_true", help="also the in-memory pipeline")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workdir", type=Path, default=None, help="scratch folder")
    args = parser.parse_args(argv)

    print(
        f"machine: {platform.platform()} cpus={os.cpu_count()} python {platform.python_version()}"
    )
    slicer = Path(sys.executable).with_name("slicer")
    base = [str(slicer)] if slicer.is_file() else [sys.executable, "-m", "service.cli"]
    with tempfile.TemporaryDirectory(prefix="slicer-bands-", dir=args.workdir) as scratch:
        folder = Path(scratch)
        ply = folder / "big.ply"
        started = time.perf_counter()
        # in a process of its own: the peak RSS that wait4 gives for a command counts
        # the memory of the process that started it (kept across fork and exec), so
        # this one must stay small
        spawn = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(1, mp_context=spawn) as writer:
            source = writer.submit(write_ply, ply, args.points, args.seed, double=args.double)
            source = source.result()
        size = ply.stat().st_size
        print(
            f"input: {args.points:,} seeded samples of {source}, binary PLY "
            f"{'double' if args.double else 'float'} ({size / 1e9:.2f} GB, written in "
            f"{time.perf_counter() - started:.0f} s)"
        )
        for layers in args.layers:
            out = folder / "out.json"
            command = [*base, "slice", str(ply), "-o", str(out), "--layers", str(layers)]
            wall, cpu, peak, code = run([*command, "--quiet"])
            if code != 0:
                return 1
            report(f"slicer slice, {layers} layers", wall, cpu, peak)
            target = TARGETS.get((args.points, layers))
            if target is not None:
                seconds, limit = target
                verdict = "met" if wall <= seconds else "MISSED"
                print(f"    target <= {seconds:g} s: {verdict} (wall, at this load)", end="")
                if limit is not None:
                    print(f"; peak <= {limit / 1e9:g} GB: {'met' if peak <= limit else 'MISSED'}")
                else:
                    print()
            if args.points >= 50_000_000:
                print(
                    f"    peak <= {BIG_PEAK / 1e9:g} GB: {'met' if peak <= BIG_PEAK else 'MISSED'}"
                )
            if args.baseline:
                child = [sys.executable, "-c", _BASELINE, str(ply), str(layers), str(out) + ".b"]
                b_wall, b_cpu, b_peak, code = run(child)
                if code != 0:
                    return 1
                report(f"in-memory baseline, {layers} layers", b_wall, b_cpu, b_peak)
                print(
                    f"    banded / in-memory: {wall / b_wall:.2f} wall, {cpu / b_cpu:.2f} CPU, "
                    f"{peak / b_peak:.2f} peak; results identical: "
                    f"{_same(out, Path(str(out) + '.b'))}"
                )
    return 0


def _same(first: Path, second: Path) -> bool:
    """The two result documents hold the same layers, parameters and error figures."""
    import json

    one, two = json.loads(first.read_text()), json.loads(second.read_text())
    for document in (one, two):
        document.get("metrics", {}).pop("seconds", None)
    return bool(one == two)


if __name__ == "__main__":
    sys.exit(main())
