"""The SQLite results store: versioned schema, WAL, one row per key, clear refusals."""

from __future__ import annotations

import json
import sqlite3

import pytest

from activeslam.cli import main
from activeslam.errors import StoreError
from activeslam.runs import RunFailure, RunSpec, attempt
from activeslam.store import SCHEMA_VERSION, ResultStore


@pytest.fixture(scope="module")
def outcome():
    return attempt(RunSpec("paper-3", "greedy", steps=4, seed=1).resolved())


def test_a_new_store_is_versioned_and_in_wal_mode(tmp_path):
    with ResultStore(tmp_path / "r.sqlite") as store:
        assert store.journal_mode == "wal"
        meta = store.meta()
        assert meta["schema_version"] == str(SCHEMA_VERSION) == "2"
        assert meta["created_by"].startswith("activeslam ")
        assert len(store) == 0


def test_an_outcome_round_trips_and_is_stored_once(tmp_path, outcome):
    path = tmp_path / "r.sqlite"
    with ResultStore(path) as store:
        assert store.put(outcome) is True
        assert store.put(outcome) is False
        assert store.stored() == {outcome.spec.key: "ok"}
    with ResultStore(path, create=False) as store:  # committed: a new connection sees it
        (back,) = store.outcomes()
    assert back == outcome
    assert back.worker == outcome.worker
    assert back.final_objectives["trace"] == pytest.approx(outcome.final_trace)
    with sqlite3.connect(path) as db:
        row = db.execute(
            "SELECT status, planner, seed, steps, json_extract(params, '$.seed') FROM runs"
        ).fetchone()
    assert row == ("ok", "greedy", 1, 4, 1)


def test_only_a_failed_row_is_replaced(tmp_path, outcome):
    failed = RunFailure(outcome.spec, "RuntimeError: out of luck")
    with ResultStore(tmp_path / "r.sqlite") as store:
        assert store.put(failed) is True
        assert store.stored() == {outcome.spec.key: "failed"}
        assert store.put(outcome) is True  # a retry that worked replaces the failure
        assert store.put(failed) is False  # but nothing replaces a result
        assert store.stored() == {outcome.spec.key: "ok"}
        assert len(store) == 1


def test_outcomes_by_key_keep_the_order_asked_for(tmp_path):
    specs = [RunSpec("paper-3", "circular", steps=2, seed=s).resolved() for s in range(3)]
    with ResultStore(tmp_path / "r.sqlite") as store:
        for spec in specs:
            store.put(attempt(spec))
        keys = [specs[2].key, "no-such-key", specs[0].key]
        assert [o.spec.seed for o in store.outcomes(keys)] == [2, 0]


def test_stores_that_cannot_be_used_are_refused(tmp_path, capsys):
    text = tmp_path / "notes.sqlite"
    text.write_text("these are not the runs you are looking for\n" * 100)
    with pytest.raises(StoreError, match="not a results store"):
        ResultStore(text)
    other = tmp_path / "other.sqlite"
    with sqlite3.connect(other) as db:
        db.execute("CREATE TABLE things (x)")
    with pytest.raises(StoreError, match="not an activeslam results store"):
        ResultStore(other)
    newer = tmp_path / "newer.sqlite"
    ResultStore(newer).close()
    with sqlite3.connect(newer) as db:
        db.execute("UPDATE meta SET value = '99' WHERE name = 'schema_version'")
    with pytest.raises(StoreError, match="schema version 99; this activeslam reads version 2"):
        ResultStore(newer)
    missing = tmp_path / "missing.sqlite"
    assert main(["report", str(missing)]) == 2
    assert "no such results store" in capsys.readouterr().err
    assert not missing.exists()
    assert main(["sweep", "table1", "--db", str(tmp_path / "no" / "dir.sqlite"), "--workers", "1"]) == 2
    assert "cannot be opened" in capsys.readouterr().err


def test_the_sweeps_started_on_a_store_give_the_report_defaults(tmp_path):
    with ResultStore(tmp_path / "r.sqlite") as store:
        assert store.report_defaults() == {}
        store.record_sweep("a", "a.toml", {"report": {"baseline": "greedy"}}, 3)
        store.record_sweep("b", "b.toml", {"report": {"metric": "logdet"}}, 3)
        assert store.report_defaults() == {"metric": "logdet"}
        assert json.loads(json.dumps(store.meta()))["schema_version"] == "2"


def test_a_sweep_that_keeps_paths_stores_the_poses(tmp_path):
    from activeslam.executors import run_sweep
    from activeslam.sweepfile import sweep_from_tables

    tables = {"scenarios": ["paper-3"], "planners": ["greedy"], "steps": 4, "seeds": 2}
    with ResultStore(tmp_path / "kept.sqlite") as store:
        run_sweep(sweep_from_tables({**tables, "keep_paths": True}), store, in_process=True)
        for summary in store.outcomes():
            true_poses, est_poses = store.paths(summary.spec.key)
            assert len(true_poses) == len(est_poses) == 5
            assert all(len(pose) == 3 for pose in true_poses + est_poses)
    with ResultStore(tmp_path / "plain.sqlite") as store:
        run_sweep(sweep_from_tables(tables), store, in_process=True)
        assert all(store.paths(o.spec.key) is None for o in store.outcomes())


def test_a_version_1_store_is_upgraded_in_place(tmp_path, outcome):
    path = tmp_path / "old.sqlite"
    with ResultStore(path) as store:
        store.put(outcome)
    with sqlite3.connect(path) as db:  # as activeslam 0.1.0 left it: no paths table
        db.execute("DROP TABLE paths")
        db.execute("UPDATE meta SET value = '1' WHERE name = 'schema_version'")
    with ResultStore(path, create=False) as store:
        assert store.meta()["schema_version"] == "2"
        assert store.outcomes() == [outcome]
        assert store.paths(outcome.spec.key) is None
