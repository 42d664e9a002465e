"""Read an upload in a short-lived process: format, point count, extent along a direction."""

from __future__ import annotations

from multiprocessing.connection import Connection
from typing import Any

import numpy as np

from slicer_core.errors import SlicerError
from slicer_core.io import load_point_cloud


def inspect_cloud(path: str, direction: tuple[float, float, float], conn: Connection) -> None:
    """Process entry: send ``("ok", facts)`` or ``("error", type, title, message)``."""
    reply: tuple[Any, ...]
    try:
        cloud = load_point_cloud(path)
        heights = cloud.points @ np.asarray(direction, dtype=np.float64)
        extent = float(heights.max() - heights.min()) if len(heights) else 0.0
        reply = (
            "ok",
            {
                "format": cloud.format,
                "points": len(cloud.points),
                "dropped": cloud.dropped_total,
                "extent": extent,
            },
        )
    except SlicerError as error:
        reply = ("error", type(error).__name__, error.title, str(error))
    except Exception as error:
        reply = ("error", "PointCloudError", "Unreadable point cloud", f"{error}")
    conn.send(reply)
    conn.close()
