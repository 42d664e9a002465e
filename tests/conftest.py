"""Shared fixtures: the real models in ../shared/data; every result checked against its schema."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from tests.result_schema import SCHEMA_PATH, ResultChecker, tagged

_REPO = Path(__file__).resolve().parent.parent


def _data_dir() -> Path | None:
    env = os.environ.get("SLICER_TEST_DATA")
    candidates = [Path(env)] if env else []
    candidates.append(_REPO.parent / "shared" / "data")
    for candidate in candidates:
        if (candidate / "MANIFEST.md").is_file():
            return candidate
    return None


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The folder of real models (``../shared/data`` or ``$SLICER_TEST_DATA``).

    Tests that use it are skipped, with the reason, when it is absent. The files
    are read in place and never copied into the repository (some carry
    research-only terms).
    """
    found = _data_dir()
    if found is None:
        pytest.skip("real models not found: put them in ../shared/data or set SLICER_TEST_DATA")
    return found


# --- every result document the tests produce matches openapi/slicer-result.schema.json ---

_RESULTS = ResultChecker()


@pytest.fixture(autouse=True, scope="session")
def _check_fetched_results() -> Iterator[None]:
    """Check each result document an httpx client receives (TestClient, live servers)."""

    def checked(response: httpx.Response) -> httpx.Response:
        if response.headers.get("content-type", "").startswith("application/json"):
            body = response.content
            if tagged(body[:4096]):
                _RESULTS.check_bytes(body, f"{response.request.method} {response.request.url}")
        return response

    send, send_async = httpx.Client.send, httpx.AsyncClient.send

    def sync(self: httpx.Client, request: httpx.Request, **kwargs: Any) -> httpx.Response:
        response = send(self, request, **kwargs)
        return response if kwargs.get("stream") else checked(response)

    async def async_(
        self: httpx.AsyncClient, request: httpx.Request, **kwargs: Any
    ) -> httpx.Response:
        response = await send_async(self, request, **kwargs)
        return response if kwargs.get("stream") else checked(response)

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(httpx.Client, "send", sync)
        patch.setattr(httpx.AsyncClient, "send", async_)
        yield


@pytest.fixture(autouse=True, scope="module")
def _check_written_results(tmp_path_factory: pytest.TempPathFactory) -> Iterator[None]:
    """After each module: check the result files written anywhere under pytest's temp folder
    (module and session fixtures' folders too: servers' data folders, CLI outputs)."""
    yield
    _RESULTS.check_tree(tmp_path_factory.getbasetemp())


@pytest.fixture(autouse=True)
def _check_written_results_of_test(request: pytest.FixtureRequest) -> Iterator[None]:
    """After each test that has a ``tmp_path``: check the result files written there."""
    yield
    folder = request.node.funcargs.get("tmp_path") if hasattr(request.node, "funcargs") else None
    if folder is not None:
        _RESULTS.check_tree(folder)


def pytest_sessionfinish(session: pytest.Session) -> None:
    """In a pytest-xdist worker: hand what it checked to the controller, which reports it."""
    output = getattr(session.config, "workeroutput", None)
    if output is not None:
        output["result_digests"] = dict(_RESULTS.digests)
        output["result_seconds"] = _RESULTS.seconds


@pytest.hookimpl(optionalhook=True)
def pytest_testnodedown(node: Any, error: object) -> None:
    """pytest-xdist: a worker finished; count its checked documents in the controller's."""
    output = getattr(node, "workeroutput", {})
    _RESULTS.merge(output.get("result_digests", {}), output.get("result_seconds", 0.0))


def pytest_terminal_summary(terminalreporter: pytest.TerminalReporter) -> None:
    """How many result documents were checked, so a silent check shows as 0."""
    terminalreporter.write_line(
        f"result schema: {_RESULTS.documents} distinct result documents "
        f"({_RESULTS.bytes / 1e6:.1f} MB) match {SCHEMA_PATH.name} "
        f"({_RESULTS.seconds:.1f} s)"
    )
