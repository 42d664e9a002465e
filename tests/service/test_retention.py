"""Retention (issue 11): finished jobs older than result_ttl_s lose their files, keep their row
(status expired), and their results answer 410; on the local store and on S3."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from service.files import Layout
from service.retention import Sweeper
from service.settings import Settings
from service.storage.local import LocalStore
from service.store import JobStatus, JobStore
from service.store.tables import jobs
from tests.service.conftest import live_server, server_settings
from tests.service.s3 import S3Server
from tests.service.test_api import assert_problem

RESULT_PATHS = [
    "result",
    "result.svg",
    "result.cli",
    "result.3mf",
    "layers/0.svg",
    "layers/0/points",
]


@pytest.mark.parametrize("backend", ["local", "s3"])
def test_finished_jobs_older_than_the_ttl_expire_keeping_their_row(
    backend: str, tmp_path: Path, cloud: Path, request: pytest.FixtureRequest
) -> None:
    data_dir = tmp_path / "data"
    extra = {}
    if backend == "s3":
        s3: S3Server = request.getfixturevalue("s3")
        bucket = s3.bucket()
        extra = s3.settings(bucket)
    settings = server_settings(
        data_dir, result_ttl_s=2.0, sweep_interval_s=0.2, max_attempts=1, **extra
    )
    with live_server(settings) as live:
        good = live.submit(cloud, '{"layers": 3}').json()
        bad = live.submit(cloud, '{"layers": 3}', hook="die-always").json()
        done = live.wait(good["id"], timeout=60)
        assert done["status"] == "succeeded"
        assert live.client.get(f"/v1/jobs/{good['id']}/result").status_code == 200
        assert live.wait(bad["id"], timeout=60)["status"] == "failed"
        expired = [
            live.wait(job["id"], lambda j: j["status"] == "expired", timeout=30)
            for job in (good, bad)
        ]
        for job, before in zip(expired, (done, None), strict=True):
            assert job["finished_at"] is not None and job["input"]["name"] == "cylinder.xyz"
            if before is not None:  # the row keeps what it said, but for the status
                assert {k: v for k, v in job.items() if k != "status"} == {
                    k: v for k, v in before.items() if k != "status"
                }
        for path in RESULT_PATHS:
            body = assert_problem(live.client.get(f"/v1/jobs/{good['id']}/{path}"), 410)
            assert "expired" in str(body["detail"])
        listed = live.client.get("/v1/jobs", params={"status": "expired"}).json()
        assert {job["id"] for job in listed["data"]} == {good["id"], bad["id"]}
        gauges = [
            line
            for line in live.client.get("/metrics").text.splitlines()
            if line.startswith('slicer_jobs{status="expired"')
        ]
        assert len(gauges) == 1 and gauges[0].endswith(" 2.0"), gauges
        if backend == "s3":
            assert s3.keys(bucket) == []
        for folder in ("inputs", "results"):
            for job in (good, bad):
                assert not (data_dir / folder / job["id"]).exists()
        assert live.client.delete(f"/v1/jobs/{good['id']}").status_code == 204
        assert_problem(live.client.get(f"/v1/jobs/{good['id']}"), 404)


def test_unfinished_and_recent_jobs_keep_their_files(tmp_path: Path) -> None:
    settings = Settings(data_dir=tmp_path, result_ttl_s=3600.0)
    layout, storage = Layout(tmp_path), LocalStore(tmp_path)
    layout.create()
    store = JobStore(settings.resolved_database_url)
    try:
        now = time.time()
        ages = {"old": 7200.0, "recent": 60.0, "running": 7200.0, "queued": 7200.0}
        for name, age in ages.items():
            key = f"inputs/{name}/cloud.xyz"
            storage.put(key, b"0 0 0\n")
            store.create(
                id=name,
                parameters="{}",
                input_path=key,
                input_name="c.xyz",
                input_format="xyz",
                input_points=1,
                input_bytes=6,
                input_sha256="0" * 64,
                created_at=now - age,
            )
        for name in ("old", "recent", "running"):
            assert store.claim(name, 0, "w", 30)
        store.fail("old", 1, error_type="X", title="x", detail="x")
        store.fail("recent", 1, error_type="X", title="x", detail="x")
        with store.engine.begin() as conn:  # "old" finished two hours ago
            conn.execute(jobs.update().where(jobs.c.id == "old").values(finished_at=now - 7200))
        swept = Sweeper(settings, store, storage, layout).sweep()
        assert swept.expired == 1
        statuses = {name: store.get(name).status for name in ages}  # type: ignore[union-attr]
        assert statuses == {
            "old": JobStatus.EXPIRED,
            "recent": JobStatus.FAILED,
            "running": JobStatus.RUNNING,
            "queued": JobStatus.QUEUED,
        }
        assert [k.split("/")[1] for k in storage.list("inputs/")] == [
            "queued",
            "recent",
            "running",
        ]
        assert Sweeper(settings, store, storage, layout).sweep().expired == 0  # idempotent
    finally:
        store.close()


def test_without_a_ttl_nothing_expires(tmp_path: Path) -> None:
    settings = Settings(data_dir=tmp_path)
    store = JobStore(settings.resolved_database_url)
    try:
        sweeper = Sweeper(settings, store, LocalStore(tmp_path), Layout(tmp_path))
        assert sweeper.expire_old_jobs() == 0
    finally:
        store.close()
