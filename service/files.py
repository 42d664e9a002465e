"""Where a job's files live under ``data_dir``, and atomic writes (fsync, then rename)."""

from __future__ import annotations

import os
import re
import shutil
import time
import uuid
from pathlib import Path

_SUFFIX = re.compile(r"^\.[a-z0-9]{1,8}$")


def fsync_dir(path: Path) -> None:
    """Make a rename or unlink in ``path`` durable."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` so that readers see the old file or all of the new one."""
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_name(f".{path.name}.{uuid.uuid4().hex}.tmp")
    try:
        with open(temporary, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(temporary, path)
    finally:
        temporary.unlink(missing_ok=True)
    fsync_dir(path.parent)


def safe_suffix(filename: str | None) -> str:
    """The lower-case extension of an uploaded name if it is harmless, else ``""``."""
    suffix = Path(filename or "").suffix.lower()
    return suffix if _SUFFIX.match(suffix) else ""


class Layout:
    """The folders of one data directory; stored paths are relative to it."""

    def __init__(self, data_dir: Path) -> None:
        self.root = data_dir.resolve()
        self.tmp = self.root / "tmp"
        self.inputs = self.root / "inputs"
        self.results = self.root / "results"

    def create(self) -> None:
        """Make the folders (idempotent)."""
        for folder in (self.tmp, self.inputs, self.results):
            folder.mkdir(parents=True, exist_ok=True)

    def absolute(self, relative: str) -> Path:
        """A stored relative path as an absolute one inside the data directory."""
        return self.root / relative

    def relative(self, path: Path) -> str:
        """The path to store for a file inside the data directory."""
        return path.resolve().relative_to(self.root).as_posix()

    def input_path(self, job_id: str, suffix: str) -> Path:
        """Where the job's upload is kept."""
        return self.inputs / job_id / f"cloud{suffix}"

    def attempt_dir(self, job_id: str, attempt: int) -> Path:
        """The result folder of one attempt (an orphaned attempt writes only here)."""
        return self.results / job_id / f"attempt-{attempt}"

    def sweep_tmp(self, older_than_s: float) -> int:
        """Remove temp uploads not touched for ``older_than_s`` (left by a crash); how many."""
        removed, cutoff = 0, time.time() - older_than_s
        for path in self.tmp.glob("upload-*"):
            try:
                if path.stat().st_mtime < cutoff:
                    path.unlink()
                    removed += 1
            except FileNotFoundError:
                pass
        return removed

    def remove_job(self, job_id: str) -> None:
        """Delete a job's input and results."""
        for folder in (self.inputs / job_id, self.results / job_id):
            shutil.rmtree(folder, ignore_errors=True)
