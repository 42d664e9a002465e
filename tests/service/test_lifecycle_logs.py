"""Job lifecycle logs: started, succeeded, failed, cancelled (and retried), each with the
attempt, durations and the request id of the POST that created the job."""

from __future__ import annotations

import json
import logging
import sqlite3
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from service.logs import JsonFormatter
from service.store import JobStore
from tests.service.conftest import Live, cylinder, live_server, server_settings


@pytest.fixture
def job_logs(caplog: pytest.LogCaptureFixture) -> Iterator[pytest.LogCaptureFixture]:
    with caplog.at_level(logging.INFO, logger="slicer.jobs"):
        yield caplog


def lines(caplog: pytest.LogCaptureFixture, job_id: str) -> list[dict[str, Any]]:
    """The job's lifecycle lines as the JSON logs print them, oldest first."""
    formatter = JsonFormatter()
    return [
        json.loads(formatter.format(record))
        for record in caplog.records
        if record.name == "slicer.jobs" and getattr(record, "job_id", None) == job_id
    ]


def wait_for(caplog: pytest.LogCaptureFixture, job_id: str, message: str) -> list[dict[str, Any]]:
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        found = lines(caplog, job_id)
        if any(line["message"] == message for line in found):
            return found
        time.sleep(0.05)
    raise AssertionError(f"no {message!r} line for {job_id}: {lines(caplog, job_id)}")


def submit(live: Live, cloud: Path, request_id: str, **kwargs: Any) -> str:
    response = live.submit(cloud, headers={"X-Request-ID": request_id}, **kwargs)
    assert response.status_code == 202, response.text
    job_id: str = response.json()["id"]
    return job_id


@pytest.fixture
def small_cloud(tmp_path: Path) -> Path:
    return cylinder(tmp_path / "c.xyz", points=500)


def test_a_job_logs_started_then_succeeded_with_the_posts_request_id(
    tmp_path: Path, small_cloud: Path, job_logs: pytest.LogCaptureFixture
) -> None:
    with live_server(server_settings(tmp_path / "data")) as live:
        job_id = submit(live, small_cloud, "post-ok-1", parameters='{"layers": 3}')
        job = live.wait(job_id)
        found = wait_for(job_logs, job_id, "job succeeded")
    started, succeeded = found
    assert started["message"] == "job started" and started["level"] == "info"
    assert succeeded["level"] == "info" and job["status"] == "succeeded"
    for line in found:
        assert line["request_id"] == "post-ok-1" and line["attempt"] == 1
    assert started["queued_s"] >= 0
    assert 0 < succeeded["duration_s"] <= succeeded["total_s"] < 30
    assert succeeded["status"] == "succeeded" and "error_type" not in succeeded
    assert succeeded["layers_done"] == succeeded["layers_total"] == 3


def test_a_lost_attempt_logs_retried_then_failed_on_the_last_attempt(
    tmp_path: Path, small_cloud: Path, job_logs: pytest.LogCaptureFixture
) -> None:
    settings = server_settings(tmp_path / "data", max_attempts=2)
    with live_server(settings) as live:
        job_id = submit(live, small_cloud, "post-dies", hook="die-always")
        assert live.wait(job_id)["status"] == "failed"
        found = wait_for(job_logs, job_id, "job failed")
    messages = [(line["message"], line["attempt"]) for line in found]
    assert messages == [
        ("job started", 1),
        ("job retried", 1),
        ("job started", 2),
        ("job failed", 2),
    ]
    failed = found[-1]
    assert failed["level"] == "warning" and failed["error_type"] == "ProcessDied"
    assert found[1]["reason"] == "ProcessDied"
    assert {line["request_id"] for line in found} == {"post-dies"}
    assert failed["duration_s"] > 0


def test_a_running_job_cancelled_logs_its_duration(
    tmp_path: Path, small_cloud: Path, job_logs: pytest.LogCaptureFixture
) -> None:
    with live_server(server_settings(tmp_path / "data")) as live:
        job_id = submit(live, small_cloud, "post-slow", hook="slow:0.3")
        live.wait(job_id, lambda job: job["progress"]["layers_done"] >= 1)
        response = live.client.delete(f"/v1/jobs/{job_id}", headers={"X-Request-ID": "del-1"})
        assert response.status_code == 202
        assert live.wait(job_id)["status"] == "cancelled"
        found = wait_for(job_logs, job_id, "job cancelled")
    cancelled = found[-1]
    assert [line["message"] for line in found] == ["job started", "job cancelled"]
    assert cancelled["request_id"] == "post-slow" and cancelled["attempt"] == 1
    assert cancelled["duration_s"] >= 0.3 and cancelled["status"] == "cancelled"


def test_a_queued_job_cancelled_names_both_requests(
    tmp_path: Path, small_cloud: Path, job_logs: pytest.LogCaptureFixture
) -> None:
    with live_server(server_settings(tmp_path / "data"), run_workers=False) as live:
        job_id = submit(live, small_cloud, "post-queued")
        response = live.client.delete(f"/v1/jobs/{job_id}", headers={"X-Request-ID": "del-2"})
        assert response.status_code == 200 and response.json()["status"] == "cancelled"
        (cancelled,) = wait_for(job_logs, job_id, "job cancelled")
    assert cancelled["request_id"] == "post-queued"
    assert cancelled["cancel_request_id"] == "del-2"
    assert cancelled["attempt"] == 0 and cancelled["duration_s"] >= 0


def test_a_store_from_before_the_request_id_column_opens_and_gains_it(tmp_path: Path) -> None:
    path = tmp_path / "old.sqlite3"
    url = f"sqlite:///{path}"
    JobStore(url).close()
    with sqlite3.connect(path) as conn:  # the table as the previous version made it
        conn.execute("ALTER TABLE jobs DROP COLUMN request_id")
        conn.execute(
            "INSERT INTO jobs (id, status, owner_key, parameters, input_path, input_name,"
            " input_format, input_points, input_dropped, input_bytes, input_sha256, attempt,"
            " layers_done, created_at, updated_at)"
            " VALUES ('old', 'queued', '', '{}', 'p', 'n', 'xyz', 3, 0, 9, 'h', 0, 0, 1, 1)"
        )
    conn.close()
    store = JobStore(url)
    try:
        old = store.get("old")
        assert old is not None and old.request_id is None
        new = store.create(
            id="new",
            parameters="{}",
            input_path="p",
            input_name="n",
            input_format="xyz",
            input_points=3,
            input_bytes=9,
            input_sha256="h",
            request_id="post-9",
        )
        assert new.request_id == "post-9"
    finally:
        store.close()
    JobStore(url).close()  # a second opening finds nothing to add
    with sqlite3.connect(path) as conn:
        names = [row[1] for row in conn.execute("PRAGMA table_info(jobs)")]
    conn.close()
    assert names.count("request_id") == 1
