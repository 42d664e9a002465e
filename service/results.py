"""The result files of a finished attempt (JSON, plain and gzip) and the exports made from them.

The worker writes only the JSON document (and its gzip) when a job ends; every other
export of the table (SVG, CLI, 3MF, PNG masks, sheet) is made from that document when it
is first asked for, and kept in a small in-memory cache. Jobs nobody downloads cost
nothing more, a new export needs no migration of old results, and nothing is written
into a result folder after the job (so a DELETE never races a late write).
"""

from __future__ import annotations

import datetime as dt
import gzip
import hashlib
import threading
from functools import lru_cache
from typing import Any

import numpy as np

from service.storage import ObjectStore
from service.storage.keys import join
from slicer_core.export import ExportOptions, export_named, result_from_json, result_to_json_bytes
from slicer_core.io import load_input
from slicer_core.layer_points import LayerPoints, layer_points
from slicer_core.mesh import Mesh
from slicer_core.result import SliceResult

RESULT_JSON = "result.json"
RESULT_JSON_GZ = "result.json.gz"
GZIP_LEVEL = 1  # 1M points / 200 layers: 54 ms for 2.72 MB; level 6: 320 ms for 2.53 MB


def write_result_files(
    storage: ObjectStore,
    prefix: str,
    result: SliceResult,
    *,
    source: dict[str, Any],
    seconds: dict[str, float],
) -> str:
    """Store the result document under ``prefix`` (plain and gzip); returns its sha256.

    ``result.json`` is written last: its presence means the folder is complete.
    """
    document = result_to_json_bytes(result, source=source, seconds=seconds)
    gzipped = gzip.compress(document, compresslevel=GZIP_LEVEL, mtime=0)
    storage.put(join(prefix, RESULT_JSON_GZ), gzipped)
    storage.put(join(prefix, RESULT_JSON), document)
    return hashlib.sha256(document).hexdigest()


@lru_cache(maxsize=8)
def load_result(storage: ObjectStore, key: str) -> SliceResult:
    """The result stored under ``key`` (files of an attempt never change: caching is safe)."""
    return result_from_json(storage.read(key))


@lru_cache(maxsize=8)
def export_bytes(
    storage: ObjectStore, key: str, name: str, *, day: dt.date, pixel_size: float
) -> bytes:
    """Export ``name`` of the result document stored under ``key`` (cached: the document
    never changes).

    Raises
    ------
    FileNotFoundError
        When the document is gone.
    SlicerError
        When the export cannot be made (a pixel size too small for the part).
    """
    options = ExportOptions(date=day, pixel_size=pixel_size)
    return export_named(name).write(load_result(storage, key), options)


_LOADING_POINTS = threading.Lock()


def load_layer_points(
    storage: ObjectStore, input_key: str, input_format: str, as_points: bool, result_key: str
) -> LayerPoints | None:
    """`_load_layer_points`, one load at a time: requests for several layers of a job that
    is not cached yet (a viewer's slider moving) wait for one read instead of each
    reading and placing the whole input."""
    with _LOADING_POINTS:
        return _load_layer_points(storage, input_key, input_format, as_points, result_key)


@lru_cache(maxsize=2)  # a 1M-point cloud is 24 MB placed: two jobs' clouds at most
def _load_layer_points(
    storage: ObjectStore, input_key: str, input_format: str, as_points: bool, result_key: str
) -> LayerPoints | None:
    """The points of each layer of the result stored under ``result_key``, read from the
    job's stored input (``input_key``, read as the worker read it); None for a mesh,
    which is cut exactly and has no layer points.

    Raises
    ------
    FileNotFoundError
        When the input or the result is gone.
    """
    result = load_result(storage, result_key)
    with storage.local_path(input_key) as path:
        loaded = load_input(path, format=input_format, as_points=as_points)
    if isinstance(loaded, Mesh):
        return None
    heights = np.array([layer.z for layer in result.layers], dtype=np.float64)
    return layer_points(loaded.points, result.parameters, heights)
