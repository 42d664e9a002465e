"""What a farm host installs (issue 11, defect 10); CI also runs ``install_smoke.py``."""

from __future__ import annotations

import tomllib
from pathlib import Path

REPO = Path(__file__).resolve().parents[3]


def test_the_celery_extra_declares_packaging_which_kombus_redis_transport_imports() -> None:
    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    celery = project["optional-dependencies"]["celery"]
    names = {requirement.split(">")[0].split("=")[0].split("[")[0] for requirement in celery}
    assert {"celery", "redis", "packaging"} <= names
    assert (REPO / "tests/service/farm/install_smoke.py").is_file()
    assert "install_smoke.py" in (REPO / ".ci/run").read_text()
