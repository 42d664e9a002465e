"""The one-sheet test's kernel (``_sheet_kernel.second_sheets``) against plain numpy."""

from __future__ import annotations

import numpy as np
import pytest

from slicer_core._sheet_kernel import second_sheets


def _reference(points: np.ndarray, asked: np.ndarray, k: int, rise: float) -> int:
    """Brute force: each asked point's k nearest others in xy, any more than rise off."""
    found = 0
    for q in asked:
        d = np.hypot(*(points[:, :2] - points[q, :2]).T)
        d[q] = np.inf
        near = np.argsort(d, kind="stable")[:k]
        found += bool(np.any(np.abs(points[near, 2] - points[q, 2]) > rise))
    return found


def _shell(n: int, rng: np.random.Generator, axes: tuple[float, float, float]) -> np.ndarray:
    unit = rng.normal(size=(n, 3))
    return unit / np.linalg.norm(unit, axis=1)[:, None] * np.array(axes)


@pytest.mark.parametrize("seed", range(3))
def test_second_sheets_equal_the_brute_force_count(seed: int) -> None:
    rng = np.random.default_rng(seed)
    clouds = {
        "flat ellipsoid": _shell(3000, rng, (5.0, 3.0, 0.4)),
        "terrain": np.column_stack([rng.random((2000, 2)), 0.05 * rng.random(2000)]),
        "long thin strip": np.column_stack(
            [1000.0 * rng.random(1500), rng.random(1500), rng.random(1500)]
        ),
        "clumps far apart": np.vstack(
            [rng.normal(size=(500, 3)), rng.normal(size=(500, 3)) + np.array([1e4, -3e3, 2.0])]
        ),
    }
    for name, points in clouds.items():
        asked = np.sort(rng.choice(len(points), size=200, replace=False)).astype(np.intp)
        for k, rise in ((8, 0.1), (3, 0.5), (len(points) - 1, 1.0)):
            got = second_sheets(np.ascontiguousarray(points), asked, k, rise)
            assert got == _reference(points, asked, k, rise), (name, k, rise)


def test_one_point_above_another_is_a_second_sheet() -> None:
    points = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 5.0], [1.0, 0.0, 0.0]])
    assert second_sheets(points, np.array([0, 2], dtype=np.intp), 1, 1.0) == 1
    assert second_sheets(points, np.array([0, 1, 2], dtype=np.intp), 2, 1.0) == 3
