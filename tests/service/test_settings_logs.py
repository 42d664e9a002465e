"""Settings from the environment, JSON log lines, and /readyz without a supervisor."""

from __future__ import annotations

import asyncio
import json
import logging
from pathlib import Path

import httpx
import pytest

from service.api.context import request_id
from service.logs import JsonFormatter
from service.main import create_app
from service.settings import Settings


def test_settings_read_the_slicer_prefix(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("SLICER_DATA_DIR", str(tmp_path))
    monkeypatch.setenv("SLICER_API_KEYS", "one, two")
    monkeypatch.setenv("SLICER_CORS_ORIGINS", "https://a.example,https://b.example")
    monkeypatch.setenv("SLICER_MAX_UPLOAD_BYTES", "1000")
    monkeypatch.setenv("SLICER_WORKERS", "3")
    settings = Settings()
    assert settings.data_dir == tmp_path
    assert settings.api_keys == frozenset({"one", "two"})
    assert settings.cors_origins == ("https://a.example", "https://b.example")
    assert settings.max_upload_bytes == 1000 and settings.workers == 3
    assert settings.resolved_database_url == f"sqlite:///{tmp_path.resolve()}/jobs.sqlite3"


def test_settings_defaults(monkeypatch: pytest.MonkeyPatch) -> None:
    for name in ("DATA_DIR", "API_KEYS", "CORS_ORIGINS", "MAX_UPLOAD_BYTES", "WORKERS"):
        monkeypatch.delenv(f"SLICER_{name}", raising=False)
    settings = Settings()
    assert settings.max_upload_bytes == 1024**3
    assert settings.max_points == 50_000_000 and settings.max_layers == 10_000
    assert settings.max_attempts == 3 and settings.api_keys == frozenset()
    assert settings.test_hooks is False
    assert settings.workers >= 1


def test_settings_are_validated() -> None:
    with pytest.raises(ValueError, match="max_attempts"):
        Settings(max_attempts=0)


def test_json_log_lines_carry_the_request_id() -> None:
    record = logging.makeLogRecord(
        {"name": "slicer.access", "levelname": "INFO", "msg": "request", "status": 200}
    )
    token = request_id.set("req-1")
    try:
        line = json.loads(JsonFormatter().format(record))
    finally:
        request_id.reset(token)
    assert line["message"] == "request" and line["level"] == "info"
    assert line["request_id"] == "req-1" and line["status"] == 200
    assert line["time"].endswith("Z")


def test_readyz_is_503_without_a_supervisor(tmp_path: Path) -> None:
    app = create_app(Settings(data_dir=tmp_path), run_workers=False)

    async def ask() -> httpx.Response:
        async with app.router.lifespan_context(app):
            transport = httpx.ASGITransport(app=app)
            async with httpx.AsyncClient(transport=transport, base_url="http://test") as client:
                return await client.get("/readyz")

    response = asyncio.run(ask())
    assert response.status_code == 503
    assert response.headers["content-type"] == "application/problem+json"
    assert "supervisor" in response.json()["detail"]
