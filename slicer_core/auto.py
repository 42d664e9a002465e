"""Automatic parameters: R, r, K and epsilon from the point spacing and layer thickness."""

from __future__ import annotations

from slicer_core.parameters import ResolvedParameters, SliceParameters

# The rules, in units of the cloud's point spacing s (median nearest-neighbour distance):
# - column radius R = 2 s: the opposite half-space of a wall crossing the plane has a
#   point within about one spacing in xy; 2 s leaves room for uneven sampling without
#   pairing points of a different surface, which is farther in 3D and loses the
#   nearest-neighbour choice of Step 3 anyway.
# - cluster distance r = 2.5 s: projected points along a section curve are about
#   s * min(1, s / t) apart, so a chain of steps shorter than 2.5 s holds a curve
#   together even where the cloud is a few times sparser than its median, while two
#   walls 3 s or more apart stay separate classes (a tube's inner wall stays a hole).
# - K = 12 neighbours: enough to step over gaps at the first try; fewer than the
#   paper's 40 so that steps stay short and concave parts are not cut across.
# - epsilon = s / 2: closer than any two distinct points along a well sampled curve.
COLUMN_RADIUS_SPACINGS = 1.0
CLUSTER_DISTANCE_SPACINGS = 2.5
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
        column_radius=_or(parameters.column_radius, COLUMN_RADIUS_SPACINGS * s),
        cluster_distance=_or(parameters.cluster_distance, CLUSTER_DISTANCE_SPACINGS * s),
        neighbors=parameters.neighbors if parameters.neighbors is not None else DEFAULT_NEIGHBORS,
        stop_distance=_or(parameters.stop_distance, STOP_DISTANCE_SPACINGS * s),
        point_spacing=s,
    )


def _or(value: float | None, default: float) -> float:
    return float(value) if value is not None else float(default)
