"""A missing redis-server or PostgreSQL skips the farm tests, except in CI where it fails them."""

from __future__ import annotations

import pytest

from tests.service.farm.servers import unavailable


def test_without_ci_a_missing_server_skips(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("CI", raising=False)
    with pytest.raises(pytest.skip.Exception, match="redis-server not installed"):
        unavailable("redis-server not installed")


def test_in_ci_a_missing_server_fails(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("CI", "1")
    with pytest.raises(pytest.fail.Exception, match="CI is set"):
        unavailable("redis-server not installed")
