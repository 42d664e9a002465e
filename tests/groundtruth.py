"""Ground truth for slicing: seeded mesh samples, exact mesh sections, per-layer scores."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import reduce
from pathlib import Path

import numpy as np
import shapely
import trimesh
from numpy.typing import NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree
from shapely.geometry import LinearRing, MultiPolygon, Polygon
from shapely.geometry.base import BaseGeometry

from slicer_core.result import Layer, SliceResult

#: The real models used for ground truth: file in ``../shared/data`` and up axis.
MODELS: dict[str, tuple[str, int]] = {
    "horse": ("horse.ply", 2),
    "fertility": ("fertility.off", 1),
    "cat": ("cat.off", 2),
}

_EMPTY = Polygon()


# --------------------------------------------------------------------------- frames


def up_rotation(up: int) -> NDArray[np.float64]:
    """The proper rotation that takes axis ``up`` (0, 1 or 2) onto +z.

    Apply it to both the cloud and the mesh (``points @ R.T``); the pipeline is then
    run with ``build_direction=(0, 0, 1)``, whose slicing-plane frame is plain x, y.
    """
    if up == 2:
        return np.eye(3)
    if up == 1:  # (x, y, z) -> (x, -z, y)
        return np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    if up == 0:  # (x, y, z) -> (y, z, x)
        return np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    raise ValueError(f"up must be 0, 1 or 2, got {up!r}")


def load_mesh(path: str | Path, *, up: int = 2) -> trimesh.Trimesh:
    """Load a mesh (vertices merged) and rotate it so that its axis ``up`` becomes +z."""
    mesh = trimesh.load(str(path), process=True, force="mesh")
    if up != 2:
        matrix = np.eye(4)
        matrix[:3, :3] = up_rotation(up)
        mesh.apply_transform(matrix)
    return mesh


def load_model(data_dir: str | Path, name: str) -> trimesh.Trimesh:
    """One of :data:`MODELS`, loaded from ``data_dir`` with its up axis turned onto +z."""
    file, up = MODELS[name]
    return load_mesh(Path(data_dir) / file, up=up)


# --------------------------------------------------------------------------- sampling


def sample_surface(
    mesh: trimesh.Trimesh,
    n: int,
    *,
    seed: int,
    density: float | None = None,
    density_axis: Sequence[float] = (1.0, 1.0, 1.0),
    noise: float = 0.0,
) -> NDArray[np.float64]:
    """Seeded, area-weighted samples of a mesh surface.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        The surface.
    n : int
        Number of points returned.
    seed : int
        Seed of ``np.random.default_rng``; the same seed gives the same points.
    density : float, optional
        When given, the density varies smoothly across the model with
        ``max / min == density``: the local density is ``density ** s`` where ``s`` in
        [0, 1] is the position along ``density_axis``, scaled over the mesh's extent
        (rejection sampling, so the extremes are reached at the extreme vertices).
    density_axis : (3,) float
        Direction of the density gradient (default: the main diagonal, so that the
        density varies both within a layer and from layer to layer).
    noise : float
        Standard deviation of isotropic Gaussian noise added to every coordinate.

    Returns
    -------
    (n, 3) float64
    """
    rng = np.random.default_rng(seed)
    triangles = np.asarray(mesh.triangles, dtype=np.float64)
    areas = np.asarray(mesh.area_faces, dtype=np.float64)
    probabilities = areas / areas.sum()

    def draw(count: int) -> NDArray[np.float64]:
        faces = rng.choice(len(triangles), size=count, p=probabilities)
        u, v = rng.random((2, count))
        flip = u + v > 1.0
        u[flip], v[flip] = 1.0 - u[flip], 1.0 - v[flip]
        a, b, c = triangles[faces, 0], triangles[faces, 1], triangles[faces, 2]
        return np.asarray(a + u[:, None] * (b - a) + v[:, None] * (c - a))

    if density is None or density == 1.0:
        points = draw(n)
    else:
        if density < 1.0:
            raise ValueError(f"density is the ratio max/min and must be >= 1, got {density}")
        axis = np.asarray(density_axis, dtype=np.float64)
        axis = axis / np.linalg.norm(axis)
        along = np.asarray(mesh.vertices) @ axis
        low, span = float(along.min()), float(np.ptp(along))
        chunks: list[NDArray[np.float64]] = []
        have = 0
        while have < n:
            candidates = draw(max(4 * (n - have), 1024))
            s = np.clip((candidates @ axis - low) / span, 0.0, 1.0)
            keep = rng.random(len(candidates)) < density ** (s - 1.0)
            chunks.append(candidates[keep])
            have += int(keep.sum())
        points = np.concatenate(chunks)[:n]
    if noise > 0.0:
        points = points + rng.normal(scale=noise, size=points.shape)
    return np.ascontiguousarray(points)


def sample_patchy(
    mesh: trimesh.Trimesh,
    n: int,
    *,
    seed: int,
    ratio: float = 8.0,
    cells: int = 40,
    sparse_share: float = 0.5,
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Seeded surface samples whose areal density drops ``ratio`` times in random patches.

    The surface is cut into the Voronoi cells (nearest seed in 3D) of ``cells`` seeds
    drawn on it; each cell is sparse with probability ``sparse_share`` (at least one
    sparse and one dense cell). A sparse cell keeps a point with probability
    ``1 / ratio``, a dense one keeps every point: the density jumps by exactly
    ``ratio`` across a cell border, with no transition (occlusion, a dark patch).

    Parameters
    ----------
    mesh : trimesh.Trimesh
        The surface.
    n : int
        Number of points returned.
    seed : int
        Seed of ``np.random.default_rng``.
    ratio : float
        Dense-to-sparse areal density ratio, >= 1.
    cells : int
        Number of Voronoi seeds, >= 2.
    sparse_share : float
        Probability that a cell is sparse, in (0, 1).

    Returns
    -------
    points : (n, 3) float64
    sparse : (n,) bool
        True for the points of sparse cells.
    """
    if ratio < 1.0 or cells < 2 or not 0.0 < sparse_share < 1.0:
        raise ValueError(f"need ratio >= 1, cells >= 2, 0 < sparse_share < 1: {ratio, cells}")
    rng = np.random.default_rng([seed, 2])
    seeds = sample_surface(mesh, cells, seed=seed + 7_919)
    is_sparse = rng.random(cells) < sparse_share
    is_sparse[:2] = [True, False]
    tree = cKDTree(seeds)
    keep_probability = np.where(is_sparse, 1.0 / ratio, 1.0)
    chunks: list[NDArray[np.float64]] = []
    flags: list[NDArray[np.bool_]] = []
    have, draw = 0, 0
    while have < n:
        candidates = sample_surface(mesh, max(2 * (n - have), 1024), seed=seed + 104_729 * draw)
        draw += 1
        cell = tree.query(candidates)[1]
        keep = rng.random(len(candidates)) < keep_probability[cell]
        chunks.append(candidates[keep])
        flags.append(is_sparse[cell[keep]])
        have += int(keep.sum())
    return np.concatenate(chunks)[:n], np.concatenate(flags)[:n]


def area_spacing(mesh: trimesh.Trimesh, n: int) -> float:
    """``sqrt(area / n)``: the side of the square each of ``n`` surface samples covers.

    The benchmark's unit of the point spacing s (issue 9's t/s figures use it): for
    uniform random samples it is about 2.1 times the median nearest-neighbour
    distance (:func:`median_spacing`).
    """
    return math.sqrt(float(mesh.area) / n)


def median_spacing(points: NDArray[np.float64]) -> float:
    """Median distance from a point to its nearest distinct neighbour (the benchmark's unit).

    The tests' own definition, so that the unit does not move with the pipeline's
    spacing estimate.
    """
    unique = np.unique(np.asarray(points, dtype=np.float64), axis=0)
    distances, _ = cKDTree(unique).query(unique, k=2)
    return float(np.median(distances[:, 1]))


def layer_heights(points: NDArray[np.float64], layers: int) -> NDArray[np.float64]:
    """Slab centres of ``layers`` equal slabs between the lowest and highest z."""
    z = np.asarray(points, dtype=np.float64)[:, 2]
    low, high = float(z.min()), float(z.max())
    return low + (np.arange(layers) + 0.5) * (high - low) / layers


@dataclass(frozen=True)
class Case:
    """A sampled model with the exact sections at the pipeline's layer heights.

    Attributes
    ----------
    name : str
        Model name (a key of :data:`MODELS` or free text).
    mesh : trimesh.Trimesh
        The mesh, up axis already on +z.
    points : (n, 3) float64
        The cloud (same frame as ``mesh``): slice with ``build_direction=(0, 0, 1)``.
    spacing : float
        Point spacing of the noise-free cloud, the unit of distances.
    heights : (layers,) float64
        Slab centres, as the pipeline computes them with ``layers=N``.
    truths : list of shapely geometry
        The exact section at each height.
    """

    name: str
    mesh: trimesh.Trimesh
    points: NDArray[np.float64]
    spacing: float
    heights: NDArray[np.float64]
    truths: list[BaseGeometry]


def build_case(
    mesh: trimesh.Trimesh,
    *,
    name: str,
    points: int = 100_000,
    layers: int = 40,
    seed: int = 0,
    density: float | None = None,
    noise: float = 0.0,
) -> Case:
    """Sample ``mesh`` (up axis on +z) and cut its exact sections at the layer heights.

    ``noise`` is the Gaussian sigma in units of the noise-free cloud's spacing.
    """
    from slicer_core.spacing import point_spacing

    cloud = sample_surface(mesh, points, seed=seed, density=density)
    spacing = point_spacing(cloud)
    if noise > 0.0:
        rng = np.random.default_rng([seed, 1])
        cloud = cloud + rng.normal(scale=noise * spacing, size=cloud.shape)
    heights = layer_heights(cloud, layers)
    return Case(name, mesh, cloud, spacing, heights, mesh_sections(mesh, heights))


# --------------------------------------------------------------------------- sections


def mesh_sections(
    mesh: trimesh.Trimesh, heights: Sequence[float] | NDArray[np.float64], *, up: int = 2
) -> list[BaseGeometry]:
    """Exact sections of a mesh at ``heights`` along axis ``up``.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        A closed mesh (open meshes give only their closed section rings).
    heights : (k,) float
        Heights along the up axis, in the mesh's own frame.
    up : int
        The mesh's up axis (0, 1, 2). Other than 2, the mesh is first rotated by
        :func:`up_rotation`; the cloud must be rotated the same way so that both
        share the frame of ``build_direction=(0, 0, 1)`` (contour xy = input x, y).

    Returns
    -------
    list of shapely Polygon or MultiPolygon
        The region inside the section rings by the even-odd rule (outer rings minus
        holes), one per height; an empty Polygon where the plane misses the mesh.
    """
    if up != 2:
        matrix = np.eye(4)
        matrix[:3, :3] = up_rotation(up)
        mesh = mesh.copy()
        mesh.apply_transform(matrix)
    heights = np.asarray(heights, dtype=np.float64)
    lines, transforms, _ = trimesh.intersections.mesh_multiplane(
        mesh, [0.0, 0.0, 0.0], [0.0, 0.0, 1.0], heights
    )
    tolerance = 1e-9 * float(np.linalg.norm(mesh.extents))
    sections: list[BaseGeometry] = []
    for segments_2d, transform in zip(lines, transforms, strict=True):
        segments = np.asarray(segments_2d, dtype=np.float64).reshape(-1, 2)
        if len(segments) == 0:
            sections.append(_EMPTY)
            continue
        # Back to 3D (the plane's 2D frame is not promised to be plain x, y).
        flat = np.column_stack([segments, np.zeros(len(segments)), np.ones(len(segments))])
        xy = (flat @ np.asarray(transform).T)[:, :2]
        sections.append(_rings_region(xy.reshape(-1, 2, 2), tolerance))
    return sections


def _rings_region(segments: NDArray[np.float64], tolerance: float) -> BaseGeometry:
    """Even-odd region of the closed rings formed by ``(m, 2, 2)`` segments."""
    ends = segments.reshape(-1, 2)
    # The two faces sharing a mesh edge compute its crossing separately: weld ends.
    pairs = cKDTree(ends).query_pairs(tolerance, output_type="ndarray")
    graph = coo_matrix(
        (np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(ends), len(ends))
    )
    _, labels = connected_components(graph, directed=False)
    welded = np.zeros((labels.max() + 1, 2))
    welded[labels] = ends
    edges = labels.reshape(-1, 2)
    edges = edges[edges[:, 0] != edges[:, 1]]
    edges = np.unique(np.sort(edges, axis=1), axis=0)
    faces = shapely.polygonize(shapely.linestrings(welded[edges]))
    rings = [Polygon(face.exterior) for face in getattr(faces, "geoms", [])]
    if not rings:
        return _EMPTY
    # Each ring bounds exactly one face of the arrangement; XOR gives even-odd.
    return shapely.make_valid(reduce(shapely.symmetric_difference, rings))


def ring_count(region: BaseGeometry) -> int:
    """Number of rings (exteriors and interiors) of a polygonal region."""
    return sum(1 + len(polygon.interiors) for polygon in polygons_of(region))


def polygons_of(region: BaseGeometry) -> list[Polygon]:
    """The non-empty polygons of a (Multi)Polygon or GeometryCollection."""
    if region.is_empty:
        return []
    if isinstance(region, Polygon):
        return [region]
    if isinstance(region, MultiPolygon):
        return [p for p in region.geoms if not p.is_empty]
    return [p for g in getattr(region, "geoms", []) for p in polygons_of(g)]


# --------------------------------------------------------------------------- scores


def layer_region(layer: Layer) -> BaseGeometry:
    """The region of a layer's closed contours by the even-odd rule (outer minus holes)."""
    rings = []
    for contour in layer.contours:
        if contour.closed and len(contour.points) >= 3:
            polygon = Polygon(np.asarray(contour.points))
            rings.append(polygon if polygon.is_valid else shapely.make_valid(polygon))
    if not rings:
        return _EMPTY
    region = reduce(shapely.symmetric_difference, rings)
    return region if region.is_valid else shapely.make_valid(region)


@dataclass(frozen=True)
class LayerScore:
    """How one layer compares with the exact section.

    Attributes
    ----------
    index, z : int, float
        The layer.
    iou : float
        Area intersection over union (1.0 when both are empty).
    contours : int
        Closed contours produced.
    open_contours : int
        Contours the tracer could not close.
    truth_rings : int
        Rings (exteriors + interiors) of the exact section.
    boundary_distance : float
        Mean distance from the produced boundary (every closed ring, densified to
        spacing / 4) to the true boundary, in point spacings; NaN if either is empty.
    boundary_samples : int
        Number of densified boundary points behind ``boundary_distance``.
    truth_distance, truth_samples : float, int
        The other way round: from the true boundary (densified) to the produced one.
        Large when a part of the section has no contour near it; a ring that retraces
        the boundary back and forth scores well on ``boundary_distance`` but not on IoU.
    open_distance, open_samples : float, int
        Like ``boundary_distance`` but over every contour, open ones included (they
        are still in the result and in its CLI export, as open polylines).
    simple_rings : int
        Closed contours whose ring is simple (``LinearRing.is_simple``).
    area, truth_area : float
        Net areas (outer minus holes).
    """

    index: int
    z: float
    iou: float
    contours: int
    open_contours: int
    truth_rings: int
    boundary_distance: float
    boundary_samples: int
    truth_distance: float
    truth_samples: int
    open_distance: float
    open_samples: int
    simple_rings: int
    area: float
    truth_area: float

    @property
    def count_match(self) -> bool:
        """True when the closed-contour count equals the truth's ring count."""
        return self.contours == self.truth_rings

    def describe(self) -> str:
        """One line for reports."""
        return (
            f"layer {self.index:3d} z={self.z:+.5g} IoU={self.iou:.4f} "
            f"contours={self.contours} (+{self.open_contours} open) truth={self.truth_rings} "
            f"dist={self.boundary_distance:.3f} sp back={self.truth_distance:.3f} sp "
            f"with-open={self.open_distance:.3f} sp "
            f"simple={self.simple_rings}/{self.contours} "
            f"area={self.area:.5g} truth={self.truth_area:.5g}"
        )


def compare_layer(layer: Layer, truth: BaseGeometry, spacing: float) -> LayerScore:
    """Score one layer against the exact section ``truth`` (see :class:`LayerScore`)."""
    region = layer_region(layer)
    closed = [c for c in layer.contours if c.closed and len(c.points) >= 3]
    union = float(shapely.union(region, truth).area)
    iou = 1.0 if union == 0.0 else float(shapely.intersection(region, truth).area) / union
    simple = sum(bool(LinearRing(np.asarray(c.points)).is_simple) for c in closed)
    ours = _polylines(layer)
    exact = [shapely.get_coordinates(p) for p in shapely.get_parts(truth.boundary)]
    distance, samples = _mean_distance(ours, exact, spacing)
    coverage, truth_samples = _mean_distance(exact, ours, spacing)
    opened = _open_polylines(layer)
    with_open, open_samples = _mean_distance(ours + opened, exact, spacing)
    return LayerScore(
        index=layer.index,
        z=layer.z,
        iou=iou,
        contours=len(closed),
        open_contours=len(layer.contours) - len(closed),
        truth_rings=ring_count(truth),
        boundary_distance=distance,
        boundary_samples=samples,
        truth_distance=coverage,
        truth_samples=truth_samples,
        open_distance=with_open,
        open_samples=open_samples,
        simple_rings=simple,
        area=float(region.area),
        truth_area=float(truth.area),
    )


def _polylines(layer: Layer) -> list[NDArray[np.float64]]:
    """The closed rings of a layer as polylines (repeating their first point).

    Open contours are the pipeline's own "this is not a section" reports (a class
    that would not close, a patch lying in the slab); they bound nothing that is
    printed, and IoU and the contour count already charge for a missing ring, so
    the boundary distance is measured on the printable boundary only.
    """
    lines = []
    for contour in layer.contours:
        points = np.asarray(contour.points, dtype=np.float64)
        if contour.closed and len(points) >= 3:
            lines.append(np.vstack([points, points[:1]]))
    return lines


def _open_polylines(layer: Layer) -> list[NDArray[np.float64]]:
    """The open contours of a layer (what a printer would still receive as polylines)."""
    return [
        np.asarray(c.points, dtype=np.float64)
        for c in layer.contours
        if not c.closed and len(c.points) >= 2
    ]


def _mean_distance(
    source: list[NDArray[np.float64]], target: list[NDArray[np.float64]], spacing: float
) -> tuple[float, int]:
    """Mean distance (in spacings) from ``source`` polylines, densified, to ``target``."""
    source = [line for line in source if len(line) >= 2]
    target = [line for line in target if len(line) >= 2]
    if not source or not target:
        return math.nan, 0
    dense = shapely.segmentize([shapely.linestrings(line) for line in source], spacing / 4.0)
    samples = shapely.points(np.concatenate([shapely.get_coordinates(g) for g in dense]))
    segments = np.concatenate(
        [shapely.linestrings(np.stack([line[:-1], line[1:]], axis=1)) for line in target]
    )
    tree = shapely.STRtree(segments)
    _, distances = tree.query_nearest(samples, return_distance=True, all_matches=False)
    return float(np.mean(distances)) / spacing, len(samples)


@dataclass(frozen=True)
class Summary:
    """Whole-result figures against ground truth.

    Attributes
    ----------
    mean_iou : float
        Mean of the per-layer IoU.
    count_match : float
        Fraction of layers whose closed-contour count equals the truth's ring count.
    simple_fraction : float
        Fraction of closed contours that are simple rings (1.0 when there are none).
    boundary_distance : float
        Mean produced-to-true boundary distance in spacings, pooled over every
        densified boundary point of every layer (each unit of length weighs the same).
    truth_distance : float
        The same from the true boundary to the produced one (diagnostic).
    open_distance : float
        ``boundary_distance`` with the open contours counted too.
    open_contours : int
        Contours the tracer could not close, all layers together.
    layers : tuple of LayerScore
        The per-layer scores, in layer order.
    """

    mean_iou: float
    count_match: float
    simple_fraction: float
    boundary_distance: float
    truth_distance: float
    open_distance: float
    open_contours: int
    layers: tuple[LayerScore, ...]

    def worst(self, k: int = 5) -> list[LayerScore]:
        """The ``k`` layers with the lowest IoU."""
        return sorted(self.layers, key=lambda s: (s.iou, s.index))[:k]

    def describe(self) -> str:
        """One line for reports."""
        return (
            f"mean IoU {self.mean_iou:.4f}  count match {100 * self.count_match:.1f}%  "
            f"simple {100 * self.simple_fraction:.1f}%  "
            f"boundary {self.boundary_distance:.3f} spacing (back {self.truth_distance:.3f}, "
            f"with open contours {self.open_distance:.3f})  "
            f"open {self.open_contours}"
        )


def evaluate(
    result: SliceResult | Sequence[Layer],
    truths: Sequence[BaseGeometry],
    spacing: float,
    *,
    heights: Sequence[float] | NDArray[np.float64] | None = None,
) -> Summary:
    """Compare every layer of ``result`` with the exact sections ``truths``.

    Parameters
    ----------
    result : SliceResult or sequence of Layer
        What the pipeline (``build_direction=(0, 0, 1)``) or a peer produced.
    truths : sequence of shapely geometry
        One exact section per layer, from :func:`mesh_sections`.
    spacing : float
        Point spacing of the cloud; distances are reported in these units.
    heights : (k,) float, optional
        The heights the truths were cut at; checked against ``result.layers[i].z``.

    Raises
    ------
    ValueError
        When the layer count or the heights disagree.
    """
    layers = tuple(result.layers) if isinstance(result, SliceResult) else tuple(result)
    if len(layers) != len(truths):
        raise ValueError(f"{len(layers)} layers but {len(truths)} truths")
    if heights is not None:
        heights = np.asarray(heights, dtype=np.float64)
        produced = np.array([layer.z for layer in layers])
        span = float(np.ptp(heights)) if len(heights) > 1 else 1.0
        if len(heights) != len(produced) or not np.allclose(
            produced, heights, rtol=0.0, atol=1e-6 * span
        ):
            raise ValueError(
                f"layer heights differ from the truth's: max |dz| = "
                f"{np.max(np.abs(produced - heights)):.3g}"
            )
    scores = tuple(
        compare_layer(layer, truth, spacing) for layer, truth in zip(layers, truths, strict=True)
    )
    closed = sum(s.contours for s in scores)
    samples = sum(s.boundary_samples for s in scores)
    pooled = sum(s.boundary_distance * s.boundary_samples for s in scores if s.boundary_samples)
    truth_samples = sum(s.truth_samples for s in scores)
    back = sum(s.truth_distance * s.truth_samples for s in scores if s.truth_samples)
    open_samples = sum(s.open_samples for s in scores)
    with_open = sum(s.open_distance * s.open_samples for s in scores if s.open_samples)
    return Summary(
        mean_iou=float(np.mean([s.iou for s in scores])) if scores else math.nan,
        count_match=float(np.mean([s.count_match for s in scores])) if scores else math.nan,
        simple_fraction=1.0 if closed == 0 else sum(s.simple_rings for s in scores) / closed,
        boundary_distance=pooled / samples if samples else math.nan,
        truth_distance=back / truth_samples if truth_samples else math.nan,
        open_distance=with_open / open_samples if open_samples else math.nan,
        open_contours=sum(s.open_contours for s in scores),
        layers=scores,
    )
