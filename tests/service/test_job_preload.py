"""A job process imports no module: the forkserver preloaded all it runs (issue 12 item 1).

Whatever a job imports itself, every job pays again (its process is forked fresh from
the forkserver), and the first job after an install also compiles the module's
bytecode. A job is run as its process runs it (``runner.run_job``), in a process that
imported only the forkserver's preload, and the modules it imported are listed.
"""

from __future__ import annotations

import json
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from service.storage.config import StorageConfig
from service.storage.local import LocalStore
from service.store import JobStatus, JobStore
from service.workers.spec import JobSpec
from service.workers.supervisor import preloaded_modules
from tests.io.writers import ply_bytes
from tests.service.conftest import enqueue, server_settings

REPO = Path(__file__).resolve().parents[2]

# Imports the preload, then runs the pickled job spec as a job process does and prints
# the modules imported meanwhile.
_JOB = """
import importlib, json, pickle, sys
for name in json.loads(sys.argv[1]):
    importlib.import_module(name)
before = set(sys.modules)
from service.workers.runner import run_job
run_job(pickle.loads(bytes.fromhex(sys.argv[2])))
print(json.dumps(sorted(set(sys.modules) - before)))
"""


def _tube(points: int) -> np.ndarray:
    rng = np.random.default_rng(4)
    angles = rng.uniform(0.0, 2.0 * np.pi, points)
    radius = np.where(rng.random(points) < 0.5, 1.0, 0.6)
    return np.column_stack(
        [radius * np.cos(angles), radius * np.sin(angles), rng.uniform(0.0, 1.0, points)]
    )


@pytest.mark.parametrize("suffix", [".ply", ".xyz"])
def test_a_job_process_imports_nothing_beyond_the_preload(tmp_path: Path, suffix: str) -> None:
    points = _tube(3000)
    cloud = tmp_path / f"tube{suffix}"
    if suffix == ".ply":
        cloud.write_bytes(ply_bytes(points, dtype="f4", faces=False))
    else:
        np.savetxt(cloud, points, fmt="%.6f")
    settings = server_settings(tmp_path / "data")
    settings.data_dir.mkdir(parents=True)
    store = JobStore(settings.resolved_database_url)
    try:
        job_id = enqueue(store, LocalStore(settings.data_dir), cloud, layers=6)
        record = store.claim_next("test", 600.0)
        assert record is not None
        spec = JobSpec(
            job_id=record.id,
            attempt=record.attempt,
            database_url=store.url,
            storage=StorageConfig.from_settings(settings),
            input_path=record.input_path,
            input_format=record.input_format,
            parameters=record.parameter_values,
            max_layers=settings.max_layers,
            input_name=record.input_name,
        )
        done = subprocess.run(
            [
                sys.executable,
                "-c",
                _JOB,
                json.dumps(preloaded_modules()),
                pickle.dumps(spec).hex(),
            ],
            cwd=REPO,
            capture_output=True,
            text=True,
            timeout=600,
            check=True,
        )
        finished = store.get(job_id)
    finally:
        store.close()
    assert finished is not None and finished.status == JobStatus.SUCCEEDED, done.stderr
    imported = json.loads(done.stdout.splitlines()[-1])
    assert imported == []
