"""The benchmark's procedural shapes and patchy sampling: closed, seeded, varied, as documented."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from tests.groundtruth import area_spacing, mesh_sections, sample_patchy
from tests.procedural import DESIGN_POINTS, GENERATORS, procedural_mesh

SEEDS = range(3)


@pytest.mark.parametrize("family", sorted(GENERATORS))
@pytest.mark.parametrize("seed", SEEDS)
def test_shapes_are_closed_volumes_with_sections(family: str, seed: int) -> None:
    mesh = procedural_mesh(family, seed)
    assert mesh.is_watertight and mesh.is_volume and mesh.volume > 0
    low, high = mesh.bounds[:, 2]
    heights = low + (high - low) * np.array([0.25, 0.5, 0.75])
    sections = mesh_sections(mesh, heights)
    assert all(section.area > 0 for section in sections)


@pytest.mark.parametrize("family", sorted(GENERATORS))
def test_same_seed_same_mesh_other_seed_other_mesh(family: str) -> None:
    a, b, c = procedural_mesh(family, 5), procedural_mesh(family, 5), procedural_mesh(family, 6)
    assert np.array_equal(a.vertices, b.vertices)
    assert a.vertices.shape != c.vertices.shape or not np.allclose(a.vertices, c.vertices)


def test_sizes_vary_over_decades() -> None:
    sizes = [float(np.max(procedural_mesh("spheres", seed).extents)) for seed in range(8)]
    assert max(sizes) / min(sizes) > 10


def test_unknown_family_names_the_choices() -> None:
    with pytest.raises(ValueError, match="plate"):
        procedural_mesh("cube", 0)


def test_plate_has_two_through_holes() -> None:
    mesh = procedural_mesh("plate", 0)
    low = mesh.bounds[0, 2]
    section = mesh_sections(mesh, [low + 1e-3 * float(np.ptp(mesh.bounds[:, 2]))])[0]
    assert section.geom_type == "Polygon" and len(section.interiors) == 2


@pytest.mark.parametrize("seed", SEEDS)
def test_tube_walls_are_a_few_spacings_thick(seed: int) -> None:
    mesh = procedural_mesh("tubes", seed)
    spacing = area_spacing(mesh, DESIGN_POINTS)
    middle = float(np.mean(mesh.bounds[:, 2]))
    section = mesh_sections(mesh, [middle])[0]
    polygons = [section] if section.geom_type == "Polygon" else list(section.geoms)
    assert len(polygons) >= 3
    for polygon in polygons:
        assert len(polygon.interiors) == 1
        outer = np.asarray(polygon.exterior.coords)
        inner = np.asarray(polygon.interiors[0].coords)
        wall = float(np.median(cKDTree(inner).query(outer)[0]))
        assert 1.5 * spacing < wall < 6.0 * spacing


def test_patchy_density_drops_8x_in_sparse_cells() -> None:
    mesh = procedural_mesh("spheres", 1)
    points, sparse = sample_patchy(mesh, 60_000, seed=3, ratio=8.0)
    assert points.shape == (60_000, 3) and 0.02 < sparse.mean() < 0.5
    distances = cKDTree(points).query(points, k=2)[0][:, 1]
    areal = (np.median(distances[sparse]) / np.median(distances[~sparse])) ** 2
    assert 6.5 < areal < 9.5


def test_patchy_sampling_is_seeded() -> None:
    mesh = procedural_mesh("tori", 0)
    a, _ = sample_patchy(mesh, 5_000, seed=1)
    b, _ = sample_patchy(mesh, 5_000, seed=1)
    c, _ = sample_patchy(mesh, 5_000, seed=2)
    assert np.array_equal(a, b) and not np.allclose(a, c)
