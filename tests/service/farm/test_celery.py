"""Jobs through Celery with a real redis-server, real PostgreSQL and `slicer worker` processes."""

from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path
from typing import Any

import httpx
import pytest

from service.farm.app import create_celery
from service.farm.claims import claim_job
from service.farm.tasks import send_job
from tests.service.conftest import Live, live_server, server_settings
from tests.service.farm.processes import Farm, api_process, worker_process
from tests.service.farm.servers import Redis, free_port

pytestmark = pytest.mark.slow


def without_timing(document: dict[str, Any]) -> dict[str, Any]:
    metrics = dict(document["metrics"])
    metrics.pop("seconds", None)
    return {**document, "metrics": metrics}


def embedded_results(tmp_path: Path, cloud: Path, parameters: list[str]) -> list[dict[str, Any]]:
    """The results of the embedded pool (queue=local) for the same inputs."""
    documents = []
    with live_server(server_settings(tmp_path / "embedded")) as live:
        for text in parameters:
            job = live.submit(cloud, text).json()
            assert live.wait(job["id"], timeout=60)["status"] == "succeeded"
            documents.append(live.client.get(f"/v1/jobs/{job['id']}/result").json())
    return documents


@pytest.mark.load
def test_lifecycle_through_celery_equals_the_embedded_pool(
    tmp_path: Path, farm: Farm, cloud: Path
) -> None:
    parameters = ['{"layers": 4}', '{"layers": 12}']  # the second is split (split_layers=5)
    with worker_process(farm, concurrency=2), live_server(farm.settings()) as live:
        assert live.client.get("/readyz").status_code == 200
        jobs = [live.submit(cloud, text).json() for text in parameters]
        done = [live.wait(job["id"], timeout=60) for job in jobs]
        assert [job["status"] for job in done] == ["succeeded", "succeeded"], done
        assert [job["attempts"] for job in done] == [1, 1]
        assert done[1]["progress"] == {"layers_done": 12, "layers_total": 12}
        results = [live.client.get(f"/v1/jobs/{job['id']}/result").json() for job in jobs]
        assert live.client.get(f"/v1/jobs/{jobs[1]['id']}/result.svg").status_code == 200
        # a late duplicate of a finished job's message is a no-op
        assert send_job(create_celery(farm.settings(), with_tasks=False), jobs[0]["id"])
        time.sleep(1.0)
        assert live.client.get(f"/v1/jobs/{jobs[0]['id']}").json()["attempts"] == 1
    expected = embedded_results(tmp_path, cloud, parameters)
    assert [without_timing(r) for r in results] == [without_timing(r) for r in expected]


def test_of_two_deliveries_one_claims_the_job(farm: Farm, cloud: Path) -> None:
    with live_server(farm.settings()) as live:
        job = live.submit(cloud).json()
    store = farm.store()
    try:
        first = claim_job(store, job["id"], "worker-a", 10)
        second = claim_job(store, job["id"], "worker-b", 10)
        assert first is not None and first.attempt == 1 and first.lease_owner == "worker-a"
        assert second is None
    finally:
        store.close()


@pytest.mark.load
def test_kill_9_of_a_worker_mid_job_completes_on_the_other(farm: Farm, cloud: Path) -> None:
    farm.split_layers = 1000  # one task, in a job process of one worker
    with (
        worker_process(farm) as first,
        worker_process(farm) as second,
        live_server(farm.settings()) as live,
    ):
        job = live.submit(cloud, '{"layers": 20}', hook="slow:0.1").json()
        live.wait(job["id"], lambda j: j["progress"]["layers_done"] >= 2)
        victim = _worker_of(farm, job["id"], (first.pid, second.pid))
        os.killpg(victim, signal.SIGKILL)
        done = live.wait(job["id"], timeout=60)
        assert done["status"] == "succeeded", done
        assert done["attempts"] == 2
        assert done["progress"] == {"layers_done": 20, "layers_total": 20}


def test_a_job_that_kills_its_worker_every_time_fails_after_max_attempts(
    farm: Farm, cloud: Path
) -> None:
    # split (6 layers > 5): the parts run inside the pool processes, so the hook kills
    # the worker's process; Celery delivers the part again, and the store's attempt
    # counter ends the loop (a lease long enough that the redelivery comes first)
    farm.lease_s, farm.max_attempts = 15.0, 2
    with worker_process(farm), live_server(farm.settings()) as live:
        job = live.submit(cloud, '{"layers": 6}', hook="die-always").json()
        done = live.wait(job["id"], timeout=90)
        assert done["status"] == "failed", done
        assert done["attempts"] == live.settings.max_attempts == 2
        assert done["error"]["type"] == "WorkerLost"
        assert "2 of 2 attempts" in done["error"]["detail"]


def test_a_broker_restart_mid_run_loses_no_job(farm: Farm, redis: Redis, cloud: Path) -> None:
    with worker_process(farm), live_server(farm.settings()) as live:
        jobs = [live.submit(cloud, '{"layers": 10}', hook="slow:0.05").json() for _ in range(3)]
        live.wait(jobs[0]["id"], lambda j: j["status"] == "running")
        redis.stop()  # without persistence: every queued message is gone
        late = live.submit(cloud, '{"layers": 4}').json()  # never reaches the broker now
        assert late["status"] == "queued"
        redis.start()
        done = [live.wait(job["id"], timeout=90) for job in [*jobs, late]]
        assert [job["status"] for job in done] == ["succeeded"] * 4, done


def test_an_api_restart_loses_nothing(farm: Farm, cloud: Path) -> None:
    port = free_port()
    url = f"http://127.0.0.1:{port}"
    with worker_process(farm), httpx.Client(base_url=url, timeout=30) as client:
        live = Live(url, farm.settings(), client)
        with api_process(farm, port) as api:
            jobs = [_post(client, cloud, '{"layers": 8}', "slow:0.05").json() for _ in range(2)]
            live.wait(jobs[0]["id"], lambda j: j["status"] == "running")
            os.killpg(api.pid, signal.SIGKILL)
            api.wait(10)
        with api_process(farm, port):
            done = [live.wait(job["id"], timeout=60) for job in jobs]
            assert [job["status"] for job in done] == ["succeeded"] * 2, done
            result = client.get(f"/v1/jobs/{jobs[1]['id']}/result")
            assert result.status_code == 200 and len(result.json()["layers"]) == 8


def _post(client: httpx.Client, cloud: Path, parameters: str, hook: str) -> httpx.Response:
    with open(cloud, "rb") as handle:
        return client.post(
            "/v1/jobs",
            files={"file": (cloud.name, handle)},
            data={"parameters": parameters, "test_hook": hook},
        )


def _worker_of(farm: Farm, job_id: str, workers: tuple[int, ...]) -> int:
    """The session (worker) whose job process runs the job."""
    store = farm.store()
    try:
        deadline = time.monotonic() + 10
        while True:
            record = store.get(job_id)
            if record is not None and record.worker_pid is not None:
                session = os.getsid(record.worker_pid)
                assert session in workers
                return session
            assert time.monotonic() < deadline, "the job never got a job process"
            time.sleep(0.05)
    finally:
        store.close()


def test_cancel_reaches_a_running_job_and_a_split_one(farm: Farm, cloud: Path) -> None:
    with worker_process(farm, concurrency=2), live_server(farm.settings()) as live:
        # Slow enough that neither job can end by itself while the other one starts on a
        # loaded machine (whole: 3 x 3 s after its first layer; parts: 5 x 2 s each, three
        # parts on at most two slots): "cancelled", not "succeeded", shows the cancel.
        whole = live.submit(cloud, '{"layers": 4}', hook="slow:3").json()
        parts = live.submit(cloud, '{"layers": 12}', hook="slow:2").json()  # split
        for job in (whole, parts):
            live.wait(job["id"], lambda j: j["progress"]["layers_done"] >= 1, timeout=120)
        for job in (whole, parts):
            assert live.client.delete(f"/v1/jobs/{job['id']}").status_code == 202
        done = [live.wait(job["id"], timeout=60) for job in (whole, parts)]
        assert [job["status"] for job in done] == ["cancelled", "cancelled"], done


def test_lifecycle_logs_of_whole_and_split_jobs_name_the_post(
    tmp_path: Path, farm: Farm, cloud: Path
) -> None:
    with worker_process(farm, concurrency=2), live_server(farm.settings()) as live:
        ids = []
        for index, text in enumerate(['{"layers": 4}', '{"layers": 12}']):  # 12: split
            headers = {"X-Request-ID": f"farm-post-{index}"}
            response = live.client.post(
                "/v1/jobs",
                files={"file": (cloud.name, cloud.read_bytes())},
                data={"parameters": text},
                headers=headers,
            )
            assert response.status_code == 202, response.text
            ids.append(response.json()["id"])
        for job_id in ids:
            assert live.wait(job_id, timeout=60)["status"] == "succeeded"
        deadline = time.monotonic() + 10
        while True:  # the worker writes its lines just after the store commits
            found = worker_job_lines(farm)
            if all(("job succeeded", i) in {(m, j) for m, j, _ in found} for i in ids):
                break
            assert time.monotonic() < deadline, found
            time.sleep(0.1)
    for index, job_id in enumerate(ids):
        mine = [(message, request) for message, j, request in found if j == job_id]
        assert mine == [
            ("job started", f"farm-post-{index}"),
            ("job succeeded", f"farm-post-{index}"),
        ]


def test_a_mesh_job_runs_whole_on_the_farm(farm: Farm, tmp_path: Path) -> None:
    """A mesh of more layers than split_layers is not split: one pass, its exact sections."""
    import trimesh

    mesh = tmp_path / "tube.stl"
    tube = trimesh.creation.annulus(r_min=0.5, r_max=1.0, height=1.0, sections=32)
    mesh.write_bytes(tube.export(file_type="stl"))
    with worker_process(farm), live_server(farm.settings()) as live:
        job = live.submit(mesh, '{"layers": 12}').json()  # split_layers=5
        done = live.wait(job["id"], timeout=90)
        assert done["status"] == "succeeded", done
        assert done["progress"] == {"layers_done": 12, "layers_total": 12}
        document = live.client.get(f"/v1/jobs/{job['id']}/result").json()
    assert document["source"]["kind"] == "mesh" and len(document["layers"]) == 12
    assert all(
        layer["quality"] == {"sections": 2, "open_curves": 0} for layer in document["layers"]
    )
    assert document["parameters"]["method"] == "mesh-section"  # a split job slices points


def worker_job_lines(farm: Farm) -> list[tuple[str, str, str | None]]:
    """(message, job id, request id) of the workers' ``slicer.jobs`` JSON lines."""
    found = []
    for path in sorted(farm.data_dir.parent.glob("worker-*.log")):
        for line in path.read_text(errors="replace").splitlines():
            if not line.startswith("{"):
                continue
            entry = json.loads(line)
            if entry.get("logger") == "slicer.jobs":
                found.append((entry["message"], entry["job_id"], entry.get("request_id")))
    return found
