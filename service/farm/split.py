"""Slice one job in layer ranges: the pipeline's plan, computed once, then any range of it.

``slicer_core.pipeline.slice_point_cloud`` works on whole clouds. A split job computes the
same plan (rotation, height order, heights, resolved parameters, local spacing, slab
bounds) once, saves it next to the attempt's files, and each part slices its range of
layers with the pipeline's own per-layer function. The merged layers are the very values
an unsplit run computes (``tests/service/farm/test_split.py`` holds that equality).
"""

from __future__ import annotations

import json
import pickle
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from slicer_core import pipeline
from slicer_core.auto import resolve_parameters
from slicer_core.layers import plan_heights, rotation_to_z, slab_bounds
from slicer_core.parameters import ResolvedParameters, SliceParameters
from slicer_core.result import Layer, SliceResult
from slicer_core.spacing import point_spacing, spacing_profile

PLAN_DIR = "plan"


@dataclass(frozen=True)
class Plan:
    """What every layer of a slice needs: the cloud in height order and the layer plan.

    ``cloud`` is ``(n, 3)`` rotated so the build direction is +z and sorted by z;
    slab ``i`` is ``cloud[starts[i]:stops[i]]`` at ``heights[i]``.
    """

    cloud: NDArray[np.float64]
    local: NDArray[np.float64] | None
    heights: NDArray[np.float64]
    starts: NDArray[np.intp]
    stops: NDArray[np.intp]
    resolved: ResolvedParameters

    @property
    def layers(self) -> int:
        return len(self.heights)


def make_plan(points: NDArray[np.float64], parameters: SliceParameters) -> Plan:
    """The plan of ``slice_point_cloud(points, parameters)``, step for step.

    It mirrors the start of ``slice_point_cloud``; when that changes, this must follow
    (``tests/service/farm/test_split.py`` fails until it does).
    """
    cloud = pipeline._validated(points)
    rotation = rotation_to_z(parameters.build_direction)
    if not np.array_equal(rotation, np.eye(3)):
        cloud = cloud @ rotation.T
    order = np.argsort(cloud[:, 2], kind="stable")
    cloud = cloud[order]
    z = cloud[:, 2]
    heights, thickness = plan_heights(
        float(z[0]),
        float(z[-1]),
        layers=parameters.layers,
        layer_thickness=parameters.layer_thickness,
        max_layers=parameters.max_layers,
    )
    local: NDArray[np.float64] | None
    if parameters.cluster_distance is None:
        spacing, local = spacing_profile(cloud)
    else:
        spacing, local = point_spacing(cloud), None
    resolved = resolve_parameters(parameters, point_spacing=spacing, layer_thickness=thickness)
    starts, stops = slab_bounds(z, heights, thickness / 2)
    return Plan(cloud, local, heights, starts, stops, resolved)


def slice_range(
    plan: Plan, first: int, stop: int, *, progress: Callable[[int], None] | None = None
) -> list[Layer]:
    """Layers ``first .. stop - 1`` of the plan; ``progress(index)`` after each one."""
    layers = []
    for index in range(first, stop):
        begin, end = int(plan.starts[index]), int(plan.stops[index])
        slab = np.asarray(plan.cloud[begin:end])
        local = None if plan.local is None else np.asarray(plan.local[begin:end])
        layers.append(
            pipeline._slice_layer(index, float(plan.heights[index]), slab, local, plan.resolved)
        )
        if progress is not None:
            progress(index)
    return layers


def merge(resolved: ResolvedParameters, layers: list[Layer]) -> SliceResult:
    """The result of all layers, as ``slice_point_cloud`` builds it."""
    ordered = sorted(layers, key=lambda layer: layer.index)
    return SliceResult(
        parameters=resolved, layers=tuple(ordered), metrics=pipeline._metrics(ordered)
    )


def ranges(layers: int, size: int) -> list[tuple[int, int]]:
    """``[first, stop)`` ranges of at most ``size`` layers covering ``0 .. layers - 1``."""
    return [(first, min(first + size, layers)) for first in range(0, layers, size)]


# ---- on disk, shared by the parts of one attempt --------------------------------------


def save_plan(folder: Path, plan: Plan, source: dict[str, Any]) -> None:
    """Write the plan into ``folder`` (arrays as ``.npy`` so that parts map them)."""
    folder.mkdir(parents=True, exist_ok=True)
    for name in ("cloud", "heights", "starts", "stops"):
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
