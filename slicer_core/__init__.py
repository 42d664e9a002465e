"""Slice 3D point clouds into per-layer printing contours without building a mesh."""

from slicer_core.cloud import PointCloud
from slicer_core.errors import ParameterError, PointCloudError, SlicerError
from slicer_core.parameters import SliceParameters

__all__ = [
    "ParameterError",
    "PointCloud",
    "PointCloudError",
    "SliceParameters",
    "SlicerError",
]
