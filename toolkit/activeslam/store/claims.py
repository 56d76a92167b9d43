"""The claims protocol of the results store: which live sweep runs which key.

A sweep claims the keys it is about to run (:func:`take`, in one write transaction of the
store); while it holds claims, a :class:`Heartbeat` thread tells the store it is alive.
A claimant whose heartbeat went stale, or whose process on this host is gone, is dead:
the next sweep to claim takes its keys over. So two sweeps on one store never run a key
twice, and the claims of a process that died are not lost.
"""

from __future__ import annotations

import os
import socket
import sqlite3
import threading
import time
from collections import Counter
from collections.abc import Mapping, Sequence
from contextlib import closing, suppress
from dataclasses import dataclass, field
from pathlib import Path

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
    """What :meth:`ResultStore.claim <activeslam.store.ResultStore.claim>` found and took
    among the keys asked for."""

    mine: tuple[str, ...]
    """The keys this store object now holds, in the order asked: to run."""
    stored: int
    """Keys asked for that are stored already (and not retried)."""
    others: Mapping[str, int] = field(default_factory=dict)
    """Keys held by other live sweeps, by ``host:pid``: they are running them."""
    taken_over: Mapping[str, int] = field(default_factory=dict)
    """Keys whose claimant was dead (killed, or silent too long), by ``host:pid``."""


CLAIM_READS = {
    "runs": "SELECT key, status FROM runs",
    "claimants": "SELECT id, host, pid, heartbeat FROM claimants",
    "claims": "SELECT key, claimant FROM claims",
}
"""What :func:`take` reads of each table before a sweep's first write: the check on
open reads it too, so text there that is no UTF-8 refuses the store unchanged."""


def take(
    db: sqlite3.Connection, me: Claimant, keys: Sequence[str], *, retry_failed: bool, now: float, started: str
) -> Claim:
    """Claim for ``me`` the ``keys`` that are not stored (and the failed ones with
    ``retry_failed``) and that no live claimant holds; drop the claims of dead claimants.
    Runs inside the caller's write transaction on ``db``; ``started`` is when ``me`` is
    recorded to have started."""
    stored = dict(db.execute(CLAIM_READS["runs"]).fetchall())
    todo = [k for k in keys if k not in stored or (retry_failed and stored[k] == "failed")]
    claimants = {row[0]: Claimant(*row) for row in db.execute(CLAIM_READS["claimants"])}
    dead = [(i,) for i, c in claimants.items() if i != me.id and not c.alive(now)]
    busy = {i for i in claimants if i != me.id} - {i for (i,) in dead}
    held = dict(db.execute(CLAIM_READS["claims"]).fetchall())
    db.executemany("DELETE FROM claims WHERE claimant = ?", dead)
    db.executemany("DELETE FROM claimants WHERE id = ?", dead)
    mine = tuple(k for k in todo if held.get(k) not in busy)
    if mine:
        db.execute(
            "INSERT OR REPLACE INTO claimants (id, host, pid, started_at, heartbeat) VALUES (?, ?, ?, ?, ?)",
            (me.id, me.host, me.pid, started, now),
        )
        db.executemany(
            "INSERT OR REPLACE INTO claims (key, claimant) VALUES (?, ?)", [(k, me.id) for k in mine]
        )

    def owner(key: str) -> str:
        known = claimants.get(held[key])
        return str(known) if known is not None else "unknown"

    others = Counter(owner(k) for k in todo if held.get(k) in busy)
    taken = Counter(owner(k) for k in mine if held.get(k) not in {None, me.id})
    return Claim(mine, len(keys) - len(todo), dict(others), dict(taken))


def give_up(db: sqlite3.Connection, me: Claimant) -> None:
    """Drop every claim of ``me`` and ``me`` itself (inside the caller's transaction)."""
    db.execute("DELETE FROM claims WHERE claimant = ?", (me.id,))
    db.execute("DELETE FROM claimants WHERE id = ?", (me.id,))


class Heartbeat:
    """A daemon thread, on its own connection to the store at ``path``, that refreshes the
    claimant's heartbeat every :data:`HEARTBEAT_SECONDS` until :meth:`stop`."""

    def __init__(self, path: str, claimant: str) -> None:
        self.path, self.claimant = path, claimant
        self._running: tuple[threading.Event, threading.Thread] | None = None

    def start(self) -> None:
        """Start beating (once: a second call does nothing)."""
        if self._running is not None:
            return
        stop = threading.Event()

        def beat() -> None:
            with closing(sqlite3.connect(self.path, isolation_level=None, timeout=1.0)) as db:
                while not stop.wait(HEARTBEAT_SECONDS):
                    with suppress(sqlite3.Error):  # a full disk, a busy store: the next beat
                        db.execute(
                            "UPDATE claimants SET heartbeat = ? WHERE id = ?", (time.time(), self.claimant)
                        )

        thread = threading.Thread(target=beat, name="activeslam-store-heartbeat", daemon=True)
        thread.start()
        self._running = (stop, thread)

    def stop(self) -> None:
        """Stop beating and wait for the thread (at most one beat's busy wait)."""
        if self._running is None:
            return
        stop, thread = self._running
        stop.set()
        thread.join(timeout=2.0)  # at most one beat's busy wait: an interrupt ends soon
        self._running = None
