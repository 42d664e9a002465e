"""Slicing parameters as asked for (``None`` means auto) and as resolved."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, get_args

from slicer_core.errors import ParameterError

Method = Literal["compound", "vertical", "virtual-edge"]
METHODS: tuple[str, ...] = get_args(Method)
Contour = Literal["min-angle", "crust"]
CONTOURS: tuple[str, ...] = get_args(Contour)
DEFAULT_CONTOUR = "min-angle"
DEFAULT_LAYERS = 40
DEFAULT_MAX_LAYERS = 10_000


@dataclass(frozen=True, kw_only=True)
class SliceParameters:
    """What the caller asks for. ``None`` on a geometric parameter means *auto*.

    Give at most one of ``layers`` and ``layer_thickness``; with neither, the cloud
    is cut into ``DEFAULT_LAYERS`` equal slabs.

    Attributes
    ----------
    method : {"compound", "vertical", "virtual-edge"}
        Projection: the paper's compounded projection, or one of its two baselines.
    contour : {"min-angle", "crust"}
        How a layer's projected points are connected: the paper's minimum-angle walk
        per class (Algorithm 1, made robust), or curve reconstruction (NN-crust).
    layers : int or None
        Number of equal slabs between the lowest and highest point.
    layer_thickness : float or None
        Slab thickness ``2 delta`` along the build direction.
    build_direction : (3,) tuple of float
        Any non-zero vector; it is normalised.
    column_radius : float or None
        ``R`` of the R-column neighbourhood (DEF.2).
    cluster_distance : float or None
        ``r``, the class-splitting threshold (II.B).
    neighbors : int or None
        ``K``, the neighbourhood size of the contour search (Algorithm 1).
    stop_distance : float or None
        ``epsilon``, the stop threshold of Algorithm 1.
    max_layers : int
        Refuse plans with more layers than this.
    """

    method: str = "compound"
    contour: str = DEFAULT_CONTOUR
    layers: int | None = None
    layer_thickness: float | None = None
    build_direction: tuple[float, float, float] = (0.0, 0.0, 1.0)
    column_radius: float | None = None
    cluster_distance: float | None = None
    neighbors: int | None = None
    stop_distance: float | None = None
    max_layers: int = DEFAULT_MAX_LAYERS

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ParameterError(f"method must be one of {', '.join(METHODS)}, got {self.method!r}")
        if self.contour not in CONTOURS:
            raise ParameterError(
                f"contour must be one of {', '.join(CONTOURS)}, got {self.contour!r}"
            )
        if self.layers is not None and self.layer_thickness is not None:
            raise ParameterError("give either layers or layer_thickness, not both")
        if self.layers is not None and (
            isinstance(self.layers, bool) or not isinstance(self.layers, int) or self.layers < 1
        ):
            raise ParameterError(f"layers must be a positive integer, got {self.layers!r}")
        if self.layers is not None and self.layers > self.max_layers:
            raise ParameterError(
                f"layers={self.layers} exceeds the limit of {self.max_layers} layers"
            )
        for name in ("layer_thickness", "column_radius", "cluster_distance", "stop_distance"):
            value = getattr(self, name)
            if value is not None and not (
                isinstance(value, int | float) and math.isfinite(value) and value > 0
            ):
                raise ParameterError(f"{name} must be a positive finite number, got {value!r}")
        if self.neighbors is not None and (
            isinstance(self.neighbors, bool)
            or not isinstance(self.neighbors, int)
            or not 3 <= self.neighbors <= 1000
        ):
            raise ParameterError(
                f"neighbors must be an integer between 3 and 1000, got {self.neighbors!r}"
            )
        direction = tuple(float(c) for c in self.build_direction)
        norm = math.sqrt(sum(c * c for c in direction))
        if len(direction) != 3 or not math.isfinite(norm) or norm == 0.0:
            raise ParameterError(
                f"build_direction must be a non-zero 3-vector, got {self.build_direction!r}"
            )
        object.__setattr__(self, "build_direction", tuple(c / norm for c in direction))


@dataclass(frozen=True, kw_only=True)
class ResolvedParameters:
    """The values a slice actually used (every ``auto`` replaced by a number)."""

    method: str
    layer_thickness: float
    build_direction: tuple[float, float, float]
    column_radius: float
    cluster_distance: float
    neighbors: int
    stop_distance: float
    point_spacing: float
    contour: str = DEFAULT_CONTOUR
    section_band: float = 0.0
    """Thickness of the band of points each section is taken from: the layer thickness,
    or more where layers are thinner than a few spacings (0.0 in results read from
    documents written before it existed)."""
