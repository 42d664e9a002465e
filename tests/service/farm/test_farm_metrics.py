"""``/metrics`` of a farm's API, which runs no job itself: Celery workers ran them, and the
job counters come from the store they all write."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.service.conftest import live_server
from tests.service.farm.processes import Farm, worker_process
from tests.service.test_metrics import samples, total, value

pytestmark = pytest.mark.slow


def test_the_apis_metrics_count_the_jobs_the_workers_ran(farm: Farm, cloud: Path) -> None:
    with worker_process(farm, concurrency=2), live_server(farm.settings()) as live:
        parameters = ['{"layers": 4}', '{"layers": 12}', '{"layers": 3}']  # the second is split
        jobs = [live.submit(cloud, text).json() for text in parameters]
        done = [live.wait(job["id"], timeout=90) for job in jobs]
        assert [job["status"] for job in done] == ["succeeded"] * 3, done
        found = samples(live.client.get("/metrics").text)
    assert value(found, "slicer_jobs", status="succeeded", tenant="anonymous") == 3
    assert value(found, "slicer_jobs_finished_total", status="succeeded", tenant="anonymous") == 3
    # (a loaded machine may retry an attempt whose lease ran out: count what happened)
    attempts = sum(job["attempts"] for job in done)
    assert value(found, "slicer_job_attempts_total") == attempts >= 3
    assert total(found, "slicer_job_retries_total") == attempts - 3
    assert value(found, "slicer_job_queue_wait_seconds_count") == attempts
    assert value(found, "slicer_job_seconds_count", status="succeeded") == 3
    assert value(found, "slicer_job_seconds_sum", status="succeeded") > 0
