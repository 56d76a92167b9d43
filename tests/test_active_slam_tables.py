"""benchmarks/active_slam_tables.py: the page's tables from a store of the active-slam sweep,
against hand-made runs."""

from __future__ import annotations

from types import ModuleType

import pytest

from activeslam.runs import RunSpec, RunSummary
from helpers import BENCHMARKS, module_from_file
from tolerances import EXACT_TOLERANCE


@pytest.fixture(scope="module")
def tables() -> ModuleType:
    return module_from_file("active_slam_tables", BENCHMARKS / "active_slam_tables.py")


def run(scenario: str, label: str, seed: int, error: float, mapped: int = 4) -> RunSummary:
    """A run of ``scenario`` by the planner reports label ``label``, with world error
    ``error``, world uncertainty half of it, ``mapped`` of 4 landmarks and NEES 3 per
    degree of freedom."""
    name, _, horizon = label.partition("(horizon=")
    options = (("horizon", int(horizon.rstrip(")"))),) if horizon else ()
    return RunSummary(
        spec=RunSpec(scenario, name, options, 5, seed),
        final_trace=1.0,
        final_trace_per_state=0.1,
        trace_per_state=[1.0] * 6,
        decision_seconds=[0.0] * 5,
        final_objectives={},
        states=11,
        mapped=mapped,
        landmarks=4,
        landmark_nees=3.0 * 2 * mapped,
        final_world_uncertainty=error / 2,
        world_error=error,
    )


def test_the_tables_pair_active_against_both_baselines_on_common_seeds(tables):
    """Two seeds everywhere, every baseline at 10 and 11 m²; ``active`` at 9 and 8 m², so 1
    and 3 below (mean −2, its t interval ±12.706 · 1), mapping 3 and 4 of 4 landmarks."""
    runs = []
    for world in tables.WORLDS:
        for update in tables.FILTERS:
            scenario = tables.scenario_name(world, update)
            for seed in (0, 1):
                runs += [run(scenario, p, seed, 10.0 + seed) for p in tables.PLANNERS if p != "active"]
            runs += [run(scenario, "active", 0, 9.0, mapped=3), run(scenario, "active", 1, 8.0)]
    data = tables.tables(runs)
    row = data["grid-100 [invariant]"]
    against_lawnmower = row["active_minus"]["lawnmower"]
    assert against_lawnmower["seeds"] == 2
    assert against_lawnmower["mean_difference"] == pytest.approx(-2.0, abs=EXACT_TOLERANCE)
    assert against_lawnmower["ci95"] == pytest.approx([-2.0 - 12.7062047, -2.0 + 12.7062047], rel=1e-6)
    active = row["planners"]["active"]
    assert active["mapped_fraction"] == pytest.approx((3 / 4 + 1) / 2, abs=EXACT_TOLERANCE)
    assert active["world_uncertainty"] == pytest.approx(8.5 / 2, abs=EXACT_TOLERANCE)
    assert active["landmark_nees_per_dof"] == pytest.approx(3.0, abs=EXACT_TOLERANCE)
    text = tables.markdown(data)
    means = " | ".join(["10.5 (100 %)"] * 4 + ["8.5 (87.5 %)"])
    assert f"| `grid-100` | invariant | {means} |" in text
    assert "−2 [−14.7, +10.7]" in text


def test_a_store_without_every_planner_is_one_line(tables):
    with pytest.raises(SystemExit, match="does not hold every planner's runs of world-35"):
        tables.tables([run("world-35", "active", 0, 1.0)])
