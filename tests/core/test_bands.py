"""Banded slicing (issue 12 item 2): a file sorted into a store on disk and sliced window by
window gives exactly the in-memory result, with tiny buckets, windows and samples forced."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from slicer_core._knn_kernel import knn_distances
from slicer_core.bands import ArrayRows, sample_rows, windowed_knn
from slicer_core.export.json_format import result_to_dict, source_of
from slicer_core.io import load_point_cloud
from slicer_core.io.banded import slice_stream
from slicer_core.io.store import sort_into_store
from slicer_core.io.stream import open_stream
from slicer_core.parameters import SliceParameters
from slicer_core.pipeline import assemble, plan_slice, slice_layers
from slicer_core.result import SliceResult
from tests.io.writers import ply_bytes
from tests.shapes import thin_density, torus

# Small enough that every cloud here spans many buckets and windows, and is sampled.
BUCKET_ROWS = 3_000
WINDOW_ROWS = 4_000
SAMPLE = 5_000


def _in_memory(points: np.ndarray, parameters: SliceParameters) -> SliceResult:
    plan = plan_slice(points, parameters, sample=SAMPLE)
    return assemble(plan.resolved, slice_layers(plan, 0, plan.layers))


def _banded(path: Path, parameters: SliceParameters, folder: Path) -> tuple[SliceResult, dict]:
    with open_stream(path) as stream:
        result = slice_stream(
            stream,
            parameters,
            folder,
            bucket_rows=BUCKET_ROWS,
            sample=SAMPLE,
            window=WINDOW_ROWS,
        )
        return result, stream.source()


def _assert_same(path: Path, parameters: SliceParameters, folder: Path) -> SliceResult:
    cloud = load_point_cloud(path)
    expected = _in_memory(cloud.points, parameters)
    banded, source = _banded(path, parameters, folder)
    assert source == source_of(cloud)
    assert result_to_dict(banded) == result_to_dict(expected)
    assert sum(len(layer.contours) for layer in banded.layers) > 0
    return banded


CASES = {
    "default": SliceParameters(layers=12),
    "thin layers": SliceParameters(layers=300),
    "rotated, cm, fixed r": SliceParameters(
        layers=10, build_direction=(0.3, -0.2, 1.0), units="cm", cluster_distance=0.02
    ),
    "source origin, crust": SliceParameters(layers=8, z_origin="source", contour="crust"),
}


@pytest.mark.parametrize("name", list(CASES))
def test_banded_equals_in_memory_on_a_real_file(
    name: str, shared_data: Path, tmp_path: Path
) -> None:
    _assert_same(shared_data / "horse.ply", CASES[name], tmp_path)


def test_banded_equals_in_memory_on_a_procedural_cloud(tmp_path: Path) -> None:
    """A torus with a sparse half (patchy density), NaN rows and exact duplicates, as a
    float64 binary PLY with extra properties."""
    rng = np.random.default_rng(5)
    points = thin_density(rng, torus(40_000, seed=3).points, 6.0, 12_000)
    points = np.vstack([points, points[:200], [[np.nan, 0.0, 0.0]]])
    path = tmp_path / "torus.ply"
    path.write_bytes(ply_bytes(points, dtype="f8", faces=False))
    result = _assert_same(path, SliceParameters(layers=25), tmp_path)
    assert result.layers[12].points > 0


def test_an_ascii_cloud_is_streamed_from_memory(tmp_path: Path) -> None:
    path = tmp_path / "cloud.xyz"
    points = torus(6_000, seed=4).points
    np.savetxt(path, points, fmt="%.9g")
    _assert_same(path, SliceParameters(layers=6), tmp_path)


def test_the_store_is_the_stable_height_sort(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    points = rng.normal(size=(20_000, 3))
    points[::7, 2] = np.round(points[::7, 2], 1)  # many equal heights
    chunks = [points[i : i + 1_500] for i in range(0, len(points), 1_500)]
    store = sort_into_store(lambda: iter(chunks), tmp_path, bucket_rows=BUCKET_ROWS)
    expected = points[np.argsort(points[:, 2], kind="stable")]
    assert len(store) == len(points)
    assert np.array_equal(store.rows(0, len(store)), expected)
    assert np.array_equal(store.rows(123, 4_567), expected[123:4_567])
    assert np.array_equal(np.load(store.path), expected)  # a plain .npy file


def test_windowed_neighbours_are_the_whole_clouds(tmp_path: Path) -> None:
    """Also for duplicates, a far outlier and a sparse top: margins grow until exact."""
    rng = np.random.default_rng(2)
    points = np.vstack([rng.uniform(size=(8_000, 3)), rng.uniform(size=(50, 3)) * 40.0])
    points = np.vstack([points, points[:100]])
    points = points[np.argsort(points[:, 2], kind="stable")]
    queries = sample_rows(len(points), 3_000, 7)
    expected = knn_distances(points, 6, queries)
    got = windowed_knn(ArrayRows(points), 6, queries, window=500)
    assert np.array_equal(got, expected)
    every = np.arange(len(points))
    assert np.array_equal(
        windowed_knn(ArrayRows(points), 2, every, window=700), knn_distances(points, 2)
    )


def test_a_file_of_no_finite_point_is_refused(tmp_path: Path) -> None:
    from slicer_core.errors import PointCloudError

    path = tmp_path / "nan.ply"
    path.write_bytes(ply_bytes(np.full((5, 3), np.nan), faces=False))
    with pytest.raises(PointCloudError, match="holds no points"):
        _banded(path, SliceParameters(layers=3), tmp_path)


def test_a_forked_file_slice_equals_in_memory_and_leaves_no_thread(
    shared_data: Path, tmp_path: Path
) -> None:
    """The CLI's path: slice_file on forked processes, the kernels loaded on a thread
    while the store is sorted (its buckets on threads too); every thread ended."""
    import threading

    from slicer_core.forked import fork_available
    from slicer_core.io.banded import slice_file

    if not fork_available():
        pytest.skip("no fork here")
    path, parameters = shared_data / "horse.ply", SliceParameters(layers=30)
    expected = _in_memory(load_point_cloud(path).points, parameters)
    before = threading.active_count()
    result, _ = slice_file(
        path,
        parameters,
        scratch=tmp_path,
        bucket_rows=BUCKET_ROWS,
        sample=SAMPLE,
        window=WINDOW_ROWS,
        processes=2,
    )
    assert threading.active_count() == before
    assert result_to_dict(result) == result_to_dict(expected)


def test_banded_equals_in_memory_on_a_terrain_taller_than_its_band(tmp_path: Path) -> None:
    """The one-sheet fact of a cloud (``sections.one_sheet``) read from the store's rows,
    every k-th by height, as from the sorted array: the same open contour lines."""
    rng = np.random.default_rng(8)
    xy = rng.uniform(0.0, 100.0, (12_000, 2))
    relief = 5.0 * np.sin(xy[:, 0] / 15.0) * np.cos(xy[:, 1] / 20.0)
    path = tmp_path / "terrain.ply"
    path.write_bytes(ply_bytes(np.column_stack([xy, relief]), dtype="f8", faces=False))
    result = _assert_same(path, SliceParameters(layers=30), tmp_path)
    assert not any(layer.sections for layer in result.layers)


def test_every_kth_row_is_read_window_by_window() -> None:
    from slicer_core.pipeline import _strided_rows

    points = np.random.default_rng(3).random((1_003, 3))
    for stride, window in ((1, 100), (7, 50), (7, 3), (400, 1_000_000)):
        got = _strided_rows(ArrayRows(points), stride, window=window)
        assert np.array_equal(got, points[::stride]), (stride, window)
