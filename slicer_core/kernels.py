"""The numba kernels as a whole: compile (or load) them all now, and tell a cold cache.

numba compiles a kernel on its first call and keeps the machine code in its disk cache
(``__pycache__`` beside the module, or ``NUMBA_CACHE_DIR``); a later process loads it in
milliseconds. `warm_up` makes every kernel a slice needs ready in this process, so that
no job pays for compiling; `cache_is_cold` says, before a slice, whether it will. Both
take the kind of input (`KINDS`): a mesh slice needs a few kernels (seconds to compile),
a cloud slice the whole cloud pipeline's (a minute).
"""

from __future__ import annotations

import importlib
import subprocess
import sys
import time
from dataclasses import dataclass
from typing import Any, Literal, cast

import numpy as np

# Every module that defines kernels (``@njit``), imported by `kernel_dispatchers`.
KERNEL_MODULES = (
    "slicer_core._grid",
    "slicer_core._ring_kernel",
    "slicer_core._opening_kernel",
    "slicer_core._distance_kernel",
    "slicer_core._knn_kernel",
    "slicer_core._trace_kernel",
    "slicer_core._crust_kernel",
    "slicer_core._chain_kernel",
    "slicer_core.classify",
    "slicer_core.tangents",
    "slicer_core.projection",
    "slicer_core._support_kernel",
    "slicer_core._sheet_kernel",
)

Kind = Literal["mesh", "cloud"]
KINDS: tuple[Kind, ...] = ("mesh", "cloud")
# The kernels each kind of input uses: a mesh is cut exactly (chains of segments into
# rings, ``mesh_sections``, and their areas, ``topology``: these two kernels), a cloud
# goes through every stage of ``pipeline`` (every module's kernels but the chains').
# Checked by the tests: a warm-up of one kind leaves that kind warm, and slices of it
# compile nothing more.
_MESH_KERNELS = ("slicer_core._chain_kernel.chain_segments", "slicer_core._ring_kernel.ring_area")
_MESH_ONLY_MODULES = ("slicer_core._chain_kernel",)


def _of_kind(module: str, qualname: str, kind: Kind | None) -> bool:
    """Whether kernel ``module.qualname`` is used by slices of ``kind`` (None: any)."""
    if kind == "mesh":
        return f"{module}.{qualname}" in _MESH_KERNELS
    return kind is None or module not in _MESH_ONLY_MODULES


# The warm-up cloud: a seeded tube (closed sections) beside half a tube (open curves,
# whose free ends crust joins across gaps), sliced into this many layers.
_WARM_POINTS = 1200
_WARM_LAYERS = 2


# The warm-up mesh: an octahedron (closed sections).
_OCTAHEDRON_VERTICES = np.array(
    [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=np.float64
)
_OCTAHEDRON_FACES = np.array(
    [[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]],
    dtype=np.intp,
)


@dataclass(frozen=True)
class KernelReport:
    """What `warm_up` did.

    Attributes
    ----------
    seconds : float
        Wall time of the warm-up.
    compiled, loaded : int
        Kernel signatures compiled, and loaded from the disk cache, by this process
        (both 0 when they were already in memory).
    cache_dir : str
        Where the compiled kernels are kept.
    by_second_process : int
        Of ``compiled``, those compiled by a second process at the same time.
    """

    seconds: float
    compiled: int
    loaded: int
    cache_dir: str
    by_second_process: int = 0

    def summary(self) -> str:
        """One line for a log or the terminal."""
        took = f"in {self.seconds:.1f} s"
        if self.compiled:
            notes = []
            if self.by_second_process:
                notes.append(f"{self.by_second_process} of them by a second process")
            if self.loaded:
                notes.append(f"loaded {self.loaded} from the cache")
            done = f"compiled {self.compiled} kernels {took}"
            done += f" ({', '.join(notes)})" if notes else ""
        elif self.loaded:
            done = f"loaded {self.loaded} kernels from the cache {took}"
        else:
            done = f"kernels already loaded {took}"
        return f"{done}; cache {self.cache_dir}"


def kernel_dispatchers(kind: Kind | None = None) -> list[Any]:
    """Every kernel that ``kind`` of input uses (None: any), but those inlined into callers."""
    from numba.core.registry import CPUDispatcher

    found = []
    for name in KERNEL_MODULES:
        module = importlib.import_module(name)
        for value in vars(module).values():
            if (
                isinstance(value, CPUDispatcher)
                and value.py_func.__module__ == name
                and value.targetoptions.get("inline", "never") == "never"
                and _of_kind(name, value.py_func.__qualname__, kind)
            ):
                found.append(value)
    return found


def cache_dir() -> str:
    """The folder numba keeps this package's compiled kernels in."""
    return str(kernel_dispatchers()[0].stats.cache_path)


def cache_is_cold(kind: Kind | None = None) -> bool:
    """Whether a kernel ``kind`` of input uses (None: any) is neither in memory nor in the
    disk cache for this source and CPU.

    Reads each kernel's cache index as numba does on a first call: missing, written by
    another numba or Python, for an older version of the source, or for another CPU
    all count as cold.
    """
    for dispatcher in kernel_dispatchers(kind):
        if dispatcher.overloads:  # compiled or loaded in this process already
            continue
        magic = dispatcher.targetctx.codegen().magic_tuple()
        try:
            index = dispatcher._cache._cache_file._load_index()
        except Exception:  # an unreadable index is recompiled: cold
            return True
        if not any(key[1] == magic for key in index):
            return True
    return False


def _counts() -> tuple[int, int]:
    """(compiled, loaded) signatures of every kernel so far in this process."""
    compiled = loaded = 0
    for dispatcher in kernel_dispatchers():
        stats = dispatcher.stats
        compiled += sum(stats.cache_misses.values())
        loaded += sum(stats.cache_hits.values())
    return compiled, loaded


def warm_up(kind: Kind | None = None, *, second_process: bool | None = None) -> KernelReport:
    """Compile or load every kernel a slice of ``kind`` (None: of either kind) uses, by
    slicing a small seeded cloud, or mesh.

    A tube and half a tube beside it (closed sections and open curves) are sliced
    with each projection method and each contour option, and an octahedron as a mesh,
    so that every kernel is called from Python with the argument types a real slice
    passes (numba compiles one machine code per type signature).

    With a cold cache for clouds and two CPUs or more (or ``second_process=True``), a
    second process compiles the late stages' kernels meanwhile (`compile_second_part`),
    into the same disk cache, from which this one then loads them: numba compiles on
    one thread. It is stopped when this one is done (which never waits for it).
    """
    from slicer_core.forked import usable_cpus
    from slicer_core.mesh import Mesh
    from slicer_core.parameters import CONTOURS, METHODS, Contour, Method, SliceParameters
    from slicer_core.pipeline import slice_point_cloud
    from slicer_core.slicing import slice_input

    started = time.perf_counter()
    before = _counts()
    if second_process is None:
        second_process = kind != "mesh" and usable_cpus() >= 2 and cache_is_cold("cloud")
    second = _start_second_part() if second_process else None
    try:
        if kind != "mesh":
            points = _warm_cloud(_WARM_POINTS)
            runs = [SliceParameters(layers=_WARM_LAYERS, method=cast(Method, m)) for m in METHODS]
            # the crust run last: its kernels are the second process's
            runs += [
                SliceParameters(layers=_WARM_LAYERS, contour=cast(Contour, c)) for c in CONTOURS
            ]
            for parameters in runs:
                slice_point_cloud(points, parameters)
            # two walls closer than r, in layers thinner than the spacing: the split
            # of a class along its curves, and its check for points left inside
            slice_point_cloud(_warm_walls(_WARM_POINTS), SliceParameters(layer_thickness=0.01))
        if kind != "cloud":
            octahedron = Mesh(_OCTAHEDRON_VERTICES, _OCTAHEDRON_FACES, format="warm-up")
            slice_input(octahedron, SliceParameters(layers=_WARM_LAYERS))
    finally:
        by_second = _stop_second_part(second)
    after = _counts()
    return KernelReport(
        seconds=time.perf_counter() - started,
        compiled=after[0] - before[0] + by_second,
        loaded=after[1] - before[1],
        cache_dir=cache_dir(),
        by_second_process=by_second,
    )


def load_cloud_kernels() -> None:
    """Load (or compile) the kernels a cloud slice calls, on this thread: two small seeded
    clouds sliced in one thread each (the tube beside half a tube of `warm_up`, and the
    thin-walled tube of `_warm_walls` in ``_LOAD_WALL_LAYERS`` layers, whose classes are
    split along their curves: crust, tangents and the split classes' kernels).

    Far cheaper than `warm_up` (one projection method, one contour option, a few
    layers): what ``pipeline`` runs before forking workers, so that they inherit the
    kernels instead of each loading its own.
    """
    from slicer_core.parameters import SliceParameters
    from slicer_core.pipeline import plan_slice, slice_layers

    runs = (
        (_warm_cloud(_WARM_POINTS), SliceParameters(layers=_WARM_LAYERS)),
        (_warm_walls(_WARM_POINTS), SliceParameters(layers=_LOAD_WALL_LAYERS)),
    )
    for points, parameters in runs:
        plan = plan_slice(points, parameters)
        slice_layers(plan, 0, plan.layers, threads=1)


# load_cloud_kernels slices the thin-walled tube into this many layers.
_LOAD_WALL_LAYERS = 4


def _warm_walls(n: int) -> np.ndarray[Any, np.dtype[np.float64]]:
    """``(n, 3)`` seeded samples of a thin-walled tube (radii 1 and 0.9, height 1).

    Its two faces run closer than the classes' radius r, so its sections go through
    the split of a class along its curves (``sections._curves_apart``: tangents,
    classes that do not join across a curve, the check for points left inside),
    which the tube of `_warm_cloud` does not reach.
    """
    rng = np.random.default_rng(1)
    angles = rng.uniform(0.0, 2.0 * np.pi, n)
    radius = np.where(rng.random(n) < 0.5, 1.0, 0.9)
    return np.column_stack(
        [radius * np.cos(angles), radius * np.sin(angles), rng.uniform(0.0, 1.0, n)]
    )


def compile_second_part() -> None:
    """Compile (or load) the kernels of the late stages, printing the count compiled so far
    after each step (one line each, flushed: a process stopped midway has said it).

    What the second process of `warm_up` runs: the accuracy distances (every slice
    measures them at its end; the costliest kernel to compile), then a slice with
    crust contours (the last run of `warm_up`), whose first stages it loads from the
    cache once the first process has compiled them.
    """
    from slicer_core.accuracy import distances_to_segments
    from slicer_core.parameters import SliceParameters
    from slicer_core.pipeline import slice_point_cloud

    before = _counts()[0]
    points = _warm_cloud(_WARM_POINTS)
    xy = np.ascontiguousarray(points[:, :2])
    distances_to_segments(xy, xy[:-1], xy[1:])
    print(_counts()[0] - before, flush=True)
    slice_point_cloud(points, SliceParameters(layers=_WARM_LAYERS, contour="crust"))
    print(_counts()[0] - before, flush=True)


_SECOND_PART = "from slicer_core.kernels import compile_second_part; compile_second_part()"


def _start_second_part() -> subprocess.Popen[str] | None:
    """`compile_second_part` in a new Python process (same environment: same cache)."""
    try:
        return subprocess.Popen(
            [sys.executable, "-c", _SECOND_PART],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            text=True,
        )
    except OSError:  # no second process: this one compiles everything
        return None


def _stop_second_part(process: subprocess.Popen[str] | None) -> int:
    """End the second process (its work is all done here by now); what it compiled."""
    if process is None:
        return 0
    if process.poll() is None:
        process.kill()  # numba writes each cache file whole (a rename): none is left torn
    output, _ = process.communicate()
    counts = [int(line) for line in output.split() if line.isdigit()]
    return counts[-1] if counts else 0


def _warm_cloud(n: int) -> np.ndarray[Any, np.dtype[np.float64]]:
    """``(n, 3)`` seeded samples: a unit tube of height 1, and half of one at x = 3."""
    rng = np.random.default_rng(0)
    closed, half = n - n // 3, n // 3
    angles = np.concatenate([rng.uniform(0.0, 2.0 * np.pi, closed), rng.uniform(0.0, np.pi, half)])
    x = np.cos(angles) + np.where(np.arange(n) < closed, 0.0, 3.0)
    return np.column_stack([x, np.sin(angles), rng.uniform(0.0, 1.0, n)])
