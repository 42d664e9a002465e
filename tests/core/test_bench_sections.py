"""A reduced issue-9 benchmark on two procedural shapes: every layer valid, sane figures."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from tests.bench_cases import (
    CLEAN_COUNT,
    CLEAN_IOU,
    PATCHY_COUNT,
    PATCHY_IOU,
    CaseFigures,
    chosen_layers,
    clean_cloud,
    override_value,
    patchy_cloud,
    reduced_config,
    run_case,
)
from tests.procedural import procedural_mesh

SAMPLE = 10  # layers scored per case (a seeded subset of the plan's layers)
# Far below the targets: a broken pipeline (nothing closed, rings anywhere) fails here.
FLOOR = {"clean": (0.8, 0.6), "patchy": (0.3, 0.2)}  # (mean IoU, share of right counts)
CASES = [
    ("spheres-0", "clean", 6.0),
    ("spheres-0", "clean", 0.3),
    ("plate-0", "clean", 6.0),
    ("plate-0", "clean", 0.3),
    ("spheres-0", "patchy", 3.0),
    ("plate-0", "patchy", 3.0),
    # thin walls close together (44d074f gave invalid layers here; before the split along
    # the curves, the walls of neighbouring tubes were joined: IoU 0.57 / 0.47)
    ("tubes-0", "clean", 6.0),
    ("tubes-0", "clean", 1.0),
]
VALIDITY_ONLY: list[tuple[str, str, float]] = []
Run = Callable[[str, str, float], CaseFigures]


def test_small_plans_score_every_layer_big_ones_a_seeded_subset() -> None:
    config = reduced_config(sample=7, full=20)
    assert np.array_equal(chosen_layers("a/clean/t6", 20, config), np.arange(20))
    subset = chosen_layers("a/clean/t0.1", 5000, config)
    assert len(subset) == 7 and np.all(np.diff(subset) > 0) and subset[-1] < 5000
    assert np.array_equal(subset, chosen_layers("a/clean/t0.1", 5000, config))
    assert not np.array_equal(subset, chosen_layers("b/clean/t0.1", 5000, config))


def test_overrides_read_spacings_numbers_and_names() -> None:
    assert override_value("cluster_distance", "2sp", 0.5) == 1.0
    assert override_value("neighbors", "12", 0.5) == 12
    assert override_value("column_radius", "0.25", 0.5) == 0.25
    assert override_value("contour", "crust", 0.5) == "crust"
    config = reduced_config(sample=1)
    config = type(config)(**{**config.__dict__, "overrides": (("cluster_distance", "3sp"),)})
    assert config.parameters(0.1, layers=5).cluster_distance == pytest.approx(0.3)


@pytest.fixture(scope="module")
def run() -> Run:
    """``run(shape, variant, t/s)``: sample, slice a seeded subset of layers and score, once."""
    done: dict[tuple[str, str, float], CaseFigures] = {}

    def get(shape: str, variant: str, ratio: float) -> CaseFigures:
        if (shape, variant, ratio) not in done:
            family, seed = shape.rsplit("-", 1)
            make = clean_cloud if variant == "clean" else patchy_cloud
            cloud = make(shape, procedural_mesh(family, int(seed)))
            figures = run_case(cloud, variant, ratio, reduced_config(sample=SAMPLE))[0]
            print(f"\n{figures}")
            done[shape, variant, ratio] = figures
        return done[shape, variant, ratio]

    return get


def _ids(case: tuple[str, str, float]) -> str:
    return f"{case[0]}/{case[1]}/t{case[2]:g}"


@pytest.mark.slow
@pytest.mark.parametrize("case", CASES + VALIDITY_ONLY, ids=_ids)
def test_every_layer_is_a_valid_polygon_set(run: Run, case: tuple[str, str, float]) -> None:
    figures = run(*case)
    assert figures.scored == min(SAMPLE, figures.layers)
    assert figures.valid == 1.0, figures.invalid


def _cases(variant: str | None, failing: dict[tuple[str, str, float], str]) -> list[object]:
    """The cases of ``variant`` (None: all); those listed in ``failing`` are strict xfails."""
    return [
        pytest.param(
            case, id=_ids(case), marks=pytest.mark.xfail(strict=True, reason=failing[case])
        )
        if case in failing
        else pytest.param(case, id=_ids(case))
        for case in CASES
        if variant is None or case[1] == variant
    ]


# Cases below the floor (none since 594708d: plate-0 t/s 0.3 is back at IoU 0.98).
BELOW_FLOOR: dict[tuple[str, str, float], str] = {}


@pytest.mark.slow
@pytest.mark.parametrize("case", _cases(None, BELOW_FLOOR))
def test_figures_above_a_sane_floor(run: Run, case: tuple[str, str, float]) -> None:
    figures = run(*case)
    iou, count = FLOOR[case[1]]
    assert figures.mean_iou >= iou, figures.worst
    assert figures.count_match >= count, figures.worst


# Measured on surface (over ccbdd46), 10 sampled layers a case (flip these as the targets are met).
NOT_YET = {
    ("plate-0", "patchy", 3.0): "issue 9: 8x patchy density + noise, IoU 0.88, count 90%",
    ("tubes-0", "clean", 6.0): "issue 9: IoU 0.980, count right 90% (tube ends in the band)",
}


@pytest.mark.slow
@pytest.mark.parametrize("case", _cases("clean", NOT_YET))
def test_clean_cases_meet_issue_9_targets(run: Run, case: tuple[str, str, float]) -> None:
    figures = run(*case)
    assert figures.mean_iou >= CLEAN_IOU, figures.worst
    assert figures.count_match >= CLEAN_COUNT, figures.worst


@pytest.mark.slow
@pytest.mark.parametrize("case", _cases("patchy", NOT_YET))
def test_patchy_cases_meet_issue_9_targets(run: Run, case: tuple[str, str, float]) -> None:
    figures = run(*case)
    assert figures.mean_iou >= PATCHY_IOU, figures.worst
    assert figures.count_match >= PATCHY_COUNT, figures.worst
