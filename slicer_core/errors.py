"""The one error hierarchy of slicer_core; the service maps it to HTTP in one place."""


class SlicerError(Exception):
    """Base class of every error slicer_core raises on purpose.

    ``title`` is a short, stable summary (used as the problem+json title); the
    message (``str(error)``) is one sentence naming what was wrong.
    """

    title = "Slicing error"


class PointCloudError(SlicerError):
    """The input cloud cannot be read or holds no usable points."""

    title = "Unreadable point cloud"


class ParameterError(SlicerError):
    """A slicing parameter is invalid or would exceed a limit."""

    title = "Invalid slicing parameters"


class ResultFormatError(SlicerError):
    """A result document does not follow the ``slicer-result/1`` schema."""

    title = "Invalid result document"
