"""Throw-away redis-server and PostgreSQL instances on free loopback ports, for farm tests.

Each runs from the Debian packages (``redis-server``, ``/usr/lib/postgresql/*/bin``) in
its own temporary folder; nothing needs to be running beforehand. Outside CI a missing
server skips the tests with the reason; with ``CI`` set it fails them instead.
``SLICER_TEST_POSTGRES_URL`` points the tests at an existing server instead.
"""

from __future__ import annotations

import glob
import os
import pwd
import shutil
import socket
import subprocess
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


def unavailable(reason: str) -> None:
    """Skip (or, in CI, fail) the requesting test because a server is missing.

    pytest is imported here only: the install smoke test (``install_smoke.py``) uses
    these servers from a venv without the test extras, where this raises instead.
    """
    try:
        import pytest
    except ModuleNotFoundError:
        raise RuntimeError(reason) from None
    if os.environ.get("CI"):
        pytest.fail(f"{reason} (CI is set, so this is an error, not a skip)", pytrace=False)
    pytest.skip(reason)


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def _wait_port(port: int, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        with socket.socket() as sock:
            if sock.connect_ex(("127.0.0.1", port)) == 0:
                return True
        time.sleep(0.05)
    return False


class Redis:
    """A redis-server process without persistence (a restart loses every message)."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.port = free_port()
        self.process: subprocess.Popen[bytes] | None = None

    @property
    def url(self) -> str:
        return f"redis://127.0.0.1:{self.port}/0"

    def start(self) -> None:
        binary = shutil.which("redis-server")
        if binary is None:
            unavailable("redis-server not installed (apt-get install redis-server)")
        command = [str(binary), "--port", str(self.port), "--bind", "127.0.0.1"]
        command += ["--dir", str(self.folder), "--save", "", "--appendonly", "no"]
        self.process = subprocess.Popen(command, stdout=subprocess.DEVNULL)
        if not _wait_port(self.port, 10):
            self.stop()
            unavailable("redis-server did not start within 10 s")

    def stop(self) -> None:
        if self.process is not None:
            self.process.terminate()
            try:
                self.process.wait(10)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(10)
            self.process = None

    def restart(self) -> None:
        self.stop()
        self.start()


@contextmanager
def redis_server(folder: Path) -> Iterator[Redis]:
    server = Redis(folder)
    server.start()
    try:
        yield server
    finally:
        server.stop()


def _postgres_bin() -> Path | None:
    found = sorted(glob.glob("/usr/lib/postgresql/*/bin/pg_ctl"))
    return Path(found[-1]).parent if found else None


@contextmanager
def postgres_server() -> Iterator[str]:
    """Yield the URL of a fresh PostgreSQL cluster (trust auth, loopback only).

    As root the cluster runs as the ``postgres`` user (PostgreSQL refuses root).
    """
    external = os.environ.get("SLICER_TEST_POSTGRES_URL")
    if external:
        yield external
        return
    bindir = _postgres_bin()
    if bindir is None:
        unavailable("PostgreSQL not installed (apt-get install postgresql)")
        return
    folder = Path(tempfile.mkdtemp(prefix="slicer-pg-"))
    prefix: list[str] = []
    if os.geteuid() == 0:
        try:
            user = pwd.getpwnam("postgres")
        except KeyError:
            unavailable("running as root and there is no postgres user to run PostgreSQL")
            return
        os.chown(folder, user.pw_uid, user.pw_gid)
        prefix = ["runuser", "-u", "postgres", "--"]
    data, port = folder / "data", free_port()
    run = {"check": True, "stdout": subprocess.DEVNULL, "stderr": subprocess.PIPE, "timeout": 60}
    try:
        try:
            initdb = [str(bindir / "initdb"), "-D", str(data), "-U", "postgres"]
            initdb += ["--auth=trust", "--no-sync", "-E", "UTF8"]
            subprocess.run([*prefix, *initdb], **run)  # type: ignore[call-overload]
            options = f"-p {port} -k {folder} -c listen_addresses=127.0.0.1 -c fsync=off"
            start = [str(bindir / "pg_ctl"), "-D", str(data), "-o", options]
            start += ["-l", str(folder / "log"), "-w", "-t", "30", "start"]
            subprocess.run([*prefix, *start], **run)  # type: ignore[call-overload]
        except (subprocess.CalledProcessError, subprocess.TimeoutExpired) as error:
            stderr = getattr(error, "stderr", b"") or b""
            unavailable(f"PostgreSQL did not start: {stderr.decode(errors='replace')[-300:]}")
        yield f"postgresql+psycopg://postgres@127.0.0.1:{port}/postgres"
    finally:
        if (data / "postmaster.pid").exists():
            subprocess.run(
                [*prefix, str(bindir / "pg_ctl"), "-D", str(data), "-m", "immediate", "stop"],
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
                timeout=60,
                check=False,
            )
        shutil.rmtree(folder, ignore_errors=True)


def fresh_database(server_url: str) -> str:
    """Create an empty database on the server; its URL."""
    from sqlalchemy import create_engine, text
    from sqlalchemy.engine import make_url

    name = f"t_{os.urandom(6).hex()}"
    engine = create_engine(server_url, isolation_level="AUTOCOMMIT")
    try:
        with engine.connect() as conn:
            conn.execute(text(f'CREATE DATABASE "{name}"'))
    finally:
        engine.dispose()
    return make_url(server_url).set(database=name).render_as_string(hide_password=False)
