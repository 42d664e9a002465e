"""The kernels as a whole: the warm-up reaches every kernel a slice calls, with its types."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from slicer_core import kernels
from slicer_core.io import load_point_cloud
from slicer_core.parameters import CONTOURS, METHODS, SliceParameters
from slicer_core.pipeline import slice_point_cloud
from tests.shapes import holed_box, thin_pipe, torus, two_bodies, varying_density_tube


@pytest.fixture(scope="module")
def warm() -> kernels.KernelReport:
    return kernels.warm_up()


def _signatures() -> dict[str, int]:
    return {
        f"{d.py_func.__module__}.{d.py_func.__qualname__}": len(d.overloads)
        for d in kernels.kernel_dispatchers()
    }


@contextmanager
def nothing_new() -> Iterator[None]:
    """Fail unless the block compiles no kernel, nor loads one from the disk cache.

    A kernel loaded here (no compile event), yet not in memory after the warm-up, is
    one that a job would compile from a cold cache.
    """
    from numba.core import event

    class Listener(event.Listener):  # type: ignore[misc]
        def __init__(self) -> None:
            self.names: list[str] = []

        def on_start(self, e: Any) -> None:
            function = e.data["dispatcher"].py_func
            self.names.append(f"{function.__module__}.{function.__qualname__}")

        def on_end(self, e: Any) -> None:
            pass

    listener = Listener()
    before = _signatures()
    event.register("numba:compile", listener)
    try:
        yield
    finally:
        event.unregister("numba:compile", listener)
    loaded = [name for name, count in _signatures().items() if count > before[name]]
    assert listener.names == [], f"compiled after the warm-up: {sorted(set(listener.names))}"
    assert loaded == [], f"loaded after the warm-up: {loaded}"


REAL_FILES = ("bunny.ply", "cat.off", "lidar-simple.las", "pcl-milk.pcd", "gymball.xyz")
RUNS = [
    *[SliceParameters(layers=12, method=method) for method in METHODS],
    *[SliceParameters(layers=12, contour=contour) for contour in CONTOURS],
    SliceParameters(layer_thickness=0.01),  # thin layers: t below the spacing
]
SHAPES = [
    torus(4000, seed=3),
    two_bodies(4000, seed=4),
    holed_box(6000, seed=5),
    varying_density_tube(5000, seed=6),
    thin_pipe(5000, seed=7),
]


@pytest.mark.parametrize("shape", SHAPES, ids=lambda shape: shape.name)
def test_after_the_warm_up_no_slice_compiles(warm: kernels.KernelReport, shape: Any) -> None:
    with nothing_new():
        for parameters in RUNS:
            slice_point_cloud(shape.points, parameters)


def test_after_the_warm_up_real_files_compile_nothing(
    warm: kernels.KernelReport, shared_data: Path
) -> None:
    clouds = [load_point_cloud(shared_data / name).points for name in REAL_FILES]
    with nothing_new():
        for points in clouds:
            slice_point_cloud(points, SliceParameters())
            slice_point_cloud(points, SliceParameters(contour="crust"))


def test_every_kernel_is_in_the_cache(warm: kernels.KernelReport) -> None:
    """After a warm-up every kernel has machine code on disk for this source and CPU.

    (A kernel loaded from the cache brings its callees' code along: only those called
    from Python are in memory.)
    """
    dispatchers = kernels.kernel_dispatchers()
    assert len(dispatchers) > 40
    assert not kernels.cache_is_cold()
    assert Path(warm.cache_dir).is_dir()
    # numba names a kernel's index MODULE.QUALNAME-LINE.pyXY.nbi
    indexes = {path.name.rsplit("-", 1)[0] for path in Path(warm.cache_dir).glob("*.nbi")}
    names = {
        f"{d.py_func.__module__.rsplit('.', 1)[-1]}.{d.py_func.__qualname__}" for d in dispatchers
    }
    assert names <= indexes, f"no cache index: {sorted(names - indexes)}"


# In a process of its own (the cache warm): after load_cloud_kernels, default slices of
# real clouds load no kernel more (what the forked workers would each load otherwise).
_LOADED_FIRST = """
import sys
from slicer_core import kernels
from slicer_core.io import load_point_cloud
from slicer_core.parameters import SliceParameters
from slicer_core.pipeline import slice_point_cloud

def counts():
    return {f"{d.py_func.__module__}.{d.py_func.__qualname__}": len(d.overloads)
            for d in kernels.kernel_dispatchers()}

kernels.load_cloud_kernels()
before = counts()
for path in sys.argv[1:]:
    slice_point_cloud(load_point_cloud(path).points, SliceParameters(layers=40))
after = counts()
print(sum(1 for n in before.values() if n), sorted(k for k in after if after[k] > before[k]))
"""


def test_loading_the_cloud_kernels_reaches_what_slices_call(
    warm: kernels.KernelReport, shared_data: Path
) -> None:
    files = [str(shared_data / name) for name in REAL_FILES]
    done = subprocess.run(
        [sys.executable, "-c", _LOADED_FIRST, *files],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    loaded, later = done.stdout.split(" ", 1)
    assert later.strip() == "[]", f"loaded by the slices after load_cloud_kernels: {later}"
    assert int(loaded) > 20


def test_report_summary_says_what_was_done() -> None:
    compiled = kernels.KernelReport(seconds=12.34, compiled=80, loaded=0, cache_dir="/c")
    loaded = kernels.KernelReport(seconds=0.5, compiled=0, loaded=80, cache_dir="/c")
    in_memory = kernels.KernelReport(seconds=0.01, compiled=0, loaded=0, cache_dir="/c")
    assert compiled.summary() == "compiled 80 kernels in 12.3 s; cache /c"
    assert loaded.summary() == "loaded 80 kernels from the cache in 0.5 s; cache /c"
    assert in_memory.summary().startswith("kernels already loaded in 0.0 s")
    both = kernels.KernelReport(
        seconds=9.87, compiled=80, loaded=20, cache_dir="/c", by_second_process=30
    )
    assert both.summary() == (
        "compiled 80 kernels in 9.9 s (30 of them by a second process, loaded 20 from the "
        "cache); cache /c"
    )


def test_warm_up_is_deterministic_input() -> None:
    """The warm-up cloud is seeded: the same points every time."""
    assert np.array_equal(kernels._warm_cloud(60), kernels._warm_cloud(60))


MESH_FILES = ("bunny.ply", "cat.off", "fertility.off", "featuretype.stl", "teapot.obj")
# Run in a process of its own with an empty numba cache: a mesh warm-up compiles the mesh
# kernels only, after which mesh slices compile nothing more and the cloud kind is cold.
_MESH_ONLY = """
import sys
from numba.core import event
from slicer_core import kernels
from slicer_core.io import load_input
from slicer_core.parameters import SliceParameters
from slicer_core.slicing import slice_input

report = kernels.warm_up("mesh")
assert not kernels.cache_is_cold("mesh"), "the mesh warm-up left a mesh kernel cold"
compiled = []
class Names(event.Listener):
    def on_start(self, e):
        compiled.append(e.data["dispatcher"].py_func.__qualname__)
    def on_end(self, e):
        pass
names = Names()
event.register("numba:compile", names)
for path in sys.argv[1:]:
    mesh = load_input(path)
    assert type(mesh).__name__ == "Mesh", path
    slice_input(mesh, SliceParameters())
event.unregister("numba:compile", names)
print(report.compiled, kernels.cache_is_cold("cloud"), sorted(set(compiled)))
"""


@pytest.mark.timeout(1200)
def test_a_mesh_warm_up_compiles_the_mesh_kernels_only(tmp_path: Path, shared_data: Path) -> None:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba")}
    files = [str(shared_data / name) for name in MESH_FILES]
    done = subprocess.run(
        [sys.executable, "-c", _MESH_ONLY, *files],
        env=env,
        capture_output=True,
        text=True,
        timeout=1200,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    compiled, cloud_cold, after = done.stdout.split(" ", 2)
    assert after.strip() == "[]", f"mesh slices compiled after the mesh warm-up: {after}"
    assert cloud_cold == "True", "the cloud pipeline's kernels are not compiled for a mesh"
    mesh_kernels = {
        f"{d.py_func.__module__.rsplit('.', 1)[-1]}.{d.py_func.__qualname__}"
        for d in kernels.kernel_dispatchers("mesh")
    }
    indexed = {p.name.rsplit("-", 1)[0] for p in (tmp_path / "numba").rglob("*.nbi")}
    assert indexed == mesh_kernels, "the cache holds the mesh kernels, and only those"
    assert int(compiled) >= 1, "the warm-up compiled (the cache was empty)"
