"""Start ``slicer serve`` as a subprocess of its own session and wait until it is ready."""

from __future__ import annotations

import subprocess
import sys
import time
from collections.abc import Mapping
from pathlib import Path

import httpx

REPO = Path(__file__).resolve().parents[2]


def popen_serve(env: Mapping[str, str], port: int) -> subprocess.Popen[bytes]:
    """``slicer serve --port PORT`` with ``env``, leading its own session (``os.killpg``).

    Not yet ready: call :func:`wait_ready` inside the ``try`` whose ``finally`` stops it.
    """
    return subprocess.Popen(
        [sys.executable, "-m", "service.cli", "serve", "--port", str(port)],
        cwd=REPO,
        env=dict(env),
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )


def wait_ready(
    process: subprocess.Popen[bytes], port: int, *, timeout_s: float = 60.0, poll_s: float = 0.1
) -> None:
    """Wait until the server on ``port`` answers ``/readyz`` with 200."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            if httpx.get(f"http://127.0.0.1:{port}/readyz", timeout=1).status_code == 200:
                return
        except httpx.TransportError:
            pass
        if process.poll() is not None or time.monotonic() > deadline:
            raise RuntimeError("slicer serve did not become ready")
        time.sleep(poll_s)
