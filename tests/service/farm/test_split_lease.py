"""A split job whose parts wait in the queue keeps its lease (issue 11: a slow heartbeat must
never retry a live attempt), and one whose parts were lost is still retried."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.service.conftest import live_server
from tests.service.farm.processes import Farm, worker_process
from tests.service.farm.servers import Redis

pytestmark = pytest.mark.slow


@pytest.mark.load
def test_parts_waiting_behind_another_job_do_not_lose_their_lease(farm: Farm, cloud: Path) -> None:
    # one worker process: while it runs the whole job (4 s, twice the lease), the split
    # job's remaining parts wait in the broker and nothing of that attempt is running
    with worker_process(farm, concurrency=1), live_server(farm.settings()) as live:
        split = live.submit(cloud, '{"layers": 15}', hook="slow:0.3").json()
        live.wait(split["id"], lambda job: job["progress"]["layers_total"] == 15)
        whole = live.submit(cloud, '{"layers": 5}', hook="slow:0.8").json()
        done = [live.wait(job["id"], timeout=120) for job in (split, whole)]
        assert [job["status"] for job in done] == ["succeeded", "succeeded"], done
        assert [job["attempts"] for job in done] == [1, 1], done


@pytest.mark.load
def test_parts_lost_with_the_broker_are_retried(farm: Farm, redis: Redis, cloud: Path) -> None:
    with worker_process(farm, concurrency=1), live_server(farm.settings()) as live:
        split = live.submit(cloud, '{"layers": 15}', hook="slow:0.3").json()
        live.wait(split["id"], lambda job: job["progress"]["layers_done"] >= 1)
        redis.restart()  # without persistence: the queued parts are gone
        done = live.wait(split["id"], timeout=120)
        assert done["status"] == "succeeded", done
        assert done["attempts"] == 2
        assert done["progress"] == {"layers_done": 15, "layers_total": 15}


def test_the_store_counts_the_parts_not_started_of_running_split_attempts(
    tmp_path: Path,
) -> None:
    from service.store import JobStore

    store = JobStore(f"sqlite:///{tmp_path / 'jobs.sqlite3'}")
    try:
        for job_id in ("split", "whole"):
            store.create(
                id=job_id,
                parameters="{}",
                input_path=f"inputs/{job_id}/cloud.xyz",
                input_name="c.xyz",
                input_format="xyz",
                input_points=1,
                input_bytes=1,
                input_sha256="0" * 64,
            )
            assert store.claim(job_id, 0, "worker", 30)
        assert store.waiting_parts() == []
        assert store.split_into("split", 1, 15, 3)
        assert not store.split_into("split", 2, 15, 3)  # a stale attempt changes nothing
        assert store.waiting_parts() == [("split", 1, 3)]
        assert store.part_started("split", 1) and store.part_started("split", 1)
        assert store.waiting_parts() == [("split", 1, 1)]
        assert store.part_started("split", 1)
        assert store.waiting_parts() == []  # all started: the parts renew the lease
        store.requeue("split", 1)
        assert store.claim("split", 1, "worker", 30)  # a new attempt starts unsplit
        record = store.get("split")
        assert record is not None and record.parts_total is None and record.parts_started is None
    finally:
        store.close()
