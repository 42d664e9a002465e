"""LAS / LAZ reader through laspy (LAZ decompressed by lazrs), scale and offset applied."""

from __future__ import annotations

import io
import struct

import numpy as np

from slicer_core.io._source import RawCloud, Source

_VLR_HEADER = 54
_EVLR_HEADER = 60
_LAZ_MAX_RATIO = 200  # a LAZ body expands at most this much (lazrs is ~5-10x in practice)


def _check_header(source: Source) -> None:
    """Check the header's sizes against the bytes present before laspy reads anything.

    Measured with laspy 2.7: a lying VLR count makes it loop for minutes, and a lying
    point count would make it allocate the declared records.
    """
    data = source.data
    if len(data) < 227:
        raise source.error(f"the LAS file has {len(data)} bytes, fewer than its header")
    major, minor = data[24], data[25]
    header_size, point_offset, vlrs = struct.unpack_from("<HII", data, 94)
    format_id, record_length, count = struct.unpack_from("<BHI", data, 104)
    if (major, minor) >= (1, 4) and len(data) >= 255:
        evlr_start, evlrs, count_64 = struct.unpack_from("<QIQ", data, 235)
        count = count_64 or count
        if evlrs and evlr_start + evlrs * _EVLR_HEADER > len(data):
            raise source.error(f"the LAS header declares {evlrs} extended VLRs beyond the file")
    if header_size + vlrs * _VLR_HEADER > point_offset or point_offset > len(data):
        raise source.error(
            f"the LAS header declares {vlrs} VLRs and points at byte {point_offset}, which do"
            f" not fit in {len(data)} bytes"
        )
    body = len(data) - point_offset
    compressed = bool(format_id & 0xC0)
    limit = body * _LAZ_MAX_RATIO + (1 << 26) if compressed else body
    if count * record_length > limit:
        raise source.error(
            f"the LAS header declares {count} points of {record_length} bytes but only {body}"
            " bytes of point data follow"
        )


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
    _check_header(source)
    import laspy  # here, not at the top: ~90 ms (it imports requests), for LAS files only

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
