"""The results store: one SQLite file, one row per run, keyed by the run's hash.

Only the process driving a study writes, one transaction per finished run, in WAL mode
with full synchronisation: a study killed at any moment leaves every run it finished
stored and none half-written, and starting it again runs only the missing keys. A sweep
claims the keys it runs (:meth:`ResultStore.claim`), so two sweeps on one store never run
a key twice, and the claims of a process that died are taken over. The schema is
versioned (``meta.schema_version``) and documented in ``docs/studies.md``.

The store's jobs are modules of their own: :mod:`~activeslam.store.schema` (the tables,
from one versioned list of columns, and the upgrades of older versions),
:mod:`~activeslam.store.claims` (the claims protocol) and :mod:`~activeslam.store.rows`
(a run as a row and back, cell by cell checked); :class:`ResultStore` holds the
connection and the transactions.
"""

from __future__ import annotations

import datetime as dt
import json
import os
import socket
import sqlite3
import time
import uuid
from collections.abc import Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import Any

from .. import __version__
from ..errors import StoreError
from ..runs import Outcome, RunSummary, canonical_json
from .claims import CLAIM_READS, Claim, Claimant, Heartbeat, give_up, take
from .claims import HEARTBEAT_SECONDS as HEARTBEAT_SECONDS  # the names of before the split
from .claims import STALE_SECONDS as STALE_SECONDS
from .rows import MalformedCell as MalformedCell
from .rows import outcome_of, row_of
from .schema import (
    SCHEMA_VERSION,
    check_room_to_record,
    columns_of,
    create_script,
    migration,
    schema_version,
    tables_at,
    validated,
)

COLUMNS = columns_of("runs")
"""The ``runs`` columns of the current schema, in order."""

_INSERT = (
    f"INSERT INTO runs ({', '.join(COLUMNS)}) VALUES ({', '.join('?' for _ in COLUMNS)}) "
    "ON CONFLICT (key) DO UPDATE SET "
    + ", ".join(f"{c} = excluded.{c}" for c in COLUMNS if c != "key")
    + " WHERE runs.status = 'failed'"
)
"""A key is stored once; only a failed row may be replaced (``--retry-failed``)."""


def _now() -> str:
    return dt.datetime.now(dt.UTC).isoformat(timespec="milliseconds")


def _read_only_uri(file: Path) -> str:
    """The URI of a read-only connection to ``file`` that writes nothing beside it either:
    ``immutable`` when no ``-wal`` or ``-journal`` file is there (everything committed is in
    the file itself, and SQLite then needs no ``-shm`` file, so read-only media work), else
    ``mode=ro``, which reads what the journal holds through the files already there."""
    settled = not any(Path(f"{file}{suffix}").exists() for suffix in ("-wal", "-journal"))
    return file.resolve().as_uri() + "?mode=ro" + ("&immutable=1" if settled else "")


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
        self._heartbeat = Heartbeat(self.path, self._claimant.id)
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
                version, self._tables = validated(reader, self.path, CLAIM_READS)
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
                check_room_to_record(reader, self.path, self._tables)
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
            self._execute(create_script())
            self._db.executemany(
                "INSERT INTO meta (name, value) VALUES (?, ?)",
                [
                    ("schema_version", str(SCHEMA_VERSION)),
                    ("created_by", f"activeslam {__version__}"),
                    ("created_at", _now()),
                ],
            )
        return tables_at(SCHEMA_VERSION)

    def _execute(self, statements: Iterable[str]) -> None:
        """Each of ``statements``, inside the open transaction."""
        for statement in statements:
            self._db.execute(statement)

    def _upgrade(self) -> frozenset[str]:
        """Apply the :func:`~activeslam.store.schema.migration` of each version up to
        :data:`SCHEMA_VERSION`, one transaction a version
        (the version is read again in each, in case another process upgraded it meanwhile)."""
        while True:
            with self._transaction():
                version = int(schema_version(self._db) or SCHEMA_VERSION)  # validated: known
                if version >= SCHEMA_VERSION:
                    return tables_at(SCHEMA_VERSION)
                self._execute(migration(version))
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
        spec, row = outcome.spec, row_of(outcome, _now())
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
            return outcome_of(row)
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
        with self._transaction("no key was claimed"):
            claim = take(
                self._db, self._claimant, keys, retry_failed=retry_failed, now=time.time(), started=_now()
            )
        if claim.mine and self.path != ":memory:":
            self._heartbeat.start()
        return claim

    def release(self) -> None:
        """Give up every claim of this object (what it did not store is free to run again).
        Best effort: claims left by a failure here are a dead claimant's once this process
        ends or its heartbeat goes stale."""
        self._heartbeat.stop()
        if self.read_only or "claims" not in self._tables:
            return
        with suppress(StoreError), self._transaction("the claims were not released"):
            give_up(self._db, self._claimant)

    def sweep_documents(self) -> list[Any]:
        """The documents of the sweeps started on this store, oldest first, as recorded."""
        with self._reading():
            rows = self._db.execute("SELECT document FROM sweeps ORDER BY id").fetchall()
        try:
            return [json.loads(row[0]) for row in rows]
        except (TypeError, ValueError) as exc:
            raise StoreError(f"{self.path}: a sweep's document is malformed ({exc})") from None

    def report_defaults(self) -> dict[str, Any]:
        """The ``[report]`` table of the latest sweep started on this store (may be empty)."""
        documents = self.sweep_documents()
        document = documents[-1] if documents else {}
        report = document.get("report", {}) if isinstance(document, dict) else {}
        return dict(report) if isinstance(report, dict) else {}
