"""A result's layer points: each layer's slab of the input cloud, placed as the slice placed it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from slicer_core.errors import PointCloudError
from slicer_core.layers import height_order, slab_bounds
from slicer_core.parameters import ResolvedParameters
from slicer_core.placement import Placement


@dataclass(frozen=True)
class LayerPoints:
    """The correlated points of every layer of a slice (DESIGN §3: ``|z - h| <= t/2``).

    Attributes
    ----------
    cloud : (n, 3) float64
        The input placed (millimetres, build direction +z, on the bed unless the slice
        kept the source's heights), sorted by height: the slice plan's own cloud.
    starts, stops : (L,) intp
        Layer ``i``'s points are ``cloud[starts[i]:stops[i]]``; their number is the
        result's ``layers[i].points``.
    """

    cloud: NDArray[np.float64]
    starts: NDArray[np.intp]
    stops: NDArray[np.intp]

    @property
    def layers(self) -> int:
        """Number of layers."""
        return len(self.starts)

    def count(self, index: int) -> int:
        """How many points layer ``index`` has."""
        return int(self.stops[index] - self.starts[index])

    def layer(self, index: int, *, limit: int | None = None) -> NDArray[np.float64]:
        """Layer ``index``'s points in the slicing plane, as its contours are drawn.

        Parameters
        ----------
        index : int
            0 <= index < `layers`.
        limit : int, optional
            At most this many points (>= 1): above it, an even sample of the layer's
            points in height order (`even_sample`).

        Returns
        -------
        (k, 2) float64
            x, y of the output frame; k = ``min(count(index), limit)``.
        """
        if not 0 <= index < self.layers:
            raise IndexError(f"layer {index} does not exist; there are {self.layers} layers")
        slab = self.cloud[int(self.starts[index]) : int(self.stops[index]), :2]
        if limit is not None and len(slab) > limit:
            slab = slab[even_sample(len(slab), limit)]
        return np.ascontiguousarray(slab)


def layer_points(
    points: NDArray[np.float64],
    parameters: ResolvedParameters,
    heights: NDArray[np.float64],
) -> LayerPoints:
    """The points of each layer of a slice of ``points``, from what its result reports.

    The same placement (``Placement.of(parameters)``), order and slab rule as
    ``slicer_core.pipeline.plan_slice``: each layer's points are exactly the plan's.

    Parameters
    ----------
    points : (n, 3) float64
        The cloud that was sliced (as ``slicer_core.io`` read it), in its own units.
    parameters : ResolvedParameters
        The result's parameters (units, scale, build direction, z offset, thickness).
    heights : (L,) float64
        The result's layer heights ``layers[i].z``, increasing.

    Raises
    ------
    PointCloudError
        When ``points`` is not an ``(n, 3)`` array of finite numbers.
    """
    array = np.asarray(points, dtype=np.float64)
    if array.ndim != 2 or array.shape[1] != 3 or not np.isfinite(array).all():
        raise PointCloudError(f"points must be finite with shape (n, 3), got {array.shape}")
    cloud = Placement.of(parameters).apply(array)
    cloud = np.take(cloud, height_order(cloud[:, 2]), axis=0)
    levels = np.asarray(heights, dtype=np.float64)
    starts, stops = slab_bounds(cloud[:, 2], levels, parameters.layer_thickness / 2)
    return LayerPoints(cloud, starts, stops)


def even_sample(count: int, limit: int) -> NDArray[np.intp]:
    """``limit`` indices spread evenly over ``range(count)`` (all of them if fewer).

    Returns
    -------
    (min(count, limit),) intp
        Increasing and distinct: ``i * count // limit`` for ``i < limit``.
    """
    if limit < 1:
        raise ValueError(f"limit must be at least 1, got {limit}")
    if count <= limit:
        return np.arange(count, dtype=np.intp)
    return (np.arange(limit, dtype=np.intp) * count) // limit
