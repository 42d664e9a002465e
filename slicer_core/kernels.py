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
import time
from dataclasses import dataclass
from typing import Any, Literal, cast

import numpy as np

# Every module that defines kernels (``@njit``), imported by `kernel_dispatchers`.
KERNEL_MODULES = (
    "slicer_core._grid",
    "slicer_core._ring_kernel",
    "slicer_core._distance_kernel",
    "slicer_core._knn_kernel",
    "slicer_core._trace_kernel",
    "slicer_core._crust_kernel",
    "slicer_core._chain_kernel",
    "slicer_core.classify",
    "slicer_core.projection",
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
    """

    seconds: float
    compiled: int
    loaded: int
    cache_dir: str

    def summary(self) -> str:
        """One line for a log or the terminal."""
        if self.compiled:
            done = f"compiled {self.compiled} kernels"
            if self.loaded:
                done += f" (and loaded {self.loaded} from the cache)"
        elif self.loaded:
            done = f"loaded {self.loaded} kernels from the cache"
        else:
            done = "kernels already loaded"
        return f"{done} in {self.seconds:.1f} s; cache {self.cache_dir}"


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


def warm_up(kind: Kind | None = None) -> KernelReport:
    """Compile or load every kernel a slice of ``kind`` (None: of either kind) uses, by
    slicing a small seeded cloud, or mesh.

    A tube and half a tube beside it (closed sections and open curves) are sliced
    with each projection method and each contour option, and an octahedron as a mesh,
    so that every kernel is called from Python with the argument types a real slice
    passes (numba compiles one machine code per type signature).
    """
    from slicer_core.mesh import Mesh
    from slicer_core.parameters import CONTOURS, METHODS, Contour, Method, SliceParameters
    from slicer_core.pipeline import slice_point_cloud
    from slicer_core.slicing import slice_input

    started = time.perf_counter()
    before = _counts()
    if kind != "mesh":
        points = _warm_cloud(_WARM_POINTS)
        runs = [SliceParameters(layers=_WARM_LAYERS, method=cast(Method, m)) for m in METHODS]
        runs += [SliceParameters(layers=_WARM_LAYERS, contour=cast(Contour, c)) for c in CONTOURS]
        for parameters in runs:
            slice_point_cloud(points, parameters)
    if kind != "cloud":
        octahedron = Mesh(_OCTAHEDRON_VERTICES, _OCTAHEDRON_FACES, format="warm-up")
        slice_input(octahedron, SliceParameters(layers=_WARM_LAYERS))
    after = _counts()
    return KernelReport(
        seconds=time.perf_counter() - started,
        compiled=after[0] - before[0],
        loaded=after[1] - before[1],
        cache_dir=cache_dir(),
    )


def _warm_cloud(n: int) -> np.ndarray[Any, np.dtype[np.float64]]:
    """``(n, 3)`` seeded samples: a unit tube of height 1, and half of one at x = 3."""
    rng = np.random.default_rng(0)
    closed, half = n - n // 3, n // 3
    angles = np.concatenate([rng.uniform(0.0, 2.0 * np.pi, closed), rng.uniform(0.0, np.pi, half)])
    x = np.cos(angles) + np.where(np.arange(n) < closed, 0.0, 3.0)
    return np.column_stack([x, np.sin(angles), rng.uniform(0.0, 1.0, n)])
