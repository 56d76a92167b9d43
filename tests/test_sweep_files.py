"""Sweep files: grids expand into runs with stable keys; bad files fail before anything runs."""

from __future__ import annotations

from importlib import resources

import pytest

from activeslam import ConfigurationError
from activeslam.cli import main
from activeslam.errors import SweepError
from activeslam.experiments import sim_labels, sim_numbers, table1_sweep
from activeslam.runs import RunSpec, canonical_json, planner_label
from activeslam.sweepfile import builtin_sweep_tables, builtin_sweeps, load_sweep, sweep_from_tables

GRID = {
    "scenarios": ["paper-3", "paper-7"],
    "planners": [{"name": "circular", "options": {"index": 2}}, "greedy"],
    "objectives": ["trace", "logdet"],
    "steps": [5, 10],
    "seeds": 3,
}


def test_a_grid_is_every_combination_in_file_order():
    sweep = sweep_from_tables(GRID)
    assert len(sweep.runs) == 2 * 2 * 2 * 2 * 3
    first = sweep.runs[0]
    assert (first.scenario, first.steps, first.objective, first.planner, first.options, first.seed) == (
        "paper-3",
        5,
        "trace",
        "circular",
        (("index", 2),),
        0,
    )
    assert [r.seed for r in sweep.runs[:6]] == [0, 1, 2, 0, 1, 2]
    assert len({r.key for r in sweep.runs}) == len(sweep.runs)
    assert (sweep.baseline, sweep.metric, sweep.duplicates) == (None, "objective", 0)


def test_grids_take_the_top_level_as_defaults_and_merge_duplicates():
    sweep = sweep_from_tables(
        {
            "seeds": [4, 7],
            "steps": 6,
            "grid": [
                {"scenarios": "paper-3", "planners": ["greedy"]},
                {
                    "scenarios": ["paper-3", "paper-7"],
                    "planners": ["greedy"],
                    "seeds": {"start": 7, "count": 2},
                },
            ],
        }
    )
    runs = [(r.scenario, r.seed) for r in sweep.runs]
    assert runs == [("paper-3", 4), ("paper-3", 7), ("paper-3", 8), ("paper-7", 7), ("paper-7", 8)]
    assert sweep.duplicates == 1  # paper-3, seed 7 is in both grids
    assert {r.steps for r in sweep.runs} == {6}


def test_steps_default_to_the_scenarios_and_paths_are_relative_to_the_sweep_file(tmp_path):
    folder = tmp_path / "study"
    folder.mkdir()
    scenario = resources.files("activeslam") / "scenarios" / "paper-3.toml"  # copied beside the sweep
    (folder / "mine.toml").write_text(scenario.read_text("utf-8").replace("steps = 50", "steps = 12"))
    (folder / "sweep.toml").write_text('scenarios = ["mine.toml"]\nplanners = ["greedy"]\nseeds = 2\n')
    sweep = load_sweep(folder / "sweep.toml")
    assert sweep.name == "sweep"
    assert [(r.scenario, r.steps) for r in sweep.runs] == [("mine", 12), ("mine", 12)]
    # the runs carry the scenario's tables: a worker needs no file
    assert sweep.runs[0].load_scenario().steps == 12


def test_keys_are_stable_and_depend_on_every_parameter():
    tables = canonical_json({"motion": {"model": "unicycle"}, "run": {"steps": 3}})
    spec = RunSpec("s", "hybrid", (("horizon", 3), ("max_memory_mb", 64)), 50, 7, "trace", tables)
    # the same in any process on any machine, so a literal (Python's hash() would not be):
    # SHA-256 of the canonical JSON of the parameters
    assert canonical_json(spec.params()) == (
        '{"key_version":1,"objective":"trace","options":{"horizon":3,"max_memory_mb":64},'
        '"planner":"hybrid","scenario":"s","seed":7,"steps":50,'
        '"tables":{"motion":{"model":"unicycle"},"run":{"steps":3}}}'
    )
    assert spec.key == "9dc5952adab47de7c09ab6cb72fe2e65a62bcb2a6b746eecf8a0af6495201e42"
    assert (
        spec.key
        == RunSpec("s", "hybrid", (("max_memory_mb", 64), ("horizon", 3)), 50, 7, "trace", tables).key
    )
    changed = [
        RunSpec("t", "hybrid", spec.options, 50, 7, "trace", tables),
        RunSpec("s", "mpc", spec.options, 50, 7, "trace", tables),
        RunSpec("s", "hybrid", (("horizon", 2), ("max_memory_mb", 64)), 50, 7, "trace", tables),
        RunSpec("s", "hybrid", spec.options, 51, 7, "trace", tables),
        RunSpec("s", "hybrid", spec.options, 50, 8, "trace", tables),
        RunSpec("s", "hybrid", spec.options, 50, 7, "logdet", tables),
        RunSpec("s", "hybrid", spec.options, 50, 7, "trace", canonical_json({"run": {"steps": 4}})),
    ]
    assert len({spec.key, *(c.key for c in changed)}) == 1 + len(changed)
    assert RunSpec.from_params(spec.params()) == spec


def test_filter_update_runs_each_scenario_with_each_filter_and_keeps_the_default_keys():
    plain = sweep_from_tables({"scenarios": ["paper-3"], "planners": ["greedy"], "seeds": 2})
    both = sweep_from_tables(
        {
            "scenarios": ["paper-3"],
            "planners": ["greedy"],
            "seeds": 2,
            "filter_update": ["standard", "invariant"],
        }
    )
    assert [r.scenario for r in both.runs] == ["paper-3"] * 2 + ["paper-3 [invariant]"] * 2
    assert [r.key for r in both.runs[:2]] == [r.key for r in plain.runs]  # the default changes no key
    assert '"filter":{"update":"invariant"}' in both.runs[2].tables
    assert len({r.key for r in both.runs}) == 4


def test_a_spec_cannot_take_its_objective_as_an_option():
    with pytest.raises(ConfigurationError, match="objective"):
        RunSpec("paper-3", "greedy", (("objective", "logdet"),))


def test_the_built_in_table1_sweep():
    assert "table1" in builtin_sweeps()
    sweep = load_sweep("table1")
    assert len(sweep.runs) == 2 * 2 * 3 * 20
    assert (sweep.baseline, sweep.metric) == ("circular", "trace_per_state")
    labels = {(r.scenario, planner_label(r.planner, r.options)) for r in sweep.runs}
    assert labels == {
        ("paper-3", "circular(index=2)"),
        ("paper-7", "circular(index=4)"),
        *((s, p) for s in ("paper-3", "paper-7") for p in ("greedy", "hybrid(horizon=3)")),
    }
    assert sim_numbers(sweep) == {
        "circular(index=2)": 0,
        "circular(index=4)": 0,
        "greedy": 1,
        "hybrid(horizon=3)": 2,
    }
    assert sim_labels(sweep) == {0: "circular", 1: "greedy", 2: "mpc"}
    small = table1_sweep(seeds=2, steps=[5])
    assert len(small.runs) == 12
    assert {r.steps for r in small.runs} == {5}


ONE = 'scenarios = ["paper-3"]\nseeds = 2\n'

BAD = [
    ("not toml = [", "not valid TOML"),
    ('scenarios = ["paper-3"]\nplanners = ["greedy"]\nseeds = 2\nseed = 3\n', "seed: unknown field"),
    ('planners = ["greedy"]\nseeds = 2\n', "missing field scenarios"),
    ('scenarios = ["paper-3"]\nseeds = 2\n', "missing field planners"),
    ('scenarios = ["paper-3"]\nplanners = ["greedy"]\n', "seeds: missing"),
    (
        'scenarios = ["paper-3"]\nplanners = ["greedyy"]\nseeds = 2\n',
        "planners[0]: unknown planner 'greedyy'; known: ",
    ),
    (
        'scenarios = ["paper-3"]\nplanners = [{ name = "circular", options = { radius = 2 } }]\nseeds = 2\n',
        "planners[0]: planner 'circular'",
    ),
    (
        ONE + 'planners = [{ name = "circular", options = { index = "left" } }]\n',
        "index must be an integer",
    ),
    (
        ONE + 'planners = ["greedy", { name = "circular", options = { index = 3 } }]\n',
        "planners[1]: with scenario 'paper-3': circular: index 3 is outside the 3 controls of U",
    ),
    (
        ONE + 'planners = [{ name = "circular", options = { name = "x" } }]\n',
        "planners[0]: planner 'circular': got an unexpected keyword argument 'name'; it takes: index",
    ),
    (
        ONE + 'planners = [{ name = "greedy", options = { objective = "logdet" } }]\n',
        "planners[0].options.objective: set the objectives field instead",
    ),
    (
        'scenarios = ["paper-3"]\nplanners = [{ nom = "greedy" }]\nseeds = 2\n',
        "planners[0].nom: unknown field",
    ),
    (
        'scenarios = ["paper-3"]\nplanners = ["greedy"]\nseeds = 2\nobjectives = ["trase"]\n',
        "unknown objective",
    ),
    ('scenarios = ["paper-3"]\nplanners = ["greedy"]\nseeds = -1\n', "seeds must be at least 1"),
    ('scenarios = ["paper-3"]\nplanners = ["greedy"]\nseeds = [1, 1]\n', "distinct seeds"),
    (ONE.replace("2", "1000000000000") + 'planners = ["greedy"]\n', "seeds must be at most 1_000_000"),
    (
        'scenarios = ["paper-3"]\nplanners = ["greedy"]\nseeds = { count = 1000000000000 }\n',
        "seeds.count must be at most 1_000_000",
    ),
    (ONE + 'planners = ["greedy"]\nsteps = [5, 100000000000000]\n', "steps[1] must be at most 1_000_000"),
    ('scenarios = ["paper-3"]\nplanners = ["greedy"]\nseeds = [0, -2]\n', "seeds[1] must be at least 0"),
    ('scenarios = ["paper-3"]\nplanners = ["greedy"]\nseeds = { begin = 2 }\n', "seeds.begin: unknown field"),
    ('scenarios = ["paper-3"]\nplanners = ["greedy"]\nseeds = true\n', "seeds must be an integer"),
    (
        'scenarios = ["paper-3"]\nplanners = ["greedy"]\nseeds = 2\nsteps = [50, 0]\n',
        "steps[1] must be at least 1",
    ),
    ('scenarios = ["paper-3"]\nplanners = ["greedy"]\nseeds = 2\nsteps = "50"\n', "must be an integer"),
    (
        'scenarios = ["nowhere.toml"]\nplanners = ["greedy"]\nseeds = 2\n',
        "scenarios[0]: nowhere.toml: no such file",
    ),
    ('scenarios = ["broken.toml"]\nplanners = ["greedy"]\nseeds = 2\n', "scenarios[0]: "),
    ('scenarios = []\nplanners = ["greedy"]\nseeds = 2\n', "scenarios: must be a name or a non-empty list"),
    (
        'scenarios = ["paper-3"]\nplanners = ["greedy"]\nseeds = 2\n[report]\nbaseline = "circular"\n',
        "report.baseline: 'circular' is none of the sweep's planners: greedy",
    ),
    (
        'scenarios = ["paper-3"]\nplanners = ["greedy"]\nseeds = 2\n[report]\nbaseline = []\n',
        "report.baseline: must be a planner's label, got []",
    ),
    (
        'scenarios = ["paper-3"]\nplanners = ["greedy"]\nseeds = 2\n[report]\nmetric = "mse"\n',
        "report.metric",
    ),
    (
        'seeds = 2\n[[grid]]\nscenarios = ["paper-3"]\nplanner = ["greedy"]\n',
        "grid[0].planner: unknown field",
    ),
    ("seeds = 2\ngrid = 3\n", "grid: must be one or more [[grid]] tables"),
    (ONE + 'planners = ["greedy"]\ntimeout = 0\n', "timeout must be positive, got 0 (seconds one run"),
    (ONE + 'planners = ["greedy"]\ntimeout = "1 h"\n', "timeout must be a number, got '1 h'"),
    (ONE + 'planners = ["greedy"]\ntimeout = true\n', "timeout must be a number, got True"),
    (ONE + 'planners = ["greedy"]\ntimeout = inf\n', "timeout must be finite, got inf"),
    (
        ONE + 'planners = ["greedy"]\nfilter_update = ["standard", "fej"]\n',
        "filter_update[1]: filter_update must be one of 'standard', 'iterated', 'invariant', got 'fej'",
    ),
    (ONE + 'planners = ["greedy"]\nfilter_update = 1\n', "filter_update: must be a name or a non-empty list"),
]


@pytest.mark.parametrize(("text", "message"), BAD)
def test_a_bad_sweep_file_is_one_clear_line_and_nothing_is_made(tmp_path, capsys, text, message):
    (tmp_path / "broken.toml").write_text("[motion]\nmodel = 'unicycle'\n")  # a bad scenario
    path = tmp_path / "study.toml"
    path.write_text(text)
    db = tmp_path / "results.sqlite"
    assert main(["sweep", str(path), "--db", str(db)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.startswith(f"activeslam sweep: error: {path}: ")
    assert message in captured.err
    assert len(captured.err.strip().splitlines()) == 1
    assert not db.exists()


def test_a_missing_sweep_names_the_built_in_ones(capsys, tmp_path):
    assert main(["sweep", "no-such-sweep", "--db", str(tmp_path / "x.sqlite")]) == 2
    built_in = "active-slam, active-world-35, continuous, exploration, lookahead-value, table1"
    expected = f"no built-in sweep of that name; built-in: {built_in}"
    assert expected in capsys.readouterr().err
    with pytest.raises(SweepError, match="no built-in sweep 'nope'"):
        builtin_sweep_tables("nope")


def test_the_sweep_files_in_the_docs_are_valid(tmp_path):
    import re
    from pathlib import Path

    page = (Path(__file__).resolve().parents[1] / "docs" / "studies.md").read_text(encoding="utf-8")
    blocks = re.findall(r"```toml\n(.*?)```", page, re.S)
    assert len(blocks) == 3
    scenario = resources.files("activeslam") / "scenarios" / "paper-7.toml"  # circular's index 4 is in U
    (tmp_path / "my-world.toml").write_text(scenario.read_text("utf-8"))
    counts = []
    for i, block in enumerate(blocks):
        path = tmp_path / f"doc-{i}.toml"
        path.write_text(block)
        counts.append(len(load_sweep(path).runs))
    assert counts == [1280, 160, 240]  # as the page says: 2 × 2 × 2 × 4 × 40, …, 240


def test_the_timeout_of_a_sweep_file():
    tables = {"scenarios": ["paper-3"], "planners": ["greedy"], "seeds": 1}
    assert sweep_from_tables(tables).timeout is None  # no limit unless one is given
    assert sweep_from_tables({**tables, "timeout": 90}).timeout == 90.0


def test_a_planner_keeps_one_label_and_labels_are_strings():
    tables = {"scenarios": ["paper-3"], "seeds": 2, "steps": 3}
    planners = [{"name": "greedy", "label": "one"}, {"name": "greedy", "label": "two"}]
    with pytest.raises(SweepError, match=r"planners\[1\]\.label: greedy is labelled 'one' already"):
        sweep_from_tables({**tables, "planners": planners})
    with pytest.raises(SweepError, match=r"planners\[0\]\.label: must be a non-empty string"):
        sweep_from_tables({**tables, "planners": [{"name": "greedy", "label": 3}]})
    with pytest.raises(SweepError, match="keep_paths: must be true or false"):
        sweep_from_tables({**tables, "planners": ["greedy"], "keep_paths": "yes"})


def test_a_sweep_may_report_by_a_whole_world_metric():
    tables = {"scenarios": ["paper-3"], "planners": ["greedy"], "seeds": 1}
    sweep = sweep_from_tables({**tables, "report": {"metric": "world_uncertainty"}})
    assert sweep.metric == "world_uncertainty"
