"""Claims: a sweep holds the keys it runs in the store, so a second sweep on the same store
runs only the keys nobody live holds (or refuses, naming the other), and the claims of a
sweep that died (killed on this host, or silent too long) are taken over."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import sqlite3
import subprocess
import sys
import time

import pytest

from activeslam.cli import main
from activeslam.errors import StoreError
from activeslam.executors import run_sweep
from activeslam.runs import RunSpec, attempt
from activeslam.store import STALE_SECONDS, ResultStore
from activeslam.sweepfile import sweep_from_tables

HOST = socket.gethostname()
KEYS = [f"k{i}" for i in range(6)]


def other_claimant(path, keys, *, host, pid, age=0.0):
    """Claims on ``keys`` held by another process, whose last heartbeat was ``age`` s ago."""
    with contextlib.closing(sqlite3.connect(path)) as db:
        db.execute(
            "INSERT INTO claimants (id, host, pid, started_at, heartbeat) VALUES ('x', ?, ?, '', ?)",
            (host, pid, time.time() - age),
        )
        db.executemany("INSERT INTO claims (key, claimant) VALUES (?, 'x')", [(k,) for k in keys])
        db.commit()


def held(path):
    with contextlib.closing(sqlite3.connect(path)) as db:
        return dict(db.execute("SELECT key, claimant FROM claims").fetchall())


def a_pid_that_is_gone():
    process = subprocess.Popen([sys.executable, "-c", "pass"])
    process.wait()
    return process.pid


def test_a_second_claimant_gets_only_the_keys_nobody_live_holds(tmp_path):
    path = tmp_path / "r.sqlite"
    with ResultStore(path) as first, ResultStore(path) as second:
        assert first.claim(KEYS[:4]).mine == tuple(KEYS[:4])
        claim = second.claim(KEYS)
        assert claim.mine == tuple(KEYS[4:])
        assert claim.others == {f"{HOST}:{os.getpid()}": 4}
        first.release()
        assert second.claim(KEYS).mine == tuple(KEYS)  # released: free again (its own kept)
        second.release()
        assert held(path) == {}


def test_storing_a_run_drops_its_claim_and_stored_keys_are_not_claimed(tmp_path):
    outcome = attempt(RunSpec("paper-3", "greedy", steps=2).resolved())
    path = tmp_path / "r.sqlite"
    with ResultStore(path) as store:
        assert store.claim([outcome.spec.key, "other"]).mine == (outcome.spec.key, "other")
        store.put(outcome)
        assert set(held(path)) == {"other"}
        store.release()
        claim = store.claim([outcome.spec.key, "other"])
        assert (claim.mine, claim.stored) == (("other",), 1)


@pytest.mark.parametrize(
    ("host", "pid", "age", "taken"),
    [
        pytest.param(HOST, "gone", 0.0, True, marks=pytest.mark.process),  # starts a process to end
        (HOST, os.getppid(), 0.0, False),
        ("elsewhere", 1, 0.0, False),
        ("elsewhere", 1, STALE_SECONDS + 60, True),
        (HOST, os.getppid(), STALE_SECONDS + 60, True),
    ],
    ids=[
        "killed on this host: its pid is gone",
        "a live process of this host",
        "another host, a fresh heartbeat",
        "another host, silent too long",
        "this host, silent too long: its pid is another process's now",
    ],
)
def test_the_claims_of_a_dead_claimant_are_taken_over(tmp_path, host, pid, age, taken):
    path = tmp_path / "r.sqlite"
    ResultStore(path).close()
    pid = a_pid_that_is_gone() if pid == "gone" else pid
    other_claimant(path, KEYS[:3], host=host, pid=pid, age=age)
    with ResultStore(path) as store:
        claim = store.claim(KEYS)
        if taken:
            assert claim.mine == tuple(KEYS)
            assert claim.taken_over == {f"{host}:{pid}": 3}
            assert set(held(path).values()) == {store._claimant.id}
        else:
            assert claim.mine == tuple(KEYS[3:])
            assert claim.others == {f"{host}:{pid}": 3}


def test_a_claimant_keeps_its_heartbeat_fresh_until_it_releases(tmp_path, monkeypatch):
    monkeypatch.setattr("activeslam.store.claims.HEARTBEAT_SECONDS", 0.05)
    path = tmp_path / "r.sqlite"

    def heartbeats():
        with contextlib.closing(sqlite3.connect(path)) as db:
            return [row[0] for row in db.execute("SELECT heartbeat FROM claimants")]

    with ResultStore(path) as store:
        store.claim(KEYS)
        (first,) = heartbeats()
        time.sleep(0.5)
        (later,) = heartbeats()
        assert later > first
    assert heartbeats() == []  # closed: released


def test_a_sweep_whose_runs_are_all_claimed_refuses_and_changes_nothing(tmp_path, capsys):
    sweep = sweep_from_tables({"scenarios": ["paper-3"], "planners": ["greedy"], "steps": 2, "seeds": 3})
    path = tmp_path / "r.sqlite"
    ResultStore(path).close()
    other_claimant(path, [s.key for s in sweep.runs], host="elsewhere", pid=42)
    with ResultStore(path) as store:
        with pytest.raises(StoreError, match="being run by another sweep on this store: elsewhere:42"):
            run_sweep(sweep, store, in_process=True)
        assert len(store) == 0
    with contextlib.closing(sqlite3.connect(path)) as db:
        assert db.execute("SELECT COUNT(*) FROM sweeps").fetchone()[0] == 0


def test_a_sweep_shares_a_store_with_a_live_one_and_says_so(tmp_path, capsys):
    sweep_file = tmp_path / "s.toml"
    sweep_file.write_text('scenarios = ["paper-3"]\nplanners = ["greedy"]\nsteps = 2\nseeds = 4\n')
    from activeslam.sweepfile import load_sweep

    path = tmp_path / "r.sqlite"
    ResultStore(path).close()
    other_claimant(path, [s.key for s in load_sweep(sweep_file).runs[:3]], host="elsewhere", pid=42)
    assert main(["sweep", str(sweep_file), "--db", str(path), "--in-process"]) == 0
    out = capsys.readouterr().out
    assert "1 of the 4 runs stored; the others are being run by another sweep" in out
    assert "3 by elsewhere:42" in out
    assert main(["sweep", str(sweep_file), "--db", str(path), "--in-process", "--json"]) == 2
    assert "elsewhere:42 (3 runs)" in capsys.readouterr().err


SHARED = """
scenarios = ["paper-7"]
planners = [{{ name = "hybrid", options = {{ horizon = 4 }} }}]
steps = 25
seeds = {seeds}
"""
"""Runs of about 0.2 s each."""


def wait_for_runs(db, count, process):
    """Until ``count`` runs are stored in ``db`` (the sweep in ``process`` is running them)."""
    deadline = time.monotonic() + 120
    while stored_runs(db) < count and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    assert process.poll() is None


def stored_runs(db):
    if not db.exists():
        return 0
    with contextlib.closing(sqlite3.connect(db)) as reader, contextlib.suppress(sqlite3.OperationalError):
        return int(reader.execute("SELECT COUNT(*) FROM runs").fetchone()[0])
    return 0  # the tables are not made yet


def sweep_command(sweep_file, db, *extra):
    return [
        sys.executable,
        "-m",
        "activeslam",
        "sweep",
        str(sweep_file),
        "--db",
        str(db),
        "--workers",
        "1",
        *extra,
    ]


@pytest.mark.process
def test_two_sweeps_at_once_on_one_store_share_the_work(tmp_path):
    """A runs 30 seeds; C, the same sweep, and B, 36 seeds, both started once A has stored a
    run: C refuses naming A, B runs only the 6 runs that A does not hold. Every run once."""
    first, same, wider = (tmp_path / f"{n}.toml" for n in ("first", "same", "wider"))
    first.write_text(SHARED.format(seeds=30))
    same.write_text(SHARED.format(seeds=30))
    wider.write_text(SHARED.format(seeds=36))
    db = tmp_path / "r.sqlite"
    pipes = {"stdout": subprocess.PIPE, "stderr": subprocess.PIPE, "text": True}
    a = subprocess.Popen(sweep_command(first, db, "--json"), **pipes)
    started = [a]
    try:
        wait_for_runs(db, 1, a)
        c = subprocess.Popen(sweep_command(same, db), **pipes)
        b = subprocess.Popen(sweep_command(wider, db, "--json"), **pipes)
        started += [c, b]
        (out, err), (_, refusal), (b_out, b_err) = (p.communicate(timeout=300) for p in (a, c, b))
    finally:
        for process in started:
            if process.poll() is None:
                process.kill()
    assert a.returncode == 0, err
    assert c.returncode == 2
    assert refusal.count("\n") == 1
    assert f"being run by another sweep on this store: {HOST}:{a.pid}" in refusal
    assert b.returncode == 0, b_err
    mine, theirs = json.loads(out), json.loads(b_out)
    assert mine["ran"] == 30
    assert theirs["ran"] == 6
    assert list(theirs["left_to_others"]) == [f"{HOST}:{a.pid}"]
    assert theirs["already_stored"] + theirs["left_to_others"][f"{HOST}:{a.pid}"] == 30
    with contextlib.closing(sqlite3.connect(db)) as reader:
        count, distinct = reader.execute("SELECT COUNT(*), COUNT(DISTINCT key) FROM runs").fetchone()
        assert reader.execute("SELECT COUNT(*) FROM claims").fetchone()[0] == 0
    assert count == distinct == 36


@pytest.mark.process
def test_a_killed_sweep_s_claims_are_taken_over_and_it_resumes_exactly(tmp_path, capsys):
    sweep_file = tmp_path / "s.toml"
    sweep_file.write_text(SHARED.format(seeds=20))
    db = tmp_path / "r.sqlite"
    process = subprocess.Popen(
        sweep_command(sweep_file, db), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )
    try:
        wait_for_runs(db, 3, process)
        os.kill(process.pid, signal.SIGKILL)
        process.wait()
    finally:
        if process.poll() is None:
            process.kill()
        process.stderr.close()
    survived = stored_runs(db)
    assert 3 <= survived < 20
    assert len(held(db)) == 20 - survived  # the killed sweep's claims are still there
    assert main(["sweep", str(sweep_file), "--db", str(db), "--workers", "1", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert (result["already_stored"], result["ran"]) == (survived, 20 - survived)
    assert result["taken_over"] == {f"{HOST}:{process.pid}": 20 - survived}
    with contextlib.closing(sqlite3.connect(db)) as reader:
        assert reader.execute("SELECT COUNT(*), COUNT(DISTINCT key) FROM runs").fetchone() == (20, 20)
    assert held(db) == {}
