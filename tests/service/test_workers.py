"""The supervisor in burst mode: real job processes on a real store, no HTTP."""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from service.metrics import Metrics
from service.settings import Settings
from service.storage.local import LocalStore
from service.store import JobStatus, JobStore
from service.workers.supervisor import Supervisor, describe_exit
from tests.service.conftest import cylinder, enqueue, server_settings

# Bounds for a hang, not margins: a job process of this tiny cloud took 27 s at load 25
# (starting Python and loading the kernels), over the 3 s job timeout these tests had.
HANG_S = 300.0


@pytest.fixture
def world(tmp_path: Path) -> Iterator[tuple[Settings, JobStore, LocalStore, Path]]:
    settings = server_settings(tmp_path / "data", job_timeout_s=HANG_S)
    settings.data_dir.mkdir(parents=True)
    layout = LocalStore(settings.data_dir)
    store = JobStore(settings.resolved_database_url)
    yield settings, store, layout, cylinder(tmp_path / "c.xyz", points=1500)
    store.close()


def test_burst_runs_the_queue_and_returns(
    world: tuple[Settings, JobStore, LocalStore, Path],
) -> None:
    settings, store, layout, cloud = world
    ids = [enqueue(store, layout, cloud) for _ in range(3)]
    metrics = Metrics(store)
    Supervisor(settings, store).run_burst(timeout=HANG_S)
    for job_id in ids:
        record = store.get(job_id)
        assert record is not None and record.status == JobStatus.SUCCEEDED
        assert record.result_path == f"results/{job_id}/attempt-1"
        assert (layout.path(record.result_path) / "result.json").is_file()
        assert record.layers_done == record.layers_total == 4
    counted = metrics.registry.get_sample_value("slicer_job_seconds_count", {"status": "succeeded"})
    assert counted == 3


def test_a_dying_job_does_not_hurt_the_others(
    world: tuple[Settings, JobStore, LocalStore, Path],
) -> None:
    settings, store, layout, cloud = world
    doomed = enqueue(store, layout, cloud, hook="die-always")
    flaky = enqueue(store, layout, cloud, hook="die-once")
    healthy = enqueue(store, layout, cloud)
    Supervisor(settings, store).run_burst(timeout=HANG_S)
    failed = store.get(doomed)
    assert failed is not None and failed.status == JobStatus.FAILED
    assert failed.attempt == settings.max_attempts == 3
    assert failed.error_type == "ProcessDied"
    assert "killed by SIGKILL" in (failed.error_detail or "")
    assert "3 of 3 attempts" in (failed.error_detail or "")
    retried = store.get(flaky)
    assert retried is not None and retried.status == JobStatus.SUCCEEDED and retried.attempt == 2
    assert retried.result_path == f"results/{flaky}/attempt-2"
    ok = store.get(healthy)
    assert ok is not None and ok.status == JobStatus.SUCCEEDED and ok.attempt == 1


def test_a_job_over_its_timeout_fails(world: tuple[Settings, JobStore, LocalStore, Path]) -> None:
    settings, store, layout, cloud = world
    slow = enqueue(store, layout, cloud, layers=20, hook="slow:0.5")  # 10 s at least
    short = settings.model_copy(update={"job_timeout_s": 3.0})
    Supervisor(short, store).run_burst(timeout=HANG_S)
    record = store.get(slow)
    assert record is not None and record.status == JobStatus.FAILED
    assert record.error_type == "Timeout" and "job_timeout_s=3.0" in (record.error_detail or "")


def test_hooks_are_ignored_unless_enabled(
    world: tuple[Settings, JobStore, LocalStore, Path],
) -> None:
    settings, store, layout, cloud = world
    production = settings.model_copy(update={"test_hooks": False})
    job_id = enqueue(store, layout, cloud, hook="die-always")
    Supervisor(production, store).run_burst(timeout=HANG_S)
    record = store.get(job_id)
    assert record is not None and record.status == JobStatus.SUCCEEDED


def test_a_bad_input_fails_once_with_the_readers_message(
    world: tuple[Settings, JobStore, LocalStore, Path],
) -> None:
    settings, store, layout, cloud = world
    job_id = enqueue(store, layout, cloud)
    record = store.get(job_id)
    assert record is not None
    layout.path(record.input_path).write_text("not a cloud\n")
    Supervisor(settings, store).run_burst(timeout=HANG_S)
    failed = store.get(job_id)
    assert failed is not None and failed.status == JobStatus.FAILED and failed.attempt == 1
    assert failed.error_type == "PointCloudError" and failed.error_detail


def test_expired_leases_are_retried_on_start(
    world: tuple[Settings, JobStore, LocalStore, Path],
) -> None:
    settings, store, layout, cloud = world
    job_id = enqueue(store, layout, cloud)
    claimed = store.claim_next("a-dead-server", lease_s=0.01)  # its supervisor never heartbeats
    assert claimed is not None
    time.sleep(0.05)
    Supervisor(settings, store).run_burst(timeout=HANG_S)
    record = store.get(job_id)
    assert record is not None and record.status == JobStatus.SUCCEEDED and record.attempt == 2


@pytest.mark.parametrize(
    ("exitcode", "text"),
    [
        (-9, "killed by SIGKILL"),
        (-15, "killed by SIGTERM"),
        (3, "exited with status 3"),
        (None, "did not exit"),
    ],
)
def test_describe_exit(exitcode: int | None, text: str) -> None:
    assert text in describe_exit(exitcode)
