"""Find a job the caller may see (404 otherwise), shared by the job and result routers."""

from __future__ import annotations

from service.api.problems import ProblemError
from service.store import JobRecord, JobStore


def get_own_job(store: JobStore, owner: str, job_id: str) -> JobRecord:
    """The job if it exists and belongs to ``owner``; 404 (never 403) otherwise."""
    record = store.get(job_id, owner_key=owner)
    if record is None:
        raise ProblemError(404, f"no job {job_id!r}", title="Job not found")
    return record
