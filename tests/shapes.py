"""Synthetic clouds with exact cross-sections: sphere, torus, tubes, two bodies, holed box."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Points = NDArray[np.float64]


@dataclass(frozen=True)
class Section:
    """The exact cross-section of a shape at one height.

    Attributes
    ----------
    outer : int
        Number of outer rings.
    holes : int
        Number of hole rings.
    area : float
        Net area (outer minus holes).
    ring_areas : tuple of float
        Unsigned area of every ring, sorted decreasingly.
    """

    outer: int
    holes: int
    area: float
    ring_areas: tuple[float, ...]


@dataclass(frozen=True)
class Shape:
    """A seeded surface sample with its exact sections.

    Attributes
    ----------
    name : str
        The case's name (used as the test id).
    points : (n, 3) float64
        The cloud, build direction +z.
    section : callable(z) -> Section or None
        The exact section at height z; None where the answer is ambiguous for a slab
        (near caps, poles and the top or bottom of a body).
    """

    name: str
    points: Points
    section: Callable[[float], Section | None]


def _disk(radius: float) -> float:
    return math.pi * radius * radius


def _rings(outer: list[float], holes: list[float]) -> Section:
    return Section(
        outer=len(outer),
        holes=len(holes),
        area=sum(outer) - sum(holes),
        ring_areas=tuple(sorted(outer + holes, reverse=True)),
    )


def _split(rng: np.random.Generator, n: int, areas: list[float]) -> list[int]:
    """Split ``n`` samples over surface patches in proportion to their areas."""
    weights = np.asarray(areas) / sum(areas)
    return [int(c) for c in rng.multinomial(n, weights)]


def _sphere(rng: np.random.Generator, n: int, center: Points, radius: float) -> Points:
    directions = rng.normal(size=(n, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    return np.asarray(center + radius * directions)


def _cylinder_wall(rng: np.random.Generator, n: int, radius: float, z0: float, z1: float) -> Points:
    theta = rng.uniform(0.0, 2.0 * math.pi, n)
    z = rng.uniform(z0, z1, n)
    return np.column_stack([radius * np.cos(theta), radius * np.sin(theta), z])


def _annulus(rng: np.random.Generator, n: int, inner: float, outer: float, z: float) -> Points:
    theta = rng.uniform(0.0, 2.0 * math.pi, n)
    rho = np.sqrt(rng.uniform(inner * inner, outer * outer, n))
    return np.column_stack([rho * np.cos(theta), rho * np.sin(theta), np.full(n, z)])


def _torus(rng: np.random.Generator, n: int, major: float, minor: float) -> Points:
    """Area-uniform torus about z (the tube angle is weighted by the local radius)."""
    chunks: list[Points] = []
    have = 0
    while have < n:
        phi = rng.uniform(0.0, 2.0 * math.pi, 2 * n)
        keep = rng.uniform(0.0, major + minor, 2 * n) < major + minor * np.cos(phi)
        phi = phi[keep]
        theta = rng.uniform(0.0, 2.0 * math.pi, len(phi))
        rho = major + minor * np.cos(phi)
        chunks.append(
            np.column_stack([rho * np.cos(theta), rho * np.sin(theta), minor * np.sin(phi)])
        )
        have += len(phi)
    return np.concatenate(chunks)[:n]


def thin_density(rng: np.random.Generator, points: Points, ratio: float, n: int) -> Points:
    """Keep ``n`` points with a density falling smoothly by ``ratio`` from +x to -x.

    The acceptance is ``ratio ** (s - 1)`` with ``s`` in [0, 1] the scaled x, so the
    densest and sparsest ends differ by exactly ``ratio``.
    """
    x = points[:, 0]
    s = (x - x.min()) / np.ptp(x)
    kept = points[rng.random(len(points)) < ratio ** (s - 1.0)]
    if len(kept) < n:
        raise ValueError(f"only {len(kept)} points survive thinning, {n} wanted")
    return np.asarray(kept[rng.permutation(len(kept))[:n]])


def sphere(n: int = 30_000, *, seed: int = 11, radius: float = 1.0) -> Shape:
    """A sphere at the origin: one ring of area pi (a^2 - z^2) away from the poles."""
    rng = np.random.default_rng(seed)
    points = _sphere(rng, n, np.zeros(3), radius)

    def section(z: float) -> Section | None:
        if abs(z) > 0.8 * radius:
            return None
        return _rings([_disk(math.sqrt(radius**2 - z * z))], [])

    return Shape("sphere", points, section)


def torus(n: int = 40_000, *, seed: int = 12, major: float = 1.0, minor: float = 0.4) -> Shape:
    """A torus about z, sliced across its hole: an annulus of area 4 pi R w."""
    rng = np.random.default_rng(seed)
    points = _torus(rng, n, major, minor)

    def section(z: float) -> Section | None:
        if abs(z) > 0.7 * minor:
            return None
        w = math.sqrt(minor * minor - z * z)
        return _rings([_disk(major + w)], [_disk(major - w)])

    return Shape("torus", points, section)


def tube(
    n: int = 40_000,
    *,
    seed: int = 13,
    outer: float = 1.0,
    inner: float = 0.6,
    height: float = 2.0,
    name: str = "tube",
) -> Shape:
    """A closed thick-walled tube: coaxial cylinders with annular caps (an annulus)."""
    rng = np.random.default_rng(seed)
    cap = math.pi * (outer * outer - inner * inner)
    counts = _split(rng, n, [2 * math.pi * outer * height, 2 * math.pi * inner * height, cap, cap])
    points = np.concatenate(
        [
            _cylinder_wall(rng, counts[0], outer, 0.0, height),
            _cylinder_wall(rng, counts[1], inner, 0.0, height),
            _annulus(rng, counts[2], inner, outer, 0.0),
            _annulus(rng, counts[3], inner, outer, height),
        ]
    )

    def section(z: float) -> Section | None:
        if not 0.15 * height <= z <= 0.85 * height:
            return None
        return _rings([_disk(outer)], [_disk(inner)])

    return Shape(name, points, section)


def two_bodies(n: int = 40_000, *, seed: int = 14) -> Shape:
    """Two separate spheres (radii 1 and 0.8, gap 1): two outer rings."""
    rng = np.random.default_rng(seed)
    radii = (1.0, 0.8)
    centers = (np.array([-1.5, 0.0, 0.0]), np.array([1.3, 0.2, 0.0]))
    counts = _split(rng, n, [r * r for r in radii])
    points = np.concatenate(
        [_sphere(rng, c, center, r) for c, center, r in zip(counts, centers, radii, strict=True)]
    )

    def section(z: float) -> Section | None:
        if abs(z) > 0.6:
            return None
        return _rings([_disk(math.sqrt(r * r - z * z)) for r in radii], [])

    return Shape("two-bodies", points, section)


def holed_box(
    n: int = 40_000,
    *,
    seed: int = 15,
    half_x: float = 1.0,
    half_y: float = 0.7,
    height: float = 1.0,
    hole: float = 0.35,
) -> Shape:
    """A box with a cylindrical through-hole along z: a rectangle minus a disk."""
    rng = np.random.default_rng(seed)
    face = 4 * half_x * half_y - _disk(hole)
    areas = [
        2 * half_y * height,  # x = +half_x
        2 * half_y * height,  # x = -half_x
        2 * half_x * height,  # y = +half_y
        2 * half_x * height,  # y = -half_y
        face,  # top
        face,  # bottom
        2 * math.pi * hole * height,  # hole wall
    ]
    counts = _split(rng, n, areas)
    parts = []
    for sign, count in zip((1.0, -1.0), counts[0:2], strict=True):
        parts.append(
            np.column_stack(
                [
                    np.full(count, sign * half_x),
                    rng.uniform(-half_y, half_y, count),
                    rng.uniform(0.0, height, count),
                ]
            )
        )
    for sign, count in zip((1.0, -1.0), counts[2:4], strict=True):
        parts.append(
            np.column_stack(
                [
                    rng.uniform(-half_x, half_x, count),
                    np.full(count, sign * half_y),
                    rng.uniform(0.0, height, count),
                ]
            )
        )
    for z, count in zip((height, 0.0), counts[4:6], strict=True):
        xy = np.empty((0, 2))
        while len(xy) < count:
            candidates = rng.uniform([-half_x, -half_y], [half_x, half_y], (2 * count + 16, 2))
            xy = np.vstack([xy, candidates[np.hypot(*candidates.T) > hole]])
        parts.append(np.column_stack([xy[:count], np.full(count, z)]))
    parts.append(_cylinder_wall(rng, counts[6], hole, 0.0, height))
    points = np.concatenate(parts)

    def section(z: float) -> Section | None:
        if not 0.15 * height <= z <= 0.85 * height:
            return None
        return _rings([4 * half_x * half_y], [_disk(hole)])

    return Shape("holed-box", points, section)


def varying_density_tube(n: int = 30_000, *, seed: int = 16, ratio: float = 10.0) -> Shape:
    """The thick tube, its density falling 10x from +x to -x (must not fragment)."""
    dense = tube(int(n * 4), seed=seed)
    rng = np.random.default_rng(seed + 100)
    points = thin_density(rng, dense.points, ratio, n)
    return Shape("tube-density-10x", points, dense.section)


def thin_pipe(n: int = 40_000, *, seed: int = 17, walls: float = 3.0) -> Shape:
    """A closed pipe whose walls are only ``walls`` point spacings apart.

    Radii 1 and ``1 - gap`` with gap = ``walls`` times the expected spacing of the
    sample (the spacing is measured after sampling and the shape rebuilt once), so
    the inner wall must come out as a hole, not be merged with the outer one.
    """
    outer, height = 1.0, 2.0
    # Median nearest-neighbour distance of a uniform sample is ~ 0.56 / sqrt(density).
    area = 2 * math.pi * outer * height * 2
    spacing = 0.56 / math.sqrt(n / area)
    gap = walls * spacing
    return tube(n, seed=seed, outer=outer, inner=outer - gap, height=height, name="thin-pipe")


#: Every exact case, by name.
SHAPES: dict[str, Callable[[], Shape]] = {
    "sphere": sphere,
    "torus": torus,
    "tube": tube,
    "two-bodies": two_bodies,
    "holed-box": holed_box,
}
