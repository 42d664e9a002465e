"""Compose the slicing stages: layers, projection, classes, contours, topology, accuracy."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from slicer_core.parameters import SliceParameters
from slicer_core.result import SliceResult

Progress = Callable[[int, int], None]


def slice_point_cloud(
    points: NDArray[np.float64],
    parameters: SliceParameters,
    *,
    progress: Progress | None = None,
) -> SliceResult:
    """Slice a cloud into layers of contours.

    Parameters
    ----------
    points : (n, 3) float64
        The cloud; rows must be finite.
    parameters : SliceParameters
        What to do; ``None`` fields are resolved automatically and reported.
    progress : callable(layers_done, layers_total), optional
        Called once before the first layer (with 0) and after every layer.

    Returns
    -------
    SliceResult
    """
    raise NotImplementedError("pipeline is being written")
