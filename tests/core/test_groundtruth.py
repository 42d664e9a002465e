"""Ground truth on the real models: slices of seeded samples against exact mesh sections."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest
import trimesh

from slicer_core.parameters import SliceParameters
from slicer_core.pipeline import slice_point_cloud
from slicer_core.result import SliceResult
from tests.groundtruth import Case, Summary, build_case, evaluate, load_model

pytestmark = [pytest.mark.slow, pytest.mark.data]

POINTS = 100_000
LAYERS = 40
SEED = 0
MODELS = ["horse", "fertility"]
VARIANTS: dict[str, dict[str, float]] = {
    "clean": {},
    "density-10x": {"density": 10.0},
    "noise-0.2": {"noise": 0.2},
}

Run = tuple[Case, SliceResult, Summary]


@pytest.fixture(scope="module")
def run(shared_data: Path) -> Callable[[str, str], Run]:
    """``run(model, variant)``: sample, slice and score once per module."""
    meshes: dict[str, trimesh.Trimesh] = {}
    done: dict[tuple[str, str], Run] = {}

    def get(model: str, variant: str) -> Run:
        if (model, variant) not in done:
            if model not in meshes:
                meshes[model] = load_model(shared_data, model)
            case = build_case(
                meshes[model],
                name=model,
                points=POINTS,
                layers=LAYERS,
                seed=SEED,
                **VARIANTS[variant],
            )
            result = slice_point_cloud(case.points, SliceParameters(layers=LAYERS))
            summary = evaluate(result, case.truths, case.spacing, heights=case.heights)
            print(f"\n{model} {variant}: {summary.describe()}")
            done[model, variant] = (case, result, summary)
        return done[model, variant]

    return get


def _report(model: str, variant: str, summary: Summary) -> str:
    lines = [f"{model} ({variant}): {summary.describe()}", "worst layers:"]
    lines += [f"  {score.describe()}" for score in summary.worst(5)]
    return "\n".join(lines)


@pytest.mark.parametrize("model", MODELS)
def test_mean_iou_at_least_0_95(run: Callable[[str, str], Run], model: str) -> None:
    _, _, summary = run(model, "clean")
    assert summary.mean_iou >= 0.95, _report(model, "clean", summary)


@pytest.mark.parametrize("model", MODELS)
def test_contour_count_matches_in_95_percent_of_layers(
    run: Callable[[str, str], Run], model: str
) -> None:
    _, _, summary = run(model, "clean")
    mismatched = [s.describe() for s in summary.layers if not s.count_match]
    assert summary.count_match >= 0.95, (
        _report(model, "clean", summary) + "\nmismatched:\n" + "\n".join(mismatched)
    )


@pytest.mark.parametrize("model", MODELS)
def test_every_closed_contour_is_simple(run: Callable[[str, str], Run], model: str) -> None:
    _, _, summary = run(model, "clean")
    assert summary.simple_fraction == 1.0, _report(model, "clean", summary)


@pytest.mark.parametrize("model", MODELS)
def test_boundary_within_0_6_spacing(run: Callable[[str, str], Run], model: str) -> None:
    _, _, summary = run(model, "clean")
    assert summary.boundary_distance <= 0.6, _report(model, "clean", summary)


@pytest.mark.parametrize("variant", ["density-10x", "noise-0.2"])
@pytest.mark.parametrize("model", MODELS)
def test_mean_iou_at_least_0_92_on_hard_clouds(
    run: Callable[[str, str], Run], model: str, variant: str
) -> None:
    _, _, summary = run(model, variant)
    assert summary.mean_iou >= 0.92, _report(model, variant, summary)


def test_compound_beats_vertical_on_cat(shared_data: Path) -> None:
    """The paper's claim (IV.B): compounded projection lowers the cumulative error."""
    case = build_case(
        load_model(shared_data, "cat"), name="cat", points=POINTS, layers=LAYERS, seed=SEED
    )
    errors = {
        method: slice_point_cloud(
            case.points, SliceParameters(method=method, layers=LAYERS)
        ).metrics.cumulative_error
        for method in ("compound", "vertical")
    }
    reduction = 1.0 - errors["compound"] / errors["vertical"]
    figures = (
        f"cat: cumulative error compound {errors['compound']:.6g}, "
        f"vertical {errors['vertical']:.6g}, reduction {100 * reduction:.1f}% (paper: 26%)"
    )
    print(f"\n{figures}")
    assert errors["compound"] < errors["vertical"], figures
