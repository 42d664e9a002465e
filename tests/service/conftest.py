"""Fixtures of the service tests: a live uvicorn server on a free port, synthetic clouds."""

from __future__ import annotations

import json
import socket
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
import uvicorn

from service.cli.serve import uvicorn_options
from service.main import create_app
from service.settings import Settings
from service.storage.keys import input_key
from service.storage.local import LocalStore
from service.store import JobStore
from tests.service.s3 import S3Server, s3_server

FINISHED = {"succeeded", "failed", "cancelled"}
WARMUP_TIMEOUT_S = 1200  # a cold numba cache on a saturated machine


def cylinder(path: Path, *, points: int = 3000, seed: int = 0) -> Path:
    """A seeded cylinder surface (radius 1, height 1) written as XYZ text."""
    rng = np.random.default_rng(seed)
    angles = rng.uniform(0.0, 2.0 * np.pi, points)
    cloud = np.column_stack([np.cos(angles), np.sin(angles), rng.uniform(0.0, 1.0, points)])
    np.savetxt(path, cloud, fmt="%.6f")
    return path


def server_settings(data_dir: Path, **overrides: Any) -> Settings:
    """Settings for a test server: fast polling, short leases, test hooks on."""
    values: dict[str, Any] = {
        "data_dir": data_dir,
        "workers": 2,
        "poll_interval_s": 0.05,
        "lease_s": 2.0,
        "test_hooks": True,
        **overrides,
    }
    return Settings(**values)


def enqueue(
    store: JobStore,
    layout: LocalStore,
    cloud: Path,
    *,
    layers: int = 4,
    hook: str | None = None,
    points: int = 0,
) -> str:
    """Queue a job of ``cloud`` straight in the store (no HTTP); return its id."""
    job_id = uuid.uuid4().hex
    target = input_key(job_id, cloud.suffix)
    layout.put(target, cloud.read_bytes())
    store.create(
        id=job_id,
        parameters=json.dumps({"layers": layers}),
        test_hook=hook,
        input_path=target,
        input_name=cloud.name,
        input_format=cloud.suffix.lstrip("."),
        input_points=points,
        input_bytes=layout.path(target).stat().st_size,
        input_sha256="0" * 64,
    )
    return job_id


@dataclass
class Live:
    """A running server and a client bound to it."""

    url: str
    settings: Settings
    client: httpx.Client

    def submit(
        self,
        cloud: Path,
        parameters: str | None = '{"layers": 8}',
        *,
        hook: str | None = None,
        headers: dict[str, str] | None = None,
    ) -> httpx.Response:
        data = {}
        if parameters is not None:
            data["parameters"] = parameters
        if hook is not None:
            data["test_hook"] = hook
        with open(cloud, "rb") as handle:
            return self.client.post(
                "/v1/jobs", files={"file": (cloud.name, handle)}, data=data, headers=headers
            )

    def wait(
        self,
        job_id: str,
        until: Callable[[dict[str, Any]], bool] = lambda job: job["status"] in FINISHED,
        *,
        timeout: float = 300.0,
        headers: dict[str, str] | None = None,
    ) -> dict[str, Any]:
        # The timeout only bounds a hang: a job queued behind others on a loaded CI
        # machine (load 20) took over 30 s to start, and no test passes by waiting less.
        deadline = time.monotonic() + timeout
        while True:
            job: dict[str, Any] = self.client.get(f"/v1/jobs/{job_id}", headers=headers).json()
            if until(job):
                return job
            if time.monotonic() > deadline:
                raise AssertionError(f"job {job_id} did not get there in {timeout} s: {job}")
            time.sleep(0.05)


@contextmanager
def live_server(settings: Settings, *, run_workers: bool = True, **headers: str) -> Iterator[Live]:
    """Run ``create_app(settings)`` under uvicorn in a thread; stop it on exit."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    app = create_app(settings, run_workers=run_workers)
    config = uvicorn.Config(app, lifespan="on", **uvicorn_options(settings))
    server = uvicorn.Server(config)
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    deadline = time.monotonic() + 30
    while not server.started:
        if not thread.is_alive() or time.monotonic() > deadline:
            raise RuntimeError("the test server did not start")
        time.sleep(0.02)
    # the kernels are warm (loaded, or compiled if the cache is cold) before any test
    if not app.state.kernels.ready.wait(WARMUP_TIMEOUT_S):
        raise RuntimeError("the test server's kernels did not warm up")
    url = f"http://127.0.0.1:{port}"
    try:
        with httpx.Client(base_url=url, timeout=30, headers=headers) as client:
            yield Live(url, settings, client)
    finally:
        server.should_exit = True
        thread.join(30)
        sock.close()


@pytest.fixture(scope="module")
def cloud(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 3000-point synthetic cylinder (slices in well under a second)."""
    return cylinder(tmp_path_factory.mktemp("clouds") / "cylinder.xyz")


@pytest.fixture(scope="module")
def live(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Live]:
    """A server shared by the tests of one module (auth off)."""
    with live_server(server_settings(tmp_path_factory.mktemp("data"))) as server:
        yield server


@pytest.fixture(scope="session")
def s3() -> Iterator[S3Server]:
    """A real S3-compatible server (moto) on loopback, shared by the session."""
    with s3_server() as server:
        yield server
