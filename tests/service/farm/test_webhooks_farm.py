"""Webhooks on a farm: a Celery worker ends the job (its event is queued in PostgreSQL by the
same transaction) and the API processes deliver it, two replicas never the same attempt."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.service.conftest import live_server
from tests.service.farm.processes import Farm, worker_process
from tests.service.receivers import receiver
from tests.service.test_webhooks import FAST_RETRIES, SLOW, delivery_settled, submit

pytestmark = pytest.mark.slow


def test_a_split_farm_job_is_delivered_once_per_attempt_by_two_api_replicas(
    farm: Farm, cloud: Path
) -> None:
    settings = farm.settings(**FAST_RETRIES)
    with (
        receiver(statuses=[500, 500, 204]) as hook,
        worker_process(farm, concurrency=2),
        live_server(settings) as first,
        live_server(settings),  # a second API replica on the same store: a second deliverer
    ):
        created = submit(first, cloud, hook.url, parameters='{"layers": 12}')  # split in parts
        assert created.status_code == 202, created.text
        job_id = created.json()["id"]
        received = hook.wait_for(3, timeout=SLOW)
        done = first.wait(job_id, delivery_settled, timeout=SLOW)
        assert len(hook.received) == 3  # each attempt sent by one replica only
    assert done["status"] == "succeeded" and done["progress"]["layers_done"] == 12
    events = [request.verified() for request in received]
    assert {request.headers["webhook-id"] for request in received} == {
        done["webhook"]["deliveries"][0]["id"]
    }
    assert all(event["type"] == "job.succeeded" for event in events)
    assert events[0]["data"]["job"]["id"] == job_id
    (delivery,) = done["webhook"]["deliveries"]
    assert delivery["status"] == "delivered" and delivery["attempts"] == 3
