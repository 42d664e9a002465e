"""Job statuses and their allowed transitions (a pure function, tested as a table)."""

from __future__ import annotations

from enum import StrEnum


class JobStatus(StrEnum):
    """Where a job is in its life (a ``str`` enum: members compare equal to their values)."""

    # Accepted and stored, waiting for a worker slot (also after a retried attempt).
    QUEUED = "queued"
    # Claimed by a supervisor: a job process holds the lease and is slicing.
    RUNNING = "running"
    # Finished; the result files of the committed attempt are readable.
    SUCCEEDED = "succeeded"
    # Finished without a result; ``error`` says why (bad input, timeout, attempts used up).
    FAILED = "failed"
    # Stopped on request before it finished; no result.
    CANCELLED = "cancelled"

    @property
    def finished(self) -> bool:
        """True for the three terminal statuses."""
        return self in FINISHED


FINISHED = frozenset({JobStatus.SUCCEEDED, JobStatus.FAILED, JobStatus.CANCELLED})

_ALLOWED: dict[JobStatus, frozenset[JobStatus]] = {
    JobStatus.QUEUED: frozenset({JobStatus.RUNNING, JobStatus.CANCELLED, JobStatus.FAILED}),
    JobStatus.RUNNING: frozenset(
        {JobStatus.SUCCEEDED, JobStatus.FAILED, JobStatus.CANCELLED, JobStatus.QUEUED}
    ),
    JobStatus.SUCCEEDED: frozenset(),
    JobStatus.FAILED: frozenset(),
    JobStatus.CANCELLED: frozenset(),
}


def can_transition(source: JobStatus, target: JobStatus) -> bool:
    """Whether a job in ``source`` may move to ``target``.

    ``running -> queued`` is a retry (the attempt's process died or its lease
    expired); finished jobs never change again.
    """
    return target in _ALLOWED[source]


def sources_of(target: JobStatus) -> tuple[str, ...]:
    """The statuses from which ``target`` can be reached (for conditional updates)."""
    return tuple(sorted(s.value for s in JobStatus if can_transition(s, target)))
