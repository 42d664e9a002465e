"""Open data stays open: one-sided scans give open polylines, never chords or slivers."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from slicer_core.io import load_point_cloud
from slicer_core.parameters import SliceParameters
from slicer_core.pipeline import slice_point_cloud
from slicer_core.result import SliceResult
from slicer_core.spacing import point_spacing
from tests.bench_cases import REAL_UP
from tests.groundtruth import compare_layer, load_mesh, mesh_sections, up_rotation


def _half_cylinder(n: int, seed: int, noise: float = 0.0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    angle, z = rng.uniform(0.0, np.pi, n), rng.uniform(0.0, 1.0, n)
    cloud = np.column_stack([np.cos(angle), np.sin(angle), z])
    return cloud + rng.normal(scale=noise, size=cloud.shape) if noise else cloud


@pytest.mark.parametrize("noise", [0.0, 0.15])
@pytest.mark.parametrize("ratio", [0.3, 1.0, 8.0])
def test_a_one_sided_scan_gives_open_polylines_along_the_points(ratio: float, noise: float) -> None:
    # Regression (pcl-milk.pcd, a one-sided scan): layers closed by a chord across the
    # side the scanner never saw, and sliver rings that would print as solid walls.
    cloud = _half_cylinder(6000, seed=21)
    spacing = point_spacing(cloud)
    if noise:
        cloud = cloud + np.random.default_rng(22).normal(scale=noise * spacing, size=cloud.shape)
    result = slice_point_cloud(
        cloud, SliceParameters(layer_thickness=ratio * spacing, z_origin="source")
    )
    inner = [layer for layer in result.layers if 0.1 < layer.z < 0.9]
    closed = [f"z={layer.z:.3f}" for layer in inner if layer.sections]
    # Noise-free: never a ring. With noise of 0.15 s, measured: 1 layer of 250 (t = 0.3 s)
    # and of 75 (t = s) keeps a ring around a noisy stretch of the arc.
    assert len(closed) <= (0.02 * len(inner) if noise else 0), closed
    for layer in inner:
        assert layer.open_curves >= 1
        assert all(c.reason for c in layer.contours if not c.closed), "open curves say why"
        for contour in layer.contours:
            if contour.closed or not (contour.reason or "").startswith("open surface"):
                continue
            steps = np.hypot(*np.diff(np.asarray(contour.points), axis=0).T)
            assert steps.max() < 0.5, "a polyline step across missing data"
            # along the data: every vertex on the unit half circle
            radius = np.hypot(*np.asarray(contour.points).T)
            assert np.abs(radius - 1.0).max() < 0.05
    covered = [sum(len(c.points) for c in layer.contours) for layer in inner]
    assert np.mean(np.array(covered) >= 20) >= 0.95, sorted(covered)[:10]
    assert any("open curves" in warning for warning in result.warnings)


def _v_scan(n: int, seed: int, *, arm: float = 0.4, strays: int = 30) -> np.ndarray:
    """Two walls meeting at a right angle, seen from outside only, and stray points."""
    rng = np.random.default_rng(seed)
    along, z, left = rng.uniform(0.0, arm, n), rng.uniform(0.0, 1.0, n), rng.random(n) < 0.5
    walls = np.column_stack([np.where(left, -along, along), along, z]) / [np.sqrt(2), np.sqrt(2), 1]
    stray = np.column_stack(
        [rng.uniform(-0.4, 0.4, strays), rng.uniform(-0.1, 0.5, strays), rng.uniform(0, 1, strays)]
    )
    return np.vstack([walls, stray])


def test_regression_stray_points_do_not_let_a_one_sided_corner_close() -> None:
    # pcl-milk.pcd (a carton's corner seen from one side, with stray points) and
    # bunny-scan.ply: a stray point's own radius is large, and a class's reach was its
    # largest radius, so a V of open data was taken for a small compact section and
    # closed across the unseen side (12 layers of these 3 x 40; now 1).
    closed = []
    for seed in range(3):
        result = slice_point_cloud(_v_scan(8000, seed), SliceParameters(layers=40))
        closed += [(seed, layer.index) for layer in result.layers if layer.sections]
    assert len(closed) <= 2, closed


def _cylinder_with_gap(n: int, seed: int, gap_degrees: float) -> np.ndarray:
    """A unit cylinder 1 high whose points miss an angular sector of ``gap_degrees``."""
    rng = np.random.default_rng(seed)
    angle = rng.uniform(np.deg2rad(gap_degrees), 2.0 * np.pi, n)
    return np.column_stack([np.cos(angle), np.sin(angle), rng.uniform(0.0, 1.0, n)])


@pytest.mark.parametrize(("gap", "closes"), [(30.0, True), (45.0, True), (90.0, False)])
def test_a_closed_curve_with_a_short_gap_closes_and_a_long_one_stays_open(
    gap: float, closes: bool
) -> None:
    # A closed section whose data misses a short stretch (occlusion; a decimated mesh's
    # big triangles) is closed across it; one missing a quarter or more of its
    # perimeter is an open surface (one view of a convex part misses half of it).
    # Before: the chord check opened every gap wider than 1.5 class radii (a 30 degree
    # gap closed in 0 of 55 layers at t = s).
    cloud = _cylinder_with_gap(6000, seed=5, gap_degrees=gap)
    spacing = point_spacing(cloud)
    result = slice_point_cloud(cloud, SliceParameters(layer_thickness=spacing, z_origin="source"))
    inner = [layer for layer in result.layers if 0.1 < layer.z < 0.9]
    closed = [layer for layer in inner if layer.sections]
    if closes:
        assert len(closed) >= 0.95 * len(inner), (len(closed), len(inner))
        for layer in closed:  # the ring follows the circle (and its chord the gap)
            (ring,) = [c for c in layer.contours if c.closed]
            assert np.abs(np.hypot(*np.asarray(ring.points).T) - 1.0).max() < 0.05
    else:
        assert not closed
        assert all(
            (c.reason or "").startswith("open surface")
            for layer in inner
            for c in layer.contours
            if not c.closed
        )


def _real_slice(shared_data: Path, name: str, layers: int) -> tuple[SliceResult, float]:
    """The file sliced along its true up axis (data/MANIFEST.md), and its spacing."""
    cloud = np.asarray(load_point_cloud(shared_data / name).points)
    result = slice_point_cloud(
        cloud, SliceParameters(layers=layers, build_direction=REAL_UP[name], z_origin="source")
    )
    return result, point_spacing(cloud)


def test_regression_one_sided_scans_are_not_closed_across_their_unseen_side(
    shared_data: Path,
) -> None:
    # pcl-milk.pcd (a carton seen from one side) and bunny-scan.ply (one range image):
    # at 480e23d layers 0, 1 and 3 of pcl-milk and 6 layers of bunny-scan (40 layers)
    # were closed by a straight chord across the side the scanner never saw: the band's
    # points within r of the chord (the V's own arms, a surface curving away) counted
    # as data under it. The warnings say so (item 5: "is this a surface scan?").
    # Then (a6df504) layer 0 of pcl-milk and layer 34 of bunny-scan were still closed by
    # a chord over band points of the surface curving away (see the next test).
    for name in ("pcl-milk.pcd", "bunny-scan.ply"):
        result, spacing = _real_slice(shared_data, name, 40)
        closed = [layer.index for layer in result.layers if layer.sections]
        assert not closed, (name, closed)
        question = [w for w in result.warnings if "is this a surface scan" in w]
        assert question and question[0].startswith("no layer has a closed section"), question
        assert any("no closed boundary (open surface)" in w for w in result.warnings)
        for layer in result.layers:
            if layer.index in closed or not layer.contours:
                continue
            assert not layer.sections and all(c.reason for c in layer.contours)
            for contour in layer.contours:
                if (contour.reason or "").startswith("open surface"):  # along the points
                    steps = np.hypot(*np.diff(np.asarray(contour.points), axis=0).T)
                    assert steps.max() < 20 * spacing, (name, layer.index, steps.max())


def test_regression_a_walk_that_cuts_across_a_closed_body_is_rebuilt(shared_data: Path) -> None:
    # dragon.ply's vertices: the walk around the body in layers 10, 12 and 15 (40
    # layers) cut across the section's empty inside; the chord check then reported the
    # body open (IoU 0.41, 0.92 with a chord cutting a ring, 0.04). The class is now
    # rebuilt by crust and closed along its points: measured 0.98 in all three.
    up = 1
    mesh = load_mesh(shared_data / "dragon.ply", up=up)
    cloud = np.asarray(load_point_cloud(shared_data / "dragon.ply").points) @ up_rotation(up).T
    result = slice_point_cloud(cloud, SliceParameters(layers=40, z_origin="source"))
    truths = mesh_sections(mesh, [layer.z for layer in result.layers])
    spacing = point_spacing(cloud)
    ious = [
        compare_layer(layer, truth, spacing).iou
        for layer, truth in zip(result.layers, truths, strict=True)
    ]
    assert min(ious[10], ious[12], ious[15]) >= 0.95, (ious[10], ious[12], ious[15])
    assert np.mean(ious) >= 0.9  # measured 0.916 (0.864 at 480e23d)


def test_a_cloud_flatter_than_its_section_band_is_told_its_sections_are_guesses() -> None:
    # lidar-simple.las (terrain: 180 tall, spacing 63, band 6 spacings = 502): every
    # layer's band held the whole tile, and the result said nothing of it but "thin
    # layers". A tile of terrain, and a half cylinder (taller than its band) as control.
    rng = np.random.default_rng(8)
    xy = rng.uniform(0.0, 100.0, (4000, 2))
    terrain = np.column_stack([xy, np.sin(xy[:, 0] / 15.0) + rng.normal(0.0, 0.3, 4000)])
    warned = slice_point_cloud(terrain, SliceParameters(layers=40)).warnings
    assert any("every band holds the whole cloud" in w for w in warned), warned
    control = slice_point_cloud(_half_cylinder(6000, seed=21), SliceParameters(layers=40))
    assert not any("every band holds the whole cloud" in w for w in control.warnings)


def test_lidar_terrain_is_told_its_sections_are_guesses(shared_data: Path) -> None:
    result, _ = _real_slice(shared_data, "lidar-simple.las", 40)
    assert any("every band holds the whole cloud (terrain" in w for w in result.warnings)


def _ellipsoid(n: int, seed: int, axes: tuple[float, float, float]) -> np.ndarray:
    rng = np.random.default_rng(seed)
    unit = rng.normal(size=(n, 3))
    return unit / np.linalg.norm(unit, axis=1)[:, None] * np.array(axes)


def test_a_height_field_within_its_band_gives_open_curves_and_a_flat_body_its_sections() -> None:
    # Terrain no taller than the band its sections are taken from: every layer sees the
    # whole tile, one sheet seen from above, which bounds no solid (0.5 s of relief,
    # noise 0.1). A closed ellipsoid as flat (its top and bottom within the band) keeps
    # a section in every layer.
    rng = np.random.default_rng(8)
    xy = rng.uniform(0.0, 100.0, (4000, 2))
    relief = 0.5 * np.sin(xy[:, 0] / 15.0) + 0.25 * np.cos(xy[:, 1] / 9.0)
    terrain = np.column_stack([xy, relief + rng.normal(0.0, 0.1, 4000)])
    result = slice_point_cloud(terrain, SliceParameters(layers=40))
    assert not any(layer.sections for layer in result.layers)
    opened = [c for layer in result.layers for c in layer.contours]
    assert len(opened) >= 100 and all(c.reason for c in opened)
    assert sum((c.reason or "").startswith("open surface") for c in opened) >= 0.6 * len(opened)
    assert any("no layer has a closed section" in w for w in result.warnings), result.warnings
    body = slice_point_cloud(_ellipsoid(3000, 8, (50.0, 30.0, 1.5)), SliceParameters(layers=10))
    assert body.parameters.section_band >= 3.0  # the whole body in every band
    assert all(layer.sections == 1 for layer in body.layers)


def test_regression_lidar_terrain_gives_no_ring_and_no_sliver(shared_data: Path) -> None:
    # lidar-simple.las (a tile of terrain, 180 tall against a band of 502): 37 of 40
    # layers gave rings around the tile, rings inside rings and slivers (61 closed,
    # 18 slivers at 40 layers). Every layer's band holds the whole tile, a height field
    # over the layer plane: its curves are open, along the points.
    result, spacing = _real_slice(shared_data, "lidar-simple.las", 40)
    assert not any(layer.sections for layer in result.layers)
    sheet = [
        c
        for layer in result.layers
        for c in layer.contours
        if (c.reason or "").startswith("open surface: the cloud is one sheet")
    ]
    assert len(sheet) >= 100
    for contour in sheet:  # along the points: no step across the tile
        steps = np.hypot(*np.diff(np.asarray(contour.points), axis=0).T)
        assert steps.max() < 20 * spacing


def _terrain(n: int, seed: int, relief: float) -> np.ndarray:
    """A 100 x 100 tile of hills and valleys ``relief`` high, noise 0.1 (a height field)."""
    rng = np.random.default_rng(seed)
    xy = rng.uniform(0.0, 100.0, (n, 2))
    return np.column_stack([xy, _relief(xy, relief) + rng.normal(0.0, 0.1, n)])


def _relief(xy: np.ndarray, relief: float) -> np.ndarray:
    return relief * np.sin(xy[:, 0] / 15.0) * np.cos(xy[:, 1] / 20.0)


@pytest.mark.parametrize("layers", [40, 200])
def test_regression_a_height_field_taller_than_its_band_gives_open_contour_lines(
    layers: int,
) -> None:
    # A tile of terrain 10 high sliced across its height (band 2.8): the one-sheet rule
    # (07d0e1c) asked for the whole cloud in the layer's band, so every layer of this
    # tile kept rings (40 of 40 layers, 99 closed; 196 of 200 layers, 317 closed):
    # contour lines closed around hills and valleys, and chords across the tile. The
    # cloud is one sheet over the plane, decided once for the cloud: every layer open.
    cloud = _terrain(20_000, seed=8, relief=5.0)
    result = slice_point_cloud(cloud, SliceParameters(layers=layers, z_origin="source"))
    assert result.parameters.section_band < 0.5 * np.ptp(cloud[:, 2])  # taller than the band
    assert not any(layer.sections for layer in result.layers)
    lines = [(layer.z, c) for layer in result.layers for c in layer.contours]
    assert len(lines) >= layers
    spacing = result.parameters.point_spacing
    for z, contour in lines:
        assert (contour.reason or "").startswith("open surface: the cloud is one sheet")
        points = np.asarray(contour.points)
        steps = np.hypot(*np.diff(points, axis=0).T)
        assert steps.max() < 20 * spacing, "a step across the tile"  # (measured 16.3)
        # along the data: each vertex where the terrain is at the layer's height, within
        # the noise (0.1) and the band's spread (measured 0.50 at most)
        assert np.abs(_relief(points, 5.0) - z).max() < 0.7


def test_a_closed_body_taller_than_its_band_keeps_its_sections() -> None:
    # The cloud-level one-sheet fact leaves closed bodies alone, flat or not: a flat
    # ellipsoid (its share of points with a second sheet over them 0.82) and a half
    # cylinder seen from one side lying down (a dome, 0.56) are not one sheet.
    body = slice_point_cloud(_ellipsoid(6000, 8, (50.0, 30.0, 10.0)), SliceParameters(layers=40))
    assert body.parameters.section_band < 10.0  # of a body 20 tall
    inner = [layer for layer in body.layers if 2 <= layer.index < 38]
    assert all(layer.sections == 1 for layer in inner)
    dome = _half_cylinder(6000, seed=21)[:, [0, 2, 1]]
    lying = slice_point_cloud(dome, SliceParameters(layers=40))
    assert not any("one sheet" in (c.reason or "") for lay in lying.layers for c in lay.contours)


@pytest.mark.parametrize(
    ("name", "layers", "before", "most"),
    [
        ("bunny-scan.ply", 40, [34], 0),
        ("bunny-scan.ply", 200, [158, 161, 166, 170, 173, 175, 178, 179, 180], 0),
        ("pcl-milk.pcd", 40, [0], 0),
        ("pcl-milk.pcd", 200, [1, 2, 3], 3),
    ],
)
def test_regression_a_chord_over_a_surface_curving_away_does_not_close_a_scan(
    shared_data: Path, name: str, layers: int, before: list[int], most: int
) -> None:
    # a6df504: bunny-scan's ear, seen from the front, a U closed by a straight chord of
    # 28 spacings across its unseen back (layer 34 of 40; the same at layer 175 of 200),
    # and pcl-milk's carton (layer 0 of 40, a V): the band held points of the surface
    # curving away above or below the plane near the chord, and its section points
    # near the chord's ends were the ring's own sides meeting it at an acute angle, so
    # no stretch without data was long enough. 17 of bunny-scan's 200 layers had a ring
    # (layers 158 to 180, its ears; 6 of pcl-milk's), slivers among them (a V walked
    # out and back, 1.2 spacings wide: bunny-scan layer 179). Those layers now give the
    # points as open polylines along the data; pcl-milk keeps three small rings of 6
    # to 16 points (layers 162, 198, 199 of 200: too small to tell open from closed).
    result, spacing = _real_slice(shared_data, name, layers)
    closed = [layer.index for layer in result.layers if layer.sections]
    assert len(closed) <= most and not set(closed) & set(before), closed
    for index in before:
        contours = result.layers[index].contours
        assert contours and all((c.reason or "").startswith("open surface") for c in contours)
        for contour in contours:  # along the points: no chord left in a polyline
            steps = np.hypot(*np.diff(np.asarray(contour.points), axis=0).T)
            assert steps.max() < 20 * spacing, (index, steps.max() / spacing)
    # A crust ring with a chord is opened at its chord: it was given back to its start,
    # chord and all (bunny-scan layers 159 and 169 of 200: steps of 23 and 25 spacings).
    for layer in result.layers:
        for contour in layer.contours:
            points = np.asarray(contour.points)
            if contour.closed or len(points) < 3 or not np.array_equal(points[0], points[-1]):
                continue
            steps = np.hypot(*np.diff(points, axis=0).T)
            assert steps.max() < 20 * spacing, (layer.index, steps.max() / spacing)
