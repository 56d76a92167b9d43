"""The results store: one SQLite file, one row per run, keyed by the run's hash.

Only the process driving a study writes, one transaction per finished run, in WAL mode
with full synchronisation: a study killed at any moment leaves every run it finished
stored and none half-written, and starting it again runs only the missing keys. A sweep
claims the keys it runs (:meth:`ResultStore.claim`), so two sweeps on one store never run
a key twice, and the claims of a process that died are taken over. The schema is
versioned (``meta.schema_version``) and documented in ``docs/studies.md``.
"""

from __future__ import annotations

import datetime as dt
import json
import math
import os
import socket
import sqlite3
import threading
import time
import uuid
from collections import Counter
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from contextlib import closing, contextmanager, suppress
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from . import __version__
from .errors import StoreError
from .runs import Outcome, RunFailure, RunSpec, RunSummary, canonical_json
from .world import COUNTS, METRICS

SCHEMA_VERSION = 6
"""Version of the tables below; a store of another version is refused, not guessed at
(except the older versions that :data:`MIGRATIONS` upgrades in place)."""

PATHS_TABLE = """
CREATE TABLE paths (
    key        TEXT PRIMARY KEY REFERENCES runs (key),
    true_poses TEXT NOT NULL,
    est_poses  TEXT NOT NULL
)"""

CLAIMS_TABLES = """
CREATE TABLE claimants (
    id         TEXT PRIMARY KEY,
    host       TEXT NOT NULL,
    pid        INTEGER NOT NULL,
    started_at TEXT NOT NULL,
    heartbeat  REAL NOT NULL
);
CREATE TABLE claims (
    key      TEXT PRIMARY KEY,
    claimant TEXT NOT NULL REFERENCES claimants (id)
)"""

DECISION_COLUMNS = "ALTER TABLE runs ADD COLUMN nodes TEXT; ALTER TABLE runs ADD COLUMN regret TEXT"

WORLD_COLUMNS = "; ".join(
    f"ALTER TABLE runs ADD COLUMN {name} {'INTEGER' if name in COUNTS else 'REAL'}" for name in METRICS
)

COVERAGE_COLUMN = "ALTER TABLE runs ADD COLUMN mapped_per_step TEXT"

MIGRATIONS: dict[int, str] = {
    1: PATHS_TABLE,
    2: CLAIMS_TABLES,
    3: DECISION_COLUMNS,
    4: WORLD_COLUMNS,
    5: COVERAGE_COLUMN,
}
"""The statements that upgrade a store of each older version to the next one: version 2
adds the ``paths`` table (poses of the runs of sweeps that ``keep_paths``), version 3 the
``claimants`` and ``claims`` tables (the keys live sweeps are running), version 4 the
``runs.nodes`` and ``runs.regret`` columns (the nodes and greedy's regret at each decision;
``NULL`` for the runs stored before), version 5 the whole-world metrics' columns
(:data:`activeslam.world.METRICS`; ``NULL`` for the runs stored before), version 6 the
``runs.mapped_per_step`` column (the landmarks mapped at each step; ``NULL`` for the runs
stored before)."""

TABLES: dict[int, frozenset[str]] = {
    1: frozenset({"meta", "runs", "sweeps"}),
    2: frozenset({"meta", "runs", "sweeps", "paths"}),
    3: frozenset({"meta", "runs", "sweeps", "paths", "claimants", "claims"}),
    4: frozenset({"meta", "runs", "sweeps", "paths", "claimants", "claims"}),
    5: frozenset({"meta", "runs", "sweeps", "paths", "claimants", "claims"}),
    6: frozenset({"meta", "runs", "sweeps", "paths", "claimants", "claims"}),
}
"""The tables a store of each known version has (a store lacking one is refused)."""

SCHEMA = (
    """
CREATE TABLE meta (
    name  TEXT PRIMARY KEY,
    value TEXT NOT NULL
);
CREATE TABLE runs (
    key                   TEXT PRIMARY KEY,
    params                TEXT NOT NULL,
    scenario              TEXT NOT NULL,
    planner               TEXT NOT NULL,
    options               TEXT NOT NULL,
    objective             TEXT NOT NULL,
    steps                 INTEGER NOT NULL,
    seed                  INTEGER NOT NULL,
    status                TEXT NOT NULL CHECK (status IN ('ok', 'failed')),
    error                 TEXT,
    traceback             TEXT,
    final_trace           REAL,
    final_trace_per_state REAL,
    final_objectives      TEXT,
    states                INTEGER,
    trace_per_state       TEXT,
    decision_seconds      TEXT,
    nodes                 TEXT,
    regret                TEXT,
    mapped                INTEGER,
    landmarks             INTEGER,
    map_rmse              REAL,
    robot_rmse            REAL,
    landmark_nees         REAL,
    path_length           REAL,
    final_world_uncertainty REAL,
    mapped_per_step       TEXT,
    seconds               REAL NOT NULL,
    worker                TEXT NOT NULL,
    version               TEXT NOT NULL,
    finished_at           TEXT NOT NULL
);
CREATE INDEX runs_group ON runs (scenario, steps, objective, planner);
CREATE TABLE sweeps (
    id         INTEGER PRIMARY KEY AUTOINCREMENT,
    name       TEXT NOT NULL,
    source     TEXT NOT NULL,
    document   TEXT NOT NULL,
    runs       INTEGER NOT NULL,
    started_at TEXT NOT NULL
);
"""
    + PATHS_TABLE
    + ";"
    + CLAIMS_TABLES
)


def _schema_columns(script: str) -> dict[str, tuple[str, ...]]:
    """The columns of each table that ``script`` creates, in order, as SQLite reads them
    (from a reference store in memory: the schema text is the one list of them)."""
    with closing(sqlite3.connect(":memory:")) as db:
        db.executescript(script)
        listed = db.execute(
            "SELECT name FROM sqlite_master WHERE type = 'table' AND name NOT LIKE 'sqlite_%'"
        )
        tables = [row[0] for row in listed.fetchall()]
        return {table: tuple(row[1] for row in db.execute(f"PRAGMA table_info({table})")) for table in tables}


SCHEMA_COLUMNS = _schema_columns(SCHEMA)
"""The columns of each table of :data:`SCHEMA` (a store lacking one is refused)."""

COLUMNS = SCHEMA_COLUMNS["runs"]

ADDED_COLUMNS: dict[int, tuple[str, ...]] = {4: ("nodes", "regret"), 5: METRICS, 6: ("mapped_per_step",)}
"""The ``runs`` columns that each version added (the older versions lack them)."""


def columns_of(table: str, version: int) -> tuple[str, ...]:
    """The columns of ``table`` in a store of schema ``version``."""
    later = {c for v, names in ADDED_COLUMNS.items() if v > version for c in names}
    return tuple(c for c in SCHEMA_COLUMNS[table] if table != "runs" or c not in later)


_INSERT = (
    f"INSERT INTO runs ({', '.join(COLUMNS)}) VALUES ({', '.join('?' for _ in COLUMNS)}) "
    "ON CONFLICT (key) DO UPDATE SET "
    + ", ".join(f"{c} = excluded.{c}" for c in COLUMNS if c != "key")
    + " WHERE runs.status = 'failed'"
)
"""A key is stored once; only a failed row may be replaced (``--retry-failed``)."""


def _now() -> str:
    return dt.datetime.now(dt.UTC).isoformat(timespec="milliseconds")


HEARTBEAT_SECONDS = 10.0
"""How often a sweep holding claims tells the store it is alive."""
STALE_SECONDS = 120.0
"""A claimant silent for longer is taken for dead (a sweep on another host, or a pid that
another process now has); clocks of the hosts sharing a store must agree within this."""


@dataclass(frozen=True)
class Claimant:
    """A process holding claims on a store's keys: ``host:pid``, and when it last said it
    was alive (seconds since the epoch)."""

    id: str
    host: str
    pid: int
    heartbeat: float

    def __str__(self) -> str:
        return f"{self.host}:{self.pid}"

    def alive(self, now: float) -> bool:
        """A fresh heartbeat, and on this host a process of that pid still running."""
        if now - self.heartbeat > STALE_SECONDS:
            return False
        return self.host != socket.gethostname() or _running(self.pid)


def _running(pid: int) -> bool:
    """Whether a process of ``pid`` runs on this host (a zombie, killed but not yet
    reaped, does not)."""
    if os.name != "posix":
        return True  # no cheap check: the heartbeat decides
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    with suppress(OSError, IndexError):
        if Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] == "Z":
            return False
    return True


@dataclass(frozen=True)
class Claim:
    """What :meth:`ResultStore.claim` found and took among the keys asked for."""

    mine: tuple[str, ...]
    """The keys this store object now holds, in the order asked: to run."""
    stored: int
    """Keys asked for that are stored already (and not retried)."""
    others: Mapping[str, int] = field(default_factory=dict)
    """Keys held by other live sweeps, by ``host:pid``: they are running them."""
    taken_over: Mapping[str, int] = field(default_factory=dict)
    """Keys whose claimant was dead (killed, or silent too long), by ``host:pid``."""


def _read_only_uri(file: Path) -> str:
    """The URI of a read-only connection to ``file`` that writes nothing beside it either:
    ``immutable`` when no ``-wal`` or ``-journal`` file is there (everything committed is in
    the file itself, and SQLite then needs no ``-shm`` file, so read-only media work), else
    ``mode=ro``, which reads what the journal holds through the files already there."""
    settled = not any(Path(f"{file}{suffix}").exists() for suffix in ("-wal", "-journal"))
    return file.resolve().as_uri() + "?mode=ro" + ("&immutable=1" if settled else "")


CLAIM_READS = {
    "runs": "SELECT key, status FROM runs",
    "claimants": "SELECT id, host, pid, heartbeat FROM claimants",
    "claims": "SELECT key, claimant FROM claims",
}
"""What :meth:`ResultStore.claim` reads of each table before a sweep's first write: the
check on open reads it too, so text there that is no UTF-8 refuses the store unchanged."""


def _schema_version(db: sqlite3.Connection) -> str | None:
    found = db.execute("SELECT value FROM meta WHERE name = 'schema_version'").fetchone()
    return None if found is None else str(found[0])


def _validated(db: sqlite3.Connection, path: str) -> tuple[int | None, frozenset[str]]:
    """The schema version of the store open (read-only) in ``db`` and its tables, or
    :class:`StoreError` saying why it is no store this activeslam can use; ``None`` for an
    empty database."""
    try:
        listed = db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")
        tables = frozenset(row[0] for row in listed)
        if not tables:
            return None, tables
        if "meta" not in tables:
            raise StoreError(f"{path}: an SQLite database but not an activeslam results store")
        text = _schema_version(db)
        if text not in {str(v) for v in TABLES}:
            raise StoreError(
                f"{path}: results store schema version {text or 'missing'}; "
                f"this activeslam reads version {SCHEMA_VERSION}"
            )
        version = int(text)
        missing = sorted(TABLES[version] - tables)
        if missing:
            raise StoreError(f"{path}: a results store without its {', '.join(missing)} table(s)")
        for table in sorted(TABLES[version]):
            columns = {row[1] for row in db.execute(f"PRAGMA table_info({table})")}
            lacking = [c for c in columns_of(table, version) if c not in columns]
            if lacking:
                raise StoreError(f"{path}: a results store whose {table} table lacks {', '.join(lacking)}")
        for table, query in CLAIM_READS.items():
            if table in tables:
                db.execute(query).fetchall()  # its text decodes (an OperationalError if not)
        problem = db.execute("PRAGMA quick_check(1)").fetchone()[0]
        if problem != "ok":
            first = " ".join(str(problem).replace("*** in database main ***", "").split())
            raise StoreError(f"{path}: a damaged results store ({first})")
    except sqlite3.DatabaseError as exc:
        raise StoreError(f"{path}: not a results store ({exc})") from None
    except UnicodeDecodeError as exc:
        reason = f"a name that is not UTF-8: {exc.reason} at byte {exc.start}"
        raise StoreError(f"{path}: a damaged results store ({reason})") from None
    return version, tables


LARGEST_ID = 2**63 - 1
"""SQLite's largest integer: an ``AUTOINCREMENT`` table whose ids reached it takes no row."""


def _check_room_to_record(db: sqlite3.Connection, path: str, tables: frozenset[str]) -> None:
    """Refuse, before the first write, a store in which no sweep could be recorded because
    the ``sweeps`` ids are used up (SQLite would fail the insert as a full database)."""
    if "sweeps" not in tables:  # an empty database: the store is yet to be laid out
        return
    used = "SELECT EXISTS (SELECT 1 FROM sweeps WHERE id >= ?)"
    if "sqlite_sequence" in tables:
        used += " OR EXISTS (SELECT 1 FROM sqlite_sequence WHERE name = 'sweeps' AND seq >= ?)"
    try:
        full = db.execute(used, (LARGEST_ID,) * used.count("?")).fetchone()[0]
    except sqlite3.DatabaseError as exc:
        raise StoreError(f"{path}: not a results store ({exc})") from None
    if full:
        used_up = f"sweeps ids are used up (id {LARGEST_ID})"
        raise StoreError(f"{path}: a results store whose {used_up}: no sweep can be recorded")


class ResultStore:
    """An SQLite results store, created on first use (``create=False``: it must exist).

    An existing file is validated through a read-only connection before anything is
    written to it, so a file that is refused (not SQLite, another program's database,
    another schema version, damaged) is left byte for byte as it was. ``read_only=True``
    never writes at all (``activeslam report``; a store on read-only media): it reads
    every schema version this activeslam knows, without upgrading it.

    ``":memory:"`` gives a store that lives as long as the object. Use it as a context
    manager, or call :meth:`close`.
    """

    def __init__(self, path: str | Path, *, create: bool = True, read_only: bool = False) -> None:
        self.path = str(path)
        self.read_only = read_only
        self._claimant = Claimant(uuid.uuid4().hex, socket.gethostname(), os.getpid(), 0.0)
        self._heartbeat: tuple[threading.Event, threading.Thread] | None = None
        file = Path(self.path)
        version = None
        if self.path == ":memory:":
            if read_only:
                raise StoreError(":memory: is no results store to read; give a file")
        elif file.exists():
            if not file.is_file():
                raise StoreError(f"{self.path}: not a file, so not a results store")
            reader = self._connect(_read_only_uri(file), uri=True)
            try:
                version, self._tables = _validated(reader, self.path)
                if version is None and (read_only or not create):
                    raise StoreError(f"{self.path}: an empty database, not a results store")
            except BaseException:
                reader.close()
                raise
            if read_only:
                self._db = reader
                self._columns = columns_of("runs", version or SCHEMA_VERSION)
                return
            try:
                _check_room_to_record(reader, self.path, self._tables)
            finally:
                reader.close()
        elif read_only or not create:
            raise StoreError(f"{self.path}: no such results store")
        self._db = self._connect(self.path)
        try:
            if self.path != ":memory:":
                self._db.execute("PRAGMA journal_mode = WAL")
            self._db.execute("PRAGMA synchronous = FULL")
            self._tables = self._create() if version is None else self._upgrade()
            self._columns = COLUMNS
        except sqlite3.DatabaseError as exc:
            self._db.close()
            raise StoreError(f"{self.path}: cannot be prepared for writing ({exc})") from None
        except BaseException:
            self._db.close()
            raise

    def _connect(self, target: str, *, uri: bool = False) -> sqlite3.Connection:
        try:
            return sqlite3.connect(target, uri=uri, isolation_level=None, timeout=60.0)
        except sqlite3.Error as exc:
            raise StoreError(f"{self.path}: cannot be opened: {exc}") from None

    def _create(self) -> frozenset[str]:
        """Lay out the tables of :data:`SCHEMA_VERSION` in an empty database."""
        with self._transaction():
            self._execute_script(SCHEMA)
            self._db.executemany(
                "INSERT INTO meta (name, value) VALUES (?, ?)",
                [
                    ("schema_version", str(SCHEMA_VERSION)),
                    ("created_by", f"activeslam {__version__}"),
                    ("created_at", _now()),
                ],
            )
        return TABLES[SCHEMA_VERSION]

    def _execute_script(self, script: str) -> None:
        """Each statement of ``script`` (``;``-separated), inside the open transaction."""
        for statement in script.split(";"):
            if statement.strip():
                self._db.execute(statement)

    def _upgrade(self) -> frozenset[str]:
        """Apply :data:`MIGRATIONS` up to :data:`SCHEMA_VERSION`, one transaction a version
        (the version is read again in each, in case another process upgraded it meanwhile)."""
        while True:
            with self._transaction():
                version = int(_schema_version(self._db) or SCHEMA_VERSION)  # validated: known
                if version >= SCHEMA_VERSION:
                    return TABLES[SCHEMA_VERSION]
                self._execute_script(MIGRATIONS[version])
                self._db.execute(
                    "UPDATE meta SET value = ? WHERE name = 'schema_version'", (str(version + 1),)
                )

    @contextmanager
    def _transaction(self, what: str = "the store's tables") -> Iterator[None]:
        """One write transaction; an SQLite error (a full disk, a read-only file) rolls it
        back whole and is raised as a :class:`StoreError` saying what was not stored."""
        try:
            self._db.execute("BEGIN IMMEDIATE")
            try:
                yield
                self._db.execute("COMMIT")
            except BaseException:
                if self._db.in_transaction:
                    self._db.execute("ROLLBACK")
                raise
        except sqlite3.DatabaseError as exc:
            with suppress(StoreError):
                what += f"; {len(self)} runs are stored"
            if getattr(exc, "sqlite_errorname", "") == "SQLITE_FULL":
                raise StoreError(
                    f"{self.path}: the disk or the store is full ({exc}): {what}; make room "
                    "and run the same command again to resume"
                ) from None
            raise StoreError(f"{self.path}: cannot write ({exc}): {what}") from None

    @contextmanager
    def _reading(self) -> Iterator[None]:
        """Reads: an SQLite error (a page damaged since the store was opened) as a
        :class:`StoreError`."""
        try:
            yield
        except sqlite3.DatabaseError as exc:
            raise StoreError(f"{self.path}: cannot be read ({exc})") from None

    def close(self) -> None:
        """Release this object's claims and close the database (everything put is already
        committed)."""
        self.release()
        self._db.close()

    def __enter__(self) -> ResultStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def journal_mode(self) -> str:
        """SQLite's journal mode (``wal`` for a file)."""
        return str(self._db.execute("PRAGMA journal_mode").fetchone()[0])

    def meta(self) -> dict[str, str]:
        """The ``meta`` table: ``schema_version``, ``created_by``, ``created_at``."""
        with self._reading():
            return dict(self._db.execute("SELECT name, value FROM meta").fetchall())

    def stored(self) -> dict[str, str]:
        """Status (``ok`` or ``failed``) of every stored key."""
        with self._reading():
            return dict(self._db.execute(CLAIM_READS["runs"]).fetchall())

    def __len__(self) -> int:
        with self._reading():
            return int(self._db.execute("SELECT COUNT(*) FROM runs").fetchone()[0])

    def put(self, outcome: Outcome, *, keep_paths: bool = False) -> bool:
        """Store one outcome in its own transaction; ``False`` if the key was already stored
        (a failed row is replaced by a newer outcome). ``keep_paths``: also store a finished
        run's true and estimated poses (:meth:`paths`)."""
        spec = outcome.spec
        row: dict[str, Any] = dict.fromkeys(COLUMNS)
        row.update(
            key=spec.key,
            params=canonical_json(spec.params()),
            scenario=spec.scenario,
            planner=spec.planner,
            options=canonical_json(dict(spec.options)),
            objective=spec.objective,
            steps=spec.steps,
            seed=spec.seed,
            seconds=outcome.seconds,
            worker=outcome.worker,
            version=__version__,
            finished_at=_now(),
        )
        if isinstance(outcome, RunSummary):
            row.update(
                status="ok",
                final_trace=outcome.final_trace,
                final_trace_per_state=outcome.final_trace_per_state,
                final_objectives=canonical_json(outcome.final_objectives),
                states=outcome.states,
                trace_per_state=json.dumps(outcome.trace_per_state),
                decision_seconds=json.dumps(outcome.decision_seconds),
                nodes=json.dumps(outcome.nodes),
                regret=None if outcome.regret is None else json.dumps(outcome.regret),
                mapped_per_step=json.dumps(outcome.mapped_per_step) if outcome.mapped_per_step else None,
                **outcome.world_metrics(),
            )
        else:
            row.update(status="failed", error=outcome.error, traceback=outcome.traceback)
        what = f"run {spec.key[:12]} ({spec.planner} on {spec.scenario}, seed {spec.seed}) was not stored"
        with self._transaction(what):
            cursor = self._db.execute(_INSERT, [row[c] for c in COLUMNS])
            self._db.execute("DELETE FROM claims WHERE key = ?", (spec.key,))
            if cursor.rowcount > 0 and keep_paths and isinstance(outcome, RunSummary):
                self._db.execute(
                    "INSERT OR REPLACE INTO paths (key, true_poses, est_poses) VALUES (?, ?, ?)",
                    (spec.key, json.dumps(outcome.true_poses), json.dumps(outcome.est_poses)),
                )
        return cursor.rowcount > 0

    def paths(self, key: str) -> tuple[list[list[float]], list[list[float]]] | None:
        """The true and estimated poses ``(N+1, 3)`` of a run stored with ``keep_paths``,
        or ``None`` if its poses were not kept."""
        if "paths" not in self._tables:  # a version-1 store, read without upgrading it
            return None
        with self._reading():
            row = self._db.execute("SELECT true_poses, est_poses FROM paths WHERE key = ?", (key,)).fetchone()
        return None if row is None else (json.loads(row[0]), json.loads(row[1]))

    def outcomes(self, keys: Iterable[str] | None = None) -> list[Outcome]:
        """Stored outcomes: of ``keys`` in that order (missing keys left out), or all of them
        in the order they were stored."""
        columns = self._columns  # a store read without upgrading it has its own version's
        select = f"SELECT {', '.join(columns)} FROM runs"
        with self._reading():
            if keys is None:
                rows = self._db.execute(f"{select} ORDER BY rowid").fetchall()
            else:
                found = (self._db.execute(f"{select} WHERE key = ?", (key,)).fetchone() for key in keys)
                rows = [r for r in found if r is not None]
        return [self._outcome(dict(zip(columns, r, strict=True))) for r in rows]

    def _outcome(self, row: Mapping[str, Any]) -> Outcome:
        try:
            return _outcome(row)
        except (ValueError, KeyError, TypeError, AttributeError) as exc:
            raise StoreError(
                f"{self.path}: run {str(row['key'])[:12]}: a malformed row ({type(exc).__name__}: {exc})"
            ) from None

    def results(self) -> dict[str, dict[str, Any]]:
        """The deterministic part of every stored outcome by key (for comparing stores)."""
        return {o.spec.key: {"params": o.spec.params(), **o.result()} for o in self.outcomes()}

    def record_sweep(self, name: str, source: str, document: Mapping[str, Any], runs: int) -> None:
        """Note that a sweep started on this store (its ``[report]`` table gives report defaults)."""
        with self._transaction(f"sweep {name} was not recorded"):
            self._db.execute(
                "INSERT INTO sweeps (name, source, document, runs, started_at) VALUES (?, ?, ?, ?, ?)",
                (name, source, canonical_json(dict(document)), runs, _now()),
            )

    def claim(self, keys: Sequence[str], *, retry_failed: bool = False) -> Claim:
        """Claim the ``keys`` that are not stored (and the failed ones with ``retry_failed``)
        and that no live claimant holds, in one transaction; the claims of dead claimants
        are taken over. While this object holds claims, a thread keeps its heartbeat fresh;
        :meth:`release` (or :meth:`close`) gives them up, and :meth:`put` drops each key's."""
        now = time.time()
        with self._transaction("no key was claimed"):
            stored = dict(self._db.execute(CLAIM_READS["runs"]).fetchall())
            todo = [k for k in keys if k not in stored or (retry_failed and stored[k] == "failed")]
            claimants = {row[0]: Claimant(*row) for row in self._db.execute(CLAIM_READS["claimants"])}
            me = self._claimant
            dead = [(i,) for i, c in claimants.items() if i != me.id and not c.alive(now)]
            busy = {i for i in claimants if i != me.id} - {i for (i,) in dead}
            held = dict(self._db.execute(CLAIM_READS["claims"]).fetchall())
            self._db.executemany("DELETE FROM claims WHERE claimant = ?", dead)
            self._db.executemany("DELETE FROM claimants WHERE id = ?", dead)
            mine = tuple(k for k in todo if held.get(k) not in busy)
            if mine:
                self._db.execute(
                    "INSERT OR REPLACE INTO claimants (id, host, pid, started_at, heartbeat) "
                    "VALUES (?, ?, ?, ?, ?)",
                    (me.id, me.host, me.pid, _now(), now),
                )
                self._db.executemany(
                    "INSERT OR REPLACE INTO claims (key, claimant) VALUES (?, ?)", [(k, me.id) for k in mine]
                )

        def owner(key: str) -> str:
            known = claimants.get(held[key])
            return str(known) if known is not None else "unknown"

        others = Counter(owner(k) for k in todo if held.get(k) in busy)
        taken = Counter(owner(k) for k in mine if held.get(k) not in {None, me.id})
        if mine:
            self._keep_alive()
        return Claim(mine, len(keys) - len(todo), dict(others), dict(taken))

    def _keep_alive(self) -> None:
        """Start the heartbeat thread (once), on its own connection."""
        if self._heartbeat is not None or self.path == ":memory:":
            return
        stop = threading.Event()
        claimant, path = self._claimant.id, self.path

        def beat() -> None:
            with closing(sqlite3.connect(path, isolation_level=None, timeout=1.0)) as db:
                while not stop.wait(HEARTBEAT_SECONDS):
                    with suppress(sqlite3.Error):  # a full disk, a busy store: the next beat
                        db.execute("UPDATE claimants SET heartbeat = ? WHERE id = ?", (time.time(), claimant))

        thread = threading.Thread(target=beat, name="activeslam-store-heartbeat", daemon=True)
        thread.start()
        self._heartbeat = (stop, thread)

    def release(self) -> None:
        """Give up every claim of this object (what it did not store is free to run again).
        Best effort: claims left by a failure here are a dead claimant's once this process
        ends or its heartbeat goes stale."""
        if self._heartbeat is not None:
            stop, thread = self._heartbeat
            stop.set()
            thread.join(timeout=2.0)  # at most one beat's busy wait: an interrupt ends soon
            self._heartbeat = None
        if self.read_only or "claims" not in self._tables:
            return
        with suppress(StoreError), self._transaction("the claims were not released"):
            self._db.execute("DELETE FROM claims WHERE claimant = ?", (self._claimant.id,))
            self._db.execute("DELETE FROM claimants WHERE id = ?", (self._claimant.id,))

    def report_defaults(self) -> dict[str, Any]:
        """The ``[report]`` table of the latest sweep started on this store (may be empty)."""
        with self._reading():
            row = self._db.execute("SELECT document FROM sweeps ORDER BY id DESC LIMIT 1").fetchone()
        if row is None:
            return {}
        try:
            document = json.loads(row[0])
        except ValueError as exc:
            raise StoreError(f"{self.path}: the latest sweep's document is malformed ({exc})") from None
        report = document.get("report", {}) if isinstance(document, dict) else {}
        return dict(report) if isinstance(report, dict) else {}


class MalformedCell(ValueError):
    """A stored cell that does not hold what its column is for."""


def _is_number(value: object) -> bool:
    """A finite number (what every number a run stores is); ``bool`` is none."""
    if not isinstance(value, int | float) or isinstance(value, bool):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:  # an integer too large for a float
        return False


def _is_numbers(value: object) -> bool:
    return isinstance(value, list) and all(_is_number(v) for v in value)


def _is_objectives(value: object) -> bool:
    return isinstance(value, dict) and all(v is None or _is_number(v) for v in value.values())


def _is_text(value: object) -> bool:
    return isinstance(value, str)


def _is_count(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_counts(value: object) -> bool:
    return isinstance(value, list) and all(_is_count(v) for v in value)


def _is_records(value: object) -> bool:
    return isinstance(value, list) and all(isinstance(v, dict) for v in value)


def _is_table(value: object) -> bool:
    return isinstance(value, dict)


def _checked(value: Any, valid: Callable[[Any], bool], what: str, name: str) -> Any:
    """``value`` if it is ``what`` ``valid`` checks, else :class:`MalformedCell` naming it."""
    if not valid(value):
        raise MalformedCell(f"{name} is not {what}: {str(value)[:40]!r}")
    return value


def _json_cell(row: Mapping[str, Any], column: str, valid: Callable[[Any], bool], what: str) -> Any:
    """The JSON text of ``row[column]``, parsed and checked to be ``what``."""
    text = _checked(row[column], _is_text, "JSON text", column)
    return _checked(json.loads(text), valid, what, column)


PARAMS_FIELDS: dict[str, tuple[Callable[[Any], bool], str]] = {
    "scenario": (_is_text, "a name"),
    "planner": (_is_text, "a name"),
    "options": (_is_table, "a JSON object"),
    "objective": (_is_text, "a name"),
    "steps": (_is_count, "an integer"),
    "seed": (_is_count, "an integer"),
    "tables": (_is_table, "a JSON object"),
}
"""What each field of a stored run's ``params`` holds."""


def _outcome(row: Mapping[str, Any]) -> Outcome:
    """The outcome a ``runs`` row holds, each cell checked to be what its column is for."""
    params = _json_cell(row, "params", _is_table, "a JSON object")
    for name, (valid, what) in PARAMS_FIELDS.items():
        _checked(params.get(name), valid, what, f"params.{name}")
    spec = RunSpec.from_params(params)
    status = _checked(row["status"], lambda s: s in {"ok", "failed"}, "ok or failed", "status")
    seconds = _checked(row["seconds"], _is_number, "a number", "seconds")
    worker = _checked(row["worker"], _is_text, "text", "worker")
    if status == "failed":
        return RunFailure(
            spec=spec,
            error=_checked(row["error"], _is_text, "text", "error"),
            traceback=_checked(row["traceback"], lambda t: t is None or _is_text(t), "text", "traceback")
            or "",
            seconds=seconds,
            worker=worker,
        )
    return RunSummary(
        spec=spec,
        final_trace=_checked(row["final_trace"], _is_number, "a number", "final_trace"),
        final_trace_per_state=_checked(
            row["final_trace_per_state"], _is_number, "a number", "final_trace_per_state"
        ),
        trace_per_state=_json_cell(row, "trace_per_state", _is_numbers, "a list of numbers"),
        decision_seconds=_json_cell(row, "decision_seconds", _is_numbers, "a list of numbers"),
        final_objectives=_json_cell(
            row, "final_objectives", _is_objectives, "an object of numbers or nulls by objective"
        ),
        states=_checked(row["states"], _is_count, "an integer", "states"),
        seconds=seconds,
        worker=worker,
        nodes=[] if row.get("nodes") is None else _json_cell(row, "nodes", _is_counts, "a list of counts"),
        regret=None if row.get("regret") is None else _json_cell(row, "regret", _is_records, "a list"),
        mapped=_optional(row, "mapped", _is_count, "an integer"),
        landmarks=_optional(row, "landmarks", _is_count, "an integer"),
        map_rmse=_optional(row, "map_rmse", _is_number, "a number"),
        robot_rmse=_optional(row, "robot_rmse", _is_number, "a number"),
        landmark_nees=_optional(row, "landmark_nees", _is_number, "a number"),
        path_length=_optional(row, "path_length", _is_number, "a number"),
        final_world_uncertainty=_optional(row, "final_world_uncertainty", _is_number, "a number"),
        mapped_per_step=_mapped_per_step(row, spec.steps),
    )


def _mapped_per_step(row: Mapping[str, Any], steps: int) -> list[int]:
    """The ``mapped_per_step`` cell: one count of at least 0 for each step ``0 … steps``, or
    ``[]`` (``NULL``, or a store read without upgrading it that lacks the column)."""
    if row.get("mapped_per_step") is None:
        return []

    def valid(value: object) -> bool:
        return (
            isinstance(value, list)
            and len(value) == steps + 1
            and all(_is_count(v) and v >= 0 for v in value)
        )

    what = f"a list of {steps + 1} counts of at least 0 (steps 0 … {steps})"
    return list(_json_cell(row, "mapped_per_step", valid, what))


def _optional(row: Mapping[str, Any], column: str, valid: Callable[[Any], bool], what: str) -> Any:
    """``row[column]`` checked to be ``what``, or ``None`` (``NULL``, or a column that a
    store read without upgrading it lacks)."""
    value = row.get(column)
    return None if value is None else _checked(value, valid, what, column)
