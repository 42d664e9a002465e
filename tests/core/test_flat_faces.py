"""Flat faces lying in a layer's slab (a plate's top under a wall): sections against exact ones."""

from __future__ import annotations

import manifold3d as mf
import numpy as np
import pytest
import trimesh

from slicer_core.parameters import SliceParameters
from slicer_core.pipeline import plan_slice, slice_layers
from tests.groundtruth import area_spacing, compare_layer, mesh_sections, sample_surface
from tests.validity import check_layer

POINTS = 60_000


def _plate_with_wall(thick: float) -> trimesh.Trimesh:
    """A 2 x 1.2 plate ``thick`` high with a round through-hole, and a thin wall on it."""
    plate = mf.Manifold.cube((2.0, 1.2, thick), center=True).translate((0.0, 0.0, thick / 2))
    bore = mf.Manifold.cylinder(4 * thick, 0.2, circular_segments=64).translate((0.6, 0.0, -thick))
    wall = mf.Manifold.cube((1.2, 0.1, 0.6), center=True).translate((-0.3, 0.2, thick + 0.3))
    raw = (plate - bore + wall).to_mesh()
    mesh = trimesh.Trimesh(
        np.asarray(raw.vert_properties)[:, :3], np.asarray(raw.tri_verts), process=True
    )
    assert mesh.is_watertight
    return mesh


@pytest.mark.parametrize(
    ("ratio", "above"),
    [
        (6.0, 2.5),  # the plate's top 2.5 s under the plane: only the wall is cut
        (6.0, -2.5),  # ... 2.5 s over it: the plate (and its hole) with the wall's foot
    ],
)
def test_a_flat_face_in_the_slab_leaves_the_section_as_cut(ratio: float, above: float) -> None:
    # plate-0 at t = 6 s, layer 2 (its base in the slab): the edges from the plate's top
    # to the wall rising from it crossed the plane in the air beside the wall, and the
    # wall's ring came out open (IoU 0).
    spacing = area_spacing(_plate_with_wall(0.1), POINTS)
    thickness = ratio * spacing
    # the plate's top lies ``above`` spacings under the plane of a layer, 6 s or more up
    thick = (np.ceil(6.0 / ratio) + 0.5) * thickness - above * spacing
    mesh = _plate_with_wall(thick)
    points = sample_surface(mesh, POINTS, seed=3)
    spacing = area_spacing(mesh, POINTS)
    parameters = SliceParameters(layer_thickness=thickness, z_origin="source")
    plan = plan_slice(points, parameters)
    index = int(np.argmin(np.abs(plan.heights - (thick + above * spacing))))
    assert abs(plan.heights[index] - thick - above * spacing) < 0.1 * spacing
    layer = slice_layers(plan, index, index + 1)[0]
    truth = mesh_sections(mesh, plan.heights[[index]])[0]
    score = compare_layer(layer, truth, spacing)
    assert check_layer(layer).valid
    assert score.contours == score.truth_rings, (score.contours, score.truth_rings)
    assert score.iou >= 0.95, score.iou
