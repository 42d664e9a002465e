"""LAS / LAZ reader through laspy (LAZ decompressed by lazrs), scale and offset applied."""

from __future__ import annotations

import io

import laspy
import numpy as np

from slicer_core.io._source import RawCloud, Source


def read_las(source: Source) -> RawCloud:
    """Read the scaled x, y, z of every point record of a LAS or LAZ file.

    Returns
    -------
    RawCloud
        ``points`` (n, 3) float64 with ``X * scale + offset`` per axis.

    Raises
    ------
    PointCloudError
        When laspy cannot read the file, or it holds fewer records than its header says.
    """
    if source.data[:4] != b"LASF":
        raise source.error("the file does not start with the LAS signature 'LASF'")
    try:
        las = laspy.read(io.BytesIO(source.data))
        declared = int(las.header.point_count)
        scales = np.asarray(las.header.scales, dtype=np.float64)
        offsets = np.asarray(las.header.offsets, dtype=np.float64)
        records = np.stack([np.asarray(las.X), np.asarray(las.Y), np.asarray(las.Z)], axis=1)
    except Exception as error:  # laspy and lazrs raise many kinds (ValueError, LaspyException, ...)
        detail = str(error).splitlines()[0] if str(error) else type(error).__name__
        raise source.error(f"the LAS file cannot be read ({detail})") from None
    if len(records) != declared:
        raise source.error(
            f"the LAS header declares {declared} points but {len(records)} records were read"
        )
    return RawCloud(records * scales + offsets)
