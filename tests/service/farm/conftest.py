"""Fixtures of the farm tests: a PostgreSQL cluster per session, a fresh database per test."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from tests.service.farm.servers import fresh_database, postgres_server


@pytest.fixture(scope="session")
def postgres_url() -> Iterator[str]:
    """The URL of a throw-away PostgreSQL cluster (skip, or fail in CI, without one)."""
    with postgres_server() as url:
        yield url


@pytest.fixture
def postgres_database(postgres_url: str) -> str:
    """The URL of an empty database of its own."""
    return fresh_database(postgres_url)
