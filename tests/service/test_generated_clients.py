"""Clients generated from ``openapi/openapi.json`` work: Python (openapi-python-client) drives a
job end to end; TypeScript (openapi-typescript) reads ``layers[0].contours[0].points`` under tsc.
"""

from __future__ import annotations

import importlib
import json
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest

from service import openapi
from tests.cli_reader import read_cli
from tests.core.test_export_printers import read_3mf
from tests.service.conftest import cylinder, live_server, server_settings

pytestmark = pytest.mark.slow

CONFIG = openapi.FOLDER / "python-client.yaml"
PACKAGE = "slicer_client"
KEY = "client-test-key"
# the generator's messages when it leaves something out of the client
GENERATOR_COMPLAINTS = ("warning", "unsupported", "cannot parse", "error", "skipping")


def _generate(output: Path) -> str:
    """Run openapi-python-client on the committed document; its messages."""
    bin_dir = Path(sys.executable).parent  # the generator and the ruff it runs afterwards
    command = [
        str(bin_dir / "openapi-python-client"),
        "generate",
        "--path",
        str(openapi.DEFAULT_PATH),
        "--config",
        str(CONFIG),
        "--meta",
        "none",
        "--output-path",
        str(output / PACKAGE),
    ]
    env = {**os.environ, "PATH": f"{bin_dir}{os.pathsep}{os.environ.get('PATH', '')}"}
    done = subprocess.run(command, capture_output=True, text=True, env=env, timeout=300)
    messages = done.stdout + done.stderr
    assert done.returncode == 0, messages
    return messages


@pytest.fixture(scope="module")
def python_client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[ModuleType, str]]:
    """The generated package, imported, and the generator's messages."""
    output = tmp_path_factory.mktemp("python-client")
    messages = _generate(output)
    sys.path.insert(0, str(output))
    try:
        yield importlib.import_module(PACKAGE), messages
    finally:
        sys.path.remove(str(output))
        for name in [name for name in sys.modules if name.split(".")[0] == PACKAGE]:
            del sys.modules[name]


def test_the_python_generator_leaves_nothing_out(python_client: tuple[ModuleType, str]) -> None:
    _, messages = python_client
    lowered = messages.lower()
    complaints = [word for word in GENERATOR_COMPLAINTS if word in lowered]
    assert not complaints, f"openapi-python-client said {complaints}:\n{messages}"


def test_the_python_config_reads_every_binary_result_as_bytes() -> None:
    """Each binary media type of the document is mapped to octet-stream (the generator's
    only bytes type) in openapi/python-client.yaml."""
    document = json.loads(openapi.DEFAULT_PATH.read_text())
    binary = {
        media_type
        for path in document["paths"].values()
        for operation in path.values()
        for response in operation["responses"].values()
        for media_type, content in response.get("content", {}).items()
        if content.get("schema", {}).get("format") == "binary"
    }
    overrides = _overrides(CONFIG.read_text())
    assert binary and binary <= set(overrides), (
        f"add {sorted(binary - set(overrides))} to content_type_overrides in {CONFIG}"
    )
    assert set(overrides.values()) == {"application/octet-stream"}


def _overrides(text: str) -> dict[str, str]:
    """``content_type_overrides`` of the YAML file (a flat mapping: no YAML library needed)."""
    lines = text.split("content_type_overrides:", 1)[1].splitlines()[1:]
    pairs = [line.strip().split(": ", 1) for line in lines if line.startswith("  ")]
    return {key: value for key, value in pairs}


def test_a_python_client_drives_a_job_end_to_end(
    python_client: tuple[ModuleType, str], tmp_path: Path
) -> None:
    """Submit (multipart, typed parameters), poll, the typed result, the SVG and CLI bytes."""
    package, _ = python_client
    api = importlib.import_module(f"{PACKAGE}.api.jobs")
    results = importlib.import_module(f"{PACKAGE}.api.results")
    models = importlib.import_module(f"{PACKAGE}.models")
    types = importlib.import_module(f"{PACKAGE}.types")
    create_job = importlib.import_module(f"{api.__name__}.create_job")
    get_job = importlib.import_module(f"{api.__name__}.get_job")

    cloud = cylinder(tmp_path / "cylinder.xyz")
    settings = server_settings(tmp_path / "data", api_keys=frozenset({KEY}))
    with live_server(settings) as live:
        client = package.AuthenticatedClient(
            base_url=live.url, token=KEY, raise_on_unexpected_status=True, timeout=None
        )
        with client, open(cloud, "rb") as handle:
            body = models.CreateJobBody(
                file=types.File(payload=handle, file_name=cloud.name),
                parameters=models.SliceParametersIn(
                    layers=6, method=models.SliceParametersInMethod.COMPOUND
                ),
            )
            job = create_job.sync(client=client, body=body)
            assert isinstance(job, models.JobPublic), job
            assert job.parameters.layers == 6
            job = _poll(get_job, client, job.id)
            assert job.status == models.JobStatus.SUCCEEDED, job

            result = _module(results, "get_job_result").sync(client=client, job_id=job.id)
            assert isinstance(result, models.ResultDocument)
            assert isinstance(result.layers[0], models.ResultLayer)
            ring = result.layers[0].contours[0]
            assert isinstance(ring, models.ResultContour) and ring.closed
            assert all(len(point) == 2 and isinstance(point[0], float) for point in ring.points)
            assert len(result.layers) == result.metrics.layers == 6
            raw = live.client.get(
                f"/v1/jobs/{job.id}/result", headers={"Authorization": f"Bearer {KEY}"}
            ).json()
            assert ring.points == raw["layers"][0]["contours"][0]["points"]
            assert result.to_dict() == raw  # nothing lost or added by the typed model

            svg = _module(results, "get_job_result_svg").sync(client=client, job_id=job.id)
            assert isinstance(svg, types.File)
            assert b"<svg" in svg.payload.read()
            layer = _module(results, "get_job_layer_svg").sync(
                client=client, job_id=job.id, index=0
            )
            assert b"<svg" in layer.payload.read()
            cli = _module(results, "get_job_result_cli").sync(client=client, job_id=job.id)
            read_cli(cli.payload.read().decode("ascii"))  # strict CLI 2.0
            for name in ("get_job_result_3_mf", "get_job_result_zip"):  # zip packages
                package_file = _module(results, name).sync(client=client, job_id=job.id)
                data = package_file.payload.read()
                assert data[:4] == b"PK\x03\x04", name
                if name == "get_job_result_3_mf":
                    assert read_3mf(data), "lib3mf reads the package back"
            sheet = _module(results, "get_job_result_sheet_svg").sync(client=client, job_id=job.id)
            assert b"<svg" in sheet.payload.read()
            points = _module(results, "get_job_layer_points").sync(
                client=client, job_id=job.id, index=0
            )
            assert isinstance(points, models.LayerPointsPublic), points
            assert points.total == points.count == result.layers[0].points == len(points.points)

            missing = get_job.sync(client=client, job_id="no-such-job")
            assert isinstance(missing, models.Problem) and missing.status == 404


def _module(package: ModuleType, name: str) -> Any:
    return importlib.import_module(f"{package.__name__}.{name}")


def _poll(get_job: Any, client: Any, job_id: str, timeout: float = 60.0) -> Any:
    deadline = time.monotonic() + timeout
    while True:
        job = get_job.sync(client=client, job_id=job_id)
        if job.status.value in {"succeeded", "failed", "cancelled"}:
            return job
        assert time.monotonic() < deadline, f"job {job_id} still {job.status} after {timeout} s"
        time.sleep(0.05)


# --- TypeScript ------------------------------------------------------------------------

NPM_PACKAGES = ("openapi-typescript@7.13.0", "openapi-fetch@0.17.0", "typescript@5.9.3")
CLIENT_TS = """\
// A small client of the slicer API, typed by openapi-typescript from openapi/openapi.json.
import createClient from "openapi-fetch";
import type { components, paths } from "./api.js";

type Result = components["schemas"]["ResultDocument"];
type Parameters = components["schemas"]["SliceParametersIn"];
type Status = components["schemas"]["JobStatus"];

export function connect(baseUrl: string, key: string) {
  const client = createClient<paths>({ baseUrl, headers: { Authorization: `Bearer ${key}` } });

  async function submit(file: Blob, parameters: Parameters): Promise<string> {
    const { data, error } = await client.POST("/v1/jobs", {
      body: { file: "", parameters },
      bodySerializer: () => {
        const form = new FormData();
        form.append("file", file, "cloud.xyz");
        const json = new Blob([JSON.stringify(parameters)], { type: "application/json" });
        form.append("parameters", json);
        return form;
      },
    });
    if (error) throw new Error(`${error.title}: ${error.detail}`);
    return data.id;
  }

  async function status(jobId: string): Promise<Status> {
    const { data, error } = await client.GET("/v1/jobs/{job_id}", {
      params: { path: { job_id: jobId } },
    });
    if (error) throw new Error(`${error.status}: ${error.detail}`);
    return data.status;
  }

  async function firstRing(jobId: string): Promise<Array<[number, number]>> {
    const { data, error } = await client.GET("/v1/jobs/{job_id}/result", {
      params: { path: { job_id: jobId } },
    });
    if (error) throw new Error(`${error.status}: ${error.detail}`);
    const result: Result = data;
    const points: number[][] = result.layers[0].contours[0].points;
    const closed: boolean = result.layers[0].contours[0].closed;
    const mean: number | null = result.layers[0].error.mean;
    if (!closed || result.metrics.layers !== result.layers.length || mean === undefined) {
      throw new Error("unexpected result");
    }
    return points.map(([x, y]) => [x, y]);
  }

  async function sheet(jobId: string): Promise<Blob> {
    const { data, error } = await client.GET("/v1/jobs/{job_id}/result.svg", {
      params: { path: { job_id: jobId } },
      parseAs: "blob",
    });
    if (error) throw new Error(`${error.status}: ${error.detail}`);
    return data;
  }

  return { submit, status, firstRing, sheet };
}
"""
MAIN_TS = """\
// Drive one job: node out/main.js BASE_URL KEY -> JSON on stdout.
import { connect } from "./client.js";

declare const process: { argv: string[]; stdout: { write(text: string): void } };

/** A seeded cylinder (radius 1, height 1) as XYZ text: the same points every run. */
function cylinder(points: number): Blob {
  let seed = 12345;
  const random = () => ((seed = (seed * 1103515245 + 12345) % 2147483648) / 2147483648);
  const lines: string[] = [];
  for (let i = 0; i < points; i++) {
    const angle = 2 * Math.PI * random();
    const [x, y, z] = [Math.cos(angle), Math.sin(angle), random()];
    lines.push(`${x.toFixed(6)} ${y.toFixed(6)} ${z.toFixed(6)}`);
  }
  return new Blob([lines.join("\\n") + "\\n"], { type: "text/plain" });
}

const [baseUrl, key] = process.argv.slice(2);
const api = connect(baseUrl, key);
const id = await api.submit(cylinder(3000), { layers: 5 });
let status = await api.status(id);
const finished = ["succeeded", "failed", "cancelled"];
for (let tries = 0; tries < 2400 && !finished.includes(status); tries++) {
  await new Promise((done) => setTimeout(done, 50));
  status = await api.status(id);
}
const points = await api.firstRing(id);
const svg = await (await api.sheet(id)).text();
process.stdout.write(JSON.stringify({ id, status, points, svg: svg.slice(0, 100) }));
"""
TSCONFIG = {
    "compilerOptions": {
        "strict": True,
        "target": "ES2022",
        "module": "NodeNext",
        "moduleResolution": "NodeNext",
        "lib": ["ES2022", "DOM"],
        "types": [],
        "outDir": "out",
    },
    "files": ["client.ts", "main.ts", "wrong.ts"],
}


@pytest.fixture(scope="module")
def node_modules() -> Path:
    """openapi-typescript, openapi-fetch and typescript (pinned), installed once in a cache."""
    npm = shutil.which("npm")
    if npm is None or shutil.which("node") is None:
        if os.environ.get("CI"):
            pytest.fail(
                "npm and node are needed for the TypeScript client test: .ci/run installs them"
            )
        pytest.skip("npm or node is not installed")
    cache = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache"))
    folder = cache / "slicer-tests" / "npm" / "-".join(NPM_PACKAGES).replace("@", "_")
    if not (folder / "node_modules" / ".bin" / "tsc").exists():
        folder.mkdir(parents=True, exist_ok=True)
        done = subprocess.run(
            [npm, "install", "--no-audit", "--no-fund", "--prefix", str(folder), *NPM_PACKAGES],
            capture_output=True,
            text=True,
            timeout=600,
        )
        assert done.returncode == 0, f"npm install failed:\n{done.stdout}{done.stderr}"
    return folder / "node_modules"


def test_a_typescript_client_reads_the_points_under_tsc(node_modules: Path, tmp_path: Path) -> None:
    """api.d.ts from the committed document; tsc --strict passes on the client and, so that
    the check can fail, refuses a copy that misreads the points; the compiled client then
    runs a job against a live server (submit, poll, the first ring, the SVG sheet)."""
    bin_dir = node_modules / ".bin"
    (tmp_path / "node_modules").symlink_to(node_modules)
    generated = subprocess.run(
        # defaults do not make a request's fields required (a job may send only `layers`)
        [
            str(bin_dir / "openapi-typescript"),
            str(openapi.DEFAULT_PATH),
            *("-o", "api.d.ts", "--default-non-nullable", "false"),
        ],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,
    )
    assert generated.returncode == 0, generated.stdout + generated.stderr
    (tmp_path / "client.ts").write_text(CLIENT_TS)
    (tmp_path / "main.ts").write_text(MAIN_TS)
    wrong = CLIENT_TS.replace("contours[0].points;", "contours[0].pointz;")
    assert wrong != CLIENT_TS
    (tmp_path / "wrong.ts").write_text(wrong)
    (tmp_path / "tsconfig.json").write_text(json.dumps(TSCONFIG))
    (tmp_path / "package.json").write_text('{"type": "module", "private": true}')
    checked = subprocess.run(
        [str(bin_dir / "tsc"), "-p", "."], capture_output=True, text=True, timeout=600, cwd=tmp_path
    )
    errors = [line for line in checked.stdout.splitlines() if ": error TS" in line]
    assert checked.returncode != 0 and errors, checked.stdout + checked.stderr
    # a misspelt key is `unknown` (documents may carry keys added later): not number[][]
    line = 1 + wrong.splitlines().index(next(x for x in wrong.splitlines() if "pointz" in x))
    assert all(error.startswith(f"wrong.ts({line},") for error in errors), checked.stdout

    settings = server_settings(tmp_path / "data", api_keys=frozenset({KEY}))
    with live_server(settings) as live:
        ran = subprocess.run(
            ["node", "out/main.js", live.url, KEY],
            capture_output=True,
            text=True,
            timeout=300,
            cwd=tmp_path,
        )
        assert ran.returncode == 0, ran.stdout + ran.stderr
        output = json.loads(ran.stdout)
        assert output["status"] == "succeeded"
        raw = live.client.get(
            f"/v1/jobs/{output['id']}/result", headers={"Authorization": f"Bearer {KEY}"}
        ).json()
        assert len(raw["layers"]) == 5
        assert output["points"] == raw["layers"][0]["contours"][0]["points"]
        assert "<svg" in output["svg"]
