"""``slicer serve`` and ``slicer worker``: bad arguments and bad settings exit 2 in one line."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from service.cli import main


@pytest.mark.parametrize(
    "argv",
    [
        pytest.param(["serve", "--port", "70000"], id="port-too-large"),
        pytest.param(["serve", "--port=-1"], id="port-negative"),
        pytest.param(["serve", "--port", "http"], id="port-not-a-number"),
        pytest.param(["worker", "--concurrency", "0"], id="concurrency-zero"),
        pytest.param(["worker", "--concurrency=-2"], id="concurrency-negative"),
        pytest.param(["worker", "--concurrency", "many"], id="concurrency-not-a-number"),
    ],
)
def test_bad_arguments_exit_2_before_anything_starts(
    argv: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exited:
        main(argv)
    assert exited.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("usage: slicer") and "Traceback" not in err
    assert err.splitlines()[-1].startswith(f"slicer {argv[0]}: error: argument ")


@pytest.mark.parametrize(
    ("command", "variable", "value"),
    [
        pytest.param("serve", "SLICER_WORKERS", "abc", id="serve-workers-not-a-number"),
        pytest.param("serve", "SLICER_MAX_ATTEMPTS", "0", id="serve-no-attempts"),
        pytest.param("worker", "SLICER_QUEUE", "rabbit", id="worker-unknown-queue"),
    ],
)
def test_a_bad_setting_exits_2_with_one_line_naming_it(
    command: str, variable: str, value: str
) -> None:
    done = subprocess.run(
        [sys.executable, "-m", "service.cli", command, *(["--port", "0"] * (command == "serve"))],
        env={**os.environ, variable: value},
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert done.returncode == 2, done.stderr
    assert done.stderr.count("\n") == 1 and "Traceback" not in done.stderr
    assert done.stderr.startswith(f"slicer: error: bad setting: {variable}: ")
