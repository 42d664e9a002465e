"""A real ``slicer serve`` with an empty numba cache: 503 "warming up", then 200, then jobs.

The warm-up compiles every kernel (a minute or more on a busy machine): the deadlines
are generous and nothing is timed; what is asserted is the order of things.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from tests.service.conftest import cylinder

REPO = Path(__file__).resolve().parents[2]
DEADLINE_S = 1200.0
# the suite-wide 600 s timeout is too short for a cold compile on a saturated machine
pytestmark = [pytest.mark.slow, pytest.mark.timeout(2 * DEADLINE_S)]
PROBLEM = "application/problem+json"


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port: int = sock.getsockname()[1]
        return port


def first_answer(url: str, process: subprocess.Popen[bytes], deadline: float) -> httpx.Response:
    """The first response of ``url`` once the server listens."""
    while time.monotonic() < deadline and process.poll() is None:
        try:
            return httpx.get(url, timeout=10)
        except httpx.TransportError:
            time.sleep(0.05)
    raise AssertionError("slicer serve never answered")


def test_readyz_is_503_while_warming_then_200_and_jobs_run(tmp_path: Path) -> None:
    port = free_port()
    cache = tmp_path / "numba"
    log = tmp_path / "serve.log"
    env = {
        **os.environ,
        "NUMBA_CACHE_DIR": str(cache),
        "SLICER_DATA_DIR": str(tmp_path / "data"),
        "SLICER_WORKERS": "1",
        "SLICER_LOG_LEVEL": "INFO",
    }
    base = f"http://127.0.0.1:{port}"
    with log.open("wb") as stderr:
        process = subprocess.Popen(
            [sys.executable, "-m", "service.cli", "serve", "--port", str(port)],
            cwd=REPO,
            env=env,
            start_new_session=True,
            stdout=subprocess.DEVNULL,
            stderr=stderr,
        )
    try:
        deadline = time.monotonic() + DEADLINE_S
        warming = first_answer(f"{base}/readyz", process, deadline)
        assert warming.status_code == 503, warming.text
        assert warming.headers["content-type"].startswith(PROBLEM)
        assert "warming up" in warming.json()["detail"]
        assert int(warming.headers["retry-after"]) > 0
        assert httpx.get(f"{base}/healthz", timeout=10).status_code == 200, "alive meanwhile"

        # a job submitted while warming waits in the queue: its run pays no compile
        with cylinder(tmp_path / "c.xyz").open("rb") as handle:
            files = {"file": ("c.xyz", handle)}
            submitted = httpx.post(
                f"{base}/v1/jobs", files=files, data={"parameters": '{"layers": 4}'}, timeout=600
            )
        assert submitted.status_code == 202, submitted.text
        job_id = submitted.json()["id"]

        while True:
            # the job first: readiness never goes back, so a job seen running before a 503
            # started while warming (the other order races the warm-up's end on a busy machine)
            job = httpx.get(f"{base}/v1/jobs/{job_id}", timeout=10).json()
            ready = httpx.get(f"{base}/readyz", timeout=10)
            if ready.status_code == 200:
                break
            assert ready.status_code == 503 and "warming up" in ready.json()["detail"]
            assert job["status"] == "queued", "no job starts before the kernels are warm"
            assert time.monotonic() < deadline, "never ready"
            time.sleep(0.5)
        assert ready.json()["checks"] == {
            "kernels": True,
            "store": True,
            "storage": True,
            "supervisor": True,
        }

        while (job := httpx.get(f"{base}/v1/jobs/{job_id}", timeout=10).json())["status"] in {
            "queued",
            "running",
        }:
            assert time.monotonic() < deadline
            time.sleep(0.2)
        assert job["status"] == "succeeded", job
    finally:
        os.killpg(process.pid, signal.SIGTERM)
        try:
            process.wait(30)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait(30)
    lines = [json.loads(line) for line in log.read_text().splitlines() if line.startswith("{")]
    ready_lines = [x for x in lines if x["message"].startswith("kernels ready after ")]
    assert len(ready_lines) == 1 and "compiled " in ready_lines[0]["message"], ready_lines
    assert any(path.suffix == ".nbi" for path in cache.rglob("*")), "the warm-up filled the cache"
