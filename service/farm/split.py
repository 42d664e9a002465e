"""Slice one job in layer ranges: the pipeline's plan, computed once, then any range of it.

A split job computes the plan of ``slicer_core.pipeline`` (``plan_slice``) once, saves it
next to the attempt's files, and each part slices its range with ``slice_layers``; the
merged layers (``assemble``) are the very values an unsplit run computes
(``tests/service/farm/test_split.py`` holds that equality).
"""

from __future__ import annotations

import json
import pickle
from pathlib import Path
from typing import Any

import numpy as np

from slicer_core.parameters import ResolvedParameters
from slicer_core.pipeline import SlicePlan as Plan
from slicer_core.pipeline import assemble as merge
from slicer_core.pipeline import plan_slice as make_plan
from slicer_core.pipeline import slice_layers as slice_range
from slicer_core.result import Layer

PLAN_DIR = "plan"

__all__ = ["PLAN_DIR", "Plan", "make_plan", "merge", "slice_range"]


def ranges(layers: int, size: int) -> list[tuple[int, int]]:
    """``[first, stop)`` ranges of at most ``size`` layers covering ``0 .. layers - 1``."""
    return [(first, min(first + size, layers)) for first in range(0, layers, size)]


# ---- on disk, shared by the parts of one attempt --------------------------------------


def save_plan(folder: Path, plan: Plan, source: dict[str, Any]) -> None:
    """Write the plan into ``folder`` (arrays as ``.npy`` so that parts map them)."""
    folder.mkdir(parents=True, exist_ok=True)
    for name in ("cloud", "heights", "starts", "stops", "band_starts", "band_stops"):
        np.save(folder / f"{name}.npy", getattr(plan, name))
    if plan.local is not None:
        np.save(folder / "local.npy", plan.local)
    with open(folder / "resolved.pkl", "wb") as handle:
        pickle.dump(plan.resolved, handle)
    # written last: its presence means the plan is complete
    (folder / "source.json").write_text(json.dumps(source))


def load_plan(folder: Path) -> tuple[Plan, dict[str, Any]]:
    """The plan saved by ``save_plan`` (the big arrays memory-mapped) and the source."""
    source: dict[str, Any] = json.loads((folder / "source.json").read_text())
    local_path = folder / "local.npy"
    with open(folder / "resolved.pkl", "rb") as handle:
        resolved: ResolvedParameters = pickle.load(handle)
    plan = Plan(
        cloud=np.load(folder / "cloud.npy", mmap_mode="r"),
        local=np.load(local_path, mmap_mode="r") if local_path.exists() else None,
        heights=np.load(folder / "heights.npy"),
        starts=np.load(folder / "starts.npy"),
        stops=np.load(folder / "stops.npy"),
        band_starts=np.load(folder / "band_starts.npy"),
        band_stops=np.load(folder / "band_stops.npy"),
        resolved=resolved,
    )
    return plan, source


def part_path(folder: Path, first: int) -> Path:
    return folder / f"part-{first:06d}.pkl"


def save_part(folder: Path, first: int, layers: list[Layer]) -> None:
    from service.files import atomic_write_bytes

    atomic_write_bytes(part_path(folder, first), pickle.dumps(layers))


def load_parts(folder: Path) -> list[Layer]:
    layers: list[Layer] = []
    for path in sorted(folder.glob("part-*.pkl")):
        with open(path, "rb") as handle:
            layers.extend(pickle.load(handle))
    return layers
