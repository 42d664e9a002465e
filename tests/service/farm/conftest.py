"""Fixtures of the farm tests: a PostgreSQL cluster per session, a fresh database, a
redis-server and a Farm (its settings) per test."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.service.farm.processes import Farm
from tests.service.farm.servers import Redis, fresh_database, postgres_server, redis_server


@pytest.fixture(scope="session")
def postgres_url() -> Iterator[str]:
    """The URL of a throw-away PostgreSQL cluster (skip, or fail in CI, without one)."""
    with postgres_server() as url:
        yield url


@pytest.fixture
def postgres_database(postgres_url: str) -> str:
    """The URL of an empty database of its own."""
    return fresh_database(postgres_url)


@pytest.fixture
def redis(tmp_path: Path) -> Iterator[Redis]:
    """A redis-server of its own (no persistence), stopped after the test."""
    with redis_server(tmp_path) as server:
        yield server


@pytest.fixture
def farm(tmp_path: Path, redis: Redis, postgres_database: str) -> Farm:
    """A farm on that Redis and database whose jobs of more than 5 layers are split."""
    return Farm(tmp_path / "data", postgres_database, redis.url, split_layers=5)
