"""Read benchmark (a script, not a test): seconds and peak memory of load_point_cloud.

Writes a 10M-point binary PLY (float32, and float64) and a 2M-line XYZ file to a temporary
folder, then reads each in fresh subprocesses and prints the best read time, the peak of
numpy/Python allocations (tracemalloc), the growth of the resident set (the ru_maxrss
high-water mark after the read minus VmRSS just before it) and their ratio to the file
size. Run: ``.venv/bin/python tests/benchmarks/bench_read.py``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

_CHILD = """
import json, resource, sys, time, tracemalloc
from slicer_core.io import load_point_cloud
path = sys.argv[1]
def current_kib():  # the resident set now (Linux); ru_maxrss is only a high-water mark
    try:
        with open("/proc/self/status") as status:
            return next(int(l.split()[1]) for l in status if l.startswith("VmRSS:"))
    except (OSError, StopIteration):
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
base = current_kib()
start = time.perf_counter()
cloud = load_point_cloud(path)
seconds = time.perf_counter() - start
grown = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - base
points, output = len(cloud.points), cloud.points.nbytes
del cloud
tracemalloc.start()
load_point_cloud(path)
heap = tracemalloc.get_traced_memory()[1]
print(json.dumps({"seconds": seconds, "rss_kib": grown, "heap": heap, "points": points,
                  "output": output}))
"""


def _write_ply(path: Path, points: int, rng: np.random.Generator, *, double: bool = False) -> None:
    kind, dtype = ("double", "<f8") if double else ("float", "<f4")
    header = (
        f"ply\nformat binary_little_endian 1.0\nelement vertex {points}\n"
        f"property {kind} x\nproperty {kind} y\nproperty {kind} z\nend_header\n"
    )
    with path.open("wb") as handle:
        handle.write(header.encode())
        for start in range(0, points, 1_000_000):
            count = min(1_000_000, points - start)
            handle.write(rng.normal(size=(count, 3)).astype(dtype).tobytes())


def _write_xyz(path: Path, lines: int, rng: np.random.Generator) -> None:
    np.savetxt(path, rng.normal(size=(lines, 3)), fmt="%.7g")


def _measure(path: Path, runs: int) -> dict[str, float]:
    results = []
    for _ in range(runs):
        done = subprocess.run(
            [sys.executable, "-c", _CHILD, str(path)], capture_output=True, text=True, check=True
        )
        results.append(json.loads(done.stdout))
    best = min(results, key=lambda result: result["seconds"])
    size = path.stat().st_size
    return {
        "file_mb": size / 1e6,
        "points": best["points"],
        "seconds": best["seconds"],
        "heap_peak_mb": best["heap"] / 1e6,
        "rss_growth_mb": best["rss_kib"] * 1024 / 1e6,
        "output_mb": best["output"] / 1e6,
        "heap_peak_over_size": best["heap"] / size,
        "rss_growth_over_size": best["rss_kib"] * 1024 / size,
    }


def main() -> None:
    """Write the files, measure each, print one line per file (and JSON with --json)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ply-points", type=int, default=10_000_000)
    parser.add_argument("--xyz-lines", type=int, default=2_000_000)
    parser.add_argument("--runs", type=int, default=3, help="subprocess runs; best time kept")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    report = {}
    with tempfile.TemporaryDirectory(prefix="bench_read_") as folder:
        ply, xyz = Path(folder) / "big.ply", Path(folder) / "big.xyz"
        ply64 = Path(folder) / "big64.ply"
        _write_ply(ply, args.ply_points, rng)
        _write_ply(ply64, args.ply_points, rng, double=True)
        _write_xyz(xyz, args.xyz_lines, rng)
        # float32 files cannot stay under 2x: the float64 (n, 3) result alone is 2x.
        cases = (("PLY float", ply), ("PLY double", ply64), ("XYZ", xyz))
        for label, path in cases:
            report[label] = result = _measure(path, args.runs)
            print(
                f"{label:10s} {result['points']:>10,d} points  {result['file_mb']:7.1f} MB file"
                f"  {result['seconds']:6.3f} s  heap peak {result['heap_peak_mb']:7.1f} MB"
                f" ({result['heap_peak_over_size']:.2f}x file)  RSS growth"
                f" {result['rss_growth_mb']:7.1f} MB ({result['rss_growth_over_size']:.2f}x file)"
                f"  result array {result['output_mb']:.1f} MB"
            )
    if args.json:
        print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
