"""Say when unsure: a result's warnings, from its layers and the parameters it used."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from slicer_core.parameters import ResolvedParameters
from slicer_core.placement import unit_warning
from slicer_core.result import Layer
from slicer_core.sections import OPEN_SURFACE

# Layers thinner than this many spacings get a warning: the points of one layer say
# little, and neighbouring layers are cut from nearly the same band of points.
THIN_LAYER_SPACINGS = 0.1
# A reason naming why a ring was demoted to keep the layer a valid polygon set.
INVALID_REASONS = ("crosses itself", "crosses or touches", "invalid polygon set")
# When at most this share of the layers with points has a closed section, the cloud is
# most likely a surface scan: one view of a part closes in a layer or two at its ends.
SURFACE_SHARE = 0.1


def result_warnings(parameters: ResolvedParameters, layers: Sequence[Layer]) -> tuple[str, ...]:
    """Plain-language warnings about a result, most important first.

    Parameters
    ----------
    parameters : ResolvedParameters
    layers : sequence of Layer

    Returns
    -------
    tuple of str
        One sentence each; empty when nothing looks doubtful.
    """
    warnings = _unit_doubt(parameters, layers)
    total = len(layers)
    with_points = [layer for layer in layers if layer.points or layer.contours]
    closed = [layer for layer in layers if layer.sections]
    question = "is this a surface scan (one side only), terrain, or a mesh's vertices?"
    if with_points and not closed:
        warnings.append(f"no layer has a closed section: {question}")
    elif with_points and len(closed) <= SURFACE_SHARE * len(with_points):
        warnings.append(
            f"only {len(closed)} of {len(with_points)} layers with points have a closed "
            f"section: {question}"
        )
    height, band = total * parameters.layer_thickness, parameters.section_band
    if with_points and 0 < height <= band:
        warnings.append(
            f"the cloud is {height:.4g} tall along the build direction, no more than the band"
            f" of {band:.4g} each section is taken from (s = {parameters.point_spacing:.4g}):"
            " every band holds the whole cloud (terrain, or a flat scan), so its sections are"
            " guesses"
        )
    opened = sum(1 for layer in layers if layer.open_curves)
    if opened:
        surface = sum(1 for layer in layers if _has_open_surface(layer))
        why = f"; {surface} where the data has no closed boundary (open surface)" if surface else ""
        warnings.append(
            f"{opened} of {total} layers have open curves (not printed as sections){why}"
        )
    invalid = _crossing_rings(layers)
    if invalid:
        warnings.append(
            f"{invalid} rings were not made sections because they cross or touch another "
            "ring (kept as open curves)"
        )
    s, t = parameters.point_spacing, parameters.layer_thickness
    if 0 < t < THIN_LAYER_SPACINGS * s:
        warnings.append(
            f"layers are thinner than {THIN_LAYER_SPACINGS:g} point spacing (t = {t:.4g}, "
            f"s = {s:.4g}): each section comes from a band of {parameters.section_band:.4g}, "
            "so neighbouring layers share their points"
        )
    unscored = sum(1 for layer in layers if layer.error.sum is None)
    if unscored:
        warnings.append(f"{unscored} layers have points but no contour to score them against")
    return tuple(warnings)


def mesh_warnings(
    parameters: ResolvedParameters, layers: Sequence[Layer], *, boundary_edges: int
) -> tuple[str, ...]:
    """Plain-language warnings about an exact mesh slice, most important first.

    Parameters
    ----------
    parameters : ResolvedParameters
    layers : sequence of Layer
    boundary_edges : int
        Edges of the mesh not shared by exactly two faces (0: watertight).
    """
    warnings = _unit_doubt(parameters, layers)
    opened = sum(1 for layer in layers if layer.open_curves)
    if boundary_edges:
        warnings.append(
            f"the mesh is not watertight ({boundary_edges} edges are not shared by exactly"
            f" two faces): {opened} of {len(layers)} layers have open curves (not printed as"
            " sections)"
        )
    elif opened:
        warnings.append(
            f"{opened} of {len(layers)} layers have open curves (not printed as sections)"
        )
    invalid = _crossing_rings(layers)
    if invalid:
        warnings.append(
            f"{invalid} section rings cross or touch another ring (the mesh intersects itself"
            " or touches itself): kept as open curves"
        )
    if not any(layer.contours for layer in layers):
        warnings.append("no layer crosses the mesh")
    return tuple(warnings)


def _unit_doubt(parameters: ResolvedParameters, layers: Sequence[Layer]) -> list[str]:
    """The unit warning of the part the layers outline (contours' xy, the layers' height).

    Returns
    -------
    list of str
        The warning alone, or empty: the start of a builder's list.
    """
    rings = [contour.points for layer in layers for contour in layer.contours]
    if not rings:
        return []
    xy = np.concatenate(rings)
    height = len(layers) * parameters.layer_thickness
    extent = np.array([*(xy.max(axis=0) - xy.min(axis=0)), height])
    warning = unit_warning(extent, parameters.units)
    return [] if warning is None else [warning]


def _has_open_surface(layer: Layer) -> bool:
    """True when the layer's data has no closed boundary: it has no closed section and
    one of its open curves is open because its data is.

    A layer of a closed body (dragon.ply's decimated vertices) can leave a piece of
    one of its sections open ("open surface" where its samples thin out) beside the
    sections it closes: that layer has open curves, but its data does have a closed
    boundary.
    """
    return not layer.sections and any(
        (contour.reason or "").startswith(OPEN_SURFACE)
        for contour in layer.contours
        if not contour.closed
    )


def _crossing_rings(layers: Sequence[Layer]) -> int:
    """How many rings were demoted because they cross or touch (a reason in INVALID_REASONS)."""
    return sum(
        1
        for layer in layers
        for contour in layer.contours
        if contour.reason and any(word in contour.reason for word in INVALID_REASONS)
    )
