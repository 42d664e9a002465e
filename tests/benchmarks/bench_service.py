"""Load benchmark of the service (a script, not a test).

1. 100 concurrent clients poll ``GET /v1/jobs/{id}`` (each every ``--interval`` s, on its
   own keep-alive connection) while 4 jobs slice: p50/p99 latency.
2. One 500 MB upload: throughput (MB/s) and the growth of the server process's RSS.

Run: ``.venv/bin/python tests/benchmarks/bench_service.py [--clients 100] [--upload-mb 500]``
It starts ``slicer serve`` on a free loopback port with a temporary data directory and
stops it (and every process it started) at the end.
"""

from __future__ import annotations

import argparse
import asyncio
import os
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx
import numpy as np

REPO = Path(__file__).resolve().parents[2]


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port: int = sock.getsockname()[1]
        return port


def rss_mb(pid: int) -> float:
    """Resident set size of one process (not its children), in MB."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def start_server(data_dir: Path, port: int, workers: int) -> subprocess.Popen[bytes]:
    env = {
        **os.environ,
        "SLICER_DATA_DIR": str(data_dir),
        "SLICER_WORKERS": str(workers),
        "SLICER_LOG_LEVEL": "WARNING",
        "SLICER_MAX_QUEUED": "10000",
    }
    process = subprocess.Popen(
        [sys.executable, "-m", "service.cli", "serve", "--port", str(port)],
        cwd=REPO,
        env=env,
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        try:
            if httpx.get(f"http://127.0.0.1:{port}/readyz", timeout=1).status_code == 200:
                return process
        except httpx.TransportError:
            pass
        time.sleep(0.2)
    os.killpg(process.pid, signal.SIGKILL)
    raise RuntimeError("server did not start")


def cylinder_npy(path: Path, points: int, seed: int = 0) -> Path:
    rng = np.random.default_rng(seed)
    angles = rng.uniform(0.0, 2.0 * np.pi, points)
    cloud = np.column_stack([np.cos(angles), np.sin(angles), rng.uniform(0.0, 1.0, points)])
    np.save(path, cloud)
    return path


def submit(url: str, cloud: Path, parameters: str) -> str:
    with open(cloud, "rb") as handle:
        response = httpx.post(
            f"{url}/v1/jobs",
            files={"file": (cloud.name, handle)},
            data={"parameters": parameters},
            timeout=600,
        )
    response.raise_for_status()
    job_id: str = response.json()["id"]
    return job_id


async def _get(reader: asyncio.StreamReader, writer: asyncio.StreamWriter, path: str) -> int:
    """One keep-alive GET on a raw connection (a lean client: the server is measured)."""
    writer.write(f"GET {path} HTTP/1.1\r\nHost: bench\r\n\r\n".encode())
    await writer.drain()
    head = await reader.readuntil(b"\r\n\r\n")
    length = 0
    for line in head.split(b"\r\n"):
        if line.lower().startswith(b"content-length:"):
            length = int(line.split(b":")[1])
    await reader.readexactly(length)
    return int(head.split(b" ")[1])


async def poll(
    port: int, job_ids: list[str], clients: int, interval: float
) -> tuple[list[float], int]:
    """Each client polls one job's status every ``interval`` s until every job is finished."""
    latencies: list[float] = []
    errors = 0
    stop = asyncio.Event()

    async def client(index: int) -> None:
        nonlocal errors
        reader, writer = await asyncio.open_connection("127.0.0.1", port)
        path = f"/v1/jobs/{job_ids[index % len(job_ids)]}"
        await asyncio.sleep(interval * index / clients)  # spread the clients over a period
        while not stop.is_set():
            started = time.perf_counter()
            status = await _get(reader, writer, path)
            elapsed = time.perf_counter() - started
            latencies.append(elapsed)
            errors += status != 200
            await asyncio.sleep(max(0.0, interval - elapsed))
        writer.close()

    async def until_done() -> None:
        async with httpx.AsyncClient(base_url=f"http://127.0.0.1:{port}") as http:
            while True:
                jobs = [(await http.get(f"/v1/jobs/{job_id}")).json() for job_id in job_ids]
                if all(job["status"] in ("succeeded", "failed", "cancelled") for job in jobs):
                    stop.set()
                    return
                await asyncio.sleep(0.5)

    await asyncio.gather(until_done(), *(client(i) for i in range(clients)))
    return latencies, errors


def bench_polling(
    url: str, port: int, folder: Path, clients: int, points: int, interval: float
) -> None:
    clouds = [cylinder_npy(folder / f"job-{i}.npy", points, seed=i) for i in range(4)]
    job_ids = [submit(url, cloud, '{"layers": 40}') for cloud in clouds]
    started = time.perf_counter()
    latencies, errors = asyncio.run(poll(port, job_ids, clients, interval))
    elapsed = time.perf_counter() - started
    latencies.sort()
    p50 = statistics.median(latencies) * 1000
    p99 = latencies[int(0.99 * (len(latencies) - 1))] * 1000
    statuses = [httpx.get(f"{url}/v1/jobs/{j}").json()["status"] for j in job_ids]
    print(f"polling: {clients} clients every {interval} s; 4 jobs of {points} points x 40 layers")
    print(f"  jobs: {statuses} after {elapsed:.1f} s")
    rate = len(latencies) / elapsed
    print(f"  {len(latencies)} status requests ({rate:.0f}/s), {errors} not 200")
    print(f"  status latency p50 {p50:.1f} ms, p99 {p99:.1f} ms (target p99 < 50 ms)")


def bench_upload(url: str, port: int, server_pid: int, folder: Path, megabytes: int) -> None:
    points = megabytes * 1_000_000 // 24
    cloud = cylinder_npy(folder / "big.npy", points)
    size = cloud.stat().st_size
    boundary = "benchboundary7f3a"
    head = (
        f"--{boundary}\r\n"
        'Content-Disposition: form-data; name="parameters"\r\n\r\n{"layers": 4}\r\n'
        f"--{boundary}\r\n"
        'Content-Disposition: form-data; name="file"; filename="big.npy"\r\n'
        "Content-Type: application/octet-stream\r\n\r\n"
    ).encode()
    tail = f"\r\n--{boundary}--\r\n".encode()
    peak = [rss_mb(server_pid)]
    baseline = peak[0]
    sampling = threading.Event()

    def sample() -> None:
        while not sampling.is_set():
            peak[0] = max(peak[0], rss_mb(server_pid))
            time.sleep(0.02)

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    with socket.create_connection(("127.0.0.1", port)) as sock, open(cloud, "rb") as handle:
        request = (
            f"POST /v1/jobs HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n"
            f"Content-Type: multipart/form-data; boundary={boundary}\r\n"
            f"Content-Length: {len(head) + size + len(tail)}\r\nConnection: close\r\n\r\n"
        ).encode()
        started = time.perf_counter()
        sock.sendall(request + head)
        sock.sendfile(handle)
        sock.sendall(tail)
        sent = time.perf_counter() - started
        reply = b""
        while chunk := sock.recv(65536):
            reply += chunk
        answered = time.perf_counter() - started
    sampling.set()
    sampler.join()
    status = reply.split(b"\r\n", 1)[0].decode()
    body = reply.split(b"\r\n\r\n", 1)[-1]
    job_id = httpx.Response(200, content=body).json().get("id")
    if job_id:
        httpx.delete(f"{url}/v1/jobs/{job_id}")
    mb = size / 1e6
    print(f"upload: {mb:.0f} MB .npy ({points} points) -> {status}")
    print(f"  body sent in {sent:.2f} s: {mb / sent:.0f} MB/s (target >= 200 MB/s)")
    print(
        f"  202 after {answered:.2f} s incl. validation (read in a child): {mb / answered:.0f} MB/s"
    )
    print(f"  server RSS {baseline:.0f} MB -> peak {peak[0]:.0f} MB: +{peak[0] - baseline:.0f} MB")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clients", type=int, default=100)
    parser.add_argument("--points", type=int, default=60_000, help="points per polling job")
    parser.add_argument("--interval", type=float, default=0.5, help="seconds between polls")
    parser.add_argument("--upload-mb", type=int, default=500, help="0: skip the upload")
    parser.add_argument("--workers", type=int, default=4)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="slicer-bench-") as tmp:
        folder = Path(tmp)
        port = free_port()
        url = f"http://127.0.0.1:{port}"
        server = start_server(folder / "data", port, args.workers)
        try:
            print(
                f"server pid {server.pid} on {url}, {args.workers} workers, {os.cpu_count()} CPUs"
            )
            bench_polling(url, port, folder, args.clients, args.points, args.interval)
            if args.upload_mb:
                bench_upload(url, port, server.pid, folder, args.upload_mb)
        finally:
            os.killpg(server.pid, signal.SIGTERM)
            try:
                server.wait(30)
            except subprocess.TimeoutExpired:
                os.killpg(server.pid, signal.SIGKILL)
                server.wait(10)
    return 0


if __name__ == "__main__":
    sys.exit(main())
