"""A job sliced in layer ranges merges into exactly the result of one unsplit slice."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from service.farm import split
from service.storage.local import LocalStore
from slicer_core.export import result_to_json
from slicer_core.io.buckets import BucketRows
from slicer_core.parameters import SliceParameters
from slicer_core.pipeline import assemble, plan_slice, slice_layers, slice_point_cloud
from tests.io.writers import ply_bytes

PREFIX = "results/job/attempt-1/split/"


def tube(points: int = 4000, seed: int = 3) -> np.ndarray:
    """Two coaxial cylinders (a tube with a hole), seeded."""
    rng = np.random.default_rng(seed)
    angles = rng.uniform(0.0, 2.0 * np.pi, points)
    radius = np.where(rng.random(points) < 0.5, 1.0, 0.6)
    return np.column_stack(
        [radius * np.cos(angles), radius * np.sin(angles), rng.uniform(0.0, 1.0, points)]
    )


def planned(
    tmp_path: Path, points: np.ndarray, parameters: SliceParameters, **options: int
) -> tuple[LocalStore, int]:
    """The split plan of ``points`` written as a double PLY file, in a local store."""
    path = tmp_path / "cloud.ply"
    path.write_bytes(ply_bytes(points, dtype="f8", faces=False))
    storage = LocalStore(tmp_path / "store")
    layers = split.plan_file(
        path, None, parameters, storage, PREFIX, scratch=tmp_path / "tmp", **options
    )
    assert layers is not None and split.plan_saved(storage, PREFIX)
    return storage, layers


def sliced_in_parts(storage: LocalStore, layers: int, size: int) -> str:
    """Each part from its own part plan, in reverse order, stored, merged: the JSON."""
    done: list[int] = []
    resolved = None
    for first, stop in reversed(split.ranges(layers, size)):  # any order
        plan, _ = split.part_plan(storage, PREFIX, first, stop)  # as a part sees it
        part = split.slice_range(plan, first, stop, progress=done.append)
        split.save_part(storage, PREFIX, first, part)
        resolved = plan.resolved
    assert sorted(done) == list(range(layers))
    return result_to_json(split.merge(resolved, split.load_parts(storage, PREFIX)))  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("parameters", "size"),
    [
        (SliceParameters(layers=9), 4),
        (SliceParameters(layers=9), 1),
        (SliceParameters(layer_thickness=0.15, build_direction=(0.3, 0.1, 1.0)), 2),
        (SliceParameters(layers=5, cluster_distance=0.2, method="vertical"), 3),
        (SliceParameters(layers=7, z_origin="source", units="cm"), 3),
    ],
    ids=["auto", "one-layer-parts", "thickness-tilted", "fixed-r-vertical", "source-cm"],
)
def test_merged_parts_equal_the_unsplit_slice(
    tmp_path: Path, parameters: SliceParameters, size: int
) -> None:
    points = tube()
    expected = result_to_json(slice_point_cloud(points, parameters))
    # buckets of about 300 rows: every part and every sample run reads several
    storage, layers = planned(tmp_path, points, parameters, bucket_rows=300)
    assert layers == len(slice_point_cloud(points, parameters).layers)
    assert sliced_in_parts(storage, layers, size) == expected


def test_a_sampled_plan_equals_the_in_memory_plan_of_the_same_sample(tmp_path: Path) -> None:
    """A cloud bigger than the spacing sample: the plan reads the sample runs' rows
    from unsorted buckets (selected, not sorted) and gets the in-memory plan's figures."""
    points = tube(30_000, seed=7)
    parameters = SliceParameters(layers=10)
    plan = plan_slice(points, parameters, sample=2000)
    expected = result_to_json(assemble(plan.resolved, slice_layers(plan, 0, plan.layers)))
    storage, layers = planned(tmp_path, points, parameters, bucket_rows=1000, sample=2000)
    assert sliced_in_parts(storage, layers, 3) == expected


def test_ranges_cover_every_layer_once() -> None:
    assert split.ranges(12, 5) == [(0, 5), (5, 10), (10, 12)]
    assert split.ranges(3, 5) == [(0, 3)]


def test_a_part_reads_only_its_own_band(tmp_path: Path) -> None:
    """Each part loads the buckets of its bands (and of the neighbours of their points)
    only, and the parts still merge into the unsplit result."""
    from slicer_core.bands import MIN_MARGIN

    bucket = 10_000
    points = tube(200_000, seed=5)
    parameters = SliceParameters(layers=12)
    expected = result_to_json(slice_point_cloud(points, parameters))
    storage, layers = planned(tmp_path, points, parameters, bucket_rows=bucket)
    assert len(list((tmp_path / "store").rglob("bucket-*.f8"))) >= 19  # about 20 buckets
    parts = []
    for first, stop in split.ranges(layers, 4):
        plan, _ = split.part_plan(storage, PREFIX, first, stop)
        parts += split.slice_range(plan, first, stop)
        rows = plan.cloud
        assert isinstance(rows, BucketRows)
        begin, end = int(plan.band_starts[first]), int(plan.band_stops[stop - 1])
        offsets = rows.buckets.offsets
        own = set(
            range(
                int(np.searchsorted(offsets, begin, "right")) - 1,
                int(np.searchsorted(offsets, end, "left")),
            )
        )
        assert own <= rows.loaded
        # its band and the margins its points' neighbours are looked for in
        margin = -(-MIN_MARGIN // bucket) + 1
        assert len(rows.loaded) <= len(own) + 2 * margin < 20
    assert result_to_json(split.merge(plan.resolved, parts)) == expected


def test_a_cloud_of_repeated_points_is_left_unsplit(tmp_path: Path) -> None:
    """Mostly copies of a few points: the spacing needs the cloud deduplicated, so the
    plan says to slice it whole and stores nothing."""
    points = np.repeat(tube(500), 8, axis=0)  # a point and 7 copies: the 6th neighbour at 0
    path = tmp_path / "copies.ply"
    path.write_bytes(ply_bytes(points, dtype="f8", faces=False))
    storage = LocalStore(tmp_path / "store")
    parameters = SliceParameters(layers=6)
    layers = split.plan_file(path, None, parameters, storage, PREFIX, scratch=tmp_path / "tmp")
    assert layers is None
    assert not split.plan_saved(storage, PREFIX)
    assert not list((tmp_path / "store").rglob("*.f8"))
