"""Table I in the regime where every cell of the paper's table appears: the built-in
scenarios ``table1-cells-3``/``-7``, the sweep ``table1-all-cells`` run by ``activeslam
table1 --sweep``, and ``circular``'s ``control`` option that drives its circle."""

from __future__ import annotations

import json
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from activeslam import ConfigurationError, get_planner, load_scenario, simulate
from activeslam.cli import main
from activeslam.experiments import (
    PAPER_TABLE1,
    Cell,
    Table1,
    figure_specs,
    mean_ci,
    sim_labels,
    table1,
    table1_sweep,
)
from activeslam.models import max_range_of
from activeslam.runs import planner_label
from activeslam.sweepfile import builtin_sweeps, load_sweep
from tolerances import EXACT_TOLERANCE

LANDMARKS = {
    3: [[4.8999, 3.9734], [-4.3873, 4.9246], [0.6415, -5.5535]],
    7: [
        [5.1206, 4.1524], [4.4391, 8.7598], [-4.8006, 4.1079], [-6.7939, 2.3990],
        [-6.6248, -4.5721], [-2.1237, -9.0729], [6.4644, -6.7120],
    ],
}  # fmt: skip
"""The regime's landmarks, as the issue that found it gives them."""


@pytest.mark.parametrize("count", [3, 7])
def test_the_regime_scenarios_load_with_its_numbers(count):
    scenario = load_scenario(f"table1-cells-{count}")
    assert scenario.motion.dt == pytest.approx(0.4)
    np.testing.assert_allclose(scenario.motion.noise_std, [0.01, 0.001])
    np.testing.assert_allclose(scenario.sensor.noise_std, [2.0, 0.02])
    assert max_range_of(scenario.sensor) is None  # every landmark seen at every step
    np.testing.assert_allclose(scenario.pose, [0.0, 0.0, 0.0])
    np.testing.assert_allclose(scenario.pose_std**2, [1e-8] * 3, rtol=EXACT_TOLERANCE)
    np.testing.assert_array_equal(scenario.landmarks, LANDMARKS[count])
    np.testing.assert_allclose(
        scenario.controls, np.stack([np.ones(count), np.linspace(-0.5, 0.5, count)], axis=-1), atol=1e-15
    )
    assert scenario.problem.in_box(np.array([1.0, 0.2]))  # the circle's control is feasible


def test_the_table1_all_cells_sweep_is_listed_and_shaped_like_table1():
    assert {"table1", "table1-all-cells"} <= set(builtin_sweeps())
    sweep = load_sweep("table1-all-cells")
    assert len(sweep.runs) == 2 * 2 * 3 * 20
    assert {(r.scenario, r.steps) for r in sweep.runs} == {
        (f"table1-cells-{m}", n) for m in (3, 7) for n in (50, 500)
    }
    assert {r.seed for r in sweep.runs} == set(range(20))
    assert {planner_label(r.planner, r.options) for r in sweep.runs} == {
        "circular(control=[1.0,0.2])",
        "greedy",
        "hybrid(horizon=3)",
    }
    assert sim_labels(sweep) == {0: "circular", 1: "greedy", 2: "mpc"}
    assert (sweep.baseline, sweep.metric) == ("circular", "trace_per_state")
    small = table1_sweep(seeds=2, steps=[5], sweep="table1-all-cells")
    assert (len(small.runs), {r.steps for r in small.runs}) == (12, {5})


def test_the_default_table1_sweep_is_the_built_in_table1_with_its_own_seeds_and_steps():
    keys = [spec.key for spec in load_sweep("table1").runs]
    assert [spec.key for spec in table1_sweep().runs] == keys
    assert [spec.key for spec in table1_sweep(None, None).runs] == keys


def test_a_sweep_file_keeps_its_own_seeds_for_held_out_runs(tmp_path):
    path = tmp_path / "held-out.toml"
    path.write_text(
        'seeds = { start = 20, count = 2 }\nsteps = [4, 8]\n[[grid]]\nscenarios = ["table1-cells-3", '
        '"table1-cells-7"]\nplanners = [{ name = "circular", options = { control = [1.0, 0.2] } }, '
        '"greedy", { name = "hybrid", options = { horizon = 2 } }]\n',
        encoding="utf-8",
    )
    table = table1(seeds=None, steps=None, sweep=path, in_process=True)
    assert table.sweep == "held-out"
    assert {(len(c.values), c.steps) for c in table.cells} == {(2, 4), (2, 8)}
    drawn = figure_specs(table, 4)  # Fig. 1 draws the table's first seed
    assert len(drawn) == 6
    assert {spec.seed for spec in drawn.values()} == {20}


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            'seeds = 2\nscenarios = ["paper-3", "paper-7"]\nplanners = ["circular", "greedy"]\n',
            "grid[0] has 2 planners; a Table I sweep has three",
        ),
        (
            'seeds = 2\nscenarios = ["paper-3"]\nplanners = ["circular", "greedy", "hybrid"]\n',
            "a Table I sweep has two scenarios (the table's two halves), got 1: paper-3",
        ),
        (
            'seeds = [4]\nscenarios = ["paper-3", "paper-7"]\nplanners = ["circular", "greedy", "hybrid"]\n',
            "a Table I sweep needs 2 seeds or more",
        ),
    ],
)
def test_a_sweep_not_shaped_like_table1_is_one_line(tmp_path, capsys, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    assert main(["table1", "--sweep", str(path), "--in-process"]) == 2
    err = capsys.readouterr().err
    assert message in err
    assert len(err.strip().splitlines()) == 1


def test_table1_all_cells_runs_short_with_the_table1_output(capsys, tmp_path):
    """The same output as ``table1``: rows with the paper's values, paired statistics with
    the per-seed ratio, and the fall from the shortest run length to the longest."""
    argv = ["table1", "--sweep", "table1-all-cells", "--seeds", "2", "--steps", "4,8", "--in-process"]
    argv += ["--db", str(tmp_path / "cells.sqlite")]  # the second call reads the stored runs
    assert main([*argv, "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["sweep"] == "table1-all-cells"
    assert {(r["sim"], r["landmarks"], r["controls"]) for r in result["rows"]} == {
        (s, m, None if s == 0 else m) for s in (0, 1, 2) for m in (3, 7)
    }
    means = {(r["scenario"], r["sim"], r["steps"]): r["mean"] for r in result["rows"]}
    for fall in result["falls"]:
        key = (fall["scenario"], fall["sim"])
        assert fall["fall"] == pytest.approx(means[(*key, 4)] / means[(*key, 8)], rel=EXACT_TOLERANCE)
        assert fall["paper"] is None  # the paper has no 4- or 8-step column
    assert len(result["paired"]) == 2 * 2 * 3
    for row in result["paired"]:
        low, high = row["ratio_ci95"]
        assert low <= row["mean_ratio"] <= high
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert text.startswith("Table I (sweep table1-all-cells):")
    assert "The mean falls from 4 to 8 steps by" in text


@pytest.mark.long
def test_table1_all_cells_runs_at_its_own_lengths_with_two_seeds(capsys):
    """``table1 --sweep table1-all-cells --seeds 2``: 50 and 500 steps, with the paper's
    values and falls beside ours."""
    assert main(["table1", "--sweep", "table1-all-cells", "--seeds", "2", "--in-process", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert {r["steps"] for r in result["rows"]} == {50, 500}
    assert all(r["paper"] is not None for r in result["rows"])
    assert all(f["fall"] > 1 and f["paper"] > 1 for f in result["falls"])  # the trace falls with time


def cell(sim: int, steps: int, values: list[float]) -> Cell:
    return Cell(sim, "p", "s", steps, 3, None if sim == 0 else 3, values)


def test_the_fall_is_the_mean_over_the_mean_and_the_ratio_is_paired_per_seed():
    values = {
        (0, 50): [4.0, 6.0],
        (0, 500): [1.0, 1.0],
        (1, 50): [2.0, 4.0],
        (1, 500): [1.0, 0.5],
        (2, 50): [1.0, 3.0],
        (2, 500): [0.5, 0.5],
    }
    table = Table1([cell(s, n, v) for (s, n), v in values.items()], [], 0.0, {}, {0: "c", 1: "g", 2: "m"})
    falls = {f["sim"]: f for f in table.falls()}
    assert falls[0]["fall"] == pytest.approx(5.0)
    assert falls[1]["fall"] == pytest.approx(3.0 / 0.75)
    assert falls[0]["paper"] == pytest.approx(PAPER_TABLE1[0, 50, 3] / PAPER_TABLE1[0, 500, 3])
    greedy_vs_circle = next(r for r in table.comparisons() if (r["comparison"], r["steps"]) == ("g vs c", 50))
    mean, low, high = mean_ci([2.0 / 4.0, 4.0 / 6.0])
    assert greedy_vs_circle["mean_ratio"] == pytest.approx(mean)
    assert greedy_vs_circle["ratio_ci95"] == pytest.approx([low, high])


def test_circular_drives_the_given_control_at_every_step():
    scenario = load_scenario("table1-cells-7")
    planner = get_planner("circular", control=[1.0, 0.2])
    run = simulate(scenario, planner, steps=4, seed=0)
    np.testing.assert_array_equal(run.controls, [[1.0, 0.2]] * 4)


def test_circular_takes_a_row_of_u_as_its_control_without_a_box():
    scenario = load_scenario("paper-3")
    planner = get_planner("circular", control=[1.0, 0.4])
    run = simulate(scenario, planner, steps=3, seed=0)
    np.testing.assert_array_equal(run.controls, [[1.0, 0.4]] * 3)


@pytest.mark.parametrize(
    ("scenario", "options", "message"),
    [
        ("table1-cells-3", ["-o", "index=1", "-o", "control=[1.0,0.2]"], "give index or control, not both"),
        ("table1-cells-3", ["-o", "control=[1.0,0.2,0.0]"], "control must have 2 entries for motion model"),
        ("table1-cells-3", ["-o", "control=[1.0,0.9]"], "lies outside the box controls.lower = [1.0, -0.5]"),
        ("paper-3", ["-o", "control=[1.0,0.2]"], "is no row of U and the problem has no box of controls"),
        ("table1-cells-3", ["-o", "control=left"], "control must be an array of numbers"),
        ("table1-cells-3", ["-o", "control=[1.0,2e3]"], "control must lie within ±1000"),
        ("table1-cells-3", ["-o", "control=[[1.0,0.2]]"], "control must have shape (any)"),
    ],
)
def test_a_bad_circle_control_is_one_line(capsys, scenario, options, message):
    assert main(["simulate", scenario, "--planner", "circular", *options, "--steps", "2"]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert message in captured.err
    assert len(captured.err.strip().splitlines()) == 1


def test_a_sweep_refuses_a_circle_control_outside_the_box_before_anything_runs(tmp_path):
    path = tmp_path / "outside.toml"
    path.write_text(
        'seeds = 2\nscenarios = ["table1-cells-3"]\n'
        'planners = [{ name = "circular", options = { control = [1.0, 0.6] } }]\n',
        encoding="utf-8",
    )
    with pytest.raises(ConfigurationError, match=r"planners\[0\]: with scenario 'table1-cells-3'.*outside"):
        load_sweep(path)


def test_the_held_out_sweep_file_of_the_docs_is_table1_all_cells_on_seeds_20_to_39(tmp_path):
    page = (Path(__file__).resolve().parents[1] / "docs" / "reproduction.md").read_text(encoding="utf-8")
    (block,) = re.findall(r"```toml\n(.*?)```", page, re.S)
    path = tmp_path / "held-out.toml"
    path.write_text(block, encoding="utf-8")
    held_out = table1_sweep(None, None, sweep=path)
    built_in = table1_sweep(None, None, sweep="table1-all-cells")
    assert {r.seed for r in held_out.runs} == set(range(20, 40))

    def without_seed(sweep):
        return {replace(r, seed=0).key for r in sweep.runs}

    assert without_seed(held_out) == without_seed(built_in)
    assert sim_labels(held_out) == sim_labels(built_in)
