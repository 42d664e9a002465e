"""JobStatus transitions, as a table."""

from __future__ import annotations

import pytest

from service.store.status import JobStatus, can_transition, sources_of

Q, R, S, F, C = (
    JobStatus.QUEUED,
    JobStatus.RUNNING,
    JobStatus.SUCCEEDED,
    JobStatus.FAILED,
    JobStatus.CANCELLED,
)

ALLOWED = {(Q, R), (Q, C), (Q, F), (R, S), (R, F), (R, C), (R, Q)}


@pytest.mark.parametrize("source", list(JobStatus))
@pytest.mark.parametrize("target", list(JobStatus))
def test_transition_table(source: JobStatus, target: JobStatus) -> None:
    assert can_transition(source, target) == ((source, target) in ALLOWED)


@pytest.mark.parametrize("status", [S, F, C])
def test_finished_statuses_never_change(status: JobStatus) -> None:
    assert status.finished
    assert not any(can_transition(status, target) for target in JobStatus)


def test_sources_of_matches_the_table() -> None:
    assert sources_of(R) == ("queued",)
    assert sources_of(C) == ("queued", "running")
    assert sources_of(Q) == ("running",)


def test_status_is_a_string() -> None:
    assert JobStatus("running") is R
    assert R == "running"
    assert f"{R}" == "running"
