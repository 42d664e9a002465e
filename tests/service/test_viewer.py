"""The layer viewer at ``/``, driven in headless Chromium as a user would drive it.

Upload bunny.ply through the page's form, follow the job, move the layer slider and check
that the drawn paths are the result's contours (read back from the SVG and compared with
the result JSON fetched apart), that every download button gives the API's bytes, that the
browser logged no error and asked nothing of any origin but the service's. With API keys
on, the key is typed once, kept in sessionStorage, and the events go through a stream
token. A screenshot of each run is saved under ``artifacts/`` (the path is printed).
"""

from __future__ import annotations

import asyncio
import base64
import io
import json
import os
import re
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import httpx
import numpy as np
import pytest
from numpy.typing import NDArray
from PIL import Image
from selenium import webdriver
from selenium.common.exceptions import TimeoutException
from selenium.webdriver.chrome.service import Service
from selenium.webdriver.common.by import By
from selenium.webdriver.common.keys import Keys
from selenium.webdriver.remote.webdriver import WebDriver
from selenium.webdriver.support.ui import Select, WebDriverWait

from service.api.routes.viewer import CONTENT_SECURITY_POLICY
from service.main import create_app
from service.settings import Settings
from tests.service.conftest import Live, cylinder, live_server, server_settings
from tests.service.servers import REPO

CHROMIUM = Path("/usr/bin/chromium")
CHROMEDRIVER = Path("/usr/bin/chromedriver")
# without the background-networking flags Chromium calls Google's services at start
FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--window-size=1280,1400",
)
ARTIFACTS = Path(os.environ.get("SLICER_ARTIFACTS", REPO / "artifacts"))
JOB_TIMEOUT_S = 420  # bunny.ply as a cloud, on a machine whose CPUs are busy
KEY = "viewer-key"
NETWORK_SCHEMES = {"http", "https", "ws", "wss", "ftp"}
Point = tuple[float, float]


def _require_chromium() -> None:
    missing = [str(p) for p in (CHROMIUM, CHROMEDRIVER) if not p.exists()]
    if not missing:
        return
    message = f"{', '.join(missing)} missing: apt-get install chromium chromium-driver"
    if os.environ.get("CI"):
        pytest.fail(f"{message} (.ci/run installs them)")
    pytest.skip(message)


@pytest.fixture
def downloads(tmp_path: Path) -> Path:
    folder = tmp_path / "downloads"
    folder.mkdir()
    return folder


@pytest.fixture
def browser(tmp_path: Path, downloads: Path) -> Iterator[WebDriver]:
    """Headless Chromium with a fresh profile, its console and network logs recorded."""
    _require_chromium()
    options = webdriver.ChromeOptions()
    options.binary_location = str(CHROMIUM)
    for flag in FLAGS:
        options.add_argument(flag)
    options.add_argument(f"--user-data-dir={tempfile.mkdtemp(dir=tmp_path)}")
    options.set_capability("goog:loggingPrefs", {"browser": "ALL", "performance": "ALL"})
    prefs = {"download.default_directory": str(downloads), "download.prompt_for_download": False}
    options.add_experimental_option("prefs", prefs)
    driver = webdriver.Chrome(service=Service(str(CHROMEDRIVER)), options=options)
    try:
        driver.execute_cdp_cmd(
            "Browser.setDownloadBehavior", {"behavior": "allow", "downloadPath": str(downloads)}
        )
        yield driver
    finally:
        driver.quit()


class Logs:
    """The browser's console and network logs, accumulated (each read drains them)."""

    def __init__(self, driver: WebDriver) -> None:
        self.driver = driver
        self.console: list[dict[str, Any]] = []
        self.requests: list[dict[str, Any]] = []

    def read(self) -> Logs:
        self.console += self.driver.get_log("browser")
        for entry in self.driver.get_log("performance"):
            message = json.loads(entry["message"])["message"]
            if message["method"] == "Network.requestWillBeSent":
                self.requests.append(message["params"]["request"])
        return self

    def errors(self) -> list[dict[str, Any]]:
        return [entry for entry in self.console if entry["level"] in {"SEVERE", "ERROR"}]

    def foreign(self, origin: str) -> list[str]:
        """URLs of requests that left for any origin but ``origin``.

        Every URL that goes over a network (http, https, ws, wss, ftp) must be the
        service's, and a ``blob:`` must be the page's own. The browser's built-in pages
        (``chrome://``, the ``data:,`` it starts on) never leave the machine.
        """
        foreign = []
        for request in self.requests:
            url = request["url"]
            inner = url.removeprefix("blob:")
            scheme = urlsplit(inner).scheme
            if (scheme in NETWORK_SCHEMES or url.startswith("blob:")) and _origin(inner) != origin:
                foreign.append(url)
        return foreign


def _origin(url: str) -> str:
    parts = urlsplit(url)
    return f"{parts.scheme}://{parts.netloc}"


def _wait(driver: WebDriver, condition: Callable[[WebDriver], object], timeout_s: float) -> None:
    """Wait for ``condition``; on timeout, fail with what the page and its console said."""
    try:
        WebDriverWait(driver, timeout_s, poll_frequency=0.2).until(condition)
    except TimeoutException:
        message = driver.find_element(By.ID, "message").text
        console = [entry["message"] for entry in driver.get_log("browser")]
        pytest.fail(f"timed out after {timeout_s} s; page message {message!r}; console {console}")


def _open(driver: WebDriver, url: str) -> None:
    driver.get(url + "/")
    _wait(driver, lambda d: d.execute_script("return document.body.dataset.ready") == "true", 30)


def _submit(driver: WebDriver, cloud: Path, values: dict[str, str]) -> str:
    """Choose the file, type the parameters, press Slice; the id of the job it made."""
    driver.find_element(By.ID, "file").send_keys(str(cloud.resolve()))
    _type(driver, values)
    driver.find_element(By.ID, "submit").click()
    _wait(driver, lambda d: d.find_element(By.ID, "job-id").text, 60)
    return str(driver.find_element(By.ID, "job-id").text)


def _type(driver: WebDriver, values: dict[str, str]) -> None:
    """Type each value into its field of the form (or choose it, for a choice)."""
    for name, value in values.items():
        field = driver.find_element(By.ID, f"param-{name}")
        if field.get_attribute("type") == "checkbox":
            if field.is_selected() != (value == "true"):
                field.click()
        elif field.tag_name == "select":
            Select(field).select_by_value(value)
        else:
            field.clear()
            field.send_keys(value)


def _wait_finished(driver: WebDriver, timeout_s: float) -> str:
    _wait(
        driver,
        lambda d: d.execute_script("return document.body.dataset.job") not in (None, "running"),
        timeout_s,
    )
    message = driver.find_element(By.ID, "message")
    state = str(driver.execute_script("return document.body.dataset.job"))
    assert state == "succeeded", (state, message.text)
    assert not message.is_displayed(), message.text
    return state


def tube(path: Path, *, seed: int = 0) -> Path:
    """A seeded tube: cylinder surfaces of radius 1 and 0.5 (height 1), as XYZ text."""
    rng = np.random.default_rng(seed)
    walls = []
    for radius, points in ((1.0, 3000), (0.5, 1500)):
        angles = rng.uniform(0.0, 2.0 * np.pi, points)
        walls.append(
            np.column_stack(
                [radius * np.cos(angles), radius * np.sin(angles), rng.uniform(0, 1, points)]
            )
        )
    np.savetxt(path, np.vstack(walls), fmt="%.6f")
    return path


HIT = """
const [x, y] = arguments;
const plane = document.querySelector("#layer-view g");
plane.ownerSVGElement.scrollIntoView({ block: "center" });
const at = new DOMPoint(x, y).matrixTransform(plane.getScreenCTM());
return document.elementFromPoint(at.x, at.y)?.getAttribute("class") ?? null;
"""


def _check_hole_is_empty(driver: WebDriver, layer: dict[str, Any]) -> None:
    """The browser's own hit test: inside the hole is not the section, the wall is."""
    (outer,) = (np.array(c["points"]) for c in layer["contours"] if not c["hole"])
    (hole,) = (np.array(c["points"]) for c in layer["contours"] if c["hole"])
    x, y = hole.mean(axis=0)
    wall = (hole[:, 0].max() + outer[:, 0].max()) / 2
    assert driver.execute_script(HIT, float(x), float(y)) is None  # the svg: nothing drawn
    assert driver.execute_script(HIT, float(wall), float(y)) == "sections"


def _rings(d: str | None) -> list[list[Point]]:
    """The polylines of an SVG path ``d`` made of ``M x yL x y…[Z]`` subpaths."""
    assert d, "an empty path"
    rings = []
    for chunk in d.split("M")[1:]:
        pairs = chunk.rstrip("Z").split("L")
        rings.append([(float(p.split()[0]), float(p.split()[1])) for p in pairs])
    return rings


def _contours(contours: list[dict[str, Any]]) -> list[list[Point]]:
    return [[(float(x), float(y)) for x, y in contour["points"]] for contour in contours]


def _check_drawn_layer(driver: WebDriver, layer: dict[str, Any]) -> None:
    """The page shows ``layer``: sections, holes, open curves exactly as the result has them."""
    view = driver.find_element(By.ID, "layer-view")
    assert view.get_attribute("data-layer") == str(layer["index"])
    closed = [c for c in layer["contours"] if c["closed"]]
    open_ = [c for c in layer["contours"] if not c["closed"]]
    filled = view.find_elements(By.CSS_SELECTOR, "path.sections")
    if closed:
        (path,) = filled
        assert path.get_attribute("fill-rule") == "evenodd"
        drawn = _rings(path.get_attribute("d"))
        assert [len(r) for r in drawn] == [len(c["points"]) for c in closed]
        assert drawn == _contours(closed)  # the same doubles: JS and Python print round trips
    else:
        assert filled == []
    holes = view.find_elements(By.CSS_SELECTOR, "path.hole-outline")
    assert [_rings(h.get_attribute("d"))[0] for h in holes] == _contours(
        [c for c in closed if c["hole"]]
    )
    curves = view.find_elements(By.CSS_SELECTOR, "path.open")
    assert [_rings(c.get_attribute("d"))[0] for c in curves] == _contours(open_)
    for curve in curves:
        assert curve.value_of_css_property("stroke-dasharray") not in ("", "none")
    current = driver.find_elements(By.CSS_SELECTOR, "#error-plot circle.dot.current")
    assert [c.get_attribute("data-index") for c in current] == [str(layer["index"])]


def _parameters_schema(document: dict[str, Any]) -> dict[str, Any]:
    """The schema of the ``parameters`` of ``POST /v1/jobs``, as the job echoes them."""

    def resolve(node: dict[str, Any]) -> dict[str, Any]:
        while "$ref" in node:
            node = document["components"]["schemas"][node["$ref"].rsplit("/", 1)[1]]
        return node

    operation = document["paths"]["/v1/jobs"]["post"]
    form = operation["requestBody"]["content"]["multipart/form-data"]["schema"]
    part = form["properties"]["parameters"]
    if "contentSchema" in part:  # JSON text with a schema
        return resolve(part["contentSchema"])
    if "properties" in resolve(part):  # a JSON part: the schema itself
        return resolve(part)
    job = resolve(operation["responses"]["202"]["content"]["application/json"]["schema"])
    return resolve(job["properties"]["parameters"])


def _outputs(document: dict[str, Any]) -> dict[str, str]:
    """The whole-result routes of the OpenAPI document: file suffix -> path (with
    ``{job_id}``). A route ``/result.{format}`` gives one path per value of its enum."""
    found: dict[str, str] = {}
    for path, item in document["paths"].items():
        match = re.fullmatch(r"/v1/jobs/\{[^}]+\}/result(?:\.(\w+)|\.\{(\w+)\})?", path)
        if not match or "get" not in item:
            continue
        if match[2]:
            (parameter,) = (p for p in item["get"]["parameters"] if p["name"] == match[2])
            schema = parameter["schema"]
            if "$ref" in schema:
                schema = document["components"]["schemas"][schema["$ref"].rsplit("/", 1)[1]]
            for value in schema["enum"]:
                found[f".{value}"] = path.replace(f"{{{match[2]}}}", value)
        elif match[1]:
            found[f".{match[1]}"] = path
        else:
            media = next(iter(item["get"]["responses"]["200"]["content"]))
            found.setdefault({"application/json": ".json"}[media], path)
    return found


def _check_downloads(
    driver: WebDriver, live: Live, job_id: str, folder: Path, headers: dict[str, str]
) -> None:
    """Every output the API lists has a button, and each button saves the API's bytes."""
    routes = _outputs(live.client.get("/openapi.json").json())
    buttons = driver.find_elements(By.CSS_SELECTOR, "#downloads button.download")
    suffixes = [button.get_attribute("data-suffix") or "" for button in buttons]
    assert sorted(suffixes) == sorted(routes)
    assert {".json", ".svg", ".cli"} <= set(suffixes)
    for button, suffix in zip(buttons, suffixes, strict=True):
        expected = live.client.get(routes[suffix].replace("{job_id}", job_id), headers=headers)
        assert expected.status_code == 200, routes[suffix]
        button.click()
        target = folder / f"{job_id}{suffix}"
        deadline = time.monotonic() + 30
        while not target.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        assert target.exists(), f"{suffix}: nothing saved in {sorted(folder.iterdir())}"
        assert target.read_bytes() == expected.content, suffix


def _screenshot(driver: WebDriver, name: str) -> Path:
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    path = ARTIFACTS / name
    size = driver.execute_cdp_cmd("Page.getLayoutMetrics", {})["cssContentSize"]
    clip = {"x": 0, "y": 0, "width": size["width"], "height": size["height"], "scale": 1}
    shot = driver.execute_cdp_cmd(  # the whole page, not only the window
        "Page.captureScreenshot", {"format": "png", "clip": clip, "captureBeyondViewport": True}
    )
    path.write_bytes(base64.b64decode(shot["data"]))
    print(f"viewer screenshot: {path}")
    return path


# ---- the page as served (no browser) ------------------------------------------------------


def test_the_page_is_served_with_its_own_assets_only(tmp_path: Path) -> None:
    with live_server(server_settings(tmp_path), run_workers=False) as live:
        page = live.client.get("/")
        assert page.status_code == 200
        assert page.headers["content-type"].startswith("text/html")
        assert page.headers["content-security-policy"] == CONTENT_SECURITY_POLICY
        assert "default-src 'self'" in CONTENT_SECURITY_POLICY
        assert not re.search(r"https?:|[\"'(]//", page.text), "no absolute URL"
        assert '<base href="/">' in page.text
        assert '<meta name="slicer-auth" content="off">' in page.text
        assets = re.findall(r'(?:src|href)="(viewer/[^"]+)"', page.text)
        assert "viewer/js/main.js" in assets
        modules, pending = set(), ["main.js"]
        while pending:  # main.js and every module it imports, transitively
            module = pending.pop()
            modules.add(module)
            script = live.client.get(f"/viewer/js/{module}")
            assert script.status_code == 200, module
            assert "javascript" in script.headers["content-type"], module
            code = script.text.replace("http://www.w3.org/2000/svg", "")  # a name, not a URL
            assert not re.search(r"https?://", code), module
            pending += set(re.findall(r'from "\./([\w-]+\.js)"', script.text)) - modules
        assert len(modules) >= 6
        for asset in assets:
            assert live.client.get("/" + asset).status_code == 200, asset


def test_under_a_root_path_the_page_resolves_its_urls_below_it(tmp_path: Path) -> None:
    """Behind a proxy at ``/slicer`` (``--root-path``) every URL of the page stays below it."""
    app = create_app(Settings(data_dir=tmp_path, api_keys="k"), run_workers=False)

    async def get(path: str) -> httpx.Response:
        transport = httpx.ASGITransport(app=app, root_path="/slicer")
        async with httpx.AsyncClient(transport=transport, base_url="http://test") as client:
            return await client.get(path)

    page = asyncio.run(get("/slicer/"))
    assert page.status_code == 200
    assert '<base href="/slicer/">' in page.text
    assert '<meta name="slicer-auth" content="required">' in page.text  # keys are on
    assert asyncio.run(get("/slicer/viewer/js/main.js")).status_code == 200


# ---- in the browser -----------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.data
@pytest.mark.parametrize("as_points", [False, True], ids=["mesh", "as-points"])
def test_bunny_in_the_browser(
    tmp_path: Path, shared_data: Path, browser: WebDriver, downloads: Path, as_points: bool
) -> None:
    """bunny.ply cut exactly as a mesh, and sliced as a cloud of its vertices (open curves,
    the paper's error per layer)."""
    with live_server(server_settings(tmp_path / "data")) as live:
        _open(browser, live.url)
        logs = Logs(browser)
        # the form is the parameters schema of the OpenAPI document, field by field
        document = live.client.get("/openapi.json").json()
        for name in _parameters_schema(document)["properties"]:
            assert browser.find_elements(By.ID, f"param-{name}"), f"no field for {name}"
        form = document["paths"]["/v1/jobs"]["post"]["requestBody"]["content"]
        for name in form["multipart/form-data"]["schema"]["properties"]:  # callback_url, ...
            if name not in {"file", "parameters"}:
                assert browser.find_elements(By.ID, f"param-{name}"), f"no field for {name}"
        job_id = _submit(
            browser,
            shared_data / "bunny.ply",
            # MANIFEST: metres, y up
            {
                "layers": "6",
                "build_direction": "0,1,0",
                "units": "m",
                "as_points": str(as_points).lower(),
            },
        )
        _wait_finished(browser, JOB_TIMEOUT_S)
        progress = browser.find_element(By.ID, "progress")
        assert progress.get_attribute("value") == progress.get_attribute("max") == "6"
        result = live.client.get(f"/v1/jobs/{job_id}/result").json()
        job = live.client.get(f"/v1/jobs/{job_id}").json()
        assert job["parameters"]["layers"] == 6
        assert job["parameters"]["build_direction"] == [0.0, 1.0, 0.0]
        assert job["parameters"]["units"] == "m"
        assert job["parameters"]["as_points"] is as_points
        assert result["source"]["kind"] == ("cloud" if as_points else "mesh")
        layers = result["layers"]
        assert len(layers) == 6
        assert sum(len(layer["contours"]) for layer in layers) > 0

        slider = browser.find_element(By.ID, "layer-slider")
        assert slider.get_attribute("max") == str(len(layers) - 1)
        _check_drawn_layer(browser, layers[0])
        slider.click()  # focus it (the click may move it: go back to the first layer)
        slider.send_keys(Keys.HOME)
        for index in range(1, len(layers)):
            slider.send_keys(Keys.ARROW_RIGHT)
            _check_drawn_layer(browser, layers[index])
        middle = len(layers) // 2
        browser.find_element(By.CSS_SELECTOR, f'#error-plot circle[data-index="{middle}"]').click()
        _check_drawn_layer(browser, layers[middle])
        assert browser.find_element(By.ID, "layer-slider").get_attribute("value") == str(middle)

        dots = browser.find_elements(By.CSS_SELECTOR, "#error-plot circle.dot")
        assert len(dots) == len(layers)
        scored = browser.find_elements(By.CSS_SELECTOR, "#error-plot circle.dot:not(.unscored)")
        errors = [layer["error"] and layer["error"]["mean"] for layer in layers]
        assert len(scored) == sum(e is not None for e in errors)
        if as_points:  # the cloud's slices have errors, and open curves near the holed base
            assert len(scored) == len(layers)
            assert any(not c["closed"] for layer in layers for c in layer["contours"])
        warnings = [li.text for li in browser.find_elements(By.CSS_SELECTOR, "#warnings li")]
        assert warnings == (result["warnings"] or ["none"])
        _check_downloads(browser, live, job_id, downloads, {})
        toggle = browser.find_element(By.ID, "points-toggle")
        assert toggle.is_enabled() is as_points  # a mesh is cut exactly: no points
        if as_points:  # the middle layer's points, drawn under its sections
            toggle.click()
            _wait(browser, lambda d: d.find_elements(By.CSS_SELECTOR, "path.points"), 60)
            (drawn,) = browser.find_elements(By.CSS_SELECTOR, "#layer-view path.points")
            assert len(_dots(drawn.get_attribute("d"))) == layers[middle]["points"] > 0
        _screenshot(browser, f"viewer-bunny-{'points' if as_points else 'mesh'}.png")

        logs.read()
        assert logs.errors() == []
        origin = live.url
        assert logs.foreign(origin) == []
        urls = [r["url"] for r in logs.requests]
        assert any(re.search(rf"/v1/jobs/{job_id}/events$", url) for url in urls), urls


@pytest.mark.slow
def test_with_keys_the_key_is_typed_once_and_events_use_a_stream_token(
    tmp_path: Path, browser: WebDriver, downloads: Path
) -> None:
    cloud = tube(tmp_path / "tube.xyz")
    settings = server_settings(tmp_path / "data", api_keys=KEY)
    auth = {"Authorization": f"Bearer {KEY}"}
    with live_server(settings) as live:
        _open(browser, live.url)
        logs = Logs(browser)
        assert browser.find_element(By.ID, "key-panel").is_displayed()
        assert not browser.find_element(By.ID, "submit").is_enabled()
        browser.find_element(By.ID, "api-key").send_keys(KEY)
        browser.find_element(By.ID, "key-save").click()
        stored = browser.execute_script("return sessionStorage.getItem('slicer.apiKey')")
        assert stored == KEY
        browser.refresh()  # kept for the tab: not asked again
        _open(browser, live.url)
        assert browser.find_element(By.ID, "key-status").is_displayed()
        assert not browser.find_element(By.ID, "key-form").is_displayed()
        assert browser.find_element(By.ID, "submit").is_enabled()

        job_id = _submit(browser, cloud, {"layers": "5"})
        _wait_finished(browser, 120)
        result = live.client.get(f"/v1/jobs/{job_id}/result", headers=auth).json()
        _check_drawn_layer(browser, result["layers"][0])
        _check_hole_is_empty(browser, result["layers"][0])
        browser.find_element(By.ID, "layer-slider").send_keys(Keys.END)
        _check_drawn_layer(browser, result["layers"][-1])
        _check_hole_is_empty(browser, result["layers"][-1])
        _check_downloads(browser, live, job_id, downloads, auth)
        browser.refresh()  # the address names the job: shown again, the key not asked again
        _wait(
            browser,
            lambda d: d.execute_script("return document.body.dataset.job") == "succeeded",
            60,
        )
        assert browser.current_url.endswith(f"/#job={job_id}")
        _check_drawn_layer(browser, result["layers"][0])
        _screenshot(browser, "viewer-keys.png")

        logs.read()
        assert logs.errors() == []
        assert logs.foreign(live.url) == []
        posts = [r for r in logs.requests if r["method"] == "POST"]
        assert any(r["url"].endswith(f"/v1/jobs/{job_id}/stream-token") for r in posts)
        events = [r for r in logs.requests if f"/v1/jobs/{job_id}/events" in r["url"]]
        assert events, "the page did not open the job's events"
        for request in events:
            assert re.search(r"\?token=\d+\.[\w-]{43}$", request["url"]), request["url"]
            assert "authorization" not in {name.lower() for name in request["headers"]}
        submitted = [r for r in posts if r["url"].endswith("/v1/jobs")]
        assert submitted
        sent = {name.lower(): value for name, value in submitted[0]["headers"].items()}
        assert sent["authorization"] == f"Bearer {KEY}"


def _dots(d: str | None) -> list[Point]:
    """The points of a path ``d`` made of ``M x yh0`` subpaths (one round dot each)."""
    assert d, "an empty path"
    dots = []
    for chunk in d.split("M")[1:]:
        x, y = chunk.removesuffix("h0").split()
        dots.append((float(x), float(y)))
    return dots


def _pixels(driver: WebDriver) -> NDArray[np.int16]:
    """The layer view as the browser paints it: (h, w, 3) RGB."""
    view = driver.find_element(By.ID, "layer-view")
    driver.execute_script("arguments[0].scrollIntoView({block: 'center'})", view)
    with Image.open(io.BytesIO(view.screenshot_as_png)) as image:
        return np.asarray(image.convert("RGB"), dtype=np.int16)


@pytest.mark.slow
def test_the_layers_points_are_drawn_under_its_sections(tmp_path: Path, browser: WebDriver) -> None:
    """The toggle "points" draws each layer's points from the API, dot for dot, under the
    sections; in cm with scale 2, so they are placed as the contours are."""
    cloud = tube(tmp_path / "tube.xyz")
    layers = 5
    with live_server(server_settings(tmp_path / "data")) as live:
        _open(browser, live.url)
        logs = Logs(browser)
        job_id = _submit(browser, cloud, {"layers": str(layers), "units": "cm", "scale": "2"})
        _wait_finished(browser, 120)
        result = live.client.get(f"/v1/jobs/{job_id}/result").json()
        view = browser.find_element(By.ID, "layer-view")
        toggle = browser.find_element(By.ID, "points-toggle")
        assert toggle.is_enabled() and not toggle.is_selected()
        assert view.find_elements(By.CSS_SELECTOR, "path.points") == []
        without = _pixels(browser)
        toggle.click()
        slider = browser.find_element(By.ID, "layer-slider")
        for index in range(layers):
            if index:
                slider.send_keys(Keys.ARROW_RIGHT)
            layer = result["layers"][index]
            served = live.client.get(f"/v1/jobs/{job_id}/layers/{index}/points").json()
            assert served["count"] == served["total"] == layer["points"] > 100
            _wait(
                browser,
                lambda d, i=index: d.execute_script(
                    "const v = document.getElementById('layer-view');"
                    "return v.dataset.layer === arguments[0] && !!v.querySelector('path.points')",
                    str(i),
                ),
                30,
            )
            (drawn,) = view.find_elements(By.CSS_SELECTOR, "path.points")
            dots = _dots(drawn.get_attribute("d"))
            assert len(dots) == int(drawn.get_attribute("data-count") or -1) == served["count"]
            assert dots == [(float(x), float(y)) for x, y in served["points"]]
            first = browser.execute_script(
                "return document.querySelector('#layer-view g').firstElementChild.classList[0]"
            )
            assert first == "points"  # under the sections and curves
            _check_drawn_layer(browser, layer)  # the contours as before
            info = browser.find_element(By.ID, "layer-info").text
            assert f"points drawn\n{served['count']} of {served['total']}" in info, info
        slider.send_keys(Keys.HOME)
        _wait(
            browser,
            lambda d: (
                d.find_element(By.ID, "layer-view").get_attribute("data-layer") == "0"
                and d.find_elements(By.CSS_SELECTOR, "#layer-view path.points")
            ),
            30,
        )
        with_points = _pixels(browser)
        assert with_points.shape == without.shape
        changed = np.abs(with_points - without).max(axis=2) > 40
        darker = with_points.sum(axis=2) < without.sum(axis=2)
        # hundreds of dots of 4 px on two rings: many pixels, all of them darkened
        assert changed.sum() > 300, changed.sum()
        assert (changed & ~darker).sum() < 0.02 * changed.sum()
        _screenshot(browser, "viewer-points.png")
        toggle.click()
        assert view.find_elements(By.CSS_SELECTOR, "path.points") == []

        logs.read()
        assert logs.errors() == []
        assert logs.foreign(live.url) == []
        fetched = [r["url"] for r in logs.requests if "/points" in r["url"]]
        assert sorted(fetched) == sorted(
            f"{live.url}/v1/jobs/{job_id}/layers/{i}/points" for i in range(layers)
        )  # once per layer: the way back to layer 0 used what was fetched


FORM_PROBE = """
const done = arguments[arguments.length - 1];
import(new URL("viewer/js/form.js", document.baseURI).href).then(({ buildParametersForm }) => {
  const [doc, schema] = arguments;
  const fieldset = document.createElement("fieldset");
  const values = buildParametersForm(fieldset, schema, doc);
  const control = (name) => fieldset.querySelector(`#param-${name}`);
  const controls = Object.fromEntries([...fieldset.querySelectorAll("[id^=param-]")].map(
    (c) => [c.name, { tag: c.tagName.toLowerCase(), type: c.type, value: c.value,
                      options: [...(c.options ?? [])].map((o) => o.value) }]));
  const names = [...fieldset.querySelectorAll("[id^=param-]")].map((c) => c.name);
  const untouched = values();
  control("units").value = "in";
  control("z_origin").value = "source";
  control("as_points").checked = true;
  control("layers").value = "7";
  control("scale").value = "2.5";
  control("build_direction").value = "0, 1 ,0";
  control("label").value = "part-7";
  const typed = values();
  control("layers").value = "2.5";
  let error = null;
  try { values(); } catch (e) { error = e.message; }
  done({ names, controls, untouched, typed, error });
}).catch((e) => done({ failure: String(e) }));
"""


def test_the_form_has_a_control_for_every_kind_of_parameter(
    tmp_path: Path, browser: WebDriver
) -> None:
    """A parameter the API gains shows up with a fitting control (no page edit needed)."""
    doc = {"components": {"schemas": {"Units": {"type": "string", "enum": ["mm", "cm", "in"]}}}}
    number_or_null = {"anyOf": [{"type": "integer", "minimum": 1}, {"type": "null"}]}
    schema = {
        "properties": {
            "units": {"$ref": "#/components/schemas/Units", "default": "mm"},
            "z_origin": {
                "anyOf": [{"type": "string", "enum": ["bed", "source"]}, {"type": "null"}]
            },
            "as_points": {"type": "boolean", "default": False},
            "layers": number_or_null,
            "scale": {"type": "number", "exclusiveMinimum": 0, "default": 1.0},
            "build_direction": {
                "type": "array",
                "prefixItems": [{"type": "number"}] * 3,
                "default": [0.0, 0.0, 1.0],
            },
            "label": {"type": "string"},
        }
    }
    with live_server(server_settings(tmp_path), run_workers=False) as live:
        _open(browser, live.url)
        probe = browser.execute_async_script(FORM_PROBE, doc, schema)
    assert "failure" not in probe, probe
    controls = probe["controls"]
    assert sorted(probe["names"]) == sorted(schema["properties"])  # (selenium sorts keys)
    assert controls["units"] == {
        "tag": "select",
        "type": "select-one",
        "value": "mm",
        "options": ["mm", "cm", "in"],
    }
    assert controls["z_origin"]["options"] == ["", "bed", "source"]  # "" is auto
    assert controls["as_points"]["type"] == "checkbox"
    assert (controls["layers"]["type"], controls["layers"]["value"]) == ("number", "")
    assert controls["scale"]["value"] == "1"
    assert controls["build_direction"]["value"] == "0,0,1"
    assert probe["untouched"] == {}  # defaults and autos are not sent
    assert probe["typed"] == {
        "units": "in",
        "z_origin": "source",
        "as_points": True,
        "layers": 7,
        "scale": 2.5,
        "build_direction": [0, 1, 0],
        "label": "part-7",
    }
    assert probe["error"] == 'layers: "2.5" is not a whole number'


def test_refusals_are_shown_to_the_user(tmp_path: Path, browser: WebDriver) -> None:
    """A wrong key asks for the key again; refused parameters show the API's detail."""
    cloud = cylinder(tmp_path / "cylinder.xyz")
    with live_server(server_settings(tmp_path / "data", api_keys=KEY)) as live:
        _open(browser, live.url)
        logs = Logs(browser)
        browser.find_element(By.ID, "api-key").send_keys("not-the-key")
        browser.find_element(By.ID, "key-save").click()
        _submit_and_expect_message(browser, cloud, {"layers": "4"})
        message = browser.find_element(By.ID, "message").text
        assert "refused the key" in message, message
        assert browser.find_element(By.ID, "key-form").is_displayed()
        assert browser.execute_script("return sessionStorage.getItem('slicer.apiKey')") is None

        browser.find_element(By.ID, "api-key").send_keys(KEY)
        browser.find_element(By.ID, "key-save").click()
        _submit_and_expect_message(browser, cloud, {"layers": "4", "layer_thickness": "0.1"})
        message = browser.find_element(By.ID, "message").text
        assert "layer" in message and "Traceback" not in message, message
        assert browser.find_element(By.ID, "submit").is_enabled()  # fix it and try again
        assert not browser.find_element(By.ID, "progress-panel").is_displayed()
        assert (
            live.client.get("/v1/jobs", headers={"Authorization": f"Bearer {KEY}"}).json()["count"]
            == 0
        )
        logs.read()
        assert logs.foreign(live.url) == []
        unexpected = [e for e in logs.errors() if not re.search(r"\b(401|422)\b", e["message"])]
        assert unexpected == []


def _submit_and_expect_message(driver: WebDriver, cloud: Path, values: dict[str, str]) -> None:
    driver.execute_script("document.getElementById('message').hidden = true")
    file_input = driver.find_element(By.ID, "file")
    if not file_input.get_attribute("value"):
        file_input.send_keys(str(cloud.resolve()))
    _type(driver, values)
    driver.find_element(By.ID, "submit").click()
    _wait(driver, lambda d: d.find_element(By.ID, "message").is_displayed(), 60)


@pytest.mark.slow
def test_progress_is_followed_live_through_a_stream_token(
    tmp_path: Path, browser: WebDriver
) -> None:
    """A job submitted elsewhere, opened by its address: the bar moves layer by layer."""
    cloud = cylinder(tmp_path / "cylinder.xyz")
    auth = {"Authorization": f"Bearer {KEY}"}
    layers = 10
    with live_server(server_settings(tmp_path / "data", api_keys=KEY)) as live:
        _open(browser, live.url)
        browser.find_element(By.ID, "api-key").send_keys(KEY)
        browser.find_element(By.ID, "key-save").click()
        # each layer takes at least 0.5 s: the page has time to show every step
        job = live.submit(cloud, f'{{"layers": {layers}}}', hook="slow:0.5", headers=auth).json()
        browser.get(f"{live.url}/#job={job['id']}")
        seen: list[str] = []
        deadline = time.monotonic() + 120
        while browser.execute_script("return document.body.dataset.job") != "succeeded":
            assert time.monotonic() < deadline, seen
            text = browser.find_element(By.ID, "progress-text").text
            if text and (not seen or seen[-1] != text):
                seen.append(text)
            time.sleep(0.1)
        done = {int(m[1]) for t in seen if (m := re.match(r"running: (\d+) of 10 layers", t))}
        assert len(done & set(range(1, layers))) >= 2, seen  # steps seen while it ran
        assert browser.find_element(By.ID, "progress-text").text == "succeeded: 10 of 10 layers"
        logs = Logs(browser).read()
        events = [r["url"] for r in logs.requests if f"/v1/jobs/{job['id']}/events" in r["url"]]
        assert events and all("?token=" in url for url in events), events
        assert logs.errors() == []
