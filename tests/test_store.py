"""The SQLite results store: versioned schema, WAL, one row per key, clear refusals."""

from __future__ import annotations

import contextlib
import hashlib
import json
import re
import sqlite3
from dataclasses import replace
from typing import Any

import pytest

from activeslam.cli import main
from activeslam.errors import StoreError
from activeslam.metrics import METRICS
from activeslam.runs import RunFailure, RunSpec, attempt
from activeslam.store import SCHEMA_VERSION, ResultStore, schema


@pytest.fixture(scope="module")
def outcome():
    return attempt(RunSpec("paper-3", "greedy", steps=4, seed=1).resolved())


def test_a_new_store_is_versioned_and_in_wal_mode(tmp_path):
    with ResultStore(tmp_path / "r.sqlite") as store:
        assert store.journal_mode == "wal"
        meta = store.meta()
        assert meta["schema_version"] == str(SCHEMA_VERSION) == "8"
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
    assert back.mapped_per_step == [3, 3, 3, 3, 3]  # paper-3's three landmarks, seen from k = 0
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
    with pytest.raises(StoreError, match="schema version 99; this activeslam reads version 8"):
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
        assert json.loads(json.dumps(store.meta()))["schema_version"] == "8"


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


TRUTH_COLUMNS = [f"ALTER TABLE runs DROP COLUMN {name}" for name in schema.METRICS_SINCE]
SERIES_COLUMN = ["ALTER TABLE runs DROP COLUMN series"]
COVERAGE_COLUMN = [  # version 6 kept its one series in a column of its own
    "ALTER TABLE runs ADD COLUMN mapped_per_step TEXT",
    "UPDATE runs SET mapped_per_step = json_extract(series, '$.mapped_per_step')",
    *SERIES_COLUMN,
    *TRUTH_COLUMNS,
]
WORLD_COLUMNS = [f"ALTER TABLE runs DROP COLUMN {name}" for name in METRICS] + SERIES_COLUMN
NEW_COLUMNS = ["ALTER TABLE runs DROP COLUMN nodes", "ALTER TABLE runs DROP COLUMN regret", *WORLD_COLUMNS]
OLDER = {
    1: ["DROP TABLE paths", "DROP TABLE claims", "DROP TABLE claimants", *NEW_COLUMNS],
    2: ["DROP TABLE claims", "DROP TABLE claimants", *NEW_COLUMNS],
    3: NEW_COLUMNS,
    4: WORLD_COLUMNS,
    5: SERIES_COLUMN + TRUTH_COLUMNS,
    6: COVERAGE_COLUMN,
    7: TRUTH_COLUMNS,
}
"""What each older version lacked, or had instead (version 1 is activeslam 0.1.0's)."""


def _as_kept_by(outcome, version):
    """``outcome`` as a store of ``version`` gives it back: without what it did not keep."""
    unkept: dict[str, Any] = {"series": {}} if version < 6 else {}
    if version == 6:  # its one series
        unkept["series"] = {"mapped_per_step": outcome.series["mapped_per_step"]}
    unkept |= dict.fromkeys(schema.METRICS_SINCE) if version < 8 else {}
    unkept |= (dict.fromkeys(METRICS) if version < 5 else {}) | ({"nodes": []} if version < 4 else {})
    return replace(outcome, **unkept)


def _older(path, version, outcome):
    """A store as an older activeslam left it, holding ``outcome``."""
    with ResultStore(path) as store:
        store.put(outcome)
    with contextlib.closing(sqlite3.connect(path)) as db:
        for statement in OLDER[version]:
            db.execute(statement)
        db.execute("UPDATE meta SET value = ? WHERE name = 'schema_version'", (str(version),))
        db.commit()


@pytest.mark.parametrize("version", sorted(OLDER))
def test_an_older_store_is_upgraded_in_place(tmp_path, outcome, version):
    path = tmp_path / "old.sqlite"
    _older(path, version, outcome)
    with ResultStore(path, create=False) as store:
        assert store.meta()["schema_version"] == "8"
        assert store.outcomes() == [_as_kept_by(outcome, version)]
        store.put(newer := attempt(RunSpec("paper-3", "greedy", steps=4, seed=2).resolved()))
        assert store.outcomes()[1].nodes == newer.nodes == [3, 3, 3, 3]
        assert store.outcomes()[1].world_metrics() == newer.world_metrics()
        assert store.outcomes()[1].mapped_per_step == newer.mapped_per_step == [3, 3, 3, 3, 3]
        assert newer.landmarks == 3
        assert store.paths(outcome.spec.key) is None
        assert store.claim([outcome.spec.key, "new"]).mine == ("new",)


def _snapshot(path):
    """The bytes of ``path`` and the names in its folder: what a refusal must leave as it was."""
    return hashlib.sha256(path.read_bytes()).hexdigest(), sorted(p.name for p in path.parent.iterdir())


def _foreign(path):
    with contextlib.closing(sqlite3.connect(path)) as db:
        db.execute("CREATE TABLE things (x)")
        db.commit()


def _foreign_wal(path):
    with contextlib.closing(sqlite3.connect(path)) as db:
        db.execute("PRAGMA journal_mode = WAL")
        db.execute("CREATE TABLE things (x)")
        db.commit()


def _empty(path):
    path.write_bytes(b"")


def _header_only(path):
    with contextlib.closing(sqlite3.connect(path)) as db:
        db.execute("PRAGMA user_version = 7")  # a valid SQLite file with no table


def _text(path):
    path.write_text("these are not the runs you are looking for\n" * 100)


def _edited_store(statement):
    def make(path):
        ResultStore(path).close()
        with contextlib.closing(sqlite3.connect(path)) as db:
            db.execute(statement)
            db.commit()
            db.execute("PRAGMA journal_mode = DELETE")  # as another program may leave it

    return make


def _garbled(path):
    with ResultStore(path) as store:
        for seed in range(40):
            store.put(RunFailure(RunSpec("s", "greedy", (), 3, seed, "trace", "{}"), "E: " + "x" * 400))
    with contextlib.closing(sqlite3.connect(path)) as db:
        db.execute("PRAGMA journal_mode = DELETE")
        page = db.execute("PRAGMA page_size").fetchone()[0]
    data = bytearray(path.read_bytes())
    data[3 * page : 3 * page + 200] = bytes(range(200))  # a B-tree page's header and cells
    path.write_bytes(bytes(data))


REFUSED = {
    "foreign": (_foreign, "not an activeslam results store"),
    "foreign in WAL mode": (_foreign_wal, "not an activeslam results store"),
    "empty file": (_empty, "an empty database"),
    "SQLite file without tables": (_header_only, "an empty database"),
    "not SQLite": (_text, "not a results store"),
    "schema version 99": (_edited_store("UPDATE meta SET value = '99' WHERE name = 'schema_version'"), "99"),
    "no schema_version": (_edited_store("DELETE FROM meta WHERE name = 'schema_version'"), "version missing"),
    "no meta table": (_edited_store("DROP TABLE meta"), "not an activeslam results store"),
    "no runs table": (_edited_store("DROP TABLE runs"), "without its runs table"),
    "garbled pages": (_garbled, "damaged|malformed"),
}


@pytest.mark.parametrize(("make", "message"), REFUSED.values(), ids=REFUSED.keys())
def test_a_refused_store_is_left_byte_for_byte_as_it_was(tmp_path, capsys, make, message):
    assert_refused_unchanged(tmp_path, capsys, make, message)


def assert_refused_unchanged(tmp_path, capsys, make, message):
    """``report``, ``sweep`` and ``ResultStore`` each refuse the store ``make`` writes, in
    one line matching ``message``, and leave it byte for byte as it was."""
    (tmp_path / "store").mkdir()
    path = tmp_path / "store" / "given.sqlite"
    make(path)
    before = _snapshot(path)
    assert main(["report", str(path)]) == 2
    err = capsys.readouterr().err
    assert re.search(message, err)
    assert err.count("\n") == 1
    assert "Traceback" not in err
    assert _snapshot(path) == before
    if make not in (_empty, _header_only):  # a sweep makes an empty database its store
        sweep = tmp_path / "tiny.toml"
        sweep.write_text('scenarios = ["paper-3"]\nplanners = ["greedy"]\nsteps = 2\nseeds = 1\n')
        assert main(["sweep", str(sweep), "--db", str(path), "--workers", "1"]) == 2
        assert re.search(message, capsys.readouterr().err)
        assert _snapshot(path) == before
        with pytest.raises(StoreError, match=message):
            ResultStore(path)
        assert _snapshot(path) == before


def test_report_reads_a_store_without_writing_anything_beside_it(tmp_path, capsys, outcome):
    path = tmp_path / "r.sqlite"
    with ResultStore(path) as store:
        store.put(outcome)
    before = _snapshot(path)
    assert before[1] == ["r.sqlite"]  # closed cleanly: no -wal or -shm left
    assert main(["report", str(path), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["runs"] == 1
    assert _snapshot(path) == before


def test_report_reads_what_a_live_or_killed_writer_committed_to_its_journal(tmp_path, capsys, outcome):
    """A writer still open (or killed) leaves its commits in the -wal file: the read-only
    report reads them there, through the -wal and -shm files that are already there."""
    path = tmp_path / "r.sqlite"
    writer = ResultStore(path)
    writer.put(outcome)
    before = sorted(p.name for p in tmp_path.iterdir())
    assert "r.sqlite-wal" in before
    try:
        assert main(["report", str(path), "--json"]) == 0
        assert json.loads(capsys.readouterr().out)["runs"] == 1
        assert sorted(p.name for p in tmp_path.iterdir()) == before
    finally:
        writer.close()


def test_a_version_1_store_is_reported_without_upgrading_it(tmp_path, capsys, outcome):
    path = tmp_path / "old.sqlite"
    _older(path, 1, outcome)
    before = _snapshot(path)
    with ResultStore(path, read_only=True) as store:
        assert store.outcomes() == [_as_kept_by(outcome, 1)]
        assert store.paths(outcome.spec.key) is None
    assert main(["report", str(path)]) == 0
    assert _snapshot(path) == before


def test_a_version_5_store_is_reported_without_upgrading_it_and_without_coverage(tmp_path, capsys, outcome):
    path = tmp_path / "store" / "old.sqlite"
    path.parent.mkdir()
    _older(path, 5, outcome)
    before = _snapshot(path)
    with ResultStore(path, read_only=True) as store:
        (back,) = store.outcomes()
    assert (back.mapped_per_step, back.mapped) == ([], outcome.mapped)
    out = tmp_path / "out"
    assert main(["report", str(path), "--out", str(out)]) == 0
    said = capsys.readouterr().out
    assert "report.txt, report.json, distribution.png and trace.png written to" in said
    assert sorted(p.name for p in out.iterdir()) == [
        "distribution.png",
        "report.json",
        "report.txt",
        "trace.png",
    ]
    assert json.loads((out / "report.json").read_text())["rows"][0]["mean_mapped_fraction"] == 1.0
    assert _snapshot(path) == before
    with sqlite3.connect(path) as db:
        assert db.execute("SELECT value FROM meta WHERE name = 'schema_version'").fetchone() == ("5",)


def test_a_store_read_for_a_report_is_opened_read_only(tmp_path, outcome):
    """What read-only media need: SQLite holds the file open read-only (a write through the
    connection is refused) and makes no -shm or -wal file. Tests running as root cannot
    make a read-only medium (chmod does not stop root, a read-only mount needs privileges),
    so this checks the two conditions; a read-only bind mount was checked by hand."""
    path = tmp_path / "r.sqlite"
    with ResultStore(path) as store:
        store.put(outcome)
    with ResultStore(path, read_only=True) as store:
        with pytest.raises(sqlite3.OperationalError, match="readonly"):
            store._db.execute("CREATE TABLE scribble (x)")
        assert store.outcomes() == [outcome]
        assert sorted(p.name for p in tmp_path.iterdir()) == ["r.sqlite"]


def _renamed_name_in_master(path):
    """A store whose ``meta`` table's name in ``sqlite_master`` starts with a byte that is
    no UTF-8 (a garbled page SQLite's quick check does not see)."""
    ResultStore(path).close()
    with contextlib.closing(sqlite3.connect(path)) as db:
        db.execute("PRAGMA journal_mode = DELETE")
    data = bytearray(path.read_bytes())
    record = data.index(b"tablemetameta")  # type, name and table name of meta's record
    data[record + len(b"table")] = 0x97
    path.write_bytes(bytes(data))


UNUSABLE = {
    "a sweeps column renamed": (
        _edited_store("ALTER TABLE sweeps RENAME COLUMN name TO name_old"),
        "sweeps table lacks name",
    ),
    "the sweeps id renamed": (
        _edited_store("ALTER TABLE sweeps RENAME COLUMN id TO id_old"),
        "sweeps table lacks id",
    ),
    "a claimants column renamed": (
        _edited_store("ALTER TABLE claimants RENAME COLUMN id TO id_old"),
        "claimants table lacks id",
    ),
    "a paths column renamed": (
        _edited_store("ALTER TABLE paths RENAME COLUMN est_poses TO e"),
        "paths table lacks est_poses",
    ),
    "a table name not UTF-8": (_renamed_name_in_master, "not UTF-8"),
}


@pytest.mark.parametrize(("make", "message"), UNUSABLE.values(), ids=UNUSABLE.keys())
def test_a_store_lacking_a_column_of_any_table_is_refused_unchanged(tmp_path, capsys, make, message):
    assert_refused_unchanged(tmp_path, capsys, make, message)


def _stored_key_not_utf8(path):
    """A store holding a run whose key is a byte that is no UTF-8."""
    with ResultStore(path) as store:
        store.put(RunFailure(RunSpec("s", "greedy", (), 3, 0, "trace", "{}"), "E: failed"))
    with contextlib.closing(sqlite3.connect(path)) as db:
        db.execute("UPDATE runs SET key = CAST(X'97' AS TEXT)")
        db.commit()
        db.execute("PRAGMA journal_mode = DELETE")


def test_a_stored_key_that_is_not_utf8_refuses_the_store_unchanged(tmp_path, capsys):
    assert_refused_unchanged(tmp_path, capsys, _stored_key_not_utf8, "decode to UTF-8")


def _sweep_ids_used_up(path):
    """A store whose latest sweep has SQLite's largest id: the next one cannot be recorded."""
    with ResultStore(path) as store:
        store.record_sweep("s", "s.toml", {}, 0)
    with contextlib.closing(sqlite3.connect(path)) as db:
        db.execute(f"UPDATE sweeps SET id = {2**63 - 1}")
        db.commit()
        db.execute("PRAGMA journal_mode = DELETE")


def test_a_sweep_on_a_store_whose_sweep_ids_are_used_up_is_refused_unchanged(tmp_path, capsys):
    (tmp_path / "store").mkdir()
    path = tmp_path / "store" / "given.sqlite"
    _sweep_ids_used_up(path)
    before = _snapshot(path)
    sweep = tmp_path / "tiny.toml"
    sweep.write_text('scenarios = ["paper-3"]\nplanners = ["greedy"]\nsteps = 2\nseeds = 1\n')
    assert main(["sweep", str(sweep), "--db", str(path), "--workers", "1"]) == 2
    err = capsys.readouterr().err
    assert "sweeps ids are used up" in err
    assert err.count("\n") == 1
    assert _snapshot(path) == before
    assert main(["report", str(path)]) == 0  # what it holds is still read


def test_a_version_6_store_read_without_upgrading_gives_its_coverage_as_a_series(tmp_path, outcome):
    path = tmp_path / "old.sqlite"
    _older(path, 6, outcome)
    before = _snapshot(path)
    with ResultStore(path, read_only=True) as store:
        (back,) = store.outcomes()
    assert back == _as_kept_by(outcome, 6)
    assert back.series == {"mapped_per_step": [3, 3, 3, 3, 3]}
    assert _snapshot(path) == before


def test_a_series_a_later_observer_records_is_stored_without_a_schema_change(tmp_path, outcome):
    """The ``series`` column holds every kept per-step series by name: one more (issue 26's
    world error, say, ``null`` where not finite) round-trips as it is."""
    more = replace(outcome, series={**outcome.series, "world_error": [None, 0.5, 0.25, 0.125, 0.0625]})
    with ResultStore(tmp_path / "r.sqlite") as store:
        store.put(more)
        (back,) = store.outcomes()
        assert store.meta()["schema_version"] == str(SCHEMA_VERSION)
    assert back == more
    assert back.series["world_error"] == [None, 0.5, 0.25, 0.125, 0.0625]


@pytest.mark.parametrize("version", range(1, SCHEMA_VERSION))
def test_an_upgraded_store_has_the_tables_and_columns_of_a_new_one(version):
    """The migrations and the tables of a new store come from one versioned list of columns:
    laid out at any older version and upgraded, a store has what a new one has."""

    def layout(statements):
        with contextlib.closing(sqlite3.connect(":memory:")) as db:
            for statement in statements:
                db.execute(statement)
            listed = db.execute(
                "SELECT name FROM sqlite_master WHERE type = 'table' AND name NOT LIKE 'sqlite_%'"
            )
            names = [row[0] for row in listed]
            return {n: sorted(row[1:3] for row in db.execute(f"PRAGMA table_info({n})")) for n in names}

    upgraded = [*schema.create_script(version)]
    for older in range(version, SCHEMA_VERSION):
        upgraded += schema.migration(older)
    assert layout(upgraded) == layout(schema.create_script())
    assert {n: sorted(c for c, _ in pairs) for n, pairs in layout(schema.create_script(version)).items()} == {
        n: sorted(schema.columns_of(n, version)) for n in schema.tables_at(version)
    }
