"""Crash safety with real processes: kill -9 of a job or the server, dying jobs, cancel."""

from __future__ import annotations

import os
import signal
import socket
import sqlite3
import subprocess
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import httpx
import pytest

from service.store import JobStore
from tests.service.conftest import Live, live_server, server_settings
from tests.service.servers import popen_serve, wait_ready

pytestmark = pytest.mark.slow


def worker_pid(live: Live, job_id: str) -> int:
    store = JobStore(live.settings.resolved_database_url)
    try:
        record = store.get(job_id)
        assert record is not None and record.worker_pid is not None
        return record.worker_pid
    finally:
        store.close()


@pytest.mark.load
def test_kill_9_of_the_job_process_is_retried(live: Live, cloud: Path) -> None:
    job = live.submit(cloud, '{"layers": 12}', hook="slow:0.15").json()
    live.wait(job["id"], lambda j: j["status"] == "running" and j["progress"]["layers_done"] >= 2)
    os.kill(worker_pid(live, job["id"]), signal.SIGKILL)
    done = live.wait(job["id"], timeout=60)
    assert done["status"] == "succeeded", done
    assert done["attempts"] == 2
    assert done["progress"] == {"layers_done": 12, "layers_total": 12}


def test_a_job_that_kills_itself_fails_after_max_attempts(live: Live, cloud: Path) -> None:
    job = live.submit(cloud, hook="die-always").json()
    done = live.wait(job["id"], timeout=60)
    assert done["status"] == "failed"
    assert done["attempts"] == live.settings.max_attempts == 3
    assert done["error"]["type"] == "ProcessDied"
    assert "killed by SIGKILL on attempt 3" in done["error"]["detail"]


@pytest.mark.load
@pytest.mark.parametrize("hook", ["slow:0.2", "slow:30"], ids=["cooperative", "terminated"])
def test_cancel_of_a_running_job_lands_within_2_s(live: Live, cloud: Path, hook: str) -> None:
    job = live.submit(cloud, '{"layers": 40}', hook=hook).json()
    live.wait(job["id"], lambda j: j["status"] == "running" and j["progress"]["layers_done"] >= 1)
    started = time.monotonic()
    response = live.client.delete(f"/v1/jobs/{job['id']}")
    assert response.status_code == 202 and response.json()["cancel_requested"]
    done = live.wait(job["id"], timeout=2.0)
    assert done["status"] == "cancelled"
    assert time.monotonic() - started < 2.0
    assert live.client.get(f"/v1/jobs/{job['id']}/result").status_code == 409


def test_a_queued_job_is_cancelled_at_once(tmp_path: Path, cloud: Path) -> None:
    with live_server(server_settings(tmp_path / "data", workers=1)) as live:
        busy = live.submit(cloud, '{"layers": 40}', hook="slow:0.2").json()
        live.wait(busy["id"], lambda j: j["status"] == "running")
        waiting = live.submit(cloud).json()
        response = live.client.delete(f"/v1/jobs/{waiting['id']}")
        assert response.status_code == 200 and response.json()["status"] == "cancelled"
        live.client.delete(f"/v1/jobs/{busy['id']}")
        assert live.wait(busy["id"])["status"] == "cancelled"


def test_concurrent_duplicate_posts_return_one_job(live: Live, cloud: Path) -> None:
    ids: list[str] = []

    def post() -> None:
        with httpx.Client(base_url=live.url, timeout=30) as client, open(cloud, "rb") as handle:
            response = client.post(
                "/v1/jobs",
                files={"file": ("cylinder.xyz", handle)},
                data={"parameters": '{"layers": 4}'},
                headers={"Idempotency-Key": "same-order"},
            )
            assert response.status_code == 202, response.text
            ids.append(response.json()["id"])

    threads = [threading.Thread(target=post) for _ in range(4)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(60)
    assert len(ids) == 4 and len(set(ids)) == 1
    assert live.wait(ids[0])["status"] == "succeeded"


def test_a_graceful_stop_requeues_running_jobs(tmp_path: Path, cloud: Path) -> None:
    settings = server_settings(tmp_path / "data", lease_s=60.0)  # no waiting for a lease
    with live_server(settings) as live:
        job = live.submit(cloud, '{"layers": 12}', hook="slow:0.2").json()
        live.wait(job["id"], lambda j: j["progress"]["layers_done"] >= 1)
    with live_server(settings) as live:
        done = live.wait(job["id"], timeout=30)
        assert done["status"] == "succeeded" and done["attempts"] == 2


# ---- the whole server, as a process tree -------------------------------------------


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port: int = sock.getsockname()[1]
        return port


@contextmanager
def server_process(data_dir: Path, port: int) -> Iterator[subprocess.Popen[bytes]]:
    """``slicer serve`` in its own session (so that killpg reaches every process of it)."""
    env = {
        **os.environ,
        "SLICER_DATA_DIR": str(data_dir),
        "SLICER_WORKERS": "2",
        "SLICER_LEASE_S": "2",
        "SLICER_POLL_INTERVAL_S": "0.05",
        "SLICER_TEST_HOOKS": "true",
        "SLICER_LOG_LEVEL": "WARNING",
    }
    process = popen_serve(env, port)
    try:
        wait_ready(process, port)
        yield process
    finally:
        with_group = process.poll() is None
        if with_group:
            os.killpg(process.pid, signal.SIGTERM)
        try:
            process.wait(30)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait(10)


def process_group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    return True


@pytest.mark.load
def test_kill_9_of_the_whole_server_then_restart_completes_the_job(
    tmp_path: Path, cloud: Path
) -> None:
    data_dir, port = tmp_path / "data", free_port()
    url = f"http://127.0.0.1:{port}"
    with server_process(data_dir, port) as server, httpx.Client(base_url=url, timeout=30) as client:
        with open(cloud, "rb") as handle:
            job = client.post(
                "/v1/jobs",
                files={"file": ("cylinder.xyz", handle)},
                data={"parameters": '{"layers": 12}', "test_hook": "slow:0.15"},
            ).json()
        live = Live(url, server_settings(data_dir), client)
        live.wait(
            job["id"], lambda j: j["status"] == "running" and j["progress"]["layers_done"] >= 2
        )
        os.killpg(server.pid, signal.SIGKILL)
        server.wait(10)
        deadline = time.monotonic() + 10
        while process_group_alive(server.pid) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not process_group_alive(server.pid)
    with server_process(data_dir, port), httpx.Client(base_url=url, timeout=30) as client:
        live = Live(url, server_settings(data_dir), client)
        done = live.wait(job["id"], timeout=60)
        assert done["status"] == "succeeded", done
        assert done["attempts"] == 2
        result = client.get(f"/v1/jobs/{job['id']}/result")
        assert result.status_code == 200 and len(result.json()["layers"]) == 12


@pytest.mark.load
def test_an_orphaned_attempt_never_overwrites_a_later_one(tmp_path: Path, cloud: Path) -> None:
    data_dir, port = tmp_path / "data", free_port()
    url = f"http://127.0.0.1:{port}"
    with server_process(data_dir, port) as first, httpx.Client(base_url=url, timeout=30) as client:
        with open(cloud, "rb") as handle:
            job = client.post(
                "/v1/jobs",
                files={"file": ("cylinder.xyz", handle)},
                data={"parameters": '{"layers": 80}', "test_hook": "slow:0.15"},
            ).json()
        live = Live(url, server_settings(data_dir), client)
        live.wait(job["id"], lambda j: j["progress"]["layers_done"] >= 2)
        orphan = worker_pid(live, job["id"])
        os.kill(first.pid, signal.SIGKILL)  # only the server: its job process lives on
        first.wait(10)
        # Frozen until attempt 2 has begun: on a loaded machine the orphan would otherwise
        # finish as attempt 1 before the new server starts, and there is no later attempt.
        freeze_outside_a_write(orphan, data_dir / "jobs.sqlite3")
        try:
            with server_process(data_dir, port):
                try:
                    live.wait(job["id"], lambda j: j["attempts"] >= 2, timeout=120)
                finally:
                    os.kill(orphan, signal.SIGCONT)  # still slicing, as attempt 1
                done = live.wait(job["id"], timeout=120)
                assert done["status"] == "succeeded" and done["attempts"] == 2
                store = JobStore(live.settings.resolved_database_url)
                record = store.get(job["id"])
                store.close()
                assert record is not None and record.result_path == f"results/{job['id']}/attempt-2"
                # the orphan saw that attempt 2 owns the job, stopped, and removed its files
                assert not (data_dir / "results" / job["id"] / "attempt-1").exists()
                assert not pid_alive(orphan)
        finally:
            if process_group_alive(first.pid):
                os.killpg(first.pid, signal.SIGKILL)


def freeze_outside_a_write(pid: int, database: Path) -> None:
    """SIGSTOP ``pid`` at a moment it holds no write lock on the SQLite ``database``."""
    for _ in range(200):
        os.kill(pid, signal.SIGSTOP)
        probe = sqlite3.connect(database, timeout=0.0, isolation_level=None)
        try:
            probe.execute("BEGIN IMMEDIATE")
            probe.execute("ROLLBACK")
            return
        except sqlite3.OperationalError:  # frozen inside a write: let it finish
            os.kill(pid, signal.SIGCONT)
            time.sleep(0.01)
        finally:
            probe.close()
    raise AssertionError(f"process {pid} never left its write to {database}")


def pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True
