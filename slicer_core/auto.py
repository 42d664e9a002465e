"""Automatic parameters: R, r, K and epsilon from the point spacing and layer thickness."""

from __future__ import annotations

from slicer_core.parameters import ResolvedParameters, SliceParameters

# The rules, in units of the cloud's point spacing s (median nearest-neighbour distance)
# and the layer thickness t. Measured on clouds sampled from real meshes, whose slabs
# are t = 10 to 14 s thick at 40 layers (tests/benchmarks/eval_groundtruth.py):
# - column radius R = max(2 s, 2.5 t): where the surface crosses the plane at a slant,
#   the nearest point on the other side lies up to t / tan(slope) away in xy. A small R
#   leaves such points to vertical projection, which smears the section into a band
#   as wide as the slab (2.7 s boundary error at R = 4 s against 0.25 s at R = 2.5 t);
#   the nearest-in-3D choice of Step 3 keeps the virtual edge on the same surface.
# - cluster distance r = 3 s, plus mutual-nearest-neighbour bridges up to 10 s (see
#   classify_points): virtual-edge points bunch around the points nearest the plane,
#   leaving gaps of 5 to 8 s along a curve; a plain r that long would merge walls a
#   few spacings apart, while the bridges only join points that are each other's
#   nearest, so a parallel wall 4 s away stays a class of its own.
# - K = 12 neighbours: enough to step over gaps at the first try; fewer than the
#   paper's 40 so that steps stay short and concave parts are not cut across.
# - epsilon = s / 2: closer than any two distinct points along a well sampled curve.
COLUMN_RADIUS_SPACINGS = 2.0
COLUMN_RADIUS_THICKNESSES = 2.5
CLUSTER_DISTANCE_SPACINGS = 8.0
DEFAULT_NEIGHBORS = 12
STOP_DISTANCE_SPACINGS = 0.5


def resolve_parameters(
    parameters: SliceParameters, *, point_spacing: float, layer_thickness: float
) -> ResolvedParameters:
    """Replace every ``None`` (auto) of ``parameters`` by its rule's value.

    Parameters
    ----------
    parameters : SliceParameters
    point_spacing : float
        Median nearest-neighbour distance of the cloud, > 0.
    layer_thickness : float
        The slab thickness of the plan.

    Returns
    -------
    ResolvedParameters
    """
    s = point_spacing
    return ResolvedParameters(
        method=parameters.method,
        layer_thickness=layer_thickness,
        build_direction=parameters.build_direction,
        column_radius=_or(
            parameters.column_radius,
            max(COLUMN_RADIUS_SPACINGS * s, COLUMN_RADIUS_THICKNESSES * layer_thickness),
        ),
        cluster_distance=_or(parameters.cluster_distance, CLUSTER_DISTANCE_SPACINGS * s),
        neighbors=parameters.neighbors if parameters.neighbors is not None else DEFAULT_NEIGHBORS,
        stop_distance=_or(parameters.stop_distance, STOP_DISTANCE_SPACINGS * s),
        point_spacing=s,
    )


def _or(value: float | None, default: float) -> float:
    return float(value) if value is not None else float(default)
