"""Issue 11's store-level regressions again, on PostgreSQL (where they were seen)."""

from __future__ import annotations

from pathlib import Path

from tests.service.test_hardening import (
    nul_in_the_filename_is_422_and_leaves_no_input,
    queue_limit_holds_under_50_concurrent_posts,
)


def test_queue_limit_holds_under_50_concurrent_posts_on_postgresql(
    tmp_path: Path, postgres_database: str
) -> None:
    queue_limit_holds_under_50_concurrent_posts(tmp_path, database_url=postgres_database)


def test_nul_in_the_filename_is_422_and_leaves_no_input_on_postgresql(
    tmp_path: Path, postgres_database: str
) -> None:
    nul_in_the_filename_is_422_and_leaves_no_input(tmp_path, database_url=postgres_database)
