"""``GET /v1/jobs/{id}/layers/{index}/points``: a layer's input points, placed as its contours."""

from __future__ import annotations

import shutil
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray

from service import results
from service.api.routes.points import MAX_LIMIT
from tests.service.conftest import Live, live_server, server_settings
from tests.service.test_api import assert_problem

ALICE = {"Authorization": "Bearer alice-key"}
BOB = {"Authorization": "Bearer bob-key"}
# centimetres, scale 2, built along +y, on the bed: every step of the placement moves it
PARAMETERS = '{"layers": 5, "units": "cm", "scale": 2, "build_direction": [0, 1, 0]}'


def lumpy_tube(path: Path, *, seed: int = 4, points: int = 4000) -> NDArray[np.float64]:
    """A seeded wavy tube along +y (radius about 1.5 cm, 6 cm long) off the origin, as XYZ."""
    rng = np.random.default_rng(seed)
    angles = rng.uniform(0.0, 2.0 * np.pi, points)
    along = rng.uniform(0.0, 6.0, points)
    radius = 1.5 + 0.2 * np.sin(3 * angles)
    cloud = np.column_stack([3 + radius * np.cos(angles), 1 + along, -2 + radius * np.sin(angles)])
    np.savetxt(path, cloud, fmt="%.6f")
    return np.loadtxt(path)  # the numbers as the server reads them


def placed_by_hand(cloud: NDArray[np.float64]) -> NDArray[np.float64]:
    """cm -> mm times 2; +y onto +z (x stays, z becomes -y); lowest point at height 0."""
    placed = 20.0 * np.column_stack([cloud[:, 0], -cloud[:, 2], cloud[:, 1]])
    placed[:, 2] -= placed[:, 2].min()
    return placed


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Live, Path, str]]:
    folder = tmp_path_factory.mktemp("points")
    path = folder / "tube.xyz"
    lumpy_tube(path)
    settings = server_settings(folder / "data", api_keys=frozenset({"alice-key", "bob-key"}))
    with live_server(settings) as live:
        job_id = live.submit(path, PARAMETERS, headers=ALICE).json()["id"]
        assert live.wait(job_id, headers=ALICE, timeout=120)["status"] == "succeeded"
        yield live, path, job_id


def get_points(live: Live, job_id: str, index: int, **params: Any) -> dict[str, Any]:
    response = live.client.get(
        f"/v1/jobs/{job_id}/layers/{index}/points", params=params, headers=ALICE
    )
    assert response.status_code == 200, response.text
    assert response.headers["content-type"] == "application/json"
    body: dict[str, Any] = response.json()
    return body


def _rows(points: NDArray[np.float64]) -> NDArray[np.float64]:
    return points[np.lexsort(points.T[::-1])]


def test_each_layers_points_are_the_input_slab_placed(served: tuple[Live, Path, str]) -> None:
    live, path, job_id = served
    result = live.client.get(f"/v1/jobs/{job_id}/result", headers=ALICE).json()
    placed = placed_by_hand(np.loadtxt(path))
    half = result["parameters"]["layer_thickness"] / 2
    assert len(result["layers"]) == 5
    for layer in result["layers"]:
        body = get_points(live, job_id, layer["index"])
        assert set(body) == {"index", "z", "total", "count", "sampled", "points"}
        assert (body["index"], body["z"]) == (layer["index"], layer["z"])
        assert body["total"] == body["count"] == layer["points"] > 100
        assert body["sampled"] is False
        inside = placed[np.abs(placed[:, 2] - layer["z"]) <= half * (1 + 1e-9), :2]
        got = np.array(body["points"])
        assert got.shape == inside.shape
        np.testing.assert_allclose(_rows(got), _rows(inside), rtol=0, atol=1e-9)
        # they overlay the layer's contours: every point lies near a closed section's ring
        ring = np.vstack([c["points"] for c in layer["contours"]])
        nearest = np.min(np.linalg.norm(got[:, None, :] - ring[None, :, :], axis=2), axis=1)
        assert float(np.median(nearest)) < 0.1 * float(np.ptp(ring[:, 0]))


def test_above_the_limit_an_even_sample_that_says_so(served: tuple[Live, Path, str]) -> None:
    live, _, job_id = served
    full = get_points(live, job_id, 2)
    sampled = get_points(live, job_id, 2, limit=37)
    assert (sampled["count"], sampled["total"], sampled["sampled"]) == (37, full["total"], True)
    total = full["total"]
    expected = [full["points"][i * total // 37] for i in range(37)]
    assert sampled["points"] == expected
    assert get_points(live, job_id, 2, limit=total)["sampled"] is False


def test_etag_and_304(served: tuple[Live, Path, str]) -> None:
    live, _, job_id = served
    url = f"/v1/jobs/{job_id}/layers/1/points"
    first = live.client.get(url, headers=ALICE)
    etag = first.headers["etag"]
    again = live.client.get(url, headers={**ALICE, "If-None-Match": etag})
    assert again.status_code == 304 and again.content == b""
    other = live.client.get(url, params={"limit": 10}, headers={**ALICE, "If-None-Match": etag})
    assert other.status_code == 200 and other.headers["etag"] != etag
    assert live.client.get(f"/v1/jobs/{job_id}/layers/2/points", headers=ALICE).headers[
        "etag"
    ] not in (etag, other.headers["etag"])


@pytest.mark.parametrize(
    ("path", "params", "status"),
    [
        ("layers/5/points", {}, 404),  # beyond the last layer
        ("layers/1000000/points", {}, 404),
        ("layers/1000001/points", {}, 422),
        ("layers/-1/points", {}, 422),
        ("layers/one/points", {}, 422),
        ("layers/1.5/points", {}, 422),
        ("layers/0/points", {"limit": 0}, 422),
        ("layers/0/points", {"limit": MAX_LIMIT + 1}, 422),
        ("layers/0/points", {"limit": "many"}, 422),
    ],
)
def test_bad_requests_are_problems(
    served: tuple[Live, Path, str], path: str, params: dict[str, Any], status: int
) -> None:
    live, _, job_id = served
    response = live.client.get(f"/v1/jobs/{job_id}/{path}", params=params, headers=ALICE)
    assert_problem(response, status)


def test_same_auth_and_tenant_rules(served: tuple[Live, Path, str]) -> None:
    live, _, job_id = served
    url = f"/v1/jobs/{job_id}/layers/0/points"
    assert_problem(live.client.get(url), 401)
    assert_problem(live.client.get(url, headers={"Authorization": "Bearer wrong"}), 401)
    assert_problem(live.client.get(url, headers=BOB), 404)  # not bob's job
    assert_problem(live.client.get("/v1/jobs/no-such-job/layers/0/points", headers=ALICE), 404)


MESH = """\
v 0 0 0
v 10 0 0
v 10 10 0
v 0 10 0
v 0 0 10
v 10 0 10
v 10 10 10
v 0 10 10
f 1 3 2
f 1 4 3
f 5 6 7
f 5 7 8
f 1 2 6
f 1 6 5
f 2 3 7
f 2 7 6
f 3 4 8
f 3 8 7
f 4 1 5
f 4 5 8
"""


def test_unfinished_mesh_deleted_and_removed_jobs(tmp_path: Path) -> None:
    """409 while queued and for a mesh (cut exactly: no points); 410 once the files are
    gone by hand; 404 once deleted."""
    cube = tmp_path / "cube.obj"
    cube.write_text(MESH)
    cloud = tmp_path / "tube.xyz"
    lumpy_tube(cloud)
    with live_server(server_settings(tmp_path / "idle"), run_workers=False) as idle:
        queued = idle.submit(cloud, PARAMETERS).json()["id"]
        assert_problem(idle.client.get(f"/v1/jobs/{queued}/layers/0/points"), 409)
    with live_server(server_settings(tmp_path / "data")) as live:
        mesh = live.submit(cube, '{"layers": 4}').json()["id"]
        assert live.wait(mesh, timeout=120)["status"] == "succeeded"
        body = assert_problem(live.client.get(f"/v1/jobs/{mesh}/layers/0/points"), 409)
        assert "mesh" in str(body["detail"]) and "as_points" in str(body["detail"])
        vertices = live.submit(cube, '{"layers": 4, "as_points": true}').json()["id"]
        assert live.wait(vertices, timeout=120)["status"] == "succeeded"
        result = live.client.get(f"/v1/jobs/{vertices}/result").json()
        body = live.client.get(f"/v1/jobs/{vertices}/layers/0/points").json()
        assert body["total"] == result["layers"][0]["points"]

        job_id = live.submit(cloud, PARAMETERS).json()["id"]
        assert live.wait(job_id, timeout=120)["status"] == "succeeded"
        url = f"/v1/jobs/{job_id}/layers/0/points"
        assert live.client.get(url).status_code == 200  # (now cached)
        shutil.rmtree(live.settings.data_dir / "inputs" / job_id)
        assert_problem(live.client.get(url), 410)
        assert live.client.delete(f"/v1/jobs/{job_id}").status_code == 204
        assert_problem(live.client.get(url), 404)


def test_layers_asked_at_once_read_the_input_once(served: tuple[Live, Path, str]) -> None:
    """A slider moving over a job not cached yet: every layer at once, one read of the
    (80 000-point) input, the others wait for it (the server runs in this process)."""
    live, path, _ = served
    big = path.with_name("big.xyz")
    lumpy_tube(big, seed=5, points=80_000)
    job_id = live.submit(big, '{"layers": 6, "units": "cm"}', headers=ALICE).json()["id"]
    assert live.wait(job_id, headers=ALICE, timeout=300)["status"] == "succeeded"
    before = results._load_layer_points.cache_info().misses
    with ThreadPoolExecutor(6) as pool:
        bodies = list(pool.map(lambda index: get_points(live, job_id, index), range(6)))
    assert results._load_layer_points.cache_info().misses == before + 1
    assert sum(body["total"] for body in bodies) >= 80_000
