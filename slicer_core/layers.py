"""Layer planning: rotate the build direction onto +z, choose heights, find each slab."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from slicer_core.errors import ParameterError


def rotation_to_z(direction: tuple[float, float, float]) -> NDArray[np.float64]:
    """The rotation matrix that maps the unit vector ``direction`` onto +z.

    Parameters
    ----------
    direction : (3,) unit vector

    Returns
    -------
    (3, 3) float64
        Exactly the identity for ``(0, 0, 1)``; rotated points are ``points @ M.T``.
    """
    d = np.asarray(direction, dtype=np.float64)
    d = d / np.linalg.norm(d)
    z = np.array([0.0, 0.0, 1.0])
    cos = float(d @ z)
    if cos > 1.0 - 1e-15:
        return np.eye(3)
    if cos < -1.0 + 1e-15:
        return np.diag([1.0, -1.0, -1.0])  # half turn about x
    axis = np.cross(d, z)
    sin = float(np.linalg.norm(axis))
    axis /= sin
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    rotation: NDArray[np.float64] = np.eye(3) + sin * k + (1.0 - cos) * (k @ k)
    return rotation


def plan_heights(
    z_min: float,
    z_max: float,
    *,
    layers: int | None,
    layer_thickness: float | None,
    max_layers: int,
) -> tuple[NDArray[np.float64], float]:
    """Heights of the slab centres and the slab thickness.

    With ``layers = N``: N equal slabs between ``z_min`` and ``z_max``. With
    ``layer_thickness = T``: slabs of thickness T from ``z_min`` up, enough to cover
    ``z_max``. A cloud with no extent gets one slab of thickness 0 at its height.

    Returns
    -------
    heights : (L,) float64, increasing
    thickness : float

    Raises
    ------
    ParameterError
        If the plan would have more than ``max_layers`` layers.
    """
    extent = z_max - z_min
    if extent <= 0.0:
        return np.array([z_min], dtype=np.float64), 0.0
    if layer_thickness is not None:
        ratio = extent / layer_thickness - 1e-9
        if not math.isfinite(ratio):  # a denormal thickness: math.ceil would overflow
            raise ParameterError(
                f"layer_thickness={layer_thickness:g} makes more layers over a height of "
                f"{extent:g} than the limit of {max_layers}"
            )
        count_f = math.ceil(ratio)
        if count_f > max_layers:
            raise ParameterError(
                f"layer_thickness={layer_thickness:g} makes {count_f} layers over a height of "
                f"{extent:g}, more than the limit of {max_layers}"
            )
        count = max(1, int(count_f))
        thickness = float(layer_thickness)
    else:
        count = layers if layers is not None else 40
        if count > max_layers:
            raise ParameterError(f"layers={count} exceeds the limit of {max_layers} layers")
        thickness = extent / count
    heights = z_min + (np.arange(count, dtype=np.float64) + 0.5) * thickness
    return heights, thickness


def slab_bounds(
    sorted_z: NDArray[np.float64], heights: NDArray[np.float64], half_thickness: float
) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Index ranges of the correlated points ``|z - h| <= half_thickness`` of each slab.

    Parameters
    ----------
    sorted_z : (n,) float64, non-decreasing
    heights : (L,) float64

    Returns
    -------
    starts, stops : (L,) intp
        Slab ``i`` is ``sorted_z[starts[i]:stops[i]]``.
    """
    scale = float(np.abs(sorted_z[[0, -1]]).max()) if len(sorted_z) else 0.0
    lower, upper = slab_faces(heights, half_thickness, scale)
    starts = np.searchsorted(sorted_z, lower, side="left")
    stops = np.searchsorted(sorted_z, upper, side="right")
    return starts, stops


def slab_faces(
    heights: NDArray[np.float64], half_thickness: float, scale: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The lower and upper faces ``(L,)`` of the slabs of :func:`slab_bounds`.

    ``scale`` is the largest magnitude of the lowest and highest height of the cloud.
    """
    # A face computed as h -/+ t/2 can round just inside the lowest or highest point
    # (z_min + 0.5 t - 0.5 t != z_min in floating point): widen by a few ulps.
    slack = 8 * np.finfo(np.float64).eps * max(scale, half_thickness)
    return heights - half_thickness - slack, heights + half_thickness + slack


def height_order(z: NDArray[np.float64]) -> NDArray[np.intp]:
    """The stable argsort of finite heights ``(n,)``, as ``np.argsort(z, kind="stable")``.

    Without ties every sort gives the same permutation, so numpy's quicksort (faster
    than its stable sort on a million heights) is used; runs of equal heights (a few
    percent of the points of a float32 file) are then put in index order, which is
    the stable sort's permutation. When most heights are tied (a quantised scan), the
    stable sort itself.
    """
    order: NDArray[np.intp] = np.argsort(z)
    if len(z) < 2:
        return order
    ordered = z[order]
    equal = ordered[1:] == ordered[:-1]
    tied = np.flatnonzero(equal)
    if len(tied) == 0:
        return order
    if len(tied) > len(z) // TIED_SHARE:
        stable: NDArray[np.intp] = np.argsort(z, kind="stable")
        return stable
    # every position in a run of equal heights: each tie's two sides
    runs = np.unique(np.concatenate([tied, tied + 1]))
    within = np.lexsort((order[runs], ordered[runs]))  # by height, then by index
    order[runs] = order[runs][within]
    return order


# height_order sorts stably from scratch when more than one height in this many is
# equal to the next.
TIED_SHARE = 8
