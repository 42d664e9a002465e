"""Compounded projection of a slab: project_slab, merge_close, _nearest_column_neighbour."""

from __future__ import annotations

import numpy as np
import pytest

from slicer_core.errors import ParameterError
from slicer_core.parameters import ResolvedParameters
from slicer_core.projection import (
    _eigenvector,
    _nearest_column_neighbour,
    _two_least_eigenvalues,
    layer_projection,
    merge_close,
    merge_groups,
    project_points,
    project_slab,
)

METHODS = ("compound", "vertical", "virtual-edge")


def _rows(points: np.ndarray) -> set[tuple[float, float]]:
    return {(float(x), float(y)) for x, y in points}


def _brute_nearest_column_neighbour(
    queries: np.ndarray, candidates: np.ndarray, radius: float
) -> np.ndarray:
    result = np.full(len(queries), -1)
    for i, query in enumerate(queries):
        dxy = np.hypot(*(candidates[:, :2] - query[:2]).T)
        inside = np.flatnonzero(dxy <= radius)
        if len(inside):
            d3 = np.linalg.norm(candidates[inside] - query, axis=1)
            result[i] = inside[np.argmin(d3)]
    return result


def test_unknown_method_is_refused_by_name() -> None:
    with pytest.raises(ParameterError, match="'sideways'"):
        project_slab(np.zeros((2, 3)), 0.0, method="sideways", column_radius=1.0)


@pytest.mark.parametrize("method", METHODS)
def test_empty_slab_gives_no_points(method: str) -> None:
    projected = project_slab(np.zeros((0, 3)), 1.0, method=method, column_radius=1.0)
    assert projected.shape == (0, 2)


@pytest.mark.parametrize(
    ("upper", "lower", "height", "expected"),
    [
        ((0.0, 0.0, 1.0), (0.0, 0.0, -1.0), 0.0, (0.0, 0.0)),  # same xy
        ((2.5, -1.0, 0.75), (2.5, -1.0, 0.25), 0.5, (2.5, -1.0)),
        ((0.0, 0.0, 1.0), (1.0, 0.0, -1.0), 0.0, (0.5, 0.0)),  # midway
        ((0.0, 0.0, 1.0), (1.0, 0.0, -1.0), 0.5, (0.25, 0.0)),  # a quarter of the way
        ((1.0, 2.0, 0.5), (3.0, -2.0, -1.5), 0.0, (1.5, 1.0)),
    ],
)
def test_compound_straddling_pair_meets_the_plane_on_the_edge(
    upper: tuple[float, float, float],
    lower: tuple[float, float, float],
    height: float,
    expected: tuple[float, float],
) -> None:
    points = np.array([upper, lower])
    projected = project_slab(points, height, method="compound", column_radius=10.0)
    # Both ends of the virtual edge project to its one intersection with the plane.
    assert projected.tolist() == [list(expected)]


def test_compound_projection_is_the_linear_interpolation() -> None:
    rng = np.random.default_rng(5)
    upper = np.c_[rng.uniform(-1, 1, (20, 2)), rng.uniform(0.01, 1.0, 20)]
    lower = upper.copy()
    lower[:, :2] += rng.uniform(-0.01, 0.01, (20, 2))
    lower[:, 2] = -rng.uniform(0.01, 1.0, 20)
    for p, q in zip(upper, lower, strict=True):
        projected = project_slab(np.array([p, q]), 0.0, method="compound", column_radius=0.1)
        t = p[2] / (p[2] - q[2])
        # Each end computes the intersection from its own side: equal up to rounding.
        assert 1 <= len(projected) <= 2
        for row in projected:
            np.testing.assert_allclose(row, p[:2] + t * (q[:2] - p[:2]), rtol=0, atol=1e-12)


def test_compound_picks_the_nearest_column_neighbour_in_3d() -> None:
    upper = (0.0, 0.0, 1.0)
    near_in_3d = (0.5, 0.0, -0.1)  # farther in xy, nearer in 3D
    near_in_xy = (0.0, 0.0, -3.0)
    points = np.array([upper, near_in_3d, near_in_xy])
    projected = project_slab(points, 0.0, method="compound", column_radius=1.0)
    # upper and near_in_3d share one edge; near_in_xy's only partner is upper.
    np.testing.assert_allclose(projected, [[0.0, 0.0], [0.5 / 1.1, 0.0]], atol=1e-15)


@pytest.mark.parametrize(
    ("method", "expected"),
    [
        ("compound", [[0.05, 0.0], [5.0, 5.0]]),  # the lonely point is projected vertically
        ("virtual-edge", [[0.05, 0.0]]),  # the lonely point has no edge: dropped
        ("vertical", [[0.0, 0.0], [0.1, 0.0], [5.0, 5.0]]),
    ],
)
def test_point_with_an_empty_column(method: str, expected: list[list[float]]) -> None:
    points = np.array([[0.0, 0.0, 1.0], [0.1, 0.0, -1.0], [5.0, 5.0, 0.5]])
    projected = project_slab(points, 0.0, method=method, column_radius=0.5)
    np.testing.assert_allclose(projected, expected, atol=1e-15)


def test_column_radius_is_measured_in_xy_only() -> None:
    # The partner is 0.3 away in xy and 2 away in z: inside a column of radius 0.5,
    # outside one of radius 0.2.
    points = np.array([[0.0, 0.0, 1.0], [0.3, 0.0, -1.0]])
    wide = project_slab(points, 0.0, method="virtual-edge", column_radius=0.5)
    narrow = project_slab(points, 0.0, method="virtual-edge", column_radius=0.2)
    np.testing.assert_allclose(wide, [[0.15, 0.0]])
    assert narrow.shape == (0, 2)


def test_points_on_the_same_side_never_pair() -> None:
    points = np.array([[0.0, 0.0, 1.0], [0.1, 0.0, 2.0], [0.2, 0.0, 0.5]])
    assert project_slab(points, 0.0, method="virtual-edge", column_radius=10.0).shape == (0, 2)
    np.testing.assert_array_equal(
        project_slab(points, 0.0, method="compound", column_radius=10.0), points[:, :2]
    )


@pytest.mark.parametrize("method", METHODS)
def test_point_on_the_plane_is_its_own_projection(method: str) -> None:
    points = np.array([[0.25, 0.5, 2.0]])
    projected = project_slab(points, 2.0, method=method, column_radius=1.0)
    assert projected.tolist() == [[0.25, 0.5]]


@pytest.mark.parametrize("method", METHODS)
def test_vertical_keeps_xy_and_removes_exact_duplicates(method: str) -> None:
    rng = np.random.default_rng(11)
    xy = rng.uniform(0, 1, (50, 2))
    points = np.c_[np.vstack([xy, xy[:10]]), np.zeros(60)]  # all on the plane, 10 repeated
    projected = project_slab(points, 0.0, method=method, column_radius=0.01)
    assert projected.shape == (50, 2)
    assert _rows(projected) == _rows(xy)


def test_vertical_ignores_the_column_and_the_height() -> None:
    rng = np.random.default_rng(12)
    points = rng.uniform(-1, 1, (200, 3))
    projected = project_slab(points, 0.3, method="vertical", column_radius=1e-6)
    assert _rows(projected) == _rows(points[:, :2])
    assert len(projected) == 200


@pytest.mark.parametrize("method", METHODS)
def test_output_is_unique_and_lexicographically_sorted(method: str) -> None:
    rng = np.random.default_rng(13)
    points = np.c_[rng.uniform(0, 1, (300, 2)), rng.uniform(-0.05, 0.05, 300)]
    points = np.vstack([points, points[:40]])
    projected = project_slab(points, 0.0, method=method, column_radius=0.05)
    assert np.array_equal(projected, np.unique(projected, axis=0))


def test_virtual_edge_points_are_a_subset_of_compound_ones() -> None:
    rng = np.random.default_rng(14)
    points = np.c_[rng.uniform(0, 1, (400, 2)), rng.uniform(-0.05, 0.05, 400)]
    compound = project_slab(points, 0.0, method="compound", column_radius=0.03)
    edges = project_slab(points, 0.0, method="virtual-edge", column_radius=0.03)
    assert 0 < len(edges) < len(compound)
    assert _rows(edges) <= _rows(compound)


def test_compound_lands_between_the_columns_of_its_endpoints() -> None:
    # A slanted wall x = z sampled on both sides of z = 0: every virtual edge joins
    # two points of the wall, so its intersection lies on the line x = 0.
    rng = np.random.default_rng(15)
    z = rng.uniform(-0.1, 0.1, 300)
    y = rng.uniform(0, 1, 300)
    points = np.c_[z, y, z]
    projected = project_slab(points, 0.0, method="virtual-edge", column_radius=0.5)
    assert len(projected) > 0
    np.testing.assert_allclose(projected[:, 0], 0.0, atol=1e-12)


@pytest.mark.parametrize("seed", range(40))
def test_nearest_column_neighbour_matches_brute_force(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n_queries, n_candidates = (int(v) for v in rng.integers(0, 60, 2))
    queries = np.c_[rng.uniform(0, 1, (n_queries, 2)), rng.uniform(0, 0.5, n_queries)]
    candidates = np.c_[rng.uniform(0, 1, (n_candidates, 2)), -rng.uniform(0, 0.5, n_candidates)]
    radius = float(rng.uniform(0.01, 0.4))
    got = _nearest_column_neighbour(queries, candidates, radius)
    assert got.shape == (n_queries,)
    np.testing.assert_array_equal(got, _brute_nearest_column_neighbour(queries, candidates, radius))


def test_nearest_column_neighbour_beyond_many_closer_3d_points() -> None:
    # Tall slab, narrow column: dozens of 3D-nearer candidates lie outside the column,
    # so k must grow several times before the column neighbour is reached.
    rng = np.random.default_rng(21)
    queries = np.c_[rng.uniform(0, 10, (50, 2)), rng.uniform(0, 0.01, 50)]
    candidates = np.c_[rng.uniform(0, 10, (800, 2)), -rng.uniform(0, 5, 800)]
    got = _nearest_column_neighbour(queries, candidates, 0.2)
    np.testing.assert_array_equal(got, _brute_nearest_column_neighbour(queries, candidates, 0.2))
    assert (got >= 0).any() and (got < 0).any()


@pytest.mark.parametrize(("n_queries", "n_candidates"), [(0, 5), (5, 0), (0, 0), (3, 1)])
def test_nearest_column_neighbour_small_inputs(n_queries: int, n_candidates: int) -> None:
    queries = np.c_[np.zeros((n_queries, 2)), np.ones(n_queries)]
    candidates = np.c_[np.zeros((n_candidates, 2)), -np.ones(n_candidates)]
    got = _nearest_column_neighbour(queries, candidates, 0.1)
    expected = 0 if n_candidates else -1
    assert got.tolist() == [expected] * n_queries


def test_merge_close_replaces_a_group_by_its_mean() -> None:
    points = np.array([[0.0, 0.0], [0.2, 0.4], [0.4, 0.2], [5.0, 5.0]])
    merged = merge_close(points, 1.0)
    np.testing.assert_allclose(
        merged[np.lexsort(merged.T[::-1])], [[0.2, 0.2], [5.0, 5.0]], atol=1e-15
    )


@pytest.mark.parametrize("tolerance", [0.0, -1.0])
def test_merge_close_without_tolerance_keeps_everything(tolerance: float) -> None:
    points = np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 1.0]])
    assert merge_close(points, tolerance) is points


def test_merge_close_of_no_points() -> None:
    assert merge_close(np.zeros((0, 2)), 0.5).shape == (0, 2)


def test_merge_close_keeps_points_farther_apart_than_the_tolerance() -> None:
    rng = np.random.default_rng(31)
    grid = np.stack(np.meshgrid(np.arange(10.0), np.arange(10.0)), axis=-1).reshape(-1, 2)
    merged = merge_close(grid[rng.permutation(len(grid))], 0.99)
    assert _rows(merged) == _rows(grid)


def test_merge_close_merges_each_near_pair() -> None:
    rng = np.random.default_rng(32)
    grid = np.stack(np.meshgrid(np.arange(10.0), np.arange(10.0)), axis=-1).reshape(-1, 2)
    partners = grid + rng.uniform(-0.1, 0.1, grid.shape)
    merged = merge_close(np.vstack([grid, partners]), 0.25)
    assert len(merged) == len(grid)
    merged = merged[np.lexsort(merged.T[::-1])]
    expected = (grid + partners) / 2
    np.testing.assert_allclose(merged, expected[np.lexsort(expected.T[::-1])], atol=1e-12)


def test_merge_close_does_not_chain() -> None:
    # Points 0.4 apart on a line, tolerance 1: chaining would merge all 30 into one.
    line = np.c_[np.arange(30) * 0.4, np.zeros(30)]
    merged = merge_close(line, 1.0)
    assert 1 < len(merged) < len(line)
    assert np.all(np.diff(np.sort(merged[:, 0])) > 0.5)


def test_merge_close_is_translation_covariant() -> None:
    # Coordinates on a 1/64 grid and an integer shift: every difference is exact.
    rng = np.random.default_rng(33)
    points = np.unique(rng.integers(0, 640, (400, 2)) / 64.0, axis=0)
    shift = np.array([1000.0, -37.0])
    merged = merge_close(points, 0.3)
    shifted = merge_close(points + shift, 0.3)
    assert len(merged) < len(points)
    assert len(shifted) == len(merged)
    np.testing.assert_allclose(
        shifted[np.lexsort(shifted.T[::-1])] - shift,
        merged[np.lexsort(merged.T[::-1])],
        rtol=0,
        atol=1e-9,
    )


def test_no_virtual_edge_from_a_flat_face_beside_the_plane_to_a_far_wall() -> None:
    # Regression (a plate whose top face lay in the section band: 134 s for one layer):
    # face points 0.2 above the plane paired with wall points 2 away below it, and
    # their intersections filled the face with a patch of thousands of points.
    rng = np.random.default_rng(5)
    face = np.column_stack([rng.uniform(-1, 1, (2000, 2)), np.full(2000, 0.2)])
    wall = np.column_stack([np.full(200, 3.0), rng.uniform(-1, 1, 200), rng.uniform(-1, 0, 200)])
    points = np.vstack([face, wall])
    _, bounded = project_points(points, 0.0, method="compound", column_radius=10.0, edge_slack=0.1)
    _, unbounded = project_points(points, 0.0, method="compound", column_radius=10.0)
    assert unbounded[:2000].all()  # the paper's rule: any partner within R
    assert not bounded[:2000].any()


def _reference_merge_groups(points: np.ndarray, tolerance: float) -> tuple[np.ndarray, np.ndarray]:
    """Leader clustering in ``np.lexsort`` order, means by ``np.bincount`` (the definition)."""
    order = np.lexsort((points[:, 1], points[:, 0]))
    ordered = points[order]
    leaders: list[int] = []
    group_sorted = np.empty(len(points), dtype=np.intp)
    for i, (x, y) in enumerate(ordered):
        found = next(
            (
                g
                for g, lead in enumerate(leaders)
                if (x - ordered[lead, 0]) ** 2 + (y - ordered[lead, 1]) ** 2 < tolerance**2
            ),
            None,
        )
        if found is None:
            leaders.append(i)
            found = len(leaders) - 1
        group_sorted[i] = found
    counts = np.bincount(group_sorted)
    sums = np.stack([np.bincount(group_sorted, weights=ordered[:, k]) for k in (0, 1)], axis=1)
    group = np.empty(len(points), dtype=np.intp)
    group[order] = group_sorted
    return sums / counts[:, None], group


@pytest.mark.parametrize("ties", ["none", "x", "grid", "one-column", "signed-zero"])
def test_merge_groups_is_its_definition_bit_for_bit(ties: str) -> None:
    rng = np.random.default_rng([41, len(ties)])
    points = rng.random((400, 2)) * 4.0
    if ties == "x":
        points[:, 0] = np.round(points[:, 0] * 4) / 4
    elif ties == "grid":
        points = np.round(points * 3) / 3
    elif ties == "one-column":  # a run of equal x longer than the kernel's short runs
        points[:, 0] = 1.5
    elif ties == "signed-zero":
        points[:, 0] = np.where(rng.random(len(points)) < 0.5, 0.0, -0.0)
    for tolerance in (0.05, 0.3):
        merged, group = merge_groups(points, tolerance)
        want_merged, want_group = _reference_merge_groups(points, tolerance)
        assert merged.tobytes() == want_merged.tobytes()
        assert group.tolist() == want_group.tolist()


def _grid_plane(step: float, extent: float, seed: int) -> np.ndarray:
    """(n, 2) jittered grid points of spacing about ``step`` over [-extent, extent]^2."""
    rng = np.random.default_rng(seed)
    ticks = np.arange(-extent, extent, step)
    xy = np.stack(np.meshgrid(ticks, ticks), axis=-1).reshape(-1, 2)
    return xy + rng.uniform(-0.3 * step, 0.3 * step, xy.shape)


def test_no_virtual_edge_from_a_face_in_the_slab_to_the_wall_rising_from_it() -> None:
    # A plate's top face 2 spacings below the plane and a wall rising from it across the plane
    # (the base of plate-0's wall at t = 6 s: a fan of edges from the face to the wall
    # crossed the plane in the air beside it, and the section's ring never closed).
    step = 0.05
    face = _grid_plane(step, 1.0, 1)
    face = np.c_[face[face[:, 0] > 0.0], np.full(np.count_nonzero(face[:, 0] > 0.0), -0.1)]
    yz = _grid_plane(step, 1.0, 2)
    yz = yz[yz[:, 1] > -0.1]
    wall = np.c_[np.zeros(len(yz)), yz]  # rising from the face (z = -0.1) across z = 0
    points = np.vstack([face, wall])
    kwargs = {"method": "compound", "column_radius": 0.5, "edge_slack": 2 * step}
    spacing = np.full(len(points), step)
    projected, has_edge = project_points(points, 0.0, spacing=spacing, **kwargs)  # type: ignore[arg-type]
    old, had_edge = project_points(points, 0.0, **kwargs)  # type: ignore[arg-type]
    # Every edge made crosses the plane on the wall (within two spacings), ...
    assert np.abs(projected[has_edge, 0]).max() < 2 * step
    assert np.abs(old[had_edge, 0]).max() > 4 * step  # (the slope rule alone: in the air)
    # ... and the wall's points about the plane keep theirs.
    on_wall = has_edge[len(face) :]
    assert on_wall[np.abs(wall[:, 2]) < 0.1].mean() > 0.9


def test_a_level_face_lifted_across_the_plane_by_noise_makes_no_long_edges() -> None:
    # plate-0 patchy (noise 0.15 s), layer 0: the plate's bottom lies at the plane and
    # noise scatters its points to both sides; edges along it, judged only against its
    # (level) tangent planes, turned the whole face into edge points (10x slower).
    step = 0.05
    rng = np.random.default_rng(6)
    xy = _grid_plane(step, 1.0, 5)
    points = np.c_[xy, rng.normal(-0.4 * step, 0.3 * step, size=len(xy))]  # 9% above
    kwargs = {"method": "compound", "column_radius": 1.0, "edge_slack": 2 * step}
    spacing = np.full(len(points), step)
    _, judged = project_points(points, 0.0, spacing=spacing, **kwargs)  # type: ignore[arg-type]
    _, sloped = project_points(points, 0.0, **kwargs)  # type: ignore[arg-type]
    assert np.all(sloped[judged])  # no edge beyond the slope rule's


def test_an_edge_across_to_the_other_wall_gives_way_to_one_along_its_own() -> None:
    # thin-pipe-3 (walls 3 spacings apart), layer 9: where the inner wall had a gap under
    # the plane, its points above took partners on the outer wall (the nearest across
    # the plane); those edges leave the outer wall's tangent plane steeply and are not
    # made, and without a partner on their own wall the points were lost to the section
    # and its hole never closed.
    step = 0.05

    def wall(x: float, seed: int) -> np.ndarray:  # a band 5 spacings either side of z = 0
        yz = _grid_plane(step, 1.0, seed)
        yz = yz[np.abs(yz[:, 1]) < 5 * step]
        return np.c_[np.full(len(yz), x), yz]

    wall_a = wall(0.0, 7)
    wall_a = wall_a[~((wall_a[:, 2] < 0.0) & (np.abs(wall_a[:, 1]) < 4 * step))]  # a gap
    points = np.vstack([wall_a, wall(5 * step, 8)])
    kwargs = {"method": "compound", "column_radius": 0.5, "edge_slack": 2 * step}
    spacing = np.full(len(points), step)
    projected, has_edge = project_points(points, 0.0, spacing=spacing, **kwargs)  # type: ignore[arg-type]
    old, had_edge = project_points(points, 0.0, **kwargs)  # type: ignore[arg-type]
    crossed = had_edge & (points[:, 0] == 0.0) & (old[:, 0] > 2 * step)
    assert crossed.any()  # (the slope rule alone: wall A's points cut on wall B)
    # Those points keep an edge, along their own wall, ...
    assert has_edge[crossed].all()
    assert np.abs(projected[crossed, 0]).max() < 0.5 * step
    # ... and every edge made crosses the plane on a wall.
    off = np.minimum(np.abs(projected[:, 0]), np.abs(projected[:, 0] - 5 * step))
    assert off[has_edge].max() < 0.5 * step


def test_the_closed_form_eigen_solution_is_numpys() -> None:
    # The tangent planes' fit solves the 3 x 3 scatter in closed form (np.linalg.eigh
    # was most of a band's projection): the two least eigenvalues and the normal agree.
    rng = np.random.default_rng(9)
    for k in range(2000):
        points = rng.normal(size=(20, 3)) * rng.uniform(0.01, 1.0, 3)
        points = points @ np.linalg.qr(rng.normal(size=(3, 3)))[0] * 10 ** rng.uniform(-5, 2)
        if k % 7 == 0:
            points[:, 2] = 0.0  # a level plane: a diagonal block
        centred = points - points.mean(axis=0)
        scatter = centred.T @ centred
        values, vectors = np.linalg.eigh(scatter)
        packed = tuple(scatter[i, j] for i, j in ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)))
        least, middle = _two_least_eigenvalues(packed)
        assert least == pytest.approx(values[0], abs=1e-11 * values[2])
        assert middle == pytest.approx(values[1], abs=1e-11 * values[2])
        if values[0] < 0.1 * values[1]:
            normal = np.zeros(3)
            assert _eigenvector(packed, least, normal)
            assert abs(normal @ vectors[:, 0]) == pytest.approx(1.0, abs=1e-9)


def _resolved(step: float, thickness: float, radius: float) -> ResolvedParameters:
    return ResolvedParameters(
        method="compound",
        layer_thickness=thickness,
        build_direction=(0.0, 0.0, 1.0),
        column_radius=radius,
        cluster_distance=8 * step,
        neighbors=12,
        stop_distance=step / 2,
        point_spacing=step,
        section_band=thickness,
    )


def test_a_level_face_just_beside_the_plane_is_no_patch_of_the_section() -> None:
    # plate-0 at t = s, layer 12: the plate's top face 0.8 spacings above the plane was
    # projected vertically over the whole section, its holes filled; horse t = s layer 96:
    # the belly's underside just above the plane made a leg's ring around it.
    step = 0.05
    face = _grid_plane(step, 1.0, 11)
    face = face[np.hypot(face[:, 0], face[:, 1]) > 0.3]  # a through-hole of radius 0.3
    face = np.c_[face, np.full(len(face), 0.8 * step)]
    angle = np.random.default_rng(12).uniform(0, 2 * np.pi, 2000)
    height = np.random.default_rng(13).uniform(-4 * step, 0.8 * step, 2000)
    bore = np.c_[0.3 * np.cos(angle), 0.3 * np.sin(angle), height]  # the hole's wall
    band = np.vstack([face, bore])
    band = band[np.argsort(band[:, 2], kind="stable")]
    params = _resolved(step, 2 * step, 5 * step)
    projected, on_edge, _, _ = layer_projection(
        band, slice(0, len(band)), 0.0, np.full(len(band), step), params
    )
    radius = np.hypot(projected[:, 0], projected[:, 1])
    # The face's points are left out but for a few by the hole's rim (no tangent plane
    # at the corner, and edges from there still cross in the solid, within a few
    # spacings of the wall), so every point lines the hole's wall: ...
    assert np.count_nonzero(~on_edge) < 0.1 * len(projected)
    assert np.abs(radius - 0.3).max() < 5 * step
    assert np.quantile(np.abs(radius - 0.3), 0.9) < step
    # ... not the face's 2 500 points that filled the section and its hole
    assert 100 < len(projected) < 1000
