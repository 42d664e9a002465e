"""Cold start (issue 12 item 1): compile time per kernel, first CLI slice, service readiness.

A script, not a test. Every measurement starts from an empty numba cache (a fresh
``NUMBA_CACHE_DIR`` in a scratch folder): what the first run after an install pays.
Run from the repository root, with ``nice``, once::

    nice .venv/bin/python -m tests.benchmarks.bench_coldstart [--skip-service] [--jobs 10]

1. ``compile``: each kernel's compile time in CPU and wall seconds (exclusive: without
   the kernels compiled while it was typed), from ``compile_probe`` running
   ``slicer_core.kernels.warm_up()`` in one process (every kernel in the table).
2. ``cli``: ``slicer slice bunny.ply`` with the empty cache, then again (warm), wall and
   CPU seconds. Target: the first <= 10 s (21.6 s at 44d074f). bunny.ply has faces: a
   mesh, which compiles the mesh kernels only; then the same with ``--as-points`` (its
   35947 vertices as a cloud: the cloud pipeline's kernels), with a cache of its own.
3. ``service``: ``slicer serve`` with the empty cache: seconds from the start to
   ``/readyz`` 200 (target <= 60 s), then ``--jobs`` jobs of 1M points / 200 layers one
   after the other: the first job's running time against the tenth's (target: no longer).
   ``--services N`` starts N fresh services in turn (each with an empty cache, or with
   ``--shared-cache`` one cache that the later ones find warm) and compares the median
   first job with the median last job: one pair of jobs is within the jobs' spread on a
   shared machine.

The machine is shared: the load average is printed with every figure.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import platform
import resource
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import httpx

if __package__ in (None, ""):  # run as a file: make ``tests`` importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from tests.benchmarks.bench_service import free_port
from tests.benchmarks.bench_speed import cloud, write_binary_ply

REPO = Path(__file__).resolve().parents[2]
DATA = Path(os.environ.get("SLICER_TEST_DATA", REPO.parent / "shared" / "data"))
CLI_TARGET_S = 10.0
READY_TARGET_S = 60.0


def load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"load {one:.1f} {five:.1f} {fifteen:.1f}"


def machine() -> str:
    import numba
    import numpy

    cpu = ""
    with open("/proc/cpuinfo") as info:
        for line in info:
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    return (
        f"machine: {platform.platform()}, {cpu}, cpus={os.cpu_count()}; "
        f"python {platform.python_version()}, numba {numba.__version__}, "
        f"numpy {numpy.__version__}; {load()}"
    )


def cpu_seconds() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def session_cpu_seconds(session: int) -> float:
    """CPU seconds of the live processes of a session, with their waited-for children's."""
    tick = os.sysconf("SC_CLK_TCK")
    total = 0
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:  # ended meanwhile
            continue
        if int(fields[3]) == session:  # stat field 6 (fields[0] is field 3, the state)
            total += sum(int(f) for f in fields[11:15])  # utime stime cutime cstime
    return total / tick


def timed(command: list[str], env: dict[str, str]) -> tuple[float, float, str]:
    """Run ``command``; (wall seconds, CPU seconds of it and its children, stderr)."""
    before = cpu_seconds()
    started = time.perf_counter()
    done = subprocess.run(command, env=env, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - started
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(command)}: {done.returncode}\n{done.stderr}")
    return wall, cpu_seconds() - before, done.stderr


def compile_table(scratch: Path) -> None:
    """Print every kernel's compile time, from an empty cache, in one process."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(scratch / "probe-cache")}
    print(f"\n1. compile time per kernel (kernels.warm_up(), one process, empty cache; {load()})")
    command = [sys.executable, "-m", "tests.benchmarks.compile_probe"]
    done = subprocess.run(command, env=env, cwd=REPO, capture_output=True, text=True, check=True)
    *records, summary = [json.loads(line) for line in done.stdout.splitlines()]
    totals: dict[str, list[Any]] = collections.defaultdict(lambda: [0.0, 0.0, set()])
    for record in records:
        entry = totals[record["kernel"]]
        entry[0] += record["cpu"]
        entry[1] += record["exclusive"]
        entry[2].add(record["signature"])
    ours = {k: v for k, v in totals.items() if k.startswith("slicer_core.")}
    theirs = {k: v for k, v in totals.items() if not k.startswith("slicer_core.")}
    print(f"   {'CPU s':>7} {'wall s':>7} {'sigs':>4}  kernel (exclusive of the kernels it calls)")
    for name, (cpu, wall, signatures) in sorted(ours.items(), key=lambda kv: -kv[1][0]):
        print(
            f"   {cpu:7.2f} {wall:7.2f} {len(signatures):4d}  {name.removeprefix('slicer_core.')}"
        )
    numba_cpu, numba_wall = (sum(v[i] for v in theirs.values()) for i in (0, 1))
    print(
        f"   {numba_cpu:7.2f} {numba_wall:7.2f} {len(theirs):4d}  (numba's own functions: "
        "np.*, sorts, ...), the costliest:"
    )
    for name, (cpu, wall, signatures) in sorted(theirs.items(), key=lambda kv: -kv[1][0])[:8]:
        print(f"   {cpu:7.2f} {wall:7.2f} {len(signatures):4d}    {name}")
    ours_cpu = sum(v[0] for v in ours.values())
    print(
        f"   total {ours_cpu + numba_cpu:.1f} s CPU compiling ({ours_cpu:.1f} s in {len(ours)} "
        f"of our kernels, {sum(len(v[2]) for v in ours.values())} signatures); the warm-up "
        f"took {summary['cpu']:.1f} s CPU, {summary['wall']:.1f} s wall; {load()} after"
    )


def cli(scratch: Path, bunny: Path, *extra: str) -> None:
    """The first ``slicer slice`` with an empty cache, then the second."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(scratch / f"cli-cache{'-'.join(extra)}")}
    slicer = Path(sys.executable).with_name("slicer")
    command = [str(slicer), "slice", str(bunny), *extra, "-o", str(scratch / "bunny.json")]
    shown = " ".join([*command[1:3], *extra])
    print(f"\n2. CLI: {shown} -o ... (empty NUMBA_CACHE_DIR)")
    runs = []
    for label in ("first (cold)", "second (warm)"):
        before = load()
        wall, cpu, stderr = timed(command, env)
        runs.append(wall)
        notice = [line for line in stderr.splitlines() if "compil" in line]
        print(f"   {label:14} {wall:6.2f} s wall, {cpu:6.2f} s CPU ({before}) {notice}")
    verdict = "met" if runs[0] <= CLI_TARGET_S else "MISSED"
    print(
        f"   first / second = {runs[0] / runs[1]:.1f}x; target first <= {CLI_TARGET_S:g} s: "
        f"{verdict} (21.6 s at 44d074f)"
    )


def service(scratch: Path, jobs: int, points: int, layers: int, cache: Path) -> list[float]:
    """``slicer serve`` with the numba cache ``cache`` (empty on its first use): time to
    ready, then ``jobs`` jobs in a row; their running times."""
    source, samples = cloud(points, seed=0)
    ply = scratch / "big.ply"
    if not ply.is_file():
        write_binary_ply(ply, samples)
    port = free_port()
    state = "empty" if not cache.is_dir() else "warm (filled by an earlier service)"
    data = scratch / f"data-{time.monotonic_ns()}"
    env = {
        **os.environ,
        "NUMBA_CACHE_DIR": str(cache),
        "SLICER_DATA_DIR": str(data),
        "SLICER_WORKERS": "1",
        "SLICER_LOG_LEVEL": "WARNING",
    }
    print(f"\n3. service: slicer serve, {state} NUMBA_CACHE_DIR, SLICER_WORKERS=1 ({load()})")
    url = f"http://127.0.0.1:{port}"
    started = time.perf_counter()
    process = subprocess.Popen(
        [sys.executable, "-m", "service.cli", "serve", "--port", str(port)],
        cwd=REPO,
        env=env,
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        first_answer = None
        while True:
            try:
                status = httpx.get(f"{url}/readyz", timeout=5).status_code
                if first_answer is None:
                    first_answer = (time.perf_counter() - started, status)
                if status == 200:
                    break
            except httpx.TransportError:
                pass
            if process.poll() is not None:
                raise RuntimeError("slicer serve ended")
            time.sleep(0.1)
        ready = time.perf_counter() - started
        cpu = session_cpu_seconds(process.pid)
        assert first_answer is not None
        verdict = "met" if ready <= READY_TARGET_S else "MISSED"
        print(
            f"   first answer after {first_answer[0]:.1f} s ({first_answer[1]}); /readyz 200 "
            f"after {ready:.1f} s wall, {cpu:.1f} s CPU of its processes ({load()}); "
            f"target <= {READY_TARGET_S:g} s: {verdict}"
        )
        print(f"   {jobs} jobs, one after the other: {points} points of {source}, {layers} layers")
        durations = []
        for n in range(jobs):
            before = load()
            with ply.open("rb") as handle:
                response = httpx.post(
                    f"{url}/v1/jobs",
                    files={"file": (ply.name, handle)},
                    data={"parameters": json.dumps({"layers": layers})},
                    timeout=600,
                )
            response.raise_for_status()
            job_id = response.json()["id"]
            while (job := httpx.get(f"{url}/v1/jobs/{job_id}", timeout=30).json())[
                "status"
            ] not in ("succeeded", "failed", "cancelled"):
                time.sleep(0.1)
            if job["status"] != "succeeded":
                raise RuntimeError(f"job failed: {job}")
            running = _seconds(job["finished_at"]) - _seconds(job["started_at"])
            durations.append(running)
            print(f"   job {n + 1:2d}: {running:6.2f} s running ({before})")
        first, last = durations[0], durations[-1]
        verdict = "met" if first <= last else "MISSED"
        print(
            f"   first / last = {first / last:.2f} (target <= 1: {verdict}); "
            f"median {sorted(durations)[len(durations) // 2]:.2f} s"
        )
        return durations
    finally:
        os.killpg(process.pid, signal.SIGTERM)
        try:
            process.wait(30)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)


def _seconds(stamp: str) -> float:
    from datetime import datetime

    return datetime.fromisoformat(stamp.replace("Z", "+00:00")).timestamp()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--skip-compile", action="store_true")
    parser.add_argument("--skip-cli", action="store_true")
    parser.add_argument("--skip-service", action="store_true")
    parser.add_argument("--jobs", type=int, default=10)
    parser.add_argument("--points", type=int, default=1_000_000)
    parser.add_argument("--layers", type=int, default=200)
    parser.add_argument(
        "--services", type=int, default=1, help="fresh services in turn, each with --jobs jobs"
    )
    parser.add_argument(
        "--shared-cache",
        action="store_true",
        help="one numba cache for every service (the later ones start warm), not one each",
    )
    args = parser.parse_args(argv)
    print(machine())
    commit = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], cwd=REPO, capture_output=True, text=True
    ).stdout.strip()
    print(f"commit {commit or '?'}; scratch caches under {tempfile.gettempdir()}")
    with tempfile.TemporaryDirectory(prefix="slicer-coldstart-") as folder:
        scratch = Path(folder)
        if not args.skip_compile:
            compile_table(scratch)
        if not args.skip_cli:
            bunny = DATA / "bunny.ply"
            if bunny.is_file():
                cli(scratch, bunny)  # a mesh (it has faces): the mesh kernels only
                cli(scratch, bunny, "--as-points")  # its vertices: the cloud pipeline's
            else:
                print(f"\n2. CLI: skipped, {bunny} not found")
        if not args.skip_service:
            runs = []
            for number in range(args.services):
                name = "serve-cache" if args.shared_cache else f"serve-cache-{number}"
                runs.append(service(scratch, args.jobs, args.points, args.layers, scratch / name))
            if len(runs) > 1:
                spread(runs)
    return 0


def spread(runs: list[list[float]]) -> None:
    """The first jobs of fresh services against their last jobs, over every service."""
    firsts, lasts = [run[0] for run in runs], [run[-1] for run in runs]
    ratios = [first / last for first, last in zip(firsts, lasts, strict=True)]
    median = statistics.median
    verdict = "met" if median(firsts) <= median(lasts) else "MISSED"
    print(
        f"\n   {len(runs)} fresh services: first jobs {', '.join(f'{s:.2f}' for s in firsts)} s "
        f"(median {median(firsts):.2f}), last jobs {', '.join(f'{s:.2f}' for s in lasts)} s "
        f"(median {median(lasts):.2f}); first / last per service: median "
        f"{median(ratios):.2f} (target <= 1: {verdict}); every job's median "
        f"{median([s for run in runs for s in run]):.2f} s ({load()})"
    )


if __name__ == "__main__":
    sys.exit(main())
