"""Seeded procedural watertight meshes (CAD parts, spheres, tubes, twists, tori) to slice."""

from __future__ import annotations

import math
from collections.abc import Callable

import manifold3d as mf
import numpy as np
import trimesh
from numpy.typing import NDArray

#: Points the thin walls are sized for (``tube_bundle``): walls a few spacings thick.
DESIGN_POINTS = 100_000
#: Segments of every circle (cylinders, spheres, tori).
CIRCLE_SEGMENTS = 96


def _mesh(solid: mf.Manifold) -> trimesh.Trimesh:
    """A manifold3d solid as a watertight trimesh (raises if it is not one)."""
    raw = solid.to_mesh()
    mesh = trimesh.Trimesh(
        np.asarray(raw.vert_properties, dtype=np.float64)[:, :3],
        np.asarray(raw.tri_verts, dtype=np.int64),
        process=True,
    )
    if not (mesh.is_watertight and mesh.is_volume):
        raise RuntimeError("procedural solid is not a closed volume")
    return mesh


def _place(solid: mf.Manifold, rng: np.random.Generator, *, tilt: float = 0.0) -> mf.Manifold:
    """Turn about z (any angle), tilt by up to ``tilt`` degrees, scale and move broadly.

    The size spans three decades (0.05 to 50) and the offset is up to 100 sizes, so
    that nothing depends on absolute units or a part sitting at the origin.
    """
    solid = solid.rotate((0.0, 0.0, float(rng.uniform(0.0, 360.0))))
    if tilt > 0.0:
        solid = solid.rotate((float(rng.uniform(-tilt, tilt)), float(rng.uniform(-tilt, tilt)), 0))
    scale = float(10.0 ** rng.uniform(math.log10(0.05), math.log10(50.0)))
    offset = rng.uniform(-100.0, 100.0, size=3) * scale
    return solid.scale((scale, scale, scale)).translate(tuple(float(c) for c in offset))


# --------------------------------------------------------------------------- shapes


def cad_plate(seed: int) -> trimesh.Trimesh:
    """A plate with two vertical through-holes and one or two upright walls.

    Flat horizontal faces (plate top and bottom, wall tops) and vertical walls;
    half of the seeds also bore a horizontal hole through the first wall.
    """
    rng = np.random.default_rng([seed, 101])
    length = 1.0
    width = float(rng.uniform(0.4, 1.0))
    thick = float(rng.uniform(0.04, 0.25))
    solid = mf.Manifold.cube((length, width, thick), center=True).translate((0, 0, thick / 2))
    wall_t = float(rng.uniform(0.03, 0.15))
    wall_h = float(rng.uniform(0.25, 1.0))
    wall_l = float(rng.uniform(0.3, 0.95)) * length
    wall_y = float(rng.uniform(-0.5, 0.5)) * (width - wall_t)
    wall = mf.Manifold.cube((wall_l, wall_t, wall_h + thick / 2), center=True)
    wall = wall.translate((0.0, wall_y, thick / 2 + (wall_h + thick / 2) / 2))
    if rng.random() < 0.5:  # a horizontal through-hole in the wall
        radius = float(rng.uniform(0.2, 0.4)) * min(wall_h, wall_l)
        bore = mf.Manifold.cylinder(
            4 * wall_t, radius, circular_segments=CIRCLE_SEGMENTS, center=True
        ).rotate((90.0, 0.0, 0.0))
        wall = wall - bore.translate((0.0, wall_y, thick + wall_h / 2))
    solid = solid + wall
    if rng.random() < 0.5:  # a second wall across the first (an L or a T)
        cross_l = float(rng.uniform(0.3, 0.9)) * width
        cross = mf.Manifold.cube((wall_t, cross_l, float(rng.uniform(0.2, 1.0)) * wall_h))
        x = float(rng.uniform(-0.45, 0.45)) * length
        solid = solid + cross.translate((x, -cross_l / 2, thick / 2))
    for x, y, radius in _hole_spots(rng, length, width, wall_y, wall_t):
        bore = mf.Manifold.cylinder(4 * thick, radius, circular_segments=CIRCLE_SEGMENTS)
        solid = solid - bore.translate((x, y, -thick))
    return _mesh(_place(solid, rng))


def _hole_spots(
    rng: np.random.Generator, length: float, width: float, wall_y: float, wall_t: float
) -> list[tuple[float, float, float]]:
    """Two non-overlapping hole centres and radii on the plate, clear of the first wall."""
    spots: list[tuple[float, float, float]] = []
    while len(spots) < 2:
        radius = float(rng.uniform(0.04, 0.2)) * width
        x = float(rng.uniform(-0.5, 0.5)) * (length - 3 * radius)
        y = float(rng.uniform(-0.5, 0.5)) * (width - 3 * radius)
        clear_of_wall = abs(y - wall_y) > radius + wall_t / 2 + 0.02
        clear_of_holes = all(math.hypot(x - a, y - b) > radius + c + 0.02 for a, b, c in spots)
        if clear_of_wall and clear_of_holes:
            spots.append((x, y, radius))
    return spots


def sphere_union(seed: int) -> trimesh.Trimesh:
    """A union of 3 to 7 overlapping spheres of different radii (one body)."""
    rng = np.random.default_rng([seed, 102])
    radii = rng.uniform(0.2, 0.6, size=int(rng.integers(3, 8)))
    centres = [np.zeros(3)]
    for k in range(1, len(radii)):
        j = int(rng.integers(0, k))
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        reach = (radii[j] + radii[k]) * float(rng.uniform(0.45, 0.9))
        centres.append(centres[j] + reach * direction)
    solid = mf.Manifold()
    for centre, radius in zip(centres, radii, strict=True):
        ball = mf.Manifold.sphere(float(radius), circular_segments=CIRCLE_SEGMENTS)
        solid = solid + ball.translate(tuple(float(c) for c in centre))
    return _mesh(_place(solid, rng, tilt=0.0))


def tube_bundle(seed: int, *, points: int = DESIGN_POINTS) -> trimesh.Trimesh:
    """3 to 7 upright thin-walled tubes side by side, some slightly tilted.

    Walls are 2 to 5 spacings thick and the gaps between tubes 2 to 6 spacings
    wide, for a cloud of ``points`` points sampled from the surface.
    """
    rng = np.random.default_rng([seed, 103])
    count = int(rng.integers(3, 8))
    radii = rng.uniform(0.08, 0.3, size=count)
    heights = rng.uniform(0.6, 1.2, size=count)
    area = float(np.sum(4.0 * np.pi * radii * heights))
    spacing = math.sqrt(area / points)  # the benchmark's unit (groundtruth.area_spacing)
    walls = rng.uniform(2.0, 5.0, size=count) * spacing
    centres = _pack_circles(rng, radii, rng.uniform(2.0, 6.0, size=count) * spacing)
    solid = mf.Manifold()
    for (x, y), radius, height, wall in zip(centres, radii, heights, walls, strict=True):
        outer = mf.Manifold.cylinder(height, radius, circular_segments=CIRCLE_SEGMENTS)
        inner = mf.Manifold.cylinder(
            height + 2.0, radius - wall, circular_segments=CIRCLE_SEGMENTS
        ).translate((0.0, 0.0, -1.0))
        tube = (outer - inner).translate((0.0, 0.0, float(rng.uniform(0.0, 0.3))))
        solid = solid + tube.translate((float(x), float(y), 0.0))
    return _mesh(_place(solid, rng, tilt=4.0))


def _pack_circles(
    rng: np.random.Generator, radii: NDArray[np.float64], gaps: NDArray[np.float64]
) -> list[tuple[float, float]]:
    """Centres for circles of ``radii`` placed close together, ``gaps[k]`` apart at least.

    Each circle is put at a random bearing from the previous ones, pushed out until
    it clears them all by its gap (so neighbours end up nearly touching).
    """
    placed: list[tuple[float, float]] = [(0.0, 0.0)]
    for k in range(1, len(radii)):
        bearing = float(rng.uniform(0.0, 2.0 * np.pi))
        direction = np.array([math.cos(bearing), math.sin(bearing)])
        distance = 0.0
        while True:
            x, y = distance * direction
            if all(
                math.hypot(x - a, y - b) >= radii[k] + radii[j] + gaps[k]
                for j, (a, b) in enumerate(placed)
            ):
                break
            distance += 0.1 * float(gaps[k])
        placed.append((float(x), float(y)))
    return placed


def twisted_extrusion(seed: int) -> trimesh.Trimesh:
    """A star of 3 to 7 arms (with a hole for most seeds) extruded with a twist and taper."""
    rng = np.random.default_rng([seed, 104])
    arms = int(rng.integers(3, 8))
    inner = float(rng.uniform(0.35, 0.8))
    angles = np.arange(2 * arms) * np.pi / arms
    radius = np.where(np.arange(2 * arms) % 2 == 0, 1.0, inner)
    star = np.column_stack([radius * np.cos(angles), radius * np.sin(angles)])
    contours = [star]
    if rng.random() < 0.7:
        hole = float(rng.uniform(0.15, 0.7)) * inner
        t = np.linspace(0.0, 2.0 * np.pi, CIRCLE_SEGMENTS, endpoint=False)[::-1]  # clockwise
        contours.append(np.column_stack([hole * np.cos(t), hole * np.sin(t)]))
    section = mf.CrossSection(contours)
    height = float(rng.uniform(0.8, 4.0))
    top = float(rng.uniform(0.5, 1.3))
    solid = mf.Manifold.extrude(
        section,
        height,
        n_divisions=128,
        twist_degrees=float(rng.uniform(60.0, 360.0)),
        scale_top=(top, top),
    )
    return _mesh(_place(solid, rng, tilt=10.0))


def linked_tori(seed: int) -> trimesh.Trimesh:
    """A chain of 2 or 3 interlinked tori (disjoint bodies), tilted as a whole.

    Torus k+1 is centred on the centre circle of torus k, in a plane turned about
    the chain's axis, so it passes through torus k's hole; the tube radii leave a
    clear gap between every two tori.
    """
    rng = np.random.default_rng([seed, 105])
    count = int(rng.integers(2, 4))
    while True:
        majors = rng.uniform(0.6, 1.0, size=count)
        planes = [0.0, 90.0, *rng.uniform(25.0, 65.0, size=count - 2)]
        centres = np.zeros((count, 3))
        centres[1:, 0] = np.cumsum(majors[:-1])
        circles = [_circle_points(c, r, a) for c, r, a in zip(centres, majors, planes, strict=True)]
        gap = min(
            float(np.min(np.linalg.norm(circles[i][:, None] - circles[j][None], axis=2)))
            for i in range(count)
            for j in range(i + 1, count)
        )
        if gap > 0.2 * float(majors.min()):
            break
    solid = mf.Manifold()
    for centre, major, plane in zip(centres, majors, planes, strict=True):
        minor = float(rng.uniform(0.25, 0.42)) * min(gap, float(major))
        ring = mf.CrossSection.circle(minor, circular_segments=CIRCLE_SEGMENTS // 2)
        torus = mf.Manifold.revolve(ring.translate((float(major), 0.0)), CIRCLE_SEGMENTS)
        torus = torus.rotate((float(plane), 0.0, 0.0))
        solid = solid + torus.translate(tuple(float(c) for c in centre))
    return _mesh(_place(solid, rng, tilt=50.0))


def _circle_points(
    centre: NDArray[np.float64], radius: float, plane: float, samples: int = 720
) -> NDArray[np.float64]:
    """(samples, 3) points of a circle in the xy plane turned by ``plane`` degrees about x."""
    t = np.linspace(0.0, 2.0 * np.pi, samples, endpoint=False)
    turn = math.radians(plane)
    c, s = radius * np.cos(t), radius * np.sin(t)
    return np.asarray(centre + np.column_stack([c, s * math.cos(turn), s * math.sin(turn)]))


#: Every family, by name: ``GENERATORS[name](seed)`` is a watertight mesh, +z up.
GENERATORS: dict[str, Callable[[int], trimesh.Trimesh]] = {
    "plate": cad_plate,
    "spheres": sphere_union,
    "tubes": tube_bundle,
    "twist": twisted_extrusion,
    "tori": linked_tori,
}


def procedural_mesh(family: str, seed: int) -> trimesh.Trimesh:
    """The mesh of family ``family`` (a key of :data:`GENERATORS`) for ``seed``."""
    if family not in GENERATORS:
        raise ValueError(f"family must be one of {', '.join(GENERATORS)}, got {family!r}")
    return GENERATORS[family](seed)
