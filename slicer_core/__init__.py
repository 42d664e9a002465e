"""Slice 3D point clouds into per-layer printing contours without building a mesh.

The main functions are importable from here::

    from slicer_core import SliceParameters, load_point_cloud, result_to_json, slice_point_cloud

`load_point_cloud`, `slice_point_cloud` and the result writers are imported from their
modules when first used (PEP 562), so that ``import slicer_core`` (and every ``slicer``
command that does not slice) does not pay for numba, the kernels or the readers.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from slicer_core.cloud import PointCloud
from slicer_core.errors import ParameterError, PointCloudError, SlicerError
from slicer_core.parameters import SliceParameters

if TYPE_CHECKING:
    from slicer_core.export import result_from_json, result_to_dict, result_to_json, source_of
    from slicer_core.io import load_point_cloud
    from slicer_core.pipeline import slice_point_cloud
    from slicer_core.result import SliceResult

__all__ = [
    "ParameterError",
    "PointCloud",
    "PointCloudError",
    "SliceParameters",
    "SliceResult",
    "SlicerError",
    "load_point_cloud",
    "result_from_json",
    "result_to_dict",
    "result_to_json",
    "slice_point_cloud",
    "source_of",
]

# The module of each name imported on first use.
_LAZY = {
    "SliceResult": "slicer_core.result",
    "load_point_cloud": "slicer_core.io",
    "result_from_json": "slicer_core.export",
    "result_to_dict": "slicer_core.export",
    "result_to_json": "slicer_core.export",
    "slice_point_cloud": "slicer_core.pipeline",
    "source_of": "slicer_core.export",
}


def __getattr__(name: str) -> Any:
    """``slicer_core.NAME``: imports NAME's module on first use (PEP 562)."""
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # later look-ups do not come here
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
