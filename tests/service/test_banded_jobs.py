"""Big uploads are sliced band by band in the job processes too (issue 12 item 2): the
in-memory result, without the whole cloud in memory."""

from __future__ import annotations

import json
import tracemalloc
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from service.settings import Settings
from service.storage.local import LocalStore
from service.store import JobStatus, JobStore
from service.workers import runner
from service.workers.spec import JobSpec
from service.workers.supervisor import Supervisor
from slicer_core.parameters import SliceParameters
from tests.io.writers import ply_bytes
from tests.service.conftest import enqueue, server_settings
from tests.shapes import thin_density, torus


def _cloud(path: Path, points: int, seed: int) -> Path:
    """A torus with a sparse half (patchy density) as a float64 binary PLY."""
    rng = np.random.default_rng(seed)
    cloud = thin_density(rng, torus(points * 3, seed=seed).points, 6.0, points)
    path.write_bytes(ply_bytes(cloud, dtype="f8", faces=False))
    return path


def _result_of(settings: Settings, cloud: Path, layers: int) -> dict[str, Any]:
    """The result document of one job of ``cloud`` run by a supervisor in burst mode."""
    settings.data_dir.mkdir(parents=True)
    layout = LocalStore(settings.data_dir)
    store = JobStore(settings.resolved_database_url)
    try:
        job_id = enqueue(store, layout, cloud, layers=layers)
        Supervisor(settings, store).run_burst(timeout=600)
        record = store.get(job_id)
        assert record is not None and record.status == JobStatus.SUCCEEDED, record
        assert record.result_path is not None
        document = json.loads((layout.path(record.result_path) / "result.json").read_bytes())
    finally:
        store.close()
    assert document["metrics"].pop("seconds").keys() == {"read", "slice"}
    return dict(document)


def test_a_big_upload_gives_the_in_memory_result(tmp_path: Path) -> None:
    cloud = _cloud(tmp_path / "torus.ply", 30_000, seed=3)
    size = cloud.stat().st_size
    whole = server_settings(tmp_path / "whole", workers=1, banded_bytes=size + 1)
    banded = server_settings(tmp_path / "banded", workers=1, banded_bytes=size)
    expected = _result_of(whole, cloud, layers=12)
    assert _result_of(banded, cloud, layers=12) == expected
    assert sum(len(layer["contours"]) for layer in expected["layers"]) >= 12


def _spec(path: Path, banded_bytes: int) -> JobSpec:
    return JobSpec(
        job_id="j",
        attempt=1,
        database_url="",
        storage=None,  # type: ignore[arg-type]  # not used by slice_path
        input_path=str(path),
        input_format="ply",
        parameters={},
        max_layers=10_000,
        input_name=path.name,
        banded_bytes=banded_bytes,
    )


def _slice(path: Path, banded_bytes: int, monkeypatch: pytest.MonkeyPatch) -> None:
    """Slice ``path`` as the runner does, band by band when ``banded_bytes`` says so."""
    if banded_bytes <= path.stat().st_size:
        monkeypatch.setattr(runner, "load_input", _never)  # the whole cloud is never read
    try:
        result, source, _ = runner.slice_path(
            path,
            _spec(path, banded_bytes),
            SliceParameters(layers=20),
            lambda done, total: None,
            bucket_rows=20_000,
            sample=20_000,
            window=20_000,
        )
    finally:
        monkeypatch.undo()
    assert source["points"] > 0 and len(result.layers) == 20


def _peak(path: Path, banded_bytes: int, monkeypatch: pytest.MonkeyPatch) -> int:
    """Peak bytes allocated (numpy arrays included) while `_slice` runs."""
    tracemalloc.start()
    try:
        _slice(path, banded_bytes, monkeypatch)
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def _never(*args: Any, **kwargs: Any) -> Any:
    raise AssertionError("a big cloud was read whole")


def test_a_big_upload_is_never_held_whole(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The cloud is never read whole, and the arrays held at once are far fewer than in
    memory (below the reader's chunk of 1M rows the chunk is the whole file: the read
    and the sort then hold most of the banded run's peak; the windows of 20000 rows the
    rest)."""
    cloud = _cloud(tmp_path / "big.ply", 300_000, seed=4)
    _slice(_cloud(tmp_path / "small.ply", 5_000, seed=5), 1, monkeypatch)  # compiled, not traced
    in_memory = _peak(cloud, cloud.stat().st_size + 1, monkeypatch)
    banded = _peak(cloud, 1, monkeypatch)
    assert banded < in_memory / 2  # 25 MB against 66 MB when written
