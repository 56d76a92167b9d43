"""The results store's tables, from one versioned list of columns, and what upgrades them.

:data:`LAYOUT` is the only description of the schema: each table and each column says
the version that added it (and, for a column, the one that dropped it). The tables of a
new store (:func:`create_script`), the statements that upgrade a store of each older
version to the next (:func:`migration`), the tables and columns a store of any known
version must have (:func:`tables_at`, :func:`columns_of`) all come from it. A new column
is one more :class:`Column` with ``since = SCHEMA_VERSION + 1`` and the version raised.
"""

from __future__ import annotations

import sqlite3
from dataclasses import dataclass

from ..errors import StoreError
from ..metrics import COUNTS, METRICS

SCHEMA_VERSION = 8
"""Version of the tables of :data:`LAYOUT`; a store of another version is refused, not
guessed at (except the older versions that :func:`migration` upgrades in place)."""


METRICS_SINCE = {"world_error": 8, "steps_to_90": 8, "distance_to_90": 8}
"""The whole-world metrics' columns added after version 5, which added the others."""


@dataclass(frozen=True)
class Column:
    """A column: its SQL declaration and the versions that have it."""

    name: str
    declaration: str
    since: int = 1
    """The schema version that added it."""
    until: int | None = None
    """The schema version that dropped it (``None``: it is in the current one)."""

    def at(self, version: int) -> bool:
        """Whether a store of ``version`` has this column."""
        return self.since <= version and (self.until is None or version < self.until)


@dataclass(frozen=True)
class Table:
    """A table: its columns and the version that added it."""

    name: str
    columns: tuple[Column, ...]
    since: int = 1

    def columns_at(self, version: int) -> tuple[Column, ...]:
        """The columns a store of ``version`` has, in order."""
        return tuple(c for c in self.columns if c.at(version))

    def create(self, version: int) -> str:
        """``CREATE TABLE`` with the columns of ``version``."""
        columns = ",\n    ".join(f"{c.name} {c.declaration}" for c in self.columns_at(version))
        return f"CREATE TABLE {self.name} (\n    {columns}\n)"


LAYOUT: tuple[Table, ...] = (
    Table("meta", (Column("name", "TEXT PRIMARY KEY"), Column("value", "TEXT NOT NULL"))),
    Table(
        "runs",
        (
            Column("key", "TEXT PRIMARY KEY"),
            Column("params", "TEXT NOT NULL"),
            Column("scenario", "TEXT NOT NULL"),
            Column("planner", "TEXT NOT NULL"),
            Column("options", "TEXT NOT NULL"),
            Column("objective", "TEXT NOT NULL"),
            Column("steps", "INTEGER NOT NULL"),
            Column("seed", "INTEGER NOT NULL"),
            Column("status", "TEXT NOT NULL CHECK (status IN ('ok', 'failed'))"),
            Column("error", "TEXT"),
            Column("traceback", "TEXT"),
            Column("final_trace", "REAL"),
            Column("final_trace_per_state", "REAL"),
            Column("final_objectives", "TEXT"),
            Column("states", "INTEGER"),
            Column("trace_per_state", "TEXT"),
            Column("decision_seconds", "TEXT"),
            Column("nodes", "TEXT", since=4),
            Column("regret", "TEXT", since=4),
            *(
                Column(name, "INTEGER" if name in COUNTS else "REAL", since=METRICS_SINCE.get(name, 5))
                for name in METRICS
            ),
            Column("mapped_per_step", "TEXT", since=6, until=7),
            Column("series", "TEXT", since=7),
            Column("seconds", "REAL NOT NULL"),
            Column("worker", "TEXT NOT NULL"),
            Column("version", "TEXT NOT NULL"),
            Column("finished_at", "TEXT NOT NULL"),
        ),
    ),
    Table(
        "sweeps",
        (
            Column("id", "INTEGER PRIMARY KEY AUTOINCREMENT"),
            Column("name", "TEXT NOT NULL"),
            Column("source", "TEXT NOT NULL"),
            Column("document", "TEXT NOT NULL"),
            Column("runs", "INTEGER NOT NULL"),
            Column("started_at", "TEXT NOT NULL"),
        ),
    ),
    Table(
        "paths",
        (
            Column("key", "TEXT PRIMARY KEY REFERENCES runs (key)"),
            Column("true_poses", "TEXT NOT NULL"),
            Column("est_poses", "TEXT NOT NULL"),
        ),
        since=2,
    ),
    Table(
        "claimants",
        (
            Column("id", "TEXT PRIMARY KEY"),
            Column("host", "TEXT NOT NULL"),
            Column("pid", "INTEGER NOT NULL"),
            Column("started_at", "TEXT NOT NULL"),
            Column("heartbeat", "REAL NOT NULL"),
        ),
        since=3,
    ),
    Table(
        "claims",
        (Column("key", "TEXT PRIMARY KEY"), Column("claimant", "TEXT NOT NULL REFERENCES claimants (id)")),
        since=3,
    ),
)
"""Every table and column any schema version had. Version 2 added the ``paths`` table
(poses of the runs of sweeps that ``keep_paths``), version 3 the ``claimants`` and
``claims`` tables (the keys live sweeps are running), version 4 the ``runs.nodes`` and
``runs.regret`` columns (the nodes and greedy's regret at each decision), version 5 the
whole-world metrics' columns (:data:`activeslam.metrics.METRICS`), version 6 the
``runs.mapped_per_step`` column, which version 7 folded into ``runs.series`` (every
per-step series a study keeps, by name: a new series needs no new column), version 8
the columns of the metrics scored against the truth and of how soon the world was mapped
(``world_error``, ``steps_to_90``, ``distance_to_90``). A column added later is ``NULL``
for the runs stored before (version 8's cannot be computed from what older versions kept:
the final belief and the truth are not stored)."""

INDEX = "CREATE INDEX runs_group ON runs (scenario, steps, objective, planner)"
"""The index of version 1 on the columns reports group by."""

DATA_STEPS: dict[int, tuple[str, ...]] = {
    7: (
        """UPDATE runs SET series = '{"mapped_per_step": ' || mapped_per_step || '}'
        WHERE mapped_per_step IS NOT NULL""",
    ),
}
"""What an upgrade to each version does with the stored rows, after adding that version's
columns and before dropping the ones it drops (text is moved as it is: a malformed cell
stays one, refused when read)."""


def table(name: str) -> Table:
    """The table of :data:`LAYOUT` called ``name``."""
    (found,) = (t for t in LAYOUT if t.name == name)
    return found


def tables_at(version: int) -> frozenset[str]:
    """The tables a store of ``version`` has."""
    return frozenset(t.name for t in LAYOUT if t.since <= version)


def columns_of(name: str, version: int = SCHEMA_VERSION) -> tuple[str, ...]:
    """The columns of table ``name`` in a store of schema ``version``, in order."""
    return tuple(c.name for c in table(name).columns_at(version))


def create_script(version: int = SCHEMA_VERSION) -> tuple[str, ...]:
    """The statements that lay out the tables of ``version`` in an empty database."""
    return (*(t.create(version) for t in LAYOUT if t.since <= version), INDEX)


def migration(version: int) -> tuple[str, ...]:
    """The statements that upgrade a store of ``version`` to ``version + 1``: the tables
    and columns that version adds, its :data:`DATA_STEPS`, then the columns it drops."""
    target = version + 1
    older = [t for t in LAYOUT if t.since < target]
    return (
        *(t.create(target) for t in LAYOUT if t.since == target),
        *(
            f"ALTER TABLE {t.name} ADD COLUMN {c.name} {c.declaration}"
            for t in older
            for c in t.columns
            if c.since == target
        ),
        *DATA_STEPS.get(target, ()),
        *(
            f"ALTER TABLE {t.name} DROP COLUMN {c.name}"
            for t in older
            for c in t.columns
            if c.until == target
        ),
    )


KNOWN_VERSIONS = range(1, SCHEMA_VERSION + 1)
"""The schema versions this activeslam reads (and upgrades to :data:`SCHEMA_VERSION`)."""


def schema_version(db: sqlite3.Connection) -> str | None:
    """``meta.schema_version`` as stored, or ``None``."""
    found = db.execute("SELECT value FROM meta WHERE name = 'schema_version'").fetchone()
    return None if found is None else str(found[0])


def validated(db: sqlite3.Connection, path: str, reads: dict[str, str]) -> tuple[int | None, frozenset[str]]:
    """The schema version of the store open (read-only) in ``db`` and its tables, or
    :class:`StoreError` saying why it is no store this activeslam can use; ``None`` for an
    empty database. ``reads`` are queries (by table) whose text must decode."""
    try:
        listed = db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")
        tables = frozenset(row[0] for row in listed)
        if not tables:
            return None, tables
        if "meta" not in tables:
            raise StoreError(f"{path}: an SQLite database but not an activeslam results store")
        text = schema_version(db)
        if text not in {str(v) for v in KNOWN_VERSIONS}:
            raise StoreError(
                f"{path}: results store schema version {text or 'missing'}; "
                f"this activeslam reads version {SCHEMA_VERSION}"
            )
        version = int(text)
        missing = sorted(tables_at(version) - tables)
        if missing:
            raise StoreError(f"{path}: a results store without its {', '.join(missing)} table(s)")
        for name in sorted(tables_at(version)):
            columns = {row[1] for row in db.execute(f"PRAGMA table_info({name})")}
            lacking = [c for c in columns_of(name, version) if c not in columns]
            if lacking:
                raise StoreError(f"{path}: a results store whose {name} table lacks {', '.join(lacking)}")
        for name, query in reads.items():
            if name in tables:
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


def check_room_to_record(db: sqlite3.Connection, path: str, tables: frozenset[str]) -> None:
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
