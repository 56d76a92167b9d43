"""Bad rows, a full disk, out-of-range seeds, a store in memory and outputs that cannot be
written: each a one-line error, checked before the work where it can be, and no finished
result lost to a write that could have been checked first."""

from __future__ import annotations

import contextlib
import dataclasses
import json
import sqlite3

import pytest

from activeslam import cli
from activeslam.cli import main
from activeslam.errors import ConfigurationError, StoreError, SweepError
from activeslam.executors import run_sweep
from activeslam.runs import RunSpec, attempt
from activeslam.store import ResultStore
from activeslam.sweepfile import MAX_SEED, sweep_from_tables

TINY = {"scenarios": ["paper-3"], "planners": ["greedy"], "steps": 3}


def one_line_error(capsys, *fragments):
    captured = capsys.readouterr()
    assert captured.err.count("\n") == 1, captured.err
    assert "Traceback" not in captured.err
    for fragment in fragments:
        assert fragment in captured.err
    return captured


def test_a_row_with_malformed_params_is_a_one_line_error(tmp_path, capsys):
    db = tmp_path / "r.sqlite"
    with ResultStore(db) as store:
        outcome = attempt(RunSpec("paper-3", "greedy", steps=3).resolved())
        store.put(outcome)
    with contextlib.closing(sqlite3.connect(db)) as raw:
        raw.execute("UPDATE runs SET params = '{\"scenario\": ' WHERE key = ?", (outcome.spec.key,))
        raw.commit()
    assert main(["report", str(db)]) == 2
    one_line_error(capsys, f"run {outcome.spec.key[:12]}: a malformed row")


def limited(path, pages):
    """A store that can grow by ``pages`` pages only: a full disk, as SQLite meets it."""
    store = ResultStore(path)
    count = store._db.execute("PRAGMA page_count").fetchone()[0]
    store._db.execute(f"PRAGMA max_page_count = {count + pages}")
    return store


def test_a_full_disk_stops_the_sweep_with_every_stored_run_whole(tmp_path):
    sweep = sweep_from_tables({**TINY, "seeds": 30, "keep_paths": True})
    with limited(tmp_path / "r.sqlite", 4) as store:
        with pytest.raises(StoreError, match=r"full .* runs are stored; make room and run the same"):
            run_sweep(sweep, store, in_process=True)
        stored = store.stored()
        assert 0 < len(stored) < 30
        assert all(store.paths(key) is not None for key in stored)  # no run half-written
    with ResultStore(tmp_path / "r.sqlite") as store:  # room again: the sweep resumes
        result = run_sweep(sweep, store, in_process=True)
        assert (result.already_stored, result.ran) == (len(stored), 30 - len(stored))
        assert set(store.stored()) == {spec.key for spec in sweep.runs}


def test_a_full_disk_ends_the_sweep_command_with_one_line(tmp_path, capsys, monkeypatch):
    sweep = tmp_path / "s.toml"
    sweep.write_text('scenarios = ["paper-3"]\nplanners = ["greedy"]\nsteps = 3\nseeds = 30\n')
    monkeypatch.setattr(cli, "_open_store", lambda path: limited(path, 3))
    assert main(["sweep", str(sweep), "--db", str(tmp_path / "r.sqlite"), "--in-process"]) == 2
    one_line_error(capsys, "the disk or the store is full", "runs are stored")


@pytest.mark.parametrize(
    ("seeds", "field"),
    [
        ([0, 2**63], "seeds[1] must be at most"),
        ({"start": 2**63, "count": 1}, "seeds.start must be at most"),
        ({"start": MAX_SEED, "count": 2}, "seeds: the last seed"),
    ],
)
def test_seeds_a_store_cannot_keep_are_refused_with_the_field(seeds, field):
    with pytest.raises(SweepError, match=field.replace("[", r"\[").replace("]", r"\]")):
        sweep_from_tables({**TINY, "seeds": seeds})
    assert sweep_from_tables({**TINY, "seeds": [MAX_SEED]}).runs[0].seed == MAX_SEED


def test_a_sweep_built_by_hand_with_a_seed_too_large_fails_before_it_runs(tmp_path):
    sweep = sweep_from_tables({**TINY, "seeds": 1})
    (spec,) = sweep.runs
    huge = dataclasses.replace(sweep, runs=(dataclasses.replace(spec, seed=MAX_SEED + 1),))
    with ResultStore(tmp_path / "r.sqlite") as store:
        with pytest.raises(ConfigurationError, match="seed must be at most"):
            run_sweep(huge, store, in_process=True)
        assert len(store) == 0
    with contextlib.closing(sqlite3.connect(tmp_path / "r.sqlite")) as db:
        assert db.execute("SELECT COUNT(*) FROM sweeps").fetchone()[0] == 0  # nothing written


def test_the_largest_seed_is_stored_and_one_more_is_refused_before_the_run(tmp_path, capsys):
    sweep = tmp_path / "s.toml"
    db = tmp_path / "r.sqlite"
    sweep.write_text(f'scenarios = ["paper-3"]\nplanners = ["greedy"]\nsteps = 3\nseeds = [{MAX_SEED}]\n')
    assert main(["sweep", str(sweep), "--db", str(db), "--in-process"]) == 0
    capsys.readouterr()
    sweep.write_text(f'scenarios = ["paper-3"]\nplanners = ["greedy"]\nsteps = 3\nseeds = [{MAX_SEED + 1}]\n')
    assert main(["sweep", str(sweep), "--db", str(db), "--in-process"]) == 2
    one_line_error(capsys, "seeds[0] must be at most")
    for command in (["simulate"], ["plan"], ["nees", "--runs", "2"]):
        assert main([*command, "paper-3", "--planner", "greedy", "--seed", str(MAX_SEED + 1)]) == 2
        one_line_error(capsys, "argument --seed: must be at most")
    assert main(["nees", "paper-3", "--planner", "greedy", "--runs", "2", "--seed", str(MAX_SEED)]) == 2
    one_line_error(capsys, "--seed must be at most")


def test_a_store_in_memory_is_refused_by_sweep_and_never_suggested(tmp_path, capsys):
    assert main(["sweep", "table1", "--db", ":memory:", "--in-process"]) == 2
    one_line_error(capsys, "--db :memory: would keep no result")
    assert main(["table1", "--seeds", "2", "--steps", "2", "--db", ":memory:", "--in-process"]) == 0
    out = capsys.readouterr().out
    assert "Table I" in out
    assert "report" not in out


@pytest.fixture
def no_work(monkeypatch):
    """Any run, table or simulation started fails the test: the checks come first."""

    def forbidden(*args, **kwargs):
        raise AssertionError("the work started before the outputs were checked")

    monkeypatch.setattr("activeslam.experiments.table1", forbidden)
    monkeypatch.setattr(cli, "simulate", forbidden)
    monkeypatch.setattr(cli, "_open_store", forbidden)


def test_outputs_that_cannot_be_written_are_refused_before_the_work(tmp_path, capsys, no_work):
    a_file = tmp_path / "notes.txt"
    a_file.write_text("x")
    assert main(["table1", "--seeds", "2", "--steps", "2", "--out", str(a_file / "out")]) == 2
    one_line_error(capsys, "is a file, not a folder")
    assert main(["table1", "--seeds", "2", "--steps", "2", "--out", str(a_file)]) == 2
    one_line_error(capsys, "not a folder")
    (tmp_path / "out" / "table1.json").mkdir(parents=True)  # a folder where a file goes
    assert main(["table1", "--seeds", "2", "--steps", "2", "--out", str(tmp_path / "out")]) == 2
    one_line_error(capsys, "table1.json is a folder, not a file")
    assert main(["simulate", "paper-3", "--planner", "greedy", "--plot", str(a_file / "x.png")]) == 2
    one_line_error(capsys, "--plot", "is a file, not a folder")
    assert main(["simulate", "paper-3", "--planner", "greedy", "--plot", str(tmp_path)]) == 2
    one_line_error(capsys, "--plot", "a figure's type is its suffix")
    (tmp_path / "x.png").mkdir()
    assert main(["simulate", "paper-3", "--planner", "greedy", "--plot", str(tmp_path / "x.png")]) == 2
    one_line_error(capsys, "--plot", "a folder, not a file")


def test_report_outputs_are_checked_before_the_store_is_read(tmp_path, capsys):
    db = tmp_path / "r.sqlite"
    with ResultStore(db) as store:
        store.put(attempt(RunSpec("paper-3", "greedy", steps=3).resolved()))
    (tmp_path / "out" / "trace.png").mkdir(parents=True)
    assert main(["report", str(db), "--out", str(tmp_path / "out")]) == 2
    one_line_error(capsys, "trace.png is a folder, not a file")
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["trace.png"]  # nothing half-written
    assert main(["report", str(db), "--out", str(tmp_path / "fine"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["runs"] == 1


@pytest.fixture(scope="module")
def stored_run():
    return attempt(RunSpec("paper-3", "greedy", steps=3).resolved())


@pytest.mark.parametrize(
    ("column", "value", "complaint"),
    [
        ("final_objectives", "1", "final_objectives is not an object"),
        ("final_objectives", "[1]", "final_objectives is not an object"),
        ("final_objectives", '{"trace": "x"}', "final_objectives is not an object"),
        ("final_objectives", '{"trace": Infinity}', "final_objectives is not an object"),
        ("decision_seconds", "1", "decision_seconds is not a list of numbers"),
        ("trace_per_state", '[1, "2"]', "trace_per_state is not a list of numbers"),
        ("trace_per_state", "[1, 2, 3, 4, 5]", "trace_per_state is not a list of 1 to 4 numbers (steps 0"),
        ("trace_per_state", "[]", "trace_per_state is not a list of 1 to 4 numbers"),
        ("trace_per_state", b"[1.0]", "trace_per_state is not JSON text"),
        ("states", "many", "states is not an integer"),
        ("final_trace", "x", "final_trace is not a number"),
        ("seconds", "x", "seconds is not a number"),
        ("mapped", 2.5, "mapped is not an integer"),
        ("final_world_uncertainty", "wide", "final_world_uncertainty is not a number"),
        ("world_error", "large", "world_error is not a number"),
        ("steps_to_90", 2.5, "steps_to_90 is not an integer"),
        ("distance_to_90", "far", "distance_to_90 is not a number"),
        (
            "series",
            '{"world_error_per_step": [0.5, "x", 0.5, 0.5]}',
            "series.world_error_per_step is not a list of 4 numbers or nulls",
        ),
        (
            "series",
            '{"mapped_per_step": [3, 3, 3]}',
            "series.mapped_per_step is not a list of 4 counts of at least 0 (steps 0 … 3)",
        ),
        ("series", '{"mapped_per_step": [3, 3, -1, 3]}', "series.mapped_per_step is not a list of 4 counts"),
        ("series", '{"mapped_per_step": [3, 3, 3, 2.5]}', "series.mapped_per_step is not a list of 4 counts"),
        (
            "series",
            '{"mapped_per_step": [3, 3, true, 3]}',
            "series.mapped_per_step is not a list of 4 counts",
        ),
        ("series", '{"mapped_per_step": {"0": 3}}', "series.mapped_per_step is not a list of 4 counts"),
        (
            "series",
            '{"world_error": [0.5, "x", 0.5, 0.5]}',
            "series.world_error is not a list of 4 numbers or nulls",
        ),
        ("series", "[3, 3, 3, 3]", "series is not a JSON object of series by name"),
        ("series", b'{"mapped_per_step": [3, 3, 3, 3]}', "series is not JSON text"),
        ("status", "done", "status is not ok or failed"),
        ("params", "[1]", "params is not a JSON object"),
        ("params", lambda params: json.dumps({**params, "steps": "3"}), "params.steps is not an integer"),
    ],
)
def test_a_row_whose_cells_are_not_what_their_columns_hold_is_a_one_line_error(
    tmp_path, capsys, stored_run, column, value, complaint
):
    db = tmp_path / "r.sqlite"
    with ResultStore(db) as store:
        store.put(stored_run)
    if callable(value):  # a change of the stored JSON
        value = value(stored_run.spec.params())
    with contextlib.closing(sqlite3.connect(db)) as raw:
        raw.execute("PRAGMA ignore_check_constraints = ON")
        raw.execute(f"UPDATE runs SET {column} = ? WHERE key = ?", (value, stored_run.spec.key))
        raw.commit()
    assert main(["report", str(db)]) == 2
    one_line_error(capsys, f"run {stored_run.spec.key[:12]}: a malformed row", complaint)
