"""Store writes of the Celery path, each one conditional statement like the JobStore's own.

A worker claims *the* job a message names (not the oldest queued one), and the parts of
a split job share one attempt: they renew its lease and add to its progress together.
"""

from __future__ import annotations

import time

from sqlalchemy import select, update

from service.store import JobRecord, JobStatus, JobStore
from service.store.tables import jobs


def claim_job(store: JobStore, job_id: str, lease_owner: str, lease_s: float) -> JobRecord | None:
    """Start a new attempt of this queued job; None when it is not queued (a duplicate).

    The update is conditional on the attempt counter read just before, so of two
    deliveries of the same message exactly one claims the job.
    """
    with store.engine.connect() as conn:
        row = conn.execute(select(jobs.c.status, jobs.c.attempt).where(jobs.c.id == job_id)).first()
    if row is None or row.status != JobStatus.QUEUED.value:
        return None
    if not store.claim(job_id, row.attempt, lease_owner, lease_s, queued_only=True):
        return None
    return store.get(job_id)


def _running(job_id: str, attempt: int) -> tuple[object, ...]:
    return (
        jobs.c.id == job_id,
        jobs.c.status == JobStatus.RUNNING.value,
        jobs.c.attempt == attempt,
    )


def renew_lease(store: JobStore, job_id: str, attempt: int, lease_s: float) -> bool:
    """Extend the lease of this attempt (any part of a split job may); False if stale."""
    now = time.time()
    statement = (
        update(jobs)
        .where(*_running(job_id, attempt))  # type: ignore[arg-type]
        .values(lease_expires_at=now + lease_s, updated_at=now)
    )
    with store.engine.begin() as conn:
        return bool(conn.execute(statement).rowcount == 1)


def add_progress(store: JobStore, job_id: str, attempt: int, layers: int = 1) -> int | None:
    """Count ``layers`` more layers done; the new total, or None when the attempt is stale."""
    statement = (
        update(jobs)
        .where(*_running(job_id, attempt))  # type: ignore[arg-type]
        .values(layers_done=jobs.c.layers_done + layers, updated_at=time.time())
        .returning(jobs.c.layers_done)
    )
    with store.engine.begin() as conn:
        row = conn.execute(statement).first()
    return None if row is None else int(row[0])


def set_total(store: JobStore, job_id: str, attempt: int, layers_total: int) -> bool:
    """Record the planned number of layers of a split attempt (progress starts at 0)."""
    return store.progress(job_id, attempt, 0, layers_total)
