"""The printable outputs of every real file hold its closed sections and no open curve."""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from slicer_core.export import cli_text, png_zip_bytes, threemf_bytes
from slicer_core.export.printable import bounds, printable_layers
from slicer_core.export.table import DEFAULT_PIXEL_SIZE
from slicer_core.io import load_input
from slicer_core.parameters import SliceParameters
from slicer_core.result import SliceResult
from slicer_core.slicing import slice_input
from tests.bench_cases import REAL_UP
from tests.cli_reader import read_cli
from tests.core.test_export_printers import read_3mf, region

pytestmark = [pytest.mark.slow, pytest.mark.data]

LAYERS = 24
#: The input units of the real files (MANIFEST.md), so that the printable outputs are the
#: parts' true size in mm; the others are taken as mm (lidar-simple.las: US feet, no unit).
UNITS = {
    "bunny.ply": "m",
    "bunny-scan.ply": "m",
    "pcl-bunny.pcd": "m",
    "pcl-milk.pcd": "m",
    "pcl-colored-cloud.pcd": "m",
    "horse.ply": "m",
    "gymball.xyz": "m",
    "featuretype.stl": "in",
}
#: Pixels the smallest layer's sections span in the masks checked. A 1-bit mask sampled at
#: pixel centres errs by up to half a pixel along the outline (a few pixels in all, in
#: practice), so it holds a section's area to 1% only when the section spans enough pixels:
#: at the default 0.05 mm the top layer of teapot.obj (6 mm wide at true size; 0.115 mm2)
#: is 46 pixels, one pixel 2.2% of it. The masks are checked at the pixel size at which
#: every layer spans this many (the default where that is already so; 0.0076 mm for the
#: teapot), and every layer is held to 1%.
RESOLVED = 2000
BUDGET = 16_000_000  # pixels a mask at most in this test: lidar's 3.4 km at 0.05 mm is not


@pytest.fixture(scope="module", params=sorted(REAL_UP))
def sliced(request: pytest.FixtureRequest, shared_data: Path) -> tuple[str, SliceResult]:
    file = str(request.param)
    if not (shared_data / file).is_file():
        pytest.skip(f"{file} is not in {shared_data}")
    parameters = SliceParameters(
        layers=LAYERS, build_direction=REAL_UP[file], units=UNITS.get(file, "mm")
    )
    return file, slice_input(load_input(shared_data / file), parameters)  # meshes as meshes


def test_cli_3mf_and_masks_hold_every_closed_section_and_no_open_curve(
    sliced: tuple[str, SliceResult],
) -> None:
    file, result = sliced
    printed = printable_layers(result)
    closed = [
        sum(c.closed and len(c.points) >= 3 for c in layer.contours) for layer in result.layers
    ]
    rings = [len(layer.rings) for layer in printed]
    assert rings == closed, f"{file}: a closed section was not printed"

    cli = read_cli(cli_text(result))  # strict: dir 0/1 rings closed and oriented, header true
    assert [len(layer.polylines) for layer in cli.layers] == rings
    assert all(p.direction != 2 for layer in cli.layers for p in layer.polylines), file
    assert cli.units == 1.0 and cli.layers[0].z == pytest.approx(printed[0].top)

    slices = read_3mf(threemf_bytes(result))  # every polygon closes on its start vertex
    assert [len(polygons) for _, polygons in slices] == rings

    box = bounds(printed)
    if box is None:
        return
    shapes = [region(list(layer.rings)) for layer in printed]
    width, height = box[1] - box[0]
    budget = float(np.sqrt(width * height / BUDGET))  # the finest pixel the budget allows
    smallest = min(shape.area for shape in shapes if shape.area > 0)
    pixel_size = max(min(DEFAULT_PIXEL_SIZE, float(np.sqrt(smallest / RESOLVED))), budget)
    spans = smallest / pixel_size**2
    assert spans > 0.999 * RESOLVED, f"{file}: its smallest section is only {spans:.0f} pixels"
    with zipfile.ZipFile(io.BytesIO(png_zip_bytes(result, pixel_size=pixel_size))) as package:
        manifest = json.loads(package.read("manifest.json"))
        for entry, shape in zip(manifest["layers"], shapes, strict=True):
            image = np.asarray(Image.open(io.BytesIO(package.read(entry["file"]))))
            filled = image.sum() * pixel_size**2
            assert abs(filled - shape.area) <= 0.01 * shape.area, (file, entry["file"], pixel_size)
