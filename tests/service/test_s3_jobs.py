"""Jobs through the API and the embedded pool with the S3 result store (moto on loopback)."""

from __future__ import annotations

import gzip
from pathlib import Path
from typing import Any

from tests.core.test_export_printers import read_3mf
from tests.service.conftest import cylinder, live_server, server_settings
from tests.service.s3 import S3Server
from tests.service.test_api import assert_problem
from tests.service.test_hardening import race_delete_with_reads

RESULT_PATHS = [
    "result",
    "result.svg",
    "result.cli",
    "result.3mf",
    "layers/1.svg",
    "layers/1/points",
]


def without_timing(document: dict[str, Any]) -> dict[str, Any]:
    metrics = dict(document["metrics"])
    metrics.pop("seconds", None)
    return {**document, "metrics": metrics}


def test_a_job_through_the_api_keeps_its_files_in_the_bucket_only(
    s3: S3Server, tmp_path: Path, cloud: Path
) -> None:
    bucket = s3.bucket()
    data_dir = tmp_path / "data"
    with live_server(server_settings(data_dir, **s3.settings(bucket))) as live:
        assert live.client.get("/readyz").json()["checks"]["storage"] is True
        job = live.submit(cloud, '{"layers": 6}').json()
        done = live.wait(job["id"], timeout=60)
        assert done["status"] == "succeeded", done
        keys = s3.keys(bucket)
        assert keys == [
            f"jobs/inputs/{job['id']}/cloud.xyz",
            f"jobs/results/{job['id']}/attempt-1/result.json",
            f"jobs/results/{job['id']}/attempt-1/result.json.gz",
        ]
        assert not (data_dir / "inputs").exists() and not (data_dir / "results").exists()
        stored = s3.client().get_object(Bucket=bucket, Key=keys[1])["Body"].read()
        plain = live.client.get(f"/v1/jobs/{job['id']}/result")
        assert plain.status_code == 200 and plain.content == stored
        zipped = live.client.get(
            f"/v1/jobs/{job['id']}/result", headers={"Accept-Encoding": "gzip"}
        )
        assert zipped.headers["content-encoding"] == "gzip" and zipped.content == stored
        raw = s3.client().get_object(Bucket=bucket, Key=keys[2])["Body"].read()
        assert gzip.decompress(raw) == stored
        for path in RESULT_PATHS[1:]:
            assert live.client.get(f"/v1/jobs/{job['id']}/{path}").status_code == 200
        document = plain.json()
        assert live.client.delete(f"/v1/jobs/{job['id']}").status_code == 204
        assert s3.keys(bucket) == []
        assert_problem(live.client.get(f"/v1/jobs/{job['id']}/result"), 404)
    with live_server(server_settings(tmp_path / "local")) as local:  # the same job, on disk
        again = local.submit(cloud, '{"layers": 6}').json()
        assert local.wait(again["id"], timeout=60)["status"] == "succeeded"
        expected = local.client.get(f"/v1/jobs/{again['id']}/result").json()
    assert without_timing(document) == without_timing(expected)


def test_s3_objects_deleted_by_hand_are_410(s3: S3Server, tmp_path: Path, cloud: Path) -> None:
    bucket = s3.bucket()
    with live_server(server_settings(tmp_path / "data", **s3.settings(bucket))) as live:
        job = live.submit(cloud, '{"layers": 3}').json()
        assert live.wait(job["id"], timeout=60)["status"] == "succeeded"
        for key in s3.keys(bucket, f"jobs/results/{job['id']}/"):
            s3.client().delete_object(Bucket=bucket, Key=key)
        for path in RESULT_PATHS:
            assert_problem(live.client.get(f"/v1/jobs/{job['id']}/{path}"), 410)


def test_delete_racing_result_reads_on_s3_gives_no_500_and_no_truncated_200(
    s3: S3Server, tmp_path: Path
) -> None:
    cloud = cylinder(tmp_path / "c.xyz", points=800)
    bucket = s3.bucket()
    with live_server(server_settings(tmp_path / "data", **s3.settings(bucket))) as live:
        ids = [live.submit(cloud, '{"layers": 3}').json()["id"] for _ in range(10)]
        whole = race_delete_with_reads(live, ids, RESULT_PATHS, readers=16)
        for job_id in ids:
            assert read_3mf(whole[job_id, "result.3mf"])  # lib3mf reads it back
        assert s3.keys(bucket) == []
