"""Farm benchmark (a script, not a test): Celery workers on one big cloud, and overhead.

1. One synthetic cloud of ``--points`` points (a binary PLY of a seeded tube) sliced
   into ``--layers`` layers, split into ranges of ``--split-layers``: wall time from
   submission to ``succeeded`` with 1 and with 2 ``slicer worker --concurrency 1``
   processes (upload time is printed apart), then where it went (from the workers'
   logs: the plan step, each part, the merge) and the CPU seconds of the workers.
   Each worker is pinned to a CPU of its own (``--no-pin``: not), as a worker host of
   one CPU: unpinned, the single worker slices its parts on threads on both CPUs of
   this machine, so the ratio would mix the farm's scaling with the threads' gain.
2. A small job (3000 points, 8 layers) ``--repeat`` times: submission-to-succeeded
   time through the embedded pool and through Celery (a warm worker), median and the
   difference (the Celery path's overhead).

Run: ``.venv/bin/python tests/benchmarks/bench_farm.py [--points 10000000]``
It starts a throw-away redis-server (from the Debian package) on a free loopback port,
uses a SQLite store in a temporary data directory shared by API and workers, and stops
every process it started.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import sys
import tempfile
import time
from contextlib import ExitStack
from pathlib import Path
from typing import Any

import httpx
import numpy as np

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from tests.service.conftest import Live, cylinder, live_server  # noqa: E402
from tests.service.farm.processes import Farm, api_process, worker_process  # noqa: E402
from tests.service.farm.servers import free_port, redis_server  # noqa: E402


def write_tube_ply(path: Path, points: int, seed: int = 0) -> Path:
    """A tube (outer radius 1, inner 0.6, height 1) as binary little-endian float32 PLY."""
    rng = np.random.default_rng(seed)
    with open(path, "wb") as handle:
        header = (
            "ply\nformat binary_little_endian 1.0\n"
            f"element vertex {points}\n"
            "property float x\nproperty float y\nproperty float z\nend_header\n"
        )
        handle.write(header.encode("ascii"))
        chunk = 1_000_000
        for start in range(0, points, chunk):
            n = min(chunk, points - start)
            angles = rng.uniform(0.0, 2.0 * np.pi, n)
            radius = np.where(rng.random(n) < 0.5, 1.0, 0.6)
            block = np.column_stack(
                [radius * np.cos(angles), radius * np.sin(angles), rng.uniform(0.0, 1.0, n)]
            )
            handle.write(block.astype("<f4").tobytes())
    return path


def run_job(live: Live, cloud: Path, parameters: str, timeout: float) -> dict[str, float]:
    started = time.perf_counter()
    response = live.submit(cloud, parameters)
    assert response.status_code == 202, response.text
    accepted = time.perf_counter()
    job = live.wait(response.json()["id"], timeout=timeout)
    finished = time.perf_counter()
    assert job["status"] == "succeeded", job
    return {"upload": accepted - started, "run": finished - accepted, "total": finished - started}


def big_cloud(args: argparse.Namespace, root: Path, redis_url: str) -> None:
    cloud = write_tube_ply(root / "tube.ply", args.points)
    print(f"cloud: {args.points:,} points, {cloud.stat().st_size / 1e6:.0f} MB binary PLY")
    parameters = f'{{"layers": {args.layers}}}'
    parts = -(-args.layers // args.split_layers)
    cpus = sorted(os.sched_getaffinity(0))
    runs = {}
    for workers in (1, 2):
        data = root / f"big-{workers}"
        farm = Farm(data, f"sqlite:///{data / 'jobs.sqlite3'}", redis_url, args.split_layers)
        farm.lease_s = 60.0
        overrides: dict[str, Any] = {"max_points": 100_000_000, "job_timeout_s": 7200.0}
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        since = time.time()
        with ExitStack() as stack:
            for number in range(workers):
                pin = None if args.no_pin else {cpus[number % len(cpus)]}
                stack.enter_context(worker_process(farm, cpus=pin))
            live = stack.enter_context(live_server(farm.settings(**overrides)))
            # the upload of a big cloud (and its check) outlasts the test client's 30 s
            # on a loaded machine
            live.client.timeout = httpx.Timeout(args.timeout)
            times = run_job(live, cloud, parameters, timeout=args.timeout)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)  # the workers, stopped
        cpu = after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime
        runs[workers] = times["run"]
        pinned = "unpinned" if args.no_pin else "each on a CPU of its own"
        print(
            f"{workers} worker process(es), {pinned}: {times['run']:.1f} s from submission "
            f"to succeeded ({args.layers} layers in {parts} parts; upload and check "
            f"{times['upload']:.1f} s; load {load()})"
        )
        print(f"  {timeline(root, since)}; workers' CPU {cpu:.1f} s (with their start)")
    print(f"2 workers / 1 worker: {runs[1] / runs[2]:.2f}x (target >= 1.7x)")


def load() -> str:
    return " ".join(f"{value:.1f}" for value in os.getloadavg())


def timeline(folder: Path, since: float) -> str:
    """The plan step, the parts and the merge of a run started at ``since`` (epoch
    seconds), from the logs of its workers (``worker-*.log`` in ``folder`` written since)."""
    plan: list[float] = []
    parts: list[list[float]] = []
    merge: list[float] = []
    for log in sorted(folder.glob("worker-*.log")):
        if log.stat().st_mtime < since:
            continue
        own = []
        for line in log.read_text(errors="replace").splitlines():
            try:
                record = json.loads(line)
            except ValueError:
                continue
            message = str(record.get("message", ""))
            if "merge_s" in record:
                merge.append(float(record["merge_s"]))
            elif " succeeded in " in message:
                seconds = float(message.split(" succeeded in ")[1].split("s:")[0])
                (plan if "slicer.run_job" in message else own).append(seconds)
        if own:
            parts.append(own)
    listed = "; ".join(", ".join(f"{s:.1f}" for s in own) for own in parts)
    return (
        f"plan step {sum(plan):.1f} s, parts by worker {listed} s (the last with the "
        f"merge, {sum(merge):.1f} s)"
    )


def overhead(args: argparse.Namespace, root: Path, redis_url: str) -> None:
    cloud = cylinder(root / "small.xyz")
    parameters = '{"layers": 8}'
    runs: dict[str, list[dict[str, float]]] = {}
    for name, queue in (("embedded pool", "local"), ("Celery", "celery")):
        data = root / f"small-{queue}"
        farm = Farm(data, f"sqlite:///{data / 'jobs.sqlite3'}", redis_url)
        port = free_port()
        url = f"http://127.0.0.1:{port}"
        with ExitStack() as stack:
            if queue == "celery":
                stack.enter_context(worker_process(farm))
            stack.enter_context(api_process(farm, port, SLICER_QUEUE=queue, SLICER_WORKERS="1"))
            client = stack.enter_context(httpx.Client(base_url=url, timeout=60))
            live = Live(url, farm.settings(), client)
            run_job(live, cloud, parameters, 60)  # warm-up
            runs[name] = [run_job(live, cloud, parameters, 60) for _ in range(args.repeat)]
    print(f"small job (3000 points, 8 layers), median of {args.repeat} (ms):")
    medians = {}
    for name, results in runs.items():
        medians[name] = {key: statistics.median(r[key] for r in results) for key in results[0]}
        upload, run, total = (medians[name][k] * 1000 for k in ("upload", "run", "total"))
        print(f"  {name:13s} total {total:5.0f}  (POST {upload:4.0f}, 202 to succeeded {run:5.0f})")
    extra = medians["Celery"]["total"] - medians["embedded pool"]["total"]
    print(f"  Celery path overhead: {extra * 1000:+.0f} ms")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=10_000_000)
    parser.add_argument("--layers", type=int, default=200)
    parser.add_argument("--split-layers", type=int, default=50)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--timeout", type=float, default=1800.0)
    parser.add_argument("--skip-big", action="store_true")
    parser.add_argument("--skip-small", action="store_true")
    parser.add_argument("--no-pin", action="store_true", help="workers on every CPU")
    parser.add_argument("--keep", type=Path, help="work in this folder and keep it (logs)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="slicer-bench-farm-") as folder:
        root = Path(folder) if args.keep is None else args.keep
        root.mkdir(parents=True, exist_ok=True)
        with redis_server(root) as redis:
            if not args.skip_small:
                overhead(args, root, redis.url)
            if not args.skip_big:
                big_cloud(args, root, redis.url)
    return 0


if __name__ == "__main__":
    sys.exit(main())
