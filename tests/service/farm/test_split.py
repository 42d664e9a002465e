"""A job sliced in layer ranges merges into exactly the result of one unsplit slice."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from service.farm import split
from service.storage.local import LocalStore
from slicer_core.export import result_to_json
from slicer_core.parameters import SliceParameters
from slicer_core.pipeline import slice_point_cloud


def tube(points: int = 4000, seed: int = 3) -> np.ndarray:
    """Two coaxial cylinders (a tube with a hole), seeded."""
    rng = np.random.default_rng(seed)
    angles = rng.uniform(0.0, 2.0 * np.pi, points)
    radius = np.where(rng.random(points) < 0.5, 1.0, 0.6)
    return np.column_stack(
        [radius * np.cos(angles), radius * np.sin(angles), rng.uniform(0.0, 1.0, points)]
    )


@pytest.mark.parametrize(
    ("parameters", "size"),
    [
        (SliceParameters(layers=9), 4),
        (SliceParameters(layers=9), 1),
        (SliceParameters(layer_thickness=0.15, build_direction=(0.3, 0.1, 1.0)), 2),
        (SliceParameters(layers=5, cluster_distance=0.2, method="vertical"), 3),
    ],
    ids=["auto", "one-layer-parts", "thickness-tilted", "fixed-r-vertical"],
)
def test_merged_parts_equal_the_unsplit_slice(
    tmp_path: Path, parameters: SliceParameters, size: int
) -> None:
    points = tube()
    expected = result_to_json(slice_point_cloud(points, parameters))
    storage, prefix = LocalStore(tmp_path), "results/job/attempt-1/split/"
    plan = split.make_plan(points, parameters)
    split.save_plan(storage, prefix, plan, {}, scratch=tmp_path / "tmp")
    assert split.plan_saved(storage, prefix)
    plan, _ = split.load_plan(storage, prefix)  # as a part sees it: rows read by block
    done: list[int] = []
    for first, stop in reversed(split.ranges(plan.layers, size)):  # any order
        layers = split.slice_range(plan, first, stop, progress=done.append)
        split.save_part(storage, prefix, first, layers)
    assert sorted(done) == list(range(plan.layers))
    merged = split.merge(plan.resolved, split.load_parts(storage, prefix))
    assert result_to_json(merged) == expected


def test_ranges_cover_every_layer_once() -> None:
    assert split.ranges(12, 5) == [(0, 5), (5, 10), (10, 12)]
    assert split.ranges(3, 5) == [(0, 3)]


def test_a_part_reads_only_its_own_band(tmp_path: Path) -> None:
    """Parts of a file's plan fetch the blocks of their bands (and the neighbours of
    their points) only, and still merge into the unsplit result."""
    from service.farm.split import StoredRows
    from slicer_core.bands import MIN_MARGIN
    from tests.io.writers import ply_bytes

    BLOCK = 10_000

    path = tmp_path / "tube.ply"
    points = tube(200_000, seed=5)
    path.write_bytes(ply_bytes(points, dtype="f8", faces=False))
    parameters = SliceParameters(layers=12)
    expected = result_to_json(slice_point_cloud(points, parameters))
    storage, prefix = LocalStore(tmp_path / "store"), "results/job/attempt-1/split/"
    plan, source, _ = split.plan_file(path, None, parameters, tmp_path)
    split.save_plan(storage, prefix, plan, source, scratch=tmp_path / "tmp", block_rows=BLOCK)
    layers = []
    for first, stop in split.ranges(plan.layers, 4):
        part, _ = split.load_plan(storage, prefix)
        layers += split.slice_range(part, first, stop)
        rows = part.cloud
        assert isinstance(rows, StoredRows)
        own = range(int(part.band_starts[first]) // BLOCK, int(part.band_stops[stop - 1]) // BLOCK)
        assert set(own) <= rows.fetched
        # its band and the margins its points' neighbours are looked for in
        margin = -(-MIN_MARGIN // BLOCK)
        assert len(rows.fetched) <= len(own) + 2 * margin + 1 < 20
    assert result_to_json(split.merge(plan.resolved, layers)) == expected
