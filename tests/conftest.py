"""Shared fixtures: the one way tests reach the real models in ../shared/data."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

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
