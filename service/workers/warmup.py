"""Imported by the forkserver: compile the pipeline once so every job process starts warm."""

from __future__ import annotations

import contextlib

import numpy as np


def warm_up() -> None:
    """Slice a tiny seeded cylinder (JIT kernels load once, in the forkserver)."""
    from slicer_core.parameters import SliceParameters
    from slicer_core.pipeline import slice_point_cloud

    rng = np.random.default_rng(0)
    angles = rng.uniform(0.0, 2.0 * np.pi, 400)
    points = np.column_stack([np.cos(angles), np.sin(angles), rng.uniform(0.0, 1.0, 400)])
    slice_point_cloud(points, SliceParameters(layers=2))


with contextlib.suppress(Exception):  # a cold start is slower, never fatal
    warm_up()
