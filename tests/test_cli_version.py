"""``slicer --version``: the installed package's version, on stdout, exit 0."""

from __future__ import annotations

import subprocess
import sys
from importlib import metadata

import pytest

from service.cli import main, package_version


def test_version_is_the_installed_distributions(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exited:
        main(["--version"])
    assert exited.value.code == 0
    captured = capsys.readouterr()
    assert captured.out == f"slicer {metadata.version('slicer')}\n"
    assert captured.err == ""
    assert package_version() == metadata.version("slicer") != "unknown"


def test_version_through_the_console_entry_point() -> None:
    completed = subprocess.run(
        [sys.executable, "-m", "service.cli", "--version"],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert completed.returncode == 0, completed.stderr
    assert completed.stdout == f"slicer {metadata.version('slicer')}\n"


def test_version_without_installed_metadata_says_unknown(monkeypatch: pytest.MonkeyPatch) -> None:
    def missing(name: str) -> str:
        raise metadata.PackageNotFoundError(name)

    monkeypatch.setattr(metadata, "version", missing)
    assert package_version() == "unknown"


def test_no_command_is_still_a_usage_error(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exited:
        main([])
    assert exited.value.code == 2
    assert "usage: slicer" in capsys.readouterr().err
