"""The JSON text is exactly json.dumps of the document, whichever way the floats are written.

`result_to_json` writes the layers directly (their coordinates through a numba kernel when
there are many) instead of calling json.dumps on the dicts of `result_to_dict`; these
tests hold it to the text the straightforward writer below produces, byte for byte.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator, Mapping
from dataclasses import replace
from typing import Any

import numpy as np
import pytest
from hypothesis import given
from numpy.typing import NDArray

from slicer_core.export import json_format, result_to_dict, result_to_json
from slicer_core.result import Contour, Layer, LayerError, SliceMetrics, SliceResult
from tests.core.test_export_cases import EXPORT_SETTINGS, PARAMETERS, results, sample_result

REPR_ONLY = 1 << 62  # a threshold no result reaches: every ring through repr
KERNEL_MIN_VALUES = json_format._KERNEL_MIN_VALUES
SOURCE = {"format": "ply", "points": 10, "dropped": 0, "bounds": [[0, -0.0, 1e-300], [1, 2, 3]]}
SECONDS = {"read": 0.125, "slice": 1e-7}

#: Floats whose text is easy to get wrong: signed zero, subnormals, the extremes, both
#: sides of the switches between fixed and exponent notation (1e-05, 0.0001, 1e+16).
AWKWARD = [
    -0.0,
    0.0,
    5e-324,
    -5e-324,
    1e-323,
    2.225073858507201e-308,
    2.2250738585072014e-308,
    1e-300,
    1e300,
    -1e300,
    1.7976931348623157e308,
    -1.7976931348623157e308,
    1e-05,
    9.999999999999999e-06,
    0.0001,
    0.00012345678901234567,
    1e15,
    1e16,
    9999999999999998.0,
    1.2345678901234567e16,
    123456789012345.6,
    0.1 + 0.2,
    1 / 3,
    2.0**-1074 * 3,
    2.0**63,
    2.0**64 + 2**12,
    1.0,
    -2.5,
    100.0,
    4.35,
    1e22,
    1e23,
    5e-310,
]


def _dumps(value: Any) -> str:
    return json.dumps(value, allow_nan=False, separators=(", ", ": "))


def reference_json(
    result: SliceResult,
    *,
    source: Mapping[str, Any] | None = None,
    seconds: Mapping[str, float] | None = None,
) -> str:
    """The document as json.dumps writes it: one top-level key, then one layer, a line."""
    data = result_to_dict(result, source=source, seconds=seconds)
    lines = []
    for key, value in data.items():
        if key == "layers" and value:
            body = ",\n".join(f"    {_dumps(layer)}" for layer in value)
            lines.append(f"  {_dumps(key)}: [\n{body}\n  ]")
        else:
            lines.append(f"  {_dumps(key)}: {_dumps(value)}")
    return "{\n" + ",\n".join(lines) + "\n}\n"


@pytest.fixture(params=["repr", "kernel"])
def writer(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> Iterator[str]:
    """Run a test with the coordinates written by repr, then by the numba kernel."""
    limit = REPR_ONLY if request.param == "repr" else 0
    monkeypatch.setattr(json_format, "_KERNEL_MIN_VALUES", limit)
    yield request.param


def _ring(values: list[float] | NDArray[Any]) -> NDArray[Any]:
    return np.asarray(values).reshape(-1, 2)


def awkward_result() -> SliceResult:
    """Awkward floats in every place, ints where floats go, an empty and a 1-point ring."""
    rng = np.random.default_rng(3)
    many = rng.normal(size=(300, 2)) * 10.0 ** rng.integers(-20, 20, size=(300, 2))
    layers = (
        Layer(
            index=np.int64(0),  # type: ignore[arg-type]
            z=-0.0,
            points=np.int32(12),  # type: ignore[arg-type]
            contours=(
                Contour(_ring(AWKWARD[:32]), closed=True, hole=False, area=1e300, class_points=5),
                Contour(
                    _ring([[0, 0], [4, 0], [4, 4]]),  # int coordinates: written as 0.0, 4.0
                    closed=True,
                    hole=True,
                    area=-8,  # type: ignore[arg-type]
                    class_points=np.uint16(3),  # type: ignore[arg-type]
                ),
                Contour(
                    np.empty((0, 2)),
                    closed=False,
                    hole=False,
                    area=0.0,
                    class_points=0,
                    reason='stuck "here" \u00e9\u2192 \\ \n',
                ),
            ),
            error=LayerError(mean=5e-324, sum=1e-300),
        ),
        Layer(
            index=1,
            z=2,  # type: ignore[arg-type]
            points=0,
            contours=(),
            error=LayerError(mean=None, sum=None),
        ),
        Layer(
            index=2,
            z=1e16,
            points=7,
            contours=(
                Contour(_ring([1e-5, -1e-5]), closed=False, hole=False, area=0.0, class_points=1),
                Contour(
                    many,
                    closed=True,
                    hole=False,
                    area=np.float32(0.1),  # type: ignore[arg-type]
                    class_points=300,
                ),
            ),
            error=LayerError(mean=math.nan, sum=math.inf),  # non-finite: written as null
        ),
    )
    metrics = SliceMetrics(
        layers=3, contours=5, cumulative_error=math.nan, mean_error=1e-300, unscored_layers=1
    )
    return SliceResult(parameters=PARAMETERS, layers=layers, metrics=metrics)


def test_reference_writer_is_what_result_to_json_wrote_before() -> None:
    """The reference holds the documented layout (one layer a line, ", " and ": ")."""
    text = reference_json(sample_result(), source=SOURCE)
    assert text.startswith('{\n  "schema": "slicer-result/1",\n  "source": {"format": "ply"')
    assert (
        '\n    {"index": 0, "z": 0.25, "points": 120, "contours": [{"points": [[0.0, 0.0]' in text
    )
    assert '"reason": "no candidate within K neighbours after 3 steps"}' in text
    assert text.endswith('"unscored_layers": 1, "seconds": {}},\n  "warnings": []\n}\n')


@pytest.mark.parametrize("make", [sample_result, awkward_result], ids=["sample", "awkward"])
def test_text_is_the_reference_text(writer: str, make: Any) -> None:
    result = make()
    text = result_to_json(result, source=SOURCE, seconds=SECONDS)
    assert text == reference_json(result, source=SOURCE, seconds=SECONDS)
    assert json.loads(text) == result_to_dict(result, source=SOURCE, seconds=SECONDS)
    assert result_to_json(result) == reference_json(result)


def test_awkward_floats_keep_their_repr(writer: str) -> None:
    text = result_to_json(awkward_result())
    for value in AWKWARD[:32]:
        assert repr(value) in text
    assert '"z": -0.0' in text and '"z": 2.0' in text and '"z": 1e+16' in text
    assert "[[1e-05, -1e-05]]" in text and "5e-324" in text and '"area": -8.0' in text
    assert '"points": [], "closed": false' in text


def test_rings_are_written_as_repr_writes_them(writer: str) -> None:
    """Random bit patterns, every power of two and its neighbours, powers of ten, integers."""
    rng = np.random.default_rng(11)
    noise = rng.integers(0, 2**64, size=60_000, dtype=np.uint64).view(np.float64)
    powers = np.ldexp(1.0, np.arange(-1074, 1024))
    tens = np.array(
        [10.0**e for e in range(-300, 300)] + [float(f"1e{e}") for e in range(-323, 309)]
    )
    shorts = np.array(
        [
            float(f"{m}e{e}")
            for m, e in zip(
                rng.integers(1, 10**6, 5000), rng.integers(-320, 300, 5000), strict=True
            )
        ]
    )
    values = np.concatenate(
        [
            noise,
            powers,
            -powers,
            np.nextafter(powers, np.inf),
            np.nextafter(powers, 0.0),
            tens,
            np.nextafter(tens, np.inf),
            np.nextafter(tens, 0.0),
            shorts,
            np.arange(-3000.0, 3000.0),
            np.arange(0, 6000) / 1000,
            np.arange(1, 3000, dtype=np.uint64).view(np.float64),  # the smallest subnormals
            np.array(AWKWARD),
        ]
    )
    values = values[np.isfinite(values)]
    values = values[: len(values) // 2 * 2]
    rings = np.split(values.reshape(-1, 2), np.sort(rng.integers(0, len(values) // 2, 500)))
    assert json_format._ring_texts(rings) == [repr(ring.tolist()) for ring in rings]


def test_large_result_uses_the_kernel_and_gives_the_same_text(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    calls = []
    kernel = json_format._kernel

    def counted() -> Any:
        calls.append(1)
        return kernel()

    monkeypatch.setattr(json_format, "_kernel", counted)
    rng = np.random.default_rng(5)
    base = sample_result()
    points = rng.normal(size=(KERNEL_MIN_VALUES // 2, 2))  # just the threshold's coordinates
    small = replace(base.layers[0].contours[0], points=points[:1])
    layer = replace(base.layers[0], contours=(small,))
    result = replace(base, layers=(layer, *base.layers[1:]))
    assert result_to_json(result) == reference_json(result) and not calls
    contour = replace(base.layers[0].contours[0], points=points)
    result = replace(base, layers=(replace(layer, contours=(contour, small)), *base.layers[1:]))
    assert result_to_json(result, source=SOURCE) == reference_json(result, source=SOURCE)
    assert calls == [1]


def _broken(layer: int, **changes: Any) -> SliceResult:
    result = awkward_result()
    layers = list(result.layers)
    layers[layer] = replace(layers[layer], **changes)
    return replace(result, layers=tuple(layers))


def _bad_points(layer: int, contour: int) -> SliceResult:
    result = awkward_result()
    rings = list(result.layers[layer].contours)
    rings[contour] = replace(rings[contour], points=np.array([[0.0, math.inf]]))
    return _broken(layer, contours=tuple(rings))


def _bad_area(layer: int, contour: int) -> SliceResult:
    result = awkward_result()
    rings = list(result.layers[layer].contours)
    rings[contour] = replace(rings[contour], area=math.nan)
    return _broken(layer, contours=tuple(rings))


@pytest.mark.parametrize(
    ("result", "message"),
    [
        pytest.param(_bad_points(2, 1), r"layers\[2\]\.contours\[1\]\.points", id="points"),
        pytest.param(_broken(1, z=math.inf), r"layers\[1\]\.z is not finite", id="z"),
        pytest.param(_bad_area(0, 1), r"layers\[0\]\.contours\[1\]\.area", id="area"),
        pytest.param(  # the first problem in layer order is the one named
            _broken(0, z=math.nan, contours=_bad_points(0, 2).layers[0].contours),
            r"layers\[0\]\.contours\[2\]\.points holds non-finite",
            id="points-before-z",
        ),
    ],
)
def test_non_finite_values_are_refused_as_before(
    writer: str, result: SliceResult, message: str
) -> None:
    with pytest.raises(ValueError, match=message) as written:
        result_to_json(result)
    with pytest.raises(ValueError) as reference:
        reference_json(result)
    assert str(written.value) == str(reference.value)


@EXPORT_SETTINGS
@given(results())
def test_any_result_is_written_as_the_reference_writes_it(result: SliceResult) -> None:
    expected = reference_json(result, seconds=SECONDS)
    for limit in (REPR_ONLY, 0):  # a function-scoped monkeypatch cannot serve @given
        json_format._KERNEL_MIN_VALUES = limit
        try:
            assert result_to_json(result, seconds=SECONDS) == expected
        finally:
            json_format._KERNEL_MIN_VALUES = KERNEL_MIN_VALUES
