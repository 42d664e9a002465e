"""End-to-end speed: 1M points / 200 layers through ``slicer slice`` (a script, not a test).

Writes a binary PLY of seeded surface samples (horse.ply from ``../shared/data`` when
present, else a synthetic torus) into a scratch folder outside the repository, runs the
CLI once to warm the numba cache, then times it and reads its peak memory from
``wait4``. Run from the repository root::

    .venv/bin/python -m tests.benchmarks.bench_speed [--points 1000000] [--layers 200]

Target (issue 3): <= 3 s with the cache warm, peak memory < 1.5 GB, on 2 cores.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

if __package__ in (None, ""):  # run as a file: make ``tests`` importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from tests.groundtruth import load_model, sample_surface
from tests.shapes import torus

TARGET_SECONDS = 3.0
TARGET_BYTES = 1.5e9


def write_binary_ply(path: Path, points: NDArray[np.float64], *, double: bool = False) -> None:
    """Write ``points`` as a binary little-endian PLY with x, y, z properties only."""
    kind, dtype = ("double", "<f8") if double else ("float", "<f4")
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment slicer bench_speed, seeded samples\n"
        f"element vertex {len(points)}\n"
        f"property {kind} x\nproperty {kind} y\nproperty {kind} z\nend_header\n"
    )
    with path.open("wb") as stream:
        stream.write(header.encode("ascii"))
        stream.write(np.ascontiguousarray(points, dtype=dtype).tobytes())


def cloud(points: int, seed: int) -> tuple[str, NDArray[np.float64]]:
    """Seeded samples of horse.ply when the data is present, else of a torus."""
    env = os.environ.get("SLICER_TEST_DATA")
    folder = Path(env) if env else Path(__file__).resolve().parents[3] / "shared" / "data"
    if (folder / "horse.ply").is_file():
        return "horse.ply", sample_surface(load_model(folder, "horse"), points, seed=seed)
    return "synthetic torus", torus(points, seed=seed).points


def run_cli(command: list[str]) -> tuple[float, int, int]:
    """Run ``command``; return (seconds, peak RSS in bytes, exit code)."""
    started = time.perf_counter()
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(process.pid, 0)
    seconds = time.perf_counter() - started
    process.returncode = os.waitstatus_to_exitcode(status)
    stderr = process.stderr.read().decode(errors="replace") if process.stderr else ""
    if process.returncode != 0:
        print(f"  command failed ({process.returncode}): {stderr.strip()}")
    return seconds, usage.ru_maxrss * 1024, process.returncode  # ru_maxrss is KiB on Linux


def main(argv: list[str] | None = None) -> int:
    """Time the CLI end to end and print seconds and peak memory."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=1_000_000)
    parser.add_argument("--layers", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeat", type=int, default=2, help="timed runs after the warm-up")
    parser.add_argument("--double", action="store_true", help="write doubles, not floats")
    parser.add_argument("--workdir", type=Path, default=None, help="scratch folder")
    args = parser.parse_args(argv)

    print(f"machine: {platform.platform()} {platform.processor() or ''} cpus={os.cpu_count()}")
    print(f"python {platform.python_version()}")
    slicer = Path(sys.executable).with_name("slicer")
    base = [str(slicer)] if slicer.is_file() else [sys.executable, "-m", "service.cli"]
    with tempfile.TemporaryDirectory(prefix="slicer-bench-", dir=args.workdir) as scratch:
        folder = Path(scratch)
        source, points = cloud(args.points, args.seed)
        ply = folder / "big.ply"
        write_binary_ply(ply, points, double=args.double)
        out = folder / "out.json"
        command = [*base, "slice", str(ply), "-o", str(out), "--layers", str(args.layers)]
        command.append("--quiet")
        print(
            f"input: {args.points} seeded samples of {source}, binary PLY "
            f"({ply.stat().st_size / 1e6:.1f} MB), {args.layers} layers"
        )
        print(f"command: {' '.join(command)}")
        seconds, peak, code = run_cli(command)
        print(f"  warm-up run (fills the numba cache): {seconds:.2f} s, peak {peak / 1e6:.0f} MB")
        if code != 0:
            return 1
        timings = []
        for _ in range(args.repeat):
            seconds, peak, code = run_cli(command)
            if code != 0:
                return 1
            timings.append((seconds, peak))
            print(f"  timed run: {seconds:.2f} s, peak memory {peak / 1e6:.0f} MB")
        result = json.loads(out.read_text())
        metrics = result.get("metrics", {})
        print(
            f"  output: {out.stat().st_size / 1e6:.1f} MB JSON, {metrics.get('layers')} layers, "
            f"{metrics.get('contours')} contours, seconds reported {metrics.get('seconds')}"
        )
    best = min(s for s, _ in timings)
    worst_peak = max(p for _, p in timings)
    print(
        f"best {best:.2f} s (target <= {TARGET_SECONDS:g} s: "
        f"{'met' if best <= TARGET_SECONDS else 'MISSED'}), "
        f"peak {worst_peak / 1e9:.2f} GB (target < {TARGET_BYTES / 1e9:g} GB: "
        f"{'met' if worst_peak < TARGET_BYTES else 'MISSED'})"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
