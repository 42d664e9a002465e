"""The result's warnings name likely mistakes only where the data supports them (real files)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from slicer_core.io import load_point_cloud
from slicer_core.parameters import SliceParameters
from slicer_core.pipeline import slice_point_cloud
from slicer_core.placement import unit_warning
from slicer_core.result import SliceResult
from tests.bench_cases import REAL_UP


@pytest.mark.parametrize(
    ("extent", "units", "named"),
    [
        ((0.1, 0.05, 0.15), "mm", "m"),  # a part in metres read as mm
        ((150.0e3, 120.0e3, 150.0e3), "m", "mm"),  # a part in mm read as metres
        ((0.2, 0.15, 0.1), "um", "mm"),  # a part in mm read as micrometres
        ((3359.0, 4636.0, 180.0), "mm", None),  # lidar-simple.las (US feet): a real tile
        ((3102.0, 2555.0, 4416.0), "m", None),  # gymball.xyz with --units m: a room scan
        ((3.0e6, 2.0e6, 1.0e5), "mm", None),  # a km of terrain in metres read as mm
    ],
)
def test_a_unit_is_named_only_where_it_makes_the_part_printable(
    extent: tuple[float, float, float], units: str, named: str | None
) -> None:
    warning = unit_warning(np.array(extent), units)
    assert warning is not None, extent
    if named is None:
        assert "did you mean" not in warning, warning
    else:
        assert warning.endswith(f"did you mean `--units {named}`?"), warning
    assert "um`" not in warning  # a large part is never taken for micrometres


def test_a_printable_part_gets_no_unit_warning() -> None:
    for extent in ((1.5, 1.0, 1.0), (150.0, 120.0, 160.0), (1990.0, 10.0, 10.0)):
        assert unit_warning(np.array(extent), "mm") is None


def _sliced(shared_data: Path, name: str, units: str = "mm") -> SliceResult:
    cloud = np.asarray(load_point_cloud(shared_data / name).points)
    parameters = SliceParameters(layers=40, build_direction=REAL_UP[name], units=units)
    return slice_point_cloud(cloud, parameters)


def test_regression_terrain_and_a_room_scan_are_not_told_another_unit(
    shared_data: Path,
) -> None:
    # lidar-simple.las (US feet, 4.6e3 across) was told "did you mean `--units um`"
    # (a 4.6 mm tile), gymball.xyz with --units m (a ball on a floor, 4.4 m of room)
    # "did you mean `--units in`": the unit nearest to 100 mm, however absurd.
    for name, units in (("lidar-simple.las", "mm"), ("gymball.xyz", "m")):
        warnings = _sliced(shared_data, name, units=units).warnings
        (size,) = [w for w in warnings if w.startswith("the part is")]
        assert "larger than any build volume" in size and "did you mean" not in size, size
    # the bunny in metres read as mm is still told so
    warnings = _sliced(shared_data, "bunny.ply").warnings
    assert warnings[0].endswith("did you mean `--units m`?"), warnings


def test_regression_a_closed_body_is_not_said_to_have_no_closed_boundary(
    shared_data: Path,
) -> None:
    # dragon.ply's vertices (a closed body, decimated): 5 of 40 layers left a piece of
    # a sparse section open ("open surface") beside the sections they close, and the
    # result said "5 where the data has no closed boundary".
    result = _sliced(shared_data, "dragon.ply")
    assert all(layer.sections for layer in result.layers if layer.points > 100)
    assert not any("no closed boundary" in w for w in result.warnings), result.warnings
    # one-sided scans still are (see test_open_surfaces for their layers)
    milk = _sliced(shared_data, "pcl-milk.pcd")
    assert any("no closed boundary (open surface)" in w for w in milk.warnings), milk.warnings
