"""The chord check's lookups (sections._unsupported, _local_at) against plain numpy."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.typing import NDArray

from slicer_core import sections


def _unsupported_reference(
    start: NDArray[np.float64], end: NDArray[np.float64], support: NDArray[np.float64], width: float
) -> float:
    """The check as first written: every sample against every point of the box."""
    length = float(np.hypot(*(end - start)))
    low, high = np.minimum(start, end) - width, np.maximum(start, end) + width
    near = support[np.all((support >= low) & (support <= high), axis=1)]
    steps = max(2, int(np.ceil(2.0 * length / width)) + 1)
    samples = start + np.linspace(0.0, 1.0, steps)[:, None] * (end - start)
    close = ((samples[:, None, :] - near[None, :, :]) ** 2).sum(axis=2) <= width * width
    held = np.flatnonzero(close.any(axis=1))
    if len(held) == 0:
        return length
    runs = np.diff(np.concatenate([[-1], held, [steps]])) - 1
    return float(runs.max() + 1) * length / (steps - 1) if runs.max() > 0 else 0.0


def _local_reference(
    where: NDArray[np.float64], points: NDArray[np.float64], local: NDArray[np.float64]
) -> NDArray[np.float64]:
    d2 = ((where[:, None, :] - points[None, :, :]) ** 2).sum(axis=2)
    return np.asarray(local[np.argmin(d2, axis=1)], dtype=np.float64)


def _support(rng: np.random.Generator, n: int) -> NDArray[np.float64]:
    """A curve's samples with gaps, scatter and a dense clump: (n, 2)."""
    t = np.sort(rng.uniform(0.0, 2.0 * np.pi, n))
    t = t[(t < 2.0) | (t > 3.5)]  # a gap of 1.5 radians
    xy = np.column_stack([10.0 * np.cos(t), 6.0 * np.sin(t)])
    xy += rng.normal(0.0, 0.05, xy.shape)
    clump = rng.normal([2.0, 1.0], 0.3, (n // 10, 2))
    return np.vstack([xy, clump])


@pytest.mark.parametrize("seed", range(6))
def test_unsupported_stretch_is_the_reference_bit_for_bit(seed: int) -> None:
    rng = np.random.default_rng(seed)
    support = _support(rng, 3000)
    found = 0
    for _ in range(300):
        start, end = support[rng.integers(len(support), size=2)]
        if rng.random() < 0.1:
            end = start.copy()  # a zero-length edge
        width = float(rng.choice([0.05, 0.2, 0.7, 3.0]))
        expected = _unsupported_reference(start, end, support, width)
        got = sections._unsupported(start, end, support, width)
        assert got == expected
        found += 0.0 < expected < float(np.hypot(*(end - start)))
    assert found > 10  # partly supported edges were among those compared


def test_unsupported_counts_a_point_exactly_width_away() -> None:
    # the samples of (0, 0)-(4, 0) every 0.5; the ends hold those within 1 of them, and
    # a point exactly 1 above the sample at x = 2 holds it: x = 1.5 and 2.5 stay free
    support = np.array([[2.0, 1.0], [0.0, 0.0], [4.0, 0.0]])
    start, end = np.array([0.0, 0.0]), np.array([4.0, 0.0])
    expected = _unsupported_reference(start, end, support, 1.0)
    assert sections._unsupported(start, end, support, 1.0) == expected
    assert expected == 1.0  # from x = 1 to x = 2 (and from 2 to 3)


def test_unsupported_takes_a_read_only_strided_support() -> None:
    rng = np.random.default_rng(9)
    xy = _support(rng, 800)
    band = np.column_stack([xy, rng.uniform(-1.0, 1.0, len(xy))])
    band.flags.writeable = False
    start, end = band[3, :2], band[400, :2]
    support = band[:, :2]  # a strided, read-only view, as the pipeline's band
    assert sections._unsupported(start, end, support, 0.3) == _unsupported_reference(
        start, end, support, 0.3
    )


@pytest.mark.parametrize("seed", range(4))
def test_local_spacing_at_is_that_of_the_nearest_point(seed: int) -> None:
    rng = np.random.default_rng(seed)
    points = _support(rng, 500)
    local = rng.uniform(0.5, 2.0, len(points))
    where = np.vstack([points[rng.integers(len(points), size=40)], rng.uniform(-12, 12, (40, 2))])
    got = sections._local_at(where, points, local)
    np.testing.assert_array_equal(got, _local_reference(where, points, local))
    # ties go to the first of equal distances, as np.argmin
    twins = np.array([[1.0, 0.0], [-1.0, 0.0]])
    assert sections._local_at(np.zeros((1, 2)), twins, np.array([3.0, 5.0]))[0] == 3.0
    assert sections._local_at(where, points, 1.25).tolist() == [1.25] * len(where)


def test_many_edges_at_once_are_each_edge_alone() -> None:
    rng = np.random.default_rng(11)
    support = _support(rng, 2000)
    line = support[rng.integers(len(support), size=60)]
    line.flags.writeable = False
    widths = rng.choice([0.1, 0.4, 2.0], size=59)
    got = sections._unsupported_many(line[:-1], line[1:], support, widths)
    expected = [
        _unsupported_reference(a, b, support, float(w))
        for a, b, w in zip(line[:-1], line[1:], widths, strict=True)
    ]
    assert got.tolist() == expected
    assert sections._unsupported_many(line[:0], line[:0], support, widths[:0]).shape == (0,)
    with pytest.raises(ValueError, match="positive"):
        sections._unsupported_many(line[:1], line[1:2], support, np.zeros(1))
