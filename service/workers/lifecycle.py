"""Job lifecycle log lines (logger ``slicer.jobs``): one shape for every runner.

``job started``, then one of ``job succeeded``, ``job failed``, ``job cancelled`` (and
``job retried`` when a lost attempt is queued again). Each line carries the job id, the
attempt, the durations and ``request_id``: the X-Request-ID of the POST that created the
job, so that one search by that id finds the submission and everything that followed.
"""

from __future__ import annotations

import logging
import time
from typing import Any

from service.store import JobRecord, JobStatus

log = logging.getLogger("slicer.jobs")


def job_fields(record: JobRecord) -> dict[str, Any]:
    """The fields every lifecycle line has (``request_id`` only when it is known)."""
    fields: dict[str, Any] = {"job_id": record.id, "attempt": record.attempt}
    if record.request_id is not None:
        fields["request_id"] = record.request_id
    return fields


def log_started(record: JobRecord, *, now: float | None = None) -> None:
    """``job started``, with ``queued_s``: how long the job waited since its POST."""
    now = time.time() if now is None else now
    started = record.attempt_started_at if record.attempt_started_at is not None else now
    queued_s = max(0.0, started - record.created_at)
    log.info("job started", extra={**job_fields(record), "queued_s": round(queued_s, 3)})


def log_finished(record: JobRecord, **extra: Any) -> None:
    """``job succeeded`` / ``failed`` / ``cancelled`` for a finished record.

    ``duration_s`` is the time the job ran (from its first start; from its creation
    when it never started), ``total_s`` the time since its POST. Failures and
    cancellations carry the error type; nothing is logged for an unfinished record.
    """
    if not record.status.finished:
        return
    finished = record.finished_at if record.finished_at is not None else time.time()
    began = record.started_at if record.started_at is not None else record.created_at
    fields = {
        **job_fields(record),
        "status": record.status.value,
        "duration_s": round(max(0.0, finished - began), 3),
        "total_s": round(max(0.0, finished - record.created_at), 3),
        "layers_done": record.layers_done,
        "layers_total": record.layers_total,
        **extra,
    }
    if record.status != JobStatus.SUCCEEDED and record.error_type is not None:
        fields["error_type"] = record.error_type
    level = logging.WARNING if record.status == JobStatus.FAILED else logging.INFO
    log.log(level, f"job {record.status.value}", extra=fields)


def log_retried(record: JobRecord, reason: str) -> None:
    """``job retried``: a lost attempt (``reason``) put the job back in the queue."""
    log.warning("job retried", extra={**job_fields(record), "reason": reason})
