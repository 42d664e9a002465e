"""A farm of real processes for tests: ``slicer worker`` and ``slicer serve`` subprocesses.

Each runs in its own session, so that ``killpg`` reaches every process it started (pool
processes, forkservers, job processes), and is always stopped on exit.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from service.settings import Settings
from service.store import JobStore
from tests.service.conftest import server_settings
from tests.service.servers import popen_serve, wait_ready

REPO = Path(__file__).resolve().parents[3]


@dataclass
class Farm:
    """What API and workers of one test share: data directory, database and broker."""

    data_dir: Path
    database_url: str
    broker_url: str
    split_layers: int = 1000
    lease_s: float = 2.0
    max_attempts: int = 3
    # settings of an S3 result store (tests.service.s3.S3Server.settings); empty: data_dir
    storage: dict[str, str] = field(default_factory=dict)
    # the data directory of the worker hosts; None: data_dir, shared with the API
    worker_data_dir: Path | None = None

    def env(self, **extra: str) -> dict[str, str]:
        return {
            **os.environ,
            **self._storage_env(),
            "SLICER_QUEUE": "celery",
            "SLICER_DATA_DIR": str(self.worker_data_dir or self.data_dir),
            "SLICER_DATABASE_URL": self.database_url,
            "SLICER_BROKER_URL": self.broker_url,
            "SLICER_SPLIT_LAYERS": str(self.split_layers),
            "SLICER_LEASE_S": str(self.lease_s),
            "SLICER_MAX_ATTEMPTS": str(self.max_attempts),
            "SLICER_POLL_INTERVAL_S": "0.05",
            "SLICER_RECONCILE_INTERVAL_S": "0.5",
            "SLICER_TEST_HOOKS": "true",
            "SLICER_LOG_LEVEL": "WARNING",
            **extra,
        }

    def _storage_env(self) -> dict[str, str]:
        """The result store as a farm host's environment: the bucket and endpoint as
        settings, the credentials and region as the standard AWS variables."""
        if not self.storage:
            return {}
        return {
            "SLICER_STORAGE_URL": self.storage["storage_url"],
            "SLICER_S3_ENDPOINT_URL": self.storage["s3_endpoint_url"],
            "AWS_ACCESS_KEY_ID": self.storage["s3_access_key_id"],
            "AWS_SECRET_ACCESS_KEY": self.storage["s3_secret_access_key"],
            "AWS_DEFAULT_REGION": self.storage["s3_region"],
        }

    def settings(self, **overrides: Any) -> Settings:
        """Settings of an API in the test process (queue=celery)."""
        values: dict[str, Any] = {
            "queue": "celery",
            "database_url": self.database_url,
            "broker_url": self.broker_url,
            "split_layers": self.split_layers,
            "lease_s": self.lease_s,
            "max_attempts": self.max_attempts,
            "reconcile_interval_s": 0.5,
            **self.storage,
            **overrides,
        }
        return server_settings(self.data_dir, **values)

    def store(self) -> JobStore:
        return JobStore(self.database_url)


def _stop_group(process: subprocess.Popen[bytes], *, grace: float = 20.0) -> None:
    if process.poll() is None:
        try:
            os.killpg(process.pid, signal.SIGTERM)
            process.wait(grace)
        except (subprocess.TimeoutExpired, ProcessLookupError):
            pass
    with contextlib.suppress(ProcessLookupError):  # what is left: job processes, forkservers
        os.killpg(process.pid, signal.SIGKILL)
    if process.poll() is None:
        process.wait(10)


# Runs argv[2:] with Python on the CPUs listed in argv[1] (the affinity is kept by exec).
_PINNED = (
    "import os, sys; os.sched_setaffinity(0, {int(c) for c in sys.argv[1].split(',')}); "
    "os.execv(sys.executable, [sys.executable, *sys.argv[2:]])"
)


@contextmanager
def worker_process(
    farm: Farm, *, concurrency: int = 1, cpus: set[int] | None = None
) -> Iterator[subprocess.Popen[bytes]]:
    """``slicer worker --concurrency N``, ready to take jobs when this yields; with
    ``cpus``, it and its processes run on those CPUs only (a worker host that size)."""
    log = farm.data_dir.parent / f"worker-{time.monotonic_ns()}.log"
    env = farm.env(SLICER_LOG_LEVEL="INFO")
    command = ["-m", "service.cli", "worker", "--concurrency", str(concurrency)]
    if cpus is not None:
        command = ["-c", _PINNED, ",".join(str(c) for c in sorted(cpus)), *command]
    with open(log, "wb") as output:
        process = subprocess.Popen(
            [sys.executable, *command],
            cwd=REPO,
            env=env,
            start_new_session=True,
            stdout=output,
            stderr=subprocess.STDOUT,
        )
    try:
        deadline = time.monotonic() + 60
        while b" ready." not in log.read_bytes():
            if process.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"slicer worker did not start:\n{log.read_text()[-2000:]}")
            time.sleep(0.1)
        yield process
    finally:
        _stop_group(process)


@contextmanager
def api_process(farm: Farm, port: int, **env: str) -> Iterator[subprocess.Popen[bytes]]:
    """``slicer serve`` (queue=celery unless ``env`` overrides), ready when this yields."""
    process = popen_serve(farm.env(**env), port)
    try:
        wait_ready(process, port)
        yield process
    finally:
        _stop_group(process)
