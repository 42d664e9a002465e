"""Results shared by the export tests (hand-built, and a hypothesis strategy); their checks."""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st
from numpy.typing import NDArray

from slicer_core.parameters import ResolvedParameters
from slicer_core.result import Contour, Layer, LayerError, SliceMetrics, SliceResult

PARAMETERS = ResolvedParameters(
    method="compound",
    layer_thickness=0.5,
    build_direction=(0.0, 0.0, 1.0),
    column_radius=0.125,
    cluster_distance=0.3,
    neighbors=40,
    stop_distance=0.0625,
    point_spacing=0.1,
)


def ring(points: list[tuple[float, float]]) -> NDArray[np.float64]:
    """A read-only ``(m, 2)`` array."""
    array = np.array(points, dtype=np.float64)
    array.flags.writeable = False
    return array


def shoelace(points: NDArray[np.float64]) -> float:
    """Signed area, positive for counter-clockwise."""
    x, y = points[:, 0], points[:, 1]
    return float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y)) / 2


OUTER = ring([(0.0, 0.0), (4.0, 0.0), (4.0, 4.0), (0.0, 4.0)])  # counter-clockwise
HOLE = ring([(1.0, 1.0), (1.0, 3.0), (3.0, 3.0), (3.0, 1.0)])  # clockwise
OPEN = ring([(5.0, 0.5), (6.0, 1.25), (7.5, 0.75)])
SMALL = ring([(1.5, 1.5), (2.5, 1.5), (2.5, 2.5), (1.5, 2.5)])  # counter-clockwise, side 1


def sample_result() -> SliceResult:
    """Four layers: square with a square hole; open polyline; empty; unscored (error None)."""
    layers = (
        Layer(
            index=0,
            z=0.25,
            points=120,
            contours=(
                Contour(points=OUTER, closed=True, hole=False, area=16.0, class_points=90),
                Contour(points=HOLE, closed=True, hole=True, area=-4.0, class_points=30),
            ),
            error=LayerError(mean=0.0125, sum=1.5),
        ),
        Layer(
            index=1,
            z=0.75,
            points=33,
            contours=(
                Contour(
                    points=OPEN,
                    closed=False,
                    hole=False,
                    area=0.0,
                    class_points=33,
                    reason="no candidate within K neighbours after 3 steps",
                ),
                Contour(points=SMALL, closed=True, hole=False, area=1.0, class_points=12),
            ),
            error=LayerError(mean=0.1, sum=3.3000000000000003),
        ),
        Layer(index=2, z=1.25, points=0, contours=(), error=LayerError(mean=None, sum=None)),
        Layer(index=3, z=1.75, points=7, contours=(), error=LayerError(mean=None, sum=None)),
    )
    metrics = SliceMetrics(
        layers=4, contours=4, cumulative_error=4.8, mean_error=4.8 / 153, unscored_layers=1
    )
    return SliceResult(parameters=PARAMETERS, layers=layers, metrics=metrics)


FINITE = st.floats(allow_nan=False, allow_infinity=False, width=64)
OPTIONAL = st.none() | FINITE
#: Coordinates a real cloud can have (any float64 would overflow a drawing's extent).
PLAUSIBLE = st.floats(min_value=-1e9, max_value=1e9, allow_nan=False)


EXPORT_SETTINGS = settings(
    max_examples=60,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)


@st.composite
def contours(draw: st.DrawFn, values: st.SearchStrategy[float] = FINITE) -> Contour:
    """Any contour: 0 to 6 points drawn from ``values``, open ones with a text reason."""
    size = draw(st.integers(0, 6))
    points = np.array(draw(st.lists(values, min_size=2 * size, max_size=2 * size)))
    closed = draw(st.booleans())
    return Contour(
        points=points.reshape(size, 2),
        closed=closed,
        hole=draw(st.booleans()),
        area=draw(FINITE),
        class_points=draw(st.integers(0, 10**9)),
        reason=None if closed else draw(st.text(max_size=20)),
    )


@st.composite
def results(draw: st.DrawFn, values: st.SearchStrategy[float] = FINITE) -> SliceResult:
    """Any result of 0 to 4 layers (its numbers need not be consistent with each other)."""
    layers = tuple(
        Layer(
            index=index,
            z=draw(values),
            points=draw(st.integers(0, 10**12)),
            contours=tuple(draw(st.lists(contours(values), max_size=3))),
            error=LayerError(mean=draw(OPTIONAL), sum=draw(OPTIONAL)),
        )
        for index in range(draw(st.integers(0, 4)))
    )
    metrics = SliceMetrics(
        layers=len(layers),
        contours=draw(st.integers(0, 100)),
        cumulative_error=draw(FINITE),
        mean_error=draw(FINITE),
        unscored_layers=draw(st.integers(0, 4)),
    )
    return SliceResult(parameters=PARAMETERS, layers=layers, metrics=metrics)


def test_sample_rings_have_the_orientation_they_claim() -> None:
    result = sample_result()
    for layer in result.layers:
        for contour in layer.contours:
            if contour.closed:
                assert np.isclose(shoelace(contour.points), contour.area)
                assert (contour.area < 0) == contour.hole
            else:
                assert contour.reason
