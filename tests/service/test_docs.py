"""``/docs`` and ``/redoc`` work offline: every URL of the pages is the service's own."""

from __future__ import annotations

import asyncio
import re
from html.parser import HTMLParser
from pathlib import Path

import httpx
import pytest
from fastapi import FastAPI

from service.main import create_app
from service.settings import Settings

PAGES = {
    "/docs": {"swagger-ui-bundle.js": "SwaggerUIBundle", "swagger-ui.css": ".swagger-ui"},
    "/redoc": {"redoc.standalone.js": "Redoc"},
}


class _Links(HTMLParser):
    """Every ``src``, ``href`` and ``spec-url`` of a page."""

    def __init__(self) -> None:
        super().__init__()
        self.urls: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.urls += [v for k, v in attrs if k in {"src", "href", "spec-url"} and v is not None]


def urls_of(html: str) -> list[str]:
    parser = _Links()
    parser.feed(html)
    # Swagger UI's configuration names the document in its inline script: url: '...'
    return parser.urls + re.findall(r"\burl: '([^']*)'", html)


class Client:
    """GET requests straight into the app (no server, no lifespan: the pages need neither)."""

    def __init__(self, app: FastAPI, *, root_path: str = "") -> None:
        self.app = app
        self.root_path = root_path

    def get(self, url: str) -> httpx.Response:
        async def ask() -> httpx.Response:
            transport = httpx.ASGITransport(app=self.app, root_path=self.root_path)
            async with httpx.AsyncClient(transport=transport, base_url="http://test") as client:
                response = await client.get(url)
                await response.aread()
                return response

        return asyncio.run(ask())


@pytest.fixture
def client(tmp_path: Path) -> Client:
    settings = Settings(data_dir=tmp_path, api_keys="docs-key")
    return Client(create_app(settings, run_workers=False))


@pytest.mark.parametrize("page", sorted(PAGES))
def test_page_references_only_its_own_assets_and_they_load(client: Client, page: str) -> None:
    response = client.get(page)
    assert response.status_code == 200
    assert response.headers["content-type"].startswith("text/html")
    html = response.text
    assert not re.search(r"https?:|[\"'(]//", html), "no absolute or protocol-relative URL"
    urls = urls_of(html)
    assert "/openapi.json" in urls
    for name in PAGES[page]:
        assert f"/docs/assets/{name}" in urls
    for url in urls:
        assert url.startswith("/") and not url.startswith("//"), url
        asset = client.get(url)  # open to all, like the document itself (keys are on)
        assert asset.status_code == 200, url
        assert len(asset.content) > 1000, url
    for name, marker in PAGES[page].items():
        assert marker in client.get(f"/docs/assets/{name}").text


def test_swagger_ui_reads_openapi_3_1_and_fetches_no_validator_badge(client: Client) -> None:
    html = client.get("/docs").text
    assert '"validatorUrl": null' in html
    bundle = client.get("/docs/assets/swagger-ui-bundle.js").text
    # Swagger UI 4 refuses OpenAPI 3.1 documents ("Unable to render this definition").
    assert client.get("/openapi.json").json()["openapi"].startswith("3.1")
    assert re.search(r'"5\.\d+\.\d+"', bundle), "Swagger UI 5 renders OpenAPI 3.1"


def test_pages_follow_the_root_path_of_a_proxy(tmp_path: Path) -> None:
    app = create_app(Settings(data_dir=tmp_path), run_workers=False)
    client = Client(app, root_path="/slicer")
    for page, assets in PAGES.items():
        urls = urls_of(client.get(page).text)
        assert "/slicer/openapi.json" in urls
        assert {f"/slicer/docs/assets/{name}" for name in assets} <= set(urls)


def test_missing_asset_is_404_and_assets_are_not_in_the_document(client: Client) -> None:
    assert client.get("/docs/assets/no-such-file.js").status_code == 404
    assert client.get("/docs/assets/../main.py").status_code == 404
    paths = client.get("/openapi.json").json()["paths"]
    assert not [path for path in paths if path.startswith(("/docs", "/redoc"))]
