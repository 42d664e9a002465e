"""JobStore on a real SQLite file: conditional claims, attempts, leases, idempotency, pages."""

from __future__ import annotations

import time
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from service.store import JobStatus, JobStore


@pytest.fixture
def store(tmp_path: Path) -> Iterator[JobStore]:
    created = JobStore(f"sqlite:///{tmp_path / 'jobs.sqlite3'}")
    yield created
    created.close()


def new_job(store: JobStore, **values: Any) -> str:
    return store.create(**_values(**values)).id


def test_sqlite_runs_in_wal_mode(store: JobStore) -> None:
    with store.engine.connect() as conn:
        assert conn.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"


def test_a_queued_job_is_claimed_once(store: JobStore) -> None:
    job_id = new_job(store)
    first = store.claim_next("a", 10)
    assert first is not None and first.id == job_id
    assert first.status == JobStatus.RUNNING and first.attempt == 1 and first.lease_owner == "a"
    assert store.claim_next("b", 10) is None


def test_claims_go_oldest_first(store: JobStore) -> None:
    older = new_job(store)
    time.sleep(0.01)
    new_job(store)
    claimed = store.claim_next("a", 10)
    assert claimed is not None and claimed.id == older


def test_a_stale_attempt_cannot_commit(store: JobStore) -> None:
    job_id = new_job(store)
    store.claim_next("a", 10)
    assert store.retry_or_fail(job_id, 1, max_attempts=3, error_type="X", detail="died")
    second = store.claim_next("b", 10)
    assert second is not None and second.attempt == 2
    # the orphaned attempt 1 finishes late: nothing it writes sticks
    assert not store.progress(job_id, 1, 5, 5)
    assert not store.succeed(job_id, 1, result_path="results/x/attempt-1", etag="e", seconds=1)
    assert not store.fail(job_id, 1, error_type="X", title="t", detail="d")
    assert store.succeed(job_id, 2, result_path="results/x/attempt-2", etag="e", seconds=1)
    record = store.get(job_id)
    assert record is not None
    assert record.status == JobStatus.SUCCEEDED and record.result_path.endswith("attempt-2")
    assert record.error_type is None


def test_retry_until_max_attempts_then_fail(store: JobStore) -> None:
    job_id = new_job(store)
    for attempt in (1, 2):
        store.claim_next("a", 10)
        status = store.retry_or_fail(
            job_id, attempt, max_attempts=3, error_type="ProcessDied", detail="killed"
        )
        assert status == JobStatus.QUEUED
    store.claim_next("a", 10)
    status = store.retry_or_fail(job_id, 3, max_attempts=3, error_type="ProcessDied", detail="k")
    assert status == JobStatus.FAILED
    record = store.get(job_id)
    assert record is not None and record.status == JobStatus.FAILED
    assert record.error_type == "ProcessDied" and "3 of 3 attempts" in (record.error_detail or "")


def test_heartbeat_keeps_a_lease_and_expiry_reveals_it(store: JobStore) -> None:
    job_id = new_job(store)
    store.claim_next("a", 0.05)
    time.sleep(0.1)
    assert [r.id for r in store.expired_leases()] == [job_id]
    assert store.heartbeat("a", 10) == 1
    assert store.expired_leases() == []
    assert store.heartbeat("someone-else", 10) == 0


def test_cancel_queued_is_immediate_running_is_requested(store: JobStore) -> None:
    queued = new_job(store)
    record = store.request_cancel(queued)
    assert record is not None and record.status == JobStatus.CANCELLED
    running = new_job(store)
    store.claim_next("a", 10)
    record = store.request_cancel(running)
    assert record is not None and record.status == JobStatus.RUNNING
    assert record.cancel_requested_at is not None
    assert store.cancel_requested(running, 1)
    assert store.cancelled(running, 1)
    finished = store.get(running)
    assert finished is not None and finished.status == JobStatus.CANCELLED


def test_finished_jobs_never_move(store: JobStore) -> None:
    job_id = new_job(store)
    store.claim_next("a", 10)
    store.succeed(job_id, 1, result_path="r", etag="e", seconds=1)
    assert not store.cancelled(job_id, 1)
    assert store.retry_or_fail(job_id, 1, max_attempts=3, error_type="X", detail="d") is None
    assert store.request_cancel(job_id).status == JobStatus.SUCCEEDED  # type: ignore[union-attr]


def test_idempotency_key_is_unique_per_owner(store: JobStore) -> None:
    first, created = store.create_idempotent(
        **_values(owner_key="alice", idempotency_key="k", request_fingerprint="f")
    )
    assert created
    again, created = store.create_idempotent(
        **_values(owner_key="alice", idempotency_key="k", request_fingerprint="f")
    )
    assert not created and again.id == first.id
    other, created = store.create_idempotent(
        **_values(owner_key="bob", idempotency_key="k", request_fingerprint="f")
    )
    assert created and other.id != first.id


def test_list_is_newest_first_paginated_and_per_owner(store: JobStore) -> None:
    ids = []
    for _ in range(5):
        ids.append(new_job(store, owner_key="alice"))
        time.sleep(0.005)
    new_job(store, owner_key="bob")
    page, count = store.page(owner_key="alice", limit=2, offset=1)
    assert count == 5
    assert [r.id for r in page] == [ids[3], ids[2]]
    assert store.get(ids[0], owner_key="bob") is None


def _values(**values: Any) -> dict[str, Any]:
    job_id = uuid.uuid4().hex
    return {
        "id": job_id,
        "parameters": "{}",
        "input_path": f"inputs/{job_id}/cloud.xyz",
        "input_name": "cloud.xyz",
        "input_format": "xyz",
        "input_points": 10,
        "input_bytes": 100,
        "input_sha256": "0" * 64,
        **values,
    }


def test_a_lost_attempt_of_a_cancelled_job_is_not_retried(store: JobStore) -> None:
    job_id = new_job(store)
    store.claim_next("a", 10)
    store.request_cancel(job_id)
    status = store.retry_or_fail(job_id, 1, max_attempts=3, error_type="X", detail="died")
    assert status == JobStatus.CANCELLED


def test_the_schema_compiles_for_postgresql() -> None:
    from sqlalchemy.dialects import postgresql
    from sqlalchemy.schema import CreateIndex, CreateTable

    from service.store.tables import jobs

    ddl = str(CreateTable(jobs).compile(dialect=postgresql.dialect()))
    assert "CONSTRAINT uq_jobs_idempotency UNIQUE (owner_key, idempotency_key)" in ddl
    assert "lease_expires_at FLOAT" in ddl
    for index in jobs.indexes:
        assert "CREATE INDEX" in str(CreateIndex(index).compile(dialect=postgresql.dialect()))
