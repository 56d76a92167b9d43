"""What a sweep guarantees whatever its runs do: a run over its time limit is stopped and
stored as failed, a run that raises any exception or kills its process is a recorded
failure, SIGINT and SIGTERM end a busy sweep at once with every finished run stored, and
a Dask ``--dask local`` cluster admits no client without its credentials."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from collections import Counter
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import Any

import pytest

from activeslam.cli import RUNS_FAILED, main
from activeslam.executors import execute, run_sweep
from activeslam.executors.pool import DEFAULT_RETRIES, _RunQueue
from activeslam.registry import default_registry
from activeslam.runs import RunFailure, RunSummary
from activeslam.scenario import load_scenario
from activeslam.simulate import initial_belief
from activeslam.store import ResultStore
from activeslam.sweepfile import sweep_from_tables
from test_studies import count_runs, dask_local, living_in_group, plugin_environment

pytestmark = pytest.mark.process  # process pools, Dask clusters and signalled subprocesses

__all__ = ["dask_local", "plugin_environment"]  # fixtures shared with test_studies

SEEDS = range(6)


def first_x(seed: int) -> float:
    return float(initial_belief(load_scenario("paper-3"), seed).landmark_means[0, 0])


def misbehaving(mode: str, **options: object) -> dict[str, object]:
    """A ``fragile`` planner that misbehaves (``mode``) on the seed of ``SEEDS`` whose
    landmark 0 is seen furthest east, and drives its circle on the others."""
    xs = sorted(first_x(s) for s in SEEDS)
    return {"name": "fragile", "options": {"threshold": (xs[-2] + xs[-1]) / 2, "mode": mode, **options}}


def the_misbehaving_seed() -> int:
    return max(SEEDS, key=first_x)


def fragile_sweep(*planners: dict[str, object], steps: int = 6, **top: object):
    return sweep_from_tables(
        {"scenarios": ["paper-3"], "planners": list(planners), "steps": steps, "seeds": len(SEEDS), **top},
        registry=default_registry(),
    )


def sweep_file_of(folder: Path, *planners: dict[str, object], top: str = "") -> Path:
    """A sweep file of ``planners`` (``fragile`` tables) on ``SEEDS`` of ``paper-3``."""
    tables = []
    for planner in planners:
        options = ", ".join(f"{key} = {json.dumps(value)}" for key, value in dict(planner["options"]).items())
        tables.append(f'{{ name = "fragile", options = {{ {options} }} }}')
    path = folder / "study.toml"
    path.write_text(
        f'scenarios = ["paper-3"]\nsteps = 6\nseeds = {len(SEEDS)}\n{top}planners = [{", ".join(tables)}]\n'
    )
    return path


def failures(store: ResultStore) -> dict[tuple[str, int], str]:
    """``(mode, seed): error`` of every failed run."""
    return {
        (dict(o.spec.options)["mode"], o.spec.seed): o.error
        for o in store.outcomes()
        if isinstance(o, RunFailure)
    }


def test_a_run_over_its_time_limit_is_stored_as_a_timeout_and_the_sweep_goes_on(plugin_environment):
    """The hanging run is stopped at the sweep file's limit, its worker replaced; the other
    runs, those in flight beside it included, complete and are charged with nothing."""
    sweep = fragile_sweep(misbehaving("hang"), misbehaving("raise", index=1), timeout=1.5)
    store = ResultStore(":memory:")
    started = time.monotonic()
    result = run_sweep(sweep, store, workers=2)
    assert time.monotonic() - started < 30
    assert (result.ran, len(store)) == (12, 12)
    seed = the_misbehaving_seed()
    found = failures(store)
    assert set(found) == {("hang", seed), ("raise", seed)}
    assert found["hang", seed].startswith("RunTimeout: the run was stopped after ")
    assert found["hang", seed].endswith("(limit 1.5 s of --run-timeout or the sweep's timeout)")
    assert found["raise", seed].startswith("RuntimeError: fragile")
    assert sum(isinstance(o, RunSummary) for o in store.outcomes()) == 10


def test_the_time_limit_counts_a_runs_own_time_not_its_wait(plugin_environment, monkeypatch):
    """One worker, runs in chunks (the queue packs a kind's runs together once it is timed):
    every run sleeps 0.4 s, under the limit of 1.5 s, while a chunk of them, and the wait
    of the runs behind it, are longer; no run is stopped."""
    run_seconds, limit = 0.4, 1.5
    monkeypatch.setattr("activeslam.executors.pool.CHUNK_SECONDS", 1e6)  # a kind's runs in one chunk
    chunks = []
    take = _RunQueue.next

    def recorded(queue):
        chunk = take(queue)
        chunks.append(len(chunk))
        return chunk

    monkeypatch.setattr(_RunQueue, "next", recorded)
    sleeper = {"name": "fragile", "options": {"threshold": -1e9, "mode": "sleep", "seconds": run_seconds}}
    store = ResultStore(":memory:")
    run_sweep(fragile_sweep(sleeper), store, workers=1, timeout=limit)
    outcomes = store.outcomes()
    assert all(isinstance(o, RunSummary) for o in outcomes), [getattr(o, "error", "") for o in outcomes]
    assert max(chunks) * run_seconds > limit  # a chunk, and the wait behind it, outlast the limit
    assert len(outcomes) * run_seconds > limit


MISBEHAVIOURS = {
    "system-exit": "SystemExit: 3",
    "keyboard-interrupt": "KeyboardInterrupt: raised by the planner",
    "generator-exit": "GeneratorExit: raised by the planner",
    "sigkill": "WorkerDied: the worker process died while running this run (3 times)",
}
"""Modes of ``fragile`` that raise a ``BaseException`` or kill the worker, and the error stored."""


def test_with_one_worker_any_exception_or_death_of_a_run_is_a_recorded_failure(
    plugin_environment, tmp_path, capsys
):
    """``--workers 1`` runs in a worker process, not in the driver: a run raising any
    ``BaseException`` or killing its process is stored as failed, and the sweep ends well
    (one sweep of every misbehaviour, so that the worker starts once, not once a mode)."""
    sweep_file = sweep_file_of(tmp_path, *(misbehaving(mode) for mode in MISBEHAVIOURS))
    db = tmp_path / "results.sqlite"
    assert main(["sweep", str(sweep_file), "--db", str(db), "--workers", "1", "--json"]) == RUNS_FAILED
    result = json.loads(capsys.readouterr().out)
    assert (result["ran"], result["failed"]) == (len(SEEDS) * len(MISBEHAVIOURS), len(MISBEHAVIOURS))
    with ResultStore(db) as store:
        assert failures(store) == {(mode, the_misbehaving_seed()): e for mode, e in MISBEHAVIOURS.items()}
        workers = {o.worker.rsplit(":", 1)[1] for o in store.outcomes() if isinstance(o, RunSummary)}
    assert str(os.getpid()) not in workers


def test_in_process_runs_in_the_driver(tmp_path, capsys):
    db = tmp_path / "results.sqlite"
    assert main(["table1", "--seeds", "2", "--steps", "3", "--in-process", "--db", str(db), "--json"]) == 0
    capsys.readouterr()
    with ResultStore(db) as store:
        assert {o.worker.rsplit(":", 1)[1] for o in store.outcomes()} == {str(os.getpid())}
    assert main(["table1", "--seeds", "2", "--steps", "3", "--in-process", "--workers", "2"]) == 2
    assert "--in-process runs in this process" in capsys.readouterr().err


def test_dask_stops_a_run_over_its_time_limit(plugin_environment, dask_local):
    sweep = fragile_sweep(misbehaving("hang"), timeout=1.5)
    store = ResultStore(":memory:")
    run_sweep(sweep, store, executor=dask_local)
    found = failures(store)
    assert list(found) == [("hang", the_misbehaving_seed())]
    stopped = found["hang", the_misbehaving_seed()]
    assert stopped.endswith("(limit 1.5 s of --run-timeout or the sweep's timeout)")
    assert len(store) == len(SEEDS)


@pytest.mark.parametrize(
    ("signum", "target"),
    [(signal.SIGINT, "driver"), (signal.SIGINT, "group"), (signal.SIGTERM, "driver")],
    ids=["SIGINT", "SIGINT-to-the-group", "SIGTERM"],
)
def test_a_signal_ends_a_busy_sweep_at_once_with_every_finished_run_stored(
    plugin_environment, tmp_path, signum, target
):
    """Both workers hang in runs that never end; the signal (to the driver, or to the whole
    process group as Ctrl-C in a terminal sends it) ends the sweep within seconds: the
    workers are gone, the finished runs are stored, the exit code is 128 + the signal."""
    marker = tmp_path / "hanging"
    marker.mkdir()
    sweep_file = tmp_path / "study.toml"
    sweep_file.write_text(
        'scenarios = ["paper-3"]\nsteps = 6\nseeds = 2\n'
        "planners = [\"circular\", { name = 'fragile', options = "
        f"{{ threshold = -1e9, mode = 'hang', marker = '{marker}' }} }}]\n"
    )
    db = tmp_path / "results.sqlite"
    command = [sys.executable, "-m", "activeslam", "sweep", str(sweep_file), "--db", str(db)]
    process = subprocess.Popen(
        [*command, "--workers", "2"], start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    try:
        deadline = time.monotonic() + 60
        while len(list(marker.iterdir())) < 2 and process.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert len(list(marker.iterdir())) == 2  # both workers are in a run that never ends
        sent = time.monotonic()
        if target == "group":
            os.killpg(process.pid, signum)
        else:
            os.kill(process.pid, signum)
        code = process.wait(timeout=10)
        took = time.monotonic() - sent
        stderr = process.stderr.read().decode() if process.stderr else ""
        deadline = time.monotonic() + 10
        while living_in_group(process.pid) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert living_in_group(process.pid) == []
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(process.pid, signal.SIGKILL)
        for stream in (process.stdout, process.stderr):
            if stream:
                stream.close()
    assert took < 5
    assert code == 128 + signum
    assert count_runs(db) == 2  # the two circles
    name = signal.Signals(signum).name
    assert stderr.strip() == (  # one line: nothing else, no warning of leaked semaphores
        f"activeslam sweep: interrupted ({name}); 2 runs are stored in {db}; "
        "run the same command again to resume"
    )
    with sqlite3.connect(db) as reader:
        assert reader.execute("PRAGMA integrity_check").fetchone() == ("ok",)


def test_the_local_dask_cluster_admits_no_client_without_its_credentials(dask_local):
    """``--dask local`` listens on TLS with credentials of its own: a client without them
    can neither connect nor run code on the scheduler."""
    from distributed import Client
    from distributed.security import Security

    address = dask_local._client.scheduler.address
    assert address.startswith("tls://127.0.0.1:")
    with pytest.raises((OSError, TimeoutError)):  # plain TCP: the scheduler speaks TLS only
        Client(address.replace("tls://", "tcp://"), timeout=3)
    with pytest.raises((OSError, TimeoutError)):  # TLS, but credentials the cluster did not make
        Client(address, security=Security.temporary(), timeout=3)
    assert dask_local.submit(os.getpid).result() != os.getpid()  # the sweep's own client works


def test_run_timeout_on_the_command_line_overrides_the_file(plugin_environment, tmp_path, capsys):
    sweep_file = sweep_file_of(tmp_path, misbehaving("hang"), top="timeout = 3600\n")
    db = tmp_path / "results.sqlite"
    assert (
        main(["sweep", str(sweep_file), "--db", str(db), "--workers", "2", "--run-timeout", "1"])
        == RUNS_FAILED
    )
    capsys.readouterr()
    with ResultStore(db) as store:
        (error,) = failures(store).values()
    assert error.startswith("RunTimeout: ")
    assert error.endswith("(limit 1 s of --run-timeout or the sweep's timeout)")
    for bad, message in [("0", "must be positive"), ("nan", "must be finite")]:
        assert main(["sweep", str(sweep_file), "--db", str(db), "--run-timeout", bad]) == 2
        expected = (
            f"activeslam sweep: error: argument --run-timeout: {message}, got {float(bad)!r} "
            "(see: activeslam sweep --help)\n"
        )
        assert capsys.readouterr().err == expected


def test_a_dask_sweep_whose_run_kills_its_workers_ends_with_that_run_stored_as_killed_worker(
    plugin_environment, tmp_path
):
    """A LocalCluster closes for good the nanny of a worker that is not back within
    ``distributed.deploy.lost-worker-timeout`` (15 s by default; 0.5 s here, so that it
    always happens): once the run has killed each worker in turn, no worker is left and the
    sweep would wait for ever. ``--dask local`` keeps its nannies: the run is stored as
    ``KilledWorker`` after the local pool's number of tries, the others complete."""
    sweep_file = sweep_file_of(tmp_path, misbehaving("exit"))
    db = tmp_path / "results.sqlite"
    command = [sys.executable, "-m", "activeslam", "sweep", str(sweep_file), "--db", str(db)]
    environment = {**os.environ, "DASK_DISTRIBUTED__DEPLOY__LOST_WORKER_TIMEOUT": "0.5s"}
    process = subprocess.Popen(
        [*command, "--dask", "local", "--workers", "2", "--json"],
        start_new_session=True,
        env=environment,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
    )
    try:
        out, _ = process.communicate(timeout=120)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(process.pid, signal.SIGKILL)
    assert process.returncode == RUNS_FAILED  # the sweep ran; one of its runs is stored as failed
    assert json.loads(out)["failed"] == 1
    with ResultStore(db) as store:
        (error,) = failures(store).values()
        assert sum(isinstance(o, RunSummary) for o in store.outcomes()) == len(SEEDS) - 1
    assert error.startswith("KilledWorker: Attempted to run task ")
    assert "on 3 different workers" in error


class KilledWorker(Exception):
    """Named as Dask's: the verdict that every worker that took a run died."""


class FailingFirstExecutor(ThreadPoolExecutor):
    """Threads whose first ``failures`` futures of each run fail with ``error`` before the
    run is made, as Dask's ``concurrent.futures`` adapter fails a future whose worker died
    as its finished result was fetched."""

    def __init__(self, error: Exception, failures: int) -> None:
        super().__init__(max_workers=2)
        self.error, self.failures = error, failures
        self.submitted: Counter[str] = Counter()

    def submit(self, fn, /, *args, **kwargs):  # type: ignore[override]
        spec = args[0]
        self.submitted[spec.key] += 1
        if self.submitted[spec.key] > self.failures:
            return super().submit(fn, *args, **kwargs)
        failed: Future[Any] = Future()
        failed.set_exception(self.error)
        return failed


@pytest.mark.parametrize(
    ("error", "failures", "tries", "failed"),
    [
        (TypeError("cannot unpack non-iterable RunSummary object"), 2, 3, False),  # retried, then run
        (TypeError("cannot unpack non-iterable RunSummary object"), 9, DEFAULT_RETRIES + 1, True),
        (KilledWorker("all those workers died while running it"), 1, 1, True),  # the run's: final
    ],
    ids=["retried", "retried-until-the-limit", "killed-worker-is-final"],
)
def test_a_future_the_executor_failed_is_submitted_again(error, failures, tries, failed):
    tables = {"scenarios": ["paper-3"], "planners": ["circular"], "steps": 3, "seeds": 2}
    sweep = sweep_from_tables(tables, registry=default_registry())
    outcomes: list[object] = []
    with FailingFirstExecutor(error, failures) as executor:
        execute(sweep.runs, outcomes.append, executor=executor)
    assert set(executor.submitted.values()) == {tries}
    assert len(outcomes) == 2
    for outcome in outcomes:
        assert isinstance(outcome, RunFailure) is failed
        if failed:
            assert outcome.error == f"{type(error).__name__}: {error}"
