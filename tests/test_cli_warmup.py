"""``slicer warmup`` and the first slice's notice, each with an empty numba cache of its own.

Each test compiles every kernel once (a minute or more on a busy machine): the
deadlines are generous, nothing here is timed.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from slicer_core.kernels import kernel_dispatchers

REPO = Path(__file__).resolve().parents[1]
DEADLINE_S = 1200  # a cold compile on a saturated 2-core machine
# the suite-wide 600 s timeout is too short for a cold compile on a saturated machine
pytestmark = [pytest.mark.slow, pytest.mark.timeout(2 * DEADLINE_S)]

NOTICE = "slicer: compiling the slicing kernels on first use"


def slicer(cache: Path, *argv: str) -> subprocess.CompletedProcess[str]:
    """``slicer ARGV`` in a new process whose numba cache is ``cache``."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    return subprocess.run(
        [sys.executable, "-m", "service.cli", *argv],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=DEADLINE_S,
    )


def indexed_kernels(cache: Path) -> set[str]:
    """``MODULE.QUALNAME`` of every kernel with a cache index under ``cache``."""
    return {path.name.rsplit("-", 1)[0] for path in cache.rglob("*.nbi")}


def test_warmup_fills_an_empty_cache_then_only_loads(tmp_path: Path) -> None:
    cache = tmp_path / "numba"
    first = slicer(cache, "warmup")
    assert first.returncode == 0, first.stderr
    assert first.stdout.startswith("slicer: compiled "), first.stdout
    assert " kernels in " in first.stdout and str(cache) in first.stdout
    if len(os.sched_getaffinity(0)) >= 2:
        assert " of them by a second process" in first.stdout, "two CPUs: two processes compile"
    assert "compiling the slicing kernels" in first.stderr
    names = {
        f"{d.py_func.__module__.rsplit('.', 1)[-1]}.{d.py_func.__qualname__}"
        for d in kernel_dispatchers()
    }
    assert names <= indexed_kernels(cache), "every kernel has its machine code in the cache"

    second = slicer(cache, "warmup")
    assert second.returncode == 0, second.stderr
    assert second.stdout.startswith("slicer: loaded "), second.stdout
    assert "compiled" not in second.stdout and second.stderr == ""


def test_first_slice_says_it_compiles_and_the_second_says_nothing(tmp_path: Path) -> None:
    rng = np.random.default_rng(5)
    angle = rng.uniform(0, 2 * np.pi, 2000)
    cloud = tmp_path / "cylinder.npy"
    np.save(cloud, np.column_stack([np.cos(angle), np.sin(angle), rng.uniform(0, 1, 2000)]))
    cache = tmp_path / "numba"
    argv = ("slice", str(cloud), "-o", str(tmp_path / "r.json"), "--layers", "5")

    first = slicer(cache, *argv)
    assert first.returncode == 0, first.stderr
    lines = first.stderr.splitlines()
    assert lines[0].startswith(NOTICE), "said first, before the progress"
    assert lines[1].startswith("slicer: compiled the kernels in "), first.stderr
    assert str(cache) in lines[1]
    assert sum("compil" in line for line in lines) == 2, first.stderr

    second = slicer(cache, *argv)
    assert second.returncode == 0, second.stderr
    assert "compil" not in second.stderr, second.stderr
    assert second.stderr.splitlines()[-1].startswith("slicer: 5 layers")


OCTAHEDRON_OBJ = """v 1 0 0\nv -1 0 0\nv 0 1 0\nv 0 -1 0\nv 0 0 1\nv 0 0 -1
f 1 3 5\nf 3 2 5\nf 2 4 5\nf 4 1 5\nf 3 1 6\nf 2 3 6\nf 4 2 6\nf 1 4 6
"""


def test_a_first_mesh_slice_compiles_the_mesh_kernels_only(tmp_path: Path) -> None:
    mesh = tmp_path / "octahedron.obj"
    mesh.write_text(OCTAHEDRON_OBJ)
    cache = tmp_path / "numba"
    argv = ("slice", str(mesh), "-o", str(tmp_path / "r.json"), "--layers", "4")

    first = slicer(cache, *argv)
    assert first.returncode == 0, first.stderr
    lines = first.stderr.splitlines()
    assert lines[0].startswith(NOTICE) and lines[1].startswith("slicer: compiled the kernels in ")
    assert {name.split(".")[0] for name in indexed_kernels(cache)} == {
        "_chain_kernel",
        "_ring_kernel",
    }, "no cloud pipeline kernel is compiled for a mesh"

    second = slicer(cache, *argv)
    assert second.returncode == 0, second.stderr
    assert "slicer: compil" not in second.stderr, second.stderr
    assert second.stderr.splitlines()[-1].startswith("slicer: 4 layers")
