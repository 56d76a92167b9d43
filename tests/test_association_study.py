"""benchmarks/association_study.py: its scenario variants, its pairing and its summary."""

from __future__ import annotations

import math
from types import ModuleType
from typing import Any

import pytest
from scipy import stats

from activeslam import load_scenario
from activeslam.errors import ScenarioError
from helpers import BENCHMARKS, module_from_file
from tolerances import EXACT_TOLERANCE


@pytest.fixture(scope="module")
def study() -> ModuleType:
    return module_from_file("association_study", BENCHMARKS / "association_study.py")


def row(method: str, planner: str, seed: int, wrong: int, **values: Any) -> dict[str, Any]:
    """A journal row of world ``w`` at clutter 2 with ``wrong`` wrong associations, every
    other measure ``values`` or 0."""
    measures = {"correct": 10, "new": 0, "steps": 5, "cpu_seconds": 0.0}
    measures.update({m: 0.0 for m in ("wrong_fraction", "spurious", "dropped", "map_rmse")})
    measures.update({m: 0.0 for m in ("landmark_nees_per_dof", "world_error", "mapped_fraction")})
    measures.update(values)
    return {
        "world": "w",
        "method": method,
        "clutter": 2.0,
        "planner": planner,
        "seed": seed,
        "wrong": wrong,
        **measures,
    }


def test_with_association_sets_the_method_and_the_clutter_rate(study: ModuleType) -> None:
    world = load_scenario("world-35")
    variant = study.with_association(world, "jcbb", 1.5)
    assert variant.association.method == "jcbb"
    assert variant.clutter == (1.5, 1.0)
    assert variant.name == "world-35 [jcbb, clutter 1.5]"
    assert (variant.landmarks == world.landmarks).all()
    assert study.with_association(variant, "nearest", 0.0).clutter == (0.0, 1.0)


def test_with_association_refuses_a_negative_clutter_rate_in_one_line(study: ModuleType) -> None:
    with pytest.raises(ScenarioError, match="clutter_rate") as caught:
        study.with_association(load_scenario("world-35"), "nearest", -1.0)
    assert "\n" not in str(caught.value)


def test_paired_is_the_student_t_interval_of_the_differences(study: ModuleType) -> None:
    result = study.paired([3.0, 5.0, 7.0], [2.0, 3.0, 4.0])  # differences 1, 2, 3
    half = stats.t.ppf(0.975, 2) * 1.0 / math.sqrt(3)
    assert result["pairs"] == 3
    assert result["mean"] == pytest.approx(2.0, rel=EXACT_TOLERANCE)
    assert result["low"] == pytest.approx(2.0 - half, rel=EXACT_TOLERANCE)
    assert result["high"] == pytest.approx(2.0 + half, rel=EXACT_TOLERANCE)
    assert study.paired([1.0], [3.0]) == {"pairs": 1, "mean": -2.0, "low": None, "high": None}


def test_summary_pairs_methods_and_planners_over_the_seeds_both_have(study: ModuleType) -> None:
    runs = [
        row("nearest", "waypoints", 0, 5),
        row("nearest", "waypoints", 1, 7),
        row("nearest", "waypoints", 2, 9),
        row("jcbb", "waypoints", 0, 1),
        row("jcbb", "waypoints", 1, 4),  # no seed 2: the pairs are seeds 0 and 1
        row("nearest", "greedy", 0, 2),
        row("nearest", "greedy", 1, 3),
        row("nearest", "greedy", 2, 3, map_rmse=None),  # no map: left out of map_rmse's pairs
    ]
    summary = study.summarise(runs, ["nearest", "jcbb"], ["waypoints", "greedy"])
    assert summary["means"]["w / nearest / 2 / waypoints"]["wrong"] == pytest.approx(7.0, rel=EXACT_TOLERANCE)
    assert summary["means"]["w / nearest / 2 / waypoints"]["wrong_per_seed"] == [5, 7, 9]
    methods = summary["methods"]["w / 2 / waypoints: nearest - jcbb"]
    assert methods["seeds"] == [0, 1]
    assert methods["wrong"]["mean"] == pytest.approx(3.5, rel=EXACT_TOLERANCE)  # (4 + 3) / 2
    assert "w / 2 / greedy: nearest - jcbb" not in summary["methods"]  # greedy has no jcbb run
    planners = summary["planners"]["w / nearest / 2: waypoints - greedy"]
    assert planners["seeds"] == [0, 1, 2]
    assert planners["wrong"]["mean"] == pytest.approx(13.0 / 3.0, rel=EXACT_TOLERANCE)  # (3 + 4 + 6) / 3
    assert planners["map_rmse"]["pairs"] == 2


@pytest.mark.slow
def test_one_run_counts_every_measurement_once(study: ModuleType) -> None:
    result = study.one_run("world-35", "nearest", 2.0, "greedy", 0, 8)
    assert result["steps"] == 8
    assert result["method"] == "nearest"
    assert result["spurious"] == result["spurious_in_map"]  # no landmark is ever removed
    assert result["correct"] + result["new"] > 0
    summary = study.summarise([result], ["nearest"], ["greedy"])
    assert summary["means"]["world-35 / nearest / 2 / greedy"]["runs"] == 1
