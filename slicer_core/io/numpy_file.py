"""NPY reader: an (n, 3) numeric array or a structured array with x, y, z fields."""

from __future__ import annotations

import io
import math

import numpy as np

from slicer_core.io._source import RawCloud, Source


def read_npy(source: Source) -> RawCloud:
    """Read a ``.npy`` file (never unpickles: ``allow_pickle=False``).

    Returns
    -------
    RawCloud
        ``points`` (n, 3) float64.

    Raises
    ------
    PointCloudError
        When the file is not a valid NPY file, or the array is neither (n, 3) numeric
        nor structured with numeric x, y and z fields.
    """
    stream = io.BytesIO(source.data)
    try:
        # the header first: np.load would allocate a lying shape before reading the data
        version = np.lib.format.read_magic(stream)
        if version == (1, 0):
            shape, _, dtype = np.lib.format.read_array_header_1_0(stream)
        else:
            shape, _, dtype = np.lib.format.read_array_header_2_0(stream)
    except Exception as error:  # a mangled header dict raises ValueError, SyntaxError, ...
        detail = str(error).splitlines()[0] if str(error) else type(error).__name__
        raise source.error(f"the NPY file cannot be read ({detail})") from None
    needed = math.prod(shape) * dtype.itemsize
    if needed > len(source.data) - stream.tell():
        raise source.error(
            f"the NPY header declares shape {shape} ({needed} bytes) but only"
            f" {len(source.data) - stream.tell()} bytes follow it"
        )
    try:
        array = np.load(io.BytesIO(source.data), allow_pickle=False)
    except (ValueError, OSError, EOFError) as error:
        raise source.error(f"the NPY file cannot be read ({error})") from None
    if not isinstance(array, np.ndarray):
        raise source.error("the file is an NPZ archive, not a single NPY array")
    if array.dtype.names is not None:
        missing = [axis for axis in "xyz" if axis not in array.dtype.names]
        if missing:
            raise source.error(f"the structured NPY array has no {' '.join(missing)} field")
        flat = array.reshape(-1)
        columns = [flat[axis] for axis in "xyz"]
        if not all(
            np.issubdtype(column.dtype, np.number) and column.ndim == 1 for column in columns
        ):
            raise source.error("the NPY x, y and z fields must be numeric scalars")
        return RawCloud(np.stack(columns, axis=1).astype(np.float64))
    if array.ndim != 2 or array.shape[1] != 3:
        raise source.error(f"the NPY array has shape {array.shape}, not (n, 3)")
    if not (np.issubdtype(array.dtype, np.number) or array.dtype == np.bool_) or np.iscomplexobj(
        array
    ):
        raise source.error(f"the NPY array has dtype {array.dtype}, not a real number type")
    return RawCloud(np.array(array, dtype=np.float64))
