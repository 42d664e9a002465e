"""Regression tests of issue 11 ("never stuck, never lost"): one test per case seen.

Each test is named after the defect it reproduces; it failed before the fix.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
from sqlalchemy.exc import OperationalError

from service.settings import Settings
from service.storage.local import LocalStore
from service.store import JobStatus, JobStore
from service.workers.supervisor import Supervisor
from tests.cli_reader import read_cli
from tests.service.conftest import Live, cylinder, enqueue, live_server, server_settings
from tests.service.test_api import assert_problem

REPO = Path(__file__).resolve().parents[2]


def column(path: Path, *, height: float, points: int = 1500, seed: int = 0) -> Path:
    """A cylinder surface from z = 0 to exactly z = ``height`` (XYZ text, full precision)."""
    rng = np.random.default_rng(seed)
    angles = rng.uniform(0.0, 2.0 * np.pi, points)
    z = rng.uniform(0.0, height, points)
    z[0], z[1] = 0.0, height
    np.savetxt(path, np.column_stack([np.cos(angles), np.sin(angles), z]), fmt="%.17g")
    return path


def multipart(filename: bytes, content: bytes, parameters: bytes = b'{"layers": 4}') -> bytes:
    """A multipart body written by hand (httpx percent-escapes control characters)."""
    return (
        b"--b0undary\r\n"
        b'Content-Disposition: form-data; name="parameters"\r\n\r\n' + parameters + b"\r\n"
        b"--b0undary\r\n"
        b'Content-Disposition: form-data; name="file"; filename="' + filename + b'"\r\n'
        b"Content-Type: application/octet-stream\r\n\r\n" + content + b"\r\n"
        b"--b0undary--\r\n"
    )


MULTIPART = {"Content-Type": "multipart/form-data; boundary=b0undary"}


def entries(folder: Path) -> list[Path]:
    """What ``folder`` holds (nothing when the store never made it)."""
    return list(folder.iterdir()) if folder.exists() else []


# ---- defect 3: a tiny thickness -------------------------------------------------------


def test_tiny_thickness_1e_310_is_422_not_500(live: Live, cloud: Path) -> None:
    body = assert_problem(live.submit(cloud, '{"layer_thickness": 1e-310}'), 422)
    assert "layer_thickness" in str(body["detail"])
    assert any("layer_thickness" in error["loc"] for error in body["errors"])  # type: ignore[attr-defined]


# ---- defect 7: the layer count is the pipeline's, computed once ------------------------


def test_layer_count_direction_0_0_1000_thickness_0_01_is_138_layers(
    live: Live, tmp_path: Path
) -> None:
    cloud = column(tmp_path / "c.xyz", height=1.375)
    response = live.submit(cloud, '{"build_direction": [0, 0, 1000], "layer_thickness": 0.01}')
    assert response.status_code == 202, response.text  # was a false 422: "137500 layers"
    assert response.json()["progress"] == {"layers_done": 0, "layers_total": 138}
    done = live.wait(response.json()["id"], timeout=60)
    assert done["status"] == "succeeded", done
    assert done["progress"] == {"layers_done": 138, "layers_total": 138}


def test_layer_count_direction_0_0_1e_4_is_refused_at_submission(
    live: Live, tmp_path: Path
) -> None:
    cloud = column(tmp_path / "c.xyz", height=1.0)
    # 20000 real layers: the unnormalised direction made it look like 2 (then the worker failed)
    parameters = '{"build_direction": [0, 0, 1e-4], "layer_thickness": 5e-5}'
    body = assert_problem(live.submit(cloud, parameters), 422)
    assert "layer_thickness" in str(body["detail"])
    assert "max_layers=10000" in str(body["detail"])


def test_layer_count_extent_0_9_thickness_0_03_is_the_librarys_30(tmp_path: Path) -> None:
    from slicer_core.io import load_point_cloud
    from slicer_core.parameters import SliceParameters
    from slicer_core.pipeline import plan_slice

    cloud = column(tmp_path / "c.xyz", height=0.9)
    library = plan_slice(load_point_cloud(cloud).points, SliceParameters(layer_thickness=0.03))
    assert library.layers == 30
    with live_server(server_settings(tmp_path / "data", max_layers=30)) as live:
        response = live.submit(cloud, '{"layer_thickness": 0.03}')
        assert response.status_code == 202, response.text  # the API counted 31 > 30
        assert response.json()["progress"]["layers_total"] == 30
        done = live.wait(response.json()["id"])
        assert done["progress"] == {"layers_done": 30, "layers_total": 30}


def test_layer_count_the_farm_reads_the_number_stored_at_submission(
    live: Live, tmp_path: Path
) -> None:
    pytest.importorskip("celery")
    from service.farm.tasks import planned_layers

    cloud = column(tmp_path / "c.xyz", height=0.9)
    job = live.submit(cloud, '{"layer_thickness": 0.03}').json()
    store = JobStore(live.settings.resolved_database_url)
    try:
        record = store.get(job["id"])
        assert record is not None
        assert planned_layers(record) == record.layers_total == 30
    finally:
        store.close()
    live.wait(job["id"])


# ---- defect 9: the smaller ones ---------------------------------------------------------


@pytest.mark.parametrize(
    ("parameters", "field"),
    [
        ('{"layers": true}', "layers"),
        ('{"neighbors": true}', "neighbors"),
        ('{"layer_thickness": true}', "layer_thickness"),
        ('{"build_direction": [0, 0, true]}', "build_direction"),
        ('{"layers": 2.5}', "layers"),
    ],
)
def test_layers_true_is_422_not_1_layer(
    live: Live, cloud: Path, parameters: str, field: str
) -> None:
    body = assert_problem(live.submit(cloud, parameters), 422)
    assert any(field in map(str, error["loc"]) for error in body["errors"])  # type: ignore[attr-defined]


def test_coordinates_near_1e300_are_422_at_submission(live: Live, tmp_path: Path) -> None:
    huge = tmp_path / "huge.xyz"
    rng = np.random.default_rng(0)
    np.savetxt(huge, rng.uniform(-1.0, 1.0, (500, 3)) * 1e300, fmt="%.17g")
    body = assert_problem(live.submit(huge), 422)
    assert "1e+150" in str(body["detail"])


def test_500_body_carries_the_request_id(tmp_path: Path) -> None:
    import anyio

    from service.main import create_app

    app = create_app(server_settings(tmp_path / "data"), run_workers=False)

    @app.get("/boom")
    def boom() -> None:
        raise RuntimeError("a bug")

    async def call() -> httpx.Response:
        transport = httpx.ASGITransport(app=app, raise_app_exceptions=False)
        async with httpx.AsyncClient(transport=transport, base_url="http://test") as client:
            return await client.get("/boom", headers={"X-Request-ID": "req-500"})

    response = anyio.run(call)
    body = assert_problem(response, 500)
    assert body["request_id"] == "req-500"
    assert "a bug" not in response.text  # no internals leak


@contextmanager
def small_disk(path: Path, size: str) -> Iterator[Path]:
    """A tmpfs of ``size`` at ``path`` (root only; skip with the reason otherwise)."""
    path.mkdir(parents=True, exist_ok=True)
    mounted = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)],
        capture_output=True,
        text=True,
        check=False,
    )
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs: {mounted.stderr.strip() or 'mount failed'}")
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], check=False)


def test_full_disk_during_upload_is_507(tmp_path: Path) -> None:
    with small_disk(tmp_path / "disk", "3m") as disk:
        big = cylinder(tmp_path / "big.xyz", points=200_000)  # about 5 MB of text
        small = cylinder(tmp_path / "small.xyz", points=500)
        with live_server(server_settings(disk / "data")) as live:
            response = live.submit(big)
            body = assert_problem(response, 507)
            assert body["title"] == "Insufficient storage"
            assert list((disk / "data" / "tmp").iterdir()) == []  # the partial file is gone
            accepted = live.submit(small)  # the space is back at once
            assert accepted.status_code == 202, accepted.text
            assert live.wait(accepted.json()["id"])["status"] == "succeeded"


# ---- defect 2: the queue limit under concurrency ----------------------------------------


def test_queue_limit_holds_under_50_concurrent_posts(tmp_path: Path) -> None:
    queue_limit_holds_under_50_concurrent_posts(tmp_path)


def queue_limit_holds_under_50_concurrent_posts(tmp_path: Path, **overrides: Any) -> None:
    """At most ``max_queued=5`` of 50 simultaneous submissions are queued, the rest 429."""
    cloud = cylinder(tmp_path / "c.xyz", points=300)
    settings = server_settings(tmp_path / "data", max_queued=5, retry_after_s=3, **overrides)
    with live_server(settings, run_workers=False) as live:
        start = threading.Barrier(50)

        def post(_: int) -> httpx.Response:
            with httpx.Client(base_url=live.url, timeout=60) as client, open(cloud, "rb") as f:
                start.wait()
                return client.post("/v1/jobs", files={"file": ("c.xyz", f)})

        with ThreadPoolExecutor(50) as pool:
            responses = list(pool.map(post, range(50)))
        statuses = sorted(response.status_code for response in responses)
        assert statuses.count(202) == 5, statuses
        assert statuses.count(429) == 45, statuses
        for response in responses:
            if response.status_code == 429:
                assert response.headers["retry-after"] == "3"
        store = JobStore(settings.resolved_database_url)
        try:
            assert store.queued_count() == 5
        finally:
            store.close()
        assert len(entries(settings.data_dir / "inputs")) == 5  # refused: no input kept


# ---- defect 4: a NUL in the filename; a failed insert leaks nothing --------------------


def test_nul_in_the_filename_is_422_and_leaves_no_input(tmp_path: Path) -> None:
    nul_in_the_filename_is_422_and_leaves_no_input(tmp_path)


def nul_in_the_filename_is_422_and_leaves_no_input(tmp_path: Path, **overrides: Any) -> None:
    """A NUL byte in the upload's filename (PostgreSQL refused it with a 500 and a leak)."""
    content = cylinder(tmp_path / "c.xyz", points=300).read_bytes()
    with live_server(server_settings(tmp_path / "data", **overrides)) as live:
        response = live.client.post(
            "/v1/jobs", content=multipart(b"a\x00b.xyz", content), headers=MULTIPART
        )
        body = assert_problem(response, 422)
        assert "filename" in str(body["detail"])
        assert entries(tmp_path / "data" / "inputs") == []
        assert list((tmp_path / "data" / "tmp").iterdir()) == []


def test_a_failed_insert_leaves_no_input_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def refuse(self: JobStore, **values: Any) -> None:
        raise OperationalError("INSERT", {}, Exception("the store refused the row"))

    cloud = cylinder(tmp_path / "c.xyz", points=300)
    with live_server(server_settings(tmp_path / "data")) as live:
        monkeypatch.setattr(JobStore, "create", refuse)
        assert_problem(live.submit(cloud), 500)
        assert_problem(live.submit(cloud, headers={"Idempotency-Key": "k-1"}), 500)
        assert entries(tmp_path / "data" / "inputs") == []


# ---- defect 5: DELETE racing result reads ----------------------------------------------


def test_delete_racing_result_reads_gives_no_500_and_no_truncated_200(tmp_path: Path) -> None:
    cloud = cylinder(tmp_path / "c.xyz", points=800)
    with live_server(server_settings(tmp_path / "data")) as live:
        ids = [live.submit(cloud, '{"layers": 3}').json()["id"] for _ in range(30)]
        race_delete_with_reads(live, ids, ["result", "result.svg", "result.cli", "layers/1.svg"])


def race_delete_with_reads(
    live: Live, ids: Sequence[str], paths: Sequence[str], *, readers: int = 24
) -> dict[tuple[str, str], bytes]:
    """Race each finished job's DELETE with ``readers`` GETs of its files (round robin).

    Every answer must be a 200 with the whole body read before, a 404 or a 410: never a 500,
    never a truncated 200. Returns the whole bodies, by (job id, path).
    """
    whole: dict[tuple[str, str], bytes] = {}
    for job_id in ids:
        assert live.wait(job_id, timeout=120)["status"] == "succeeded"
        for path in paths:
            whole[job_id, path] = live.client.get(f"/v1/jobs/{job_id}/{path}").content
        read_cli(whole[job_id, "result.cli"].decode("ascii"))  # a whole, strict CLI file
    seen: list[tuple[int, bool]] = []
    with httpx.Client(base_url=live.url, timeout=60) as client:
        for job_id in ids:
            start = threading.Barrier(readers + 1)

            def read(i: int, job_id: str = job_id, start: threading.Barrier = start) -> None:
                path = paths[i % len(paths)]
                start.wait()
                response = client.get(f"/v1/jobs/{job_id}/{path}")
                complete = response.content == whole[job_id, path]
                seen.append((response.status_code, response.status_code != 200 or complete))

            def delete(job_id: str = job_id, start: threading.Barrier = start) -> None:
                start.wait()
                assert client.delete(f"/v1/jobs/{job_id}").status_code == 204

            with ThreadPoolExecutor(readers + 1) as pool:
                futures = [pool.submit(read, i) for i in range(readers)] + [pool.submit(delete)]
                for future in futures:
                    future.result()
    statuses = {status for status, _ in seen}
    assert statuses <= {200, 404, 410}, statuses
    assert all(complete for _, complete in seen), "a 200 had a truncated body"
    assert len(seen) == len(ids) * readers
    return whole


def test_result_files_deleted_by_hand_are_410(live: Live, cloud: Path) -> None:
    job = live.submit(cloud, '{"layers": 3}').json()
    done = live.wait(job["id"])
    assert done["status"] == "succeeded"
    shutil.rmtree(live.settings.data_dir / "results" / job["id"])
    for path in ("result", "result.svg", "result.cli", "layers/0.svg", "layers/0/points"):
        assert_problem(live.client.get(f"/v1/jobs/{job['id']}/{path}"), 410)
    assert live.client.delete(f"/v1/jobs/{job['id']}").status_code == 204
    assert_problem(live.client.get(f"/v1/jobs/{job['id']}/result"), 404)


# ---- defect 6: the declared point count, before decoding ------------------------------


def _files(tmp_path: Path, points: np.ndarray[Any, Any]) -> dict[str, Path]:
    import laspy

    from tests.io.writers import pcd_bytes, ply_bytes

    files = {
        "ply": tmp_path / "c.ply",
        "pcd": tmp_path / "c.pcd",
        "off": tmp_path / "c.off",
        "npy": tmp_path / "c.npy",
        "las": tmp_path / "c.las",
        "laz": tmp_path / "c.laz",
    }
    files["ply"].write_bytes(ply_bytes(points))
    files["pcd"].write_bytes(pcd_bytes(points))
    rows = "\n".join(" ".join(f"{v:.6f}" for v in row) for row in points)
    files["off"].write_text(f"OFF\n{len(points)} 0 0\n{rows}\n")
    np.save(files["npy"], points)
    for kind in ("las", "laz"):
        las = laspy.create(point_format=0, file_version="1.2")
        las.header.scales = [0.001] * 3
        las.x, las.y, las.z = points[:, 0], points[:, 1], points[:, 2]
        las.write(files[kind])
    return files


@pytest.mark.parametrize("kind", ["ply", "pcd", "las", "laz", "off", "npy"])
def test_declared_point_count_is_checked_before_decoding(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, kind: str
) -> None:
    from service.workers.inspect import LimitError, facts_of
    from service.workers.spec import InspectRequest

    points = np.random.default_rng(0).uniform(0.0, 1.0, (100, 3))
    path = _files(tmp_path, points)[kind]
    request = InspectRequest(parameters={"layers": 4}, max_layers=100, max_points=1000)
    assert facts_of(str(path), request)["points"] == 100  # the file reads

    def never(*_: object, **__: object) -> None:
        raise AssertionError("decoded although the header declares too many points")

    monkeypatch.setattr("service.workers.inspect.load_input", never)
    with pytest.raises(LimitError, match="declares 100 points, more than max_points=99"):
        facts_of(str(path), InspectRequest(parameters={}, max_layers=100, max_points=99))


def _lzf_zeros(size: int) -> bytes:
    """An LZF stream that expands to ``size`` zero bytes (one literal, then back-references)."""
    chunks, rest = divmod(size - 1, 264)
    stream = b"\x00\x00" + b"\xe0\xff\x00" * chunks  # each copies 264 bytes from 1 back
    if rest >= 9:
        stream += bytes([0xE0, rest - 9, 0x00])
    elif rest >= 3:
        stream += bytes([(rest - 2) << 5, 0x00])
    else:
        stream += bytes([rest - 1]) + b"\x00" * rest if rest else b""
    return stream


def test_a_60m_point_compressed_pcd_is_refused_within_200_mb(tmp_path: Path) -> None:
    points = 60_000_000
    body = _lzf_zeros(points * 12)
    header = (
        "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
        f"WIDTH {points}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {points}\n"
        "DATA binary_compressed\n"
    ).encode()
    import struct

    path = tmp_path / "bomb.pcd"
    path.write_bytes(header + struct.pack("<II", len(body), points * 12) + body)
    assert path.stat().st_size < 9_000_000
    script = (
        "import sys\n"
        "from service.workers.inspect import LimitError, facts_of\n"
        "from service.workers.spec import InspectRequest\n"
        "request = InspectRequest(parameters={}, max_layers=10000, max_points=50_000_000)\n"
        "try:\n"
        "    facts_of(sys.argv[1], request)\n"
        "    print('accepted')\n"
        "except LimitError as error:\n"
        "    print('refused:', error)\n"
        # VmHWM: this process's peak (ru_maxrss would include pytest's, inherited by fork)
        "status = open('/proc/self/status').read().split('VmHWM:')[1]\n"
        "print(int(status.split()[0]))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", script, str(path)],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=300,
        check=True,
    )
    verdict, peak_kib = done.stdout.strip().splitlines()
    assert verdict.startswith("refused:") and "60000000" in verdict, verdict
    assert int(peak_kib) < 200 * 1024, f"peak {int(peak_kib) // 1024} MB"


# ---- defect 1: a job stuck `running` when the settle write fails ------------------------


@pytest.fixture
def world(tmp_path: Path) -> Iterator[tuple[Settings, JobStore, LocalStore, Path]]:
    settings = server_settings(tmp_path / "data", job_timeout_s=30.0)
    settings.data_dir.mkdir(parents=True)
    layout = LocalStore(settings.data_dir)
    store = JobStore(settings.resolved_database_url)
    yield settings, store, layout, cylinder(tmp_path / "c.xyz", points=1500)
    store.close()


def _wait_finished(store: JobStore, job_id: str, timeout: float) -> JobStatus:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        record = store.get(job_id)
        if record is not None and record.status.finished:
            return record.status
        time.sleep(0.05)
    record = store.get(job_id)
    raise AssertionError(f"job stuck: {record}")


@pytest.mark.parametrize("case", ["died", "cancelled"])
def test_a_failed_settle_write_is_retried_and_the_job_is_never_stuck_running(
    world: tuple[Settings, JobStore, LocalStore, Path],
    monkeypatch: pytest.MonkeyPatch,
    case: str,
) -> None:
    settings, store, layout, cloud = world
    # slow:5 sleeps in the job process after a layer: the cancel is the supervisor's own
    hook = "die-once" if case == "died" else "slow:5"
    job_id = enqueue(store, layout, cloud, hook=hook)
    real = JobStore.settle_lost
    failures = {"left": 2}

    def flaky(self: JobStore, *args: Any, **kwargs: Any) -> Any:
        if failures["left"] and self is supervisor.store:
            failures["left"] -= 1
            raise OperationalError("UPDATE", {}, Exception("database or disk is full"))
        return real(self, *args, **kwargs)

    monkeypatch.setattr(JobStore, "settle_lost", flaky)
    supervisor = Supervisor(settings, store)
    supervisor.start()
    try:
        if case == "cancelled":  # DELETE of a running job whose settle write fails
            deadline = time.monotonic() + 20
            while (record := store.get(job_id)) is None or record.layers_done < 1:
                assert time.monotonic() < deadline
                time.sleep(0.02)
            store.request_cancel(job_id)
        status = _wait_finished(store, job_id, timeout=30)
    finally:
        supervisor.stop()
    assert failures["left"] == 0  # the writes did fail
    expected = JobStatus.SUCCEEDED if case == "died" else JobStatus.CANCELLED
    assert status == expected
    if case == "died":
        record = store.get(job_id)
        assert record is not None and record.attempt == 2


def test_the_heartbeat_renews_only_the_attempts_a_supervisor_holds(
    world: tuple[Settings, JobStore, LocalStore, Path],
) -> None:
    settings, store, layout, cloud = world
    lost = enqueue(store, layout, cloud)
    supervisor = Supervisor(settings, store)
    assert store.claim_next(supervisor.owner, lease_s=0.2) is not None  # held by nobody
    time.sleep(0.3)
    supervisor.tick()  # renews nothing it does not run, so the lost attempt is recovered
    supervisor.run_burst(timeout=60)
    assert _wait_finished(store, lost, timeout=1) == JobStatus.SUCCEEDED
    supervisor.stop()


# ---- defect 8: connection timeouts and a connection limit ------------------------------


def _stall(port: int, kind: str) -> Any:
    import socket

    sock = socket.create_connection(("127.0.0.1", port), timeout=10)
    if kind == "headers":
        sock.sendall(b"GET /healthz HTTP/1.1\r\nHost: test\r\nX-Slow: ")
    else:
        head = (
            b"POST /v1/jobs HTTP/1.1\r\nHost: test\r\nContent-Length: 100000\r\n"
            b"Content-Type: multipart/form-data; boundary=b0undary\r\n\r\n"
        )
        sock.sendall(
            head + b"--b0undary\r\n"
            b'Content-Disposition: form-data; name="file"; filename="c.xyz"\r\n\r\n1 2 3\n'
        )
    return sock


def _closed_within(sock: Any, seconds: float) -> bool:
    sock.settimeout(seconds)
    try:
        while True:
            data = sock.recv(65536)
            if not data:
                return True
    except TimeoutError:
        return False
    except OSError:
        return True  # reset
    finally:
        sock.close()


def test_stalled_connections_are_closed_by_header_and_body_read_timeouts(tmp_path: Path) -> None:
    settings = server_settings(tmp_path / "data", header_timeout_s=1.0, body_timeout_s=1.0)
    with live_server(settings) as live:
        port = int(live.url.rsplit(":", 1)[1])
        headers, body = _stall(port, "headers"), _stall(port, "body")
        started = time.monotonic()
        assert _closed_within(headers, 10), "half-sent headers held the connection"
        assert _closed_within(body, 10), "a stalled upload held the connection"
        assert time.monotonic() - started < 5
        deadline = time.monotonic() + 5
        while list((tmp_path / "data" / "tmp").iterdir()) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert list((tmp_path / "data" / "tmp").iterdir()) == []  # the temp file is gone
        assert live.client.get("/healthz").status_code == 200


def test_healthz_answers_within_100_ms_while_300_stalled_clients_hold_connections(
    tmp_path: Path,
) -> None:
    with live_server(server_settings(tmp_path / "data")) as live:
        port = int(live.url.rsplit(":", 1)[1])
        stalled = [_stall(port, "headers" if i % 2 else "body") for i in range(300)]
        try:
            time.sleep(0.5)
            timings = []
            with httpx.Client(base_url=live.url, timeout=5) as client:  # (made before timing)
                for _ in range(7):
                    started = time.perf_counter()
                    assert client.get("/healthz").status_code == 200
                    timings.append(time.perf_counter() - started)
            assert sorted(timings)[3] < 0.1, timings
        finally:
            for sock in stalled:
                sock.close()


def test_beyond_max_connections_requests_are_503_at_once(tmp_path: Path) -> None:
    with live_server(server_settings(tmp_path / "data", max_connections=20)) as live:
        port = int(live.url.rsplit(":", 1)[1])
        stalled = [_stall(port, "headers") for _ in range(25)]
        try:
            time.sleep(0.3)
            started = time.perf_counter()
            response = httpx.get(f"{live.url}/healthz", timeout=5)
            assert response.status_code == 503
            assert time.perf_counter() - started < 1.0
        finally:
            for sock in stalled:
                sock.close()


def test_readyz_is_503_while_the_jobs_table_is_corrupt(tmp_path: Path) -> None:
    import sqlite3

    with live_server(server_settings(tmp_path / "data")) as live:
        assert live.client.get("/readyz").status_code == 200
        database = sqlite3.connect(tmp_path / "data" / "jobs.sqlite3")
        database.execute("ALTER TABLE jobs RENAME TO jobs_damaged")
        database.commit()
        database.close()
        body = assert_problem(live.client.get("/readyz"), 503)
        assert "store" in str(body["detail"])


def test_temp_uploads_left_by_a_crash_are_swept_at_startup(tmp_path: Path) -> None:
    tmp = tmp_path / "data" / "tmp"
    tmp.mkdir(parents=True)
    left, fresh = tmp / "upload-left.xyz", tmp / "upload-fresh.xyz"
    left.write_bytes(b"1 2 3\n")
    fresh.write_bytes(b"1 2 3\n")
    old = time.time() - 3 * 3600
    os.utime(left, (old, old))
    with live_server(server_settings(tmp_path / "data", job_timeout_s=60)) as live:
        deadline = time.monotonic() + 5
        while left.exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not left.exists()
        assert fresh.exists()  # (an upload in flight is never taken)
        assert live.client.get("/healthz").status_code == 200


# ---- defect 11: leases on one clock, renewed where load cannot starve them -------------


def test_a_lease_is_judged_by_the_stores_clock_not_a_skewed_host_clock(
    world: tuple[Settings, JobStore, LocalStore, Path], monkeypatch: pytest.MonkeyPatch
) -> None:
    _, store, layout, cloud = world
    job_id = enqueue(store, layout, cloud)
    real = time.time
    with monkeypatch.context() as skewed:  # the worker host's clock is an hour behind
        skewed.setattr("service.store.jobs.time.time", lambda: real() - 3600)
        claimed = store.claim_next("worker-host", lease_s=30)
        assert claimed is not None and claimed.id == job_id
        assert store.heartbeat("worker-host", 30, job_ids=[job_id]) == 1
    assert store.expired_leases() == []  # the API host must not retry the healthy job
    assert store.lease_alive(job_id)


class _SlowStart(Supervisor):
    """A supervisor whose job processes take seconds to start (a loaded machine)."""

    def _launch(self, record: Any) -> None:
        time.sleep(2.0)
        super()._launch(record)


@pytest.mark.load
def test_a_slow_job_start_on_a_loaded_machine_never_retries_the_live_attempt(
    tmp_path: Path,
) -> None:
    settings = server_settings(tmp_path / "data", lease_s=0.5)
    settings.data_dir.mkdir(parents=True)
    layout = LocalStore(settings.data_dir)
    store = JobStore(settings.resolved_database_url)
    job_id = enqueue(store, layout, cylinder(tmp_path / "c.xyz", points=1500))
    slow, other = _SlowStart(settings, store), Supervisor(settings, store)
    slow.start()
    try:
        deadline = time.monotonic() + 10
        while (record := store.get(job_id)) is None or record.status != JobStatus.RUNNING:
            assert time.monotonic() < deadline
            time.sleep(0.02)
        while (record := store.get(job_id)) is not None and not record.status.finished:
            other.tick()  # another server recovers expired leases meanwhile
            assert time.monotonic() < deadline + 30
            time.sleep(0.05)
    finally:
        slow.stop()
        other.stop()
    record = store.get(job_id)
    assert record is not None and record.status == JobStatus.SUCCEEDED
    assert record.attempt == 1, record.error_detail  # its lease lapsed while it started
    store.close()


# ---- disk full end to end (issue 11, target): nothing stuck once space is back ---------


def test_full_disk_while_jobs_run_leaves_nothing_stuck_once_space_is_back(
    tmp_path: Path,
) -> None:
    with small_disk(tmp_path / "disk", "6m") as disk:
        cloud = cylinder(tmp_path / "c.xyz", points=3000)
        with live_server(server_settings(disk / "data", workers=2)) as live:
            jobs = [
                live.submit(cloud, '{"layers": 40}', hook="slow:0.05").json()["id"]
                for _ in range(3)
            ]
            live.wait(jobs[0], lambda job: job["status"] == "running")
            filler = disk / "filler"
            with open(filler, "wb") as handle:  # fill the disk to the last block
                chunk = b"\0" * 65536
                try:
                    while True:
                        handle.write(chunk)
                        handle.flush()
                except OSError:
                    pass
            time.sleep(4)  # the jobs run into the full disk (results, progress, commits)
            assert_problem(live.submit(cloud), 507)
            filler.unlink()
            deadline = time.monotonic() + 60
            for job_id in jobs:
                done = live.wait(job_id, timeout=max(1.0, deadline - time.monotonic()))
                assert done["status"] in ("succeeded", "failed"), done
            outcomes = [live.wait(job_id) for job_id in jobs]
            assert [job["status"] for job in outcomes].count("succeeded") >= 1
