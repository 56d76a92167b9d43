"""Studies at scale: the same results in this process, a local pool and a Dask cluster;
failed runs recorded, dead workers resubmitted or retried, kill-and-resume without loss."""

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
from pathlib import Path

import numpy as np
import pytest

from activeslam.cli import main
from activeslam.executors import CHUNK_SECONDS, dask_executor, run_sweep
from activeslam.executors.pool import _RunQueue
from activeslam.registry import DISABLE_AUTOLOAD_ENV, default_registry
from activeslam.runs import RunFailure, RunSummary
from activeslam.scenario import load_scenario
from activeslam.simulate import initial_belief
from activeslam.store import ResultStore
from activeslam.sweepfile import sweep_from_tables

pytestmark = pytest.mark.process  # process pools, Dask clusters and killed subprocesses

TESTS = Path(__file__).resolve().parent

SMALL = {
    "name": "small",
    "scenarios": ["paper-3", "paper-7"],
    "planners": [
        {"name": "circular", "options": {"index": 1}},
        "greedy",
        {"name": "hybrid", "options": {"horizon": 2}},
    ],
    "steps": [10],
    "seeds": 6,
}
"""36 short runs."""


def stored(sweep, **how):
    store = ResultStore(":memory:")
    result = run_sweep(sweep, store, **how)
    assert result.ran == len(sweep.runs) == len(store)
    return store


@pytest.fixture(scope="module")
def plugin_environment(tmp_path_factory):
    """The ``studies_plugin`` module installed as distribution ``activeslam-study-plugin
    1.0``, autoload on: this process and every worker it starts see planner ``fragile``."""
    folder = tmp_path_factory.mktemp("plugin")
    info = folder / "activeslam_study_plugin-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: activeslam-study-plugin\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text("[activeslam]\nstudies = studies_plugin\n")
    with pytest.MonkeyPatch.context() as patch:
        patch.syspath_prepend(str(folder))
        patch.setenv("PYTHONPATH", os.pathsep.join([str(folder), str(TESTS)]))
        patch.delenv(DISABLE_AUTOLOAD_ENV)
        default_registry.cache_clear()
        yield folder
    default_registry.cache_clear()


@pytest.fixture(scope="module")
def dask_local(plugin_environment):
    """A real ``LocalCluster`` of two single-threaded worker processes on 127.0.0.1, started
    while Dask's default dashboard port 8787 is taken (as by another cluster)."""
    with socket.socket() as blocker:
        with contextlib.suppress(OSError):  # if it is taken already, so much the better
            blocker.bind(("127.0.0.1", 8787))
            blocker.listen()
        context = dask_executor("local", workers=2)
        executor = context.__enter__()
    try:
        yield executor
    finally:
        context.__exit__(None, None, None)


def fragile_threshold(scenario: str, seeds: range) -> float:
    """A threshold between the first estimates of landmark 0 over ``seeds``: some runs fail."""
    xs = sorted(float(initial_belief(load_scenario(scenario), s).landmark_means[0, 0]) for s in seeds)
    return (xs[len(xs) // 2 - 1] + xs[len(xs) // 2]) / 2


def failing_seeds(scenario: str, seeds: range, threshold: float) -> set[int]:
    return {s for s in seeds if initial_belief(load_scenario(scenario), s).landmark_means[0, 0] > threshold}


def test_a_local_pool_and_a_dask_cluster_store_what_this_process_stores(dask_local):
    sweep = sweep_from_tables(SMALL)
    here = stored(sweep, in_process=True).results()
    pool = stored(sweep, workers=2)
    cluster = stored(sweep, executor=dask_local)
    assert pool.results() == here
    assert cluster.results() == here
    assert {o.spec.key for o in cluster.outcomes()} == {s.key for s in sweep.runs}
    for store in (pool, cluster):
        workers = {o.worker.rsplit(":", 1)[1] for o in store.outcomes()}
        assert str(os.getpid()) not in workers  # the runs ran in worker processes


def test_a_planner_that_raises_fails_those_runs_only(plugin_environment):
    seeds = range(10)
    threshold = fragile_threshold("paper-3", seeds)
    sweep = sweep_from_tables(
        {
            "scenarios": ["paper-3"],
            "planners": [{"name": "fragile", "options": {"threshold": threshold}}, "circular"],
            "steps": 8,
            "seeds": len(seeds),
        },
        registry=default_registry(),
    )
    store = ResultStore(":memory:")
    result = run_sweep(sweep, store, workers=2)
    expected = failing_seeds("paper-3", seeds, threshold)
    assert 0 < len(expected) < len(seeds)
    failures = [o for o in store.outcomes() if isinstance(o, RunFailure)]
    assert {f.spec.seed for f in failures} == expected
    assert all(f.spec.planner == "fragile" for f in failures)
    assert all(f.error.startswith("RuntimeError: fragile: landmark 0 first seen at x = ") for f in failures)
    assert all("Traceback" in f.traceback for f in failures)
    assert result.failed == result.failed_in_store == len(expected)
    assert len(store) == len(sweep.runs) == 20
    # the failed ones stay failed on a restart, and run again only when asked
    assert run_sweep(sweep, store, workers=1).ran == 0
    again = run_sweep(sweep, store, workers=1, retry_failed=True)
    assert (again.ran, again.failed, len(store)) == (len(expected), len(expected), 20)


def test_the_local_pool_resubmits_the_runs_of_a_dead_worker(plugin_environment, tmp_path):
    """One run kills its worker once (then succeeds), one kills it every time (then is
    recorded as failed); every other run completes."""
    seeds = range(8)
    xs = {s: float(initial_belief(load_scenario("paper-3"), s).landmark_means[0, 0]) for s in seeds}
    ranked = sorted(seeds, key=xs.get)
    seed = ranked[-1]
    threshold = (xs[ranked[-2]] + xs[seed]) / 2
    planners = [
        {
            "name": "fragile",
            "options": {"threshold": threshold, "mode": "exit-once", "marker": str(tmp_path)},
        },
        {"name": "fragile", "options": {"index": 1, "threshold": threshold, "mode": "exit"}},
    ]
    sweep = sweep_from_tables(
        {"scenarios": ["paper-3"], "planners": planners, "steps": 6, "seeds": len(seeds)},
        registry=default_registry(),
    )
    store = ResultStore(":memory:")
    run_sweep(sweep, store, workers=2)
    assert len(store) == 16
    failures = {
        (dict(o.spec.options)["mode"], o.spec.seed): o.error
        for o in store.outcomes()
        if isinstance(o, RunFailure)
    }
    assert set(failures) == {("exit", seed)}
    assert all(
        e.startswith("WorkerDied: the worker process died while running this run (3 times")
        for e in failures.values()
    )
    assert len(list(tmp_path.iterdir())) == 1  # the exit-once run died once, then completed


def test_the_pool_queue_chunks_runs_of_a_timed_kind_only():
    sweep = sweep_from_tables({**SMALL, "planners": ["greedy", "circular"], "seeds": 10})
    greedy = [s for s in sweep.runs if s.planner == "greedy" and s.scenario == "paper-3"]
    queue = _RunQueue(sweep.runs)
    assert queue.next() == greedy[:1]  # a kind with no finished run goes alone
    queue.timed(taking(greedy[0], CHUNK_SECONDS / 4.5))
    assert queue.next() == greedy[1:5]  # four runs of it fill a chunk
    assert queue.next() == greedy[5:9]
    assert queue.next() == greedy[9:]  # a chunk ends where the kind does
    assert queue.next()[0].planner == "circular"
    unchunked = _RunQueue(greedy, chunked=False)
    unchunked.timed(taking(greedy[0], CHUNK_SECONDS / 10))
    assert unchunked.next() == greedy[:1]


def taking(spec, seconds):
    """An outcome of ``spec`` that took ``seconds``."""
    return RunFailure(spec=spec, error="timed only", seconds=seconds)


def test_a_death_in_a_chunk_is_charged_to_the_run_that_caused_it(plugin_environment, monkeypatch):
    """The run that kills its worker rides in a chunk with others: the killer is charged
    (the worker said it had started it) and fails after three deaths, the others complete."""
    xs = {s: float(initial_belief(load_scenario("paper-3"), s).landmark_means[0, 0]) for s in range(12)}
    killer = max(xs, key=xs.get)
    threshold = (xs[killer] + max(x for s, x in xs.items() if s != killer)) / 2
    sweep = sweep_from_tables(
        {
            "scenarios": ["paper-3"],
            "planners": [{"name": "fragile", "options": {"threshold": threshold, "mode": "exit"}}],
            "steps": 6,
            "seeds": [s for s in xs if s != killer] + [killer],  # the killer last: in a chunk
        },
        registry=default_registry(),
    )
    chunks = []
    take = _RunQueue.next

    def recorded(queue):
        chunk = take(queue)
        chunks.append([spec.seed for spec in chunk])
        return chunk

    monkeypatch.setattr(_RunQueue, "next", recorded)
    monkeypatch.setattr("activeslam.executors.pool.CHUNK_SECONDS", 1e6)  # once timed, the rest in one chunk
    store = ResultStore(":memory:")
    run_sweep(sweep, store, workers=2)
    assert any(killer in chunk and len(chunk) > 1 for chunk in chunks)
    failures = [o for o in store.outcomes() if isinstance(o, RunFailure)]
    assert [f.spec.seed for f in failures] == [killer]
    assert failures[0].error.startswith("WorkerDied: the worker process died while running this run (3 times")
    assert len(store) == 12


def test_dask_retries_a_run_whose_worker_died(plugin_environment, dask_local, tmp_path):
    seeds = range(6)
    xs = sorted(float(initial_belief(load_scenario("paper-3"), s).landmark_means[0, 0]) for s in seeds)
    options = {"threshold": xs[-1] - 1e-9, "mode": "exit-once", "marker": str(tmp_path)}
    sweep = sweep_from_tables(
        {
            "scenarios": ["paper-3"],
            "planners": [{"name": "fragile", "options": options}],
            "steps": 6,
            "seeds": 6,
        },
        registry=default_registry(),
    )
    store = stored(sweep, executor=dask_local)
    assert all(isinstance(o, RunSummary) for o in store.outcomes())
    assert len(list(tmp_path.iterdir())) == 1  # one worker died, and Dask ran its task elsewhere


KILLED_SWEEP = """
name = "killed"
scenarios = ["paper-7"]
planners = [{ name = "hybrid", options = { horizon = 4 } }, "greedy"]
steps = 25
seeds = 10
"""
"""20 runs, the first 10 of about 0.2 s each."""


@pytest.fixture(scope="module")
def killed_sweep(tmp_path_factory):
    """The sweep file to kill, and the results of the same sweep never interrupted (run in
    this process: a pool stores the same, as the first test here holds)."""
    from activeslam.sweepfile import load_sweep

    path = tmp_path_factory.mktemp("killed") / "killed.toml"
    path.write_text(KILLED_SWEEP)
    return path, stored(load_sweep(path), in_process=True).results()


def count_runs(db: Path) -> int:
    if not db.exists():
        return 0
    with sqlite3.connect(db) as reader:
        try:
            return int(reader.execute("SELECT COUNT(*) FROM runs").fetchone()[0])
        except sqlite3.OperationalError:  # the tables are not made yet
            return 0


def living_in_group(group: int) -> list[int]:
    """Processes of process group ``group`` that are still running (not zombies)."""
    import psutil

    found = []
    for p in psutil.process_iter(["status"]):
        with contextlib.suppress(psutil.Error, ProcessLookupError):
            if os.getpgid(p.pid) == group and p.info["status"] != psutil.STATUS_ZOMBIE:
                found.append(p.pid)
    return found


@pytest.mark.parametrize(
    "executor", [["--workers", "2"], ["--dask", "local", "--workers", "2"]], ids=["pool", "dask"]
)
def test_a_killed_sweep_resumes_without_loss_or_duplicates(tmp_path, capsys, killed_sweep, executor):
    sweep_file, uninterrupted = killed_sweep
    db = tmp_path / "killed.sqlite"
    command = [sys.executable, "-m", "activeslam", "sweep", str(sweep_file), "--db", str(db), *executor]
    process = subprocess.Popen(
        command, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )
    try:
        deadline = time.monotonic() + 60
        while count_runs(db) < 3 and process.poll() is None and time.monotonic() < deadline:
            time.sleep(0.02)
        assert process.poll() is None, process.stderr.read().decode() if process.stderr else ""
        os.kill(process.pid, signal.SIGKILL)
        process.wait()
        deadline = time.monotonic() + 20
        while living_in_group(process.pid) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert living_in_group(process.pid) == []  # its workers ended with it
    finally:
        with contextlib.suppress(ProcessLookupError):  # its worker processes, orphaned by the kill
            os.killpg(process.pid, signal.SIGKILL)
        if process.stderr:
            process.stderr.close()
    survived = count_runs(db)
    assert 3 <= survived < 20
    assert main(["sweep", str(sweep_file), "--db", str(db), "--workers", "1", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert (result["already_stored"], result["ran"], result["runs"]) == (survived, 20 - survived, 20)
    with sqlite3.connect(db) as reader:
        count, distinct = reader.execute("SELECT COUNT(*), COUNT(DISTINCT key) FROM runs").fetchone()
    assert count == distinct == 20
    with ResultStore(db) as store:
        assert store.results() == uninterrupted


def test_the_sweep_and_report_commands(tmp_path, capsys):
    sweep_file = tmp_path / "study.toml"
    sweep_file.write_text(
        'scenarios = ["paper-3"]\nplanners = [{ name = "circular", options = { index = 2 } }, "greedy"]\n'
        'steps = [5, 8]\nseeds = { start = 3, count = 4 }\nobjectives = ["trace", "logdet"]\n'
        '[report]\nbaseline = "circular"\n'
    )
    db = tmp_path / "study.sqlite"
    assert main(["sweep", str(sweep_file), "--db", str(db), "--in-process"]) == 0  # pools: above
    captured = capsys.readouterr()
    assert "0 already stored, 32 ran (0 failed)" in captured.out
    assert captured.err == ""  # no progress bar when stderr is not a terminal
    assert main(["sweep", str(sweep_file), "--db", str(db), "--workers", "1"]) == 0
    assert "32 already stored, 0 ran" in capsys.readouterr().out

    out_dir = tmp_path / "report"
    assert main(["report", str(db), "--json", "--out", str(out_dir)]) == 0
    report = json.loads(capsys.readouterr().out)
    assert (report["runs"], report["failed"], report["baseline"], report["metric"]) == (
        32,
        0,
        "circular",
        "objective",
    )
    assert len(report["rows"]) == 8  # 2 planners × 2 run lengths × 2 objectives
    assert {r["runs"] for r in report["rows"]} == {4}
    assert len(report["paired"]) == 4
    assert all(p["planner"] == "greedy" and p["baseline"] == "circular(index=2)" for p in report["paired"])
    for name in ("distribution.png", "trace.png"):
        assert (out_dir / name).read_bytes()[:4] == b"\x89PNG"
    assert json.loads((out_dir / "report.json").read_text())["rows"] == report["rows"]

    with ResultStore(db) as store:
        summaries = [o for o in store.outcomes() if isinstance(o, RunSummary)]
    row = next(
        r for r in report["rows"] if (r["planner"], r["steps"], r["objective"]) == ("greedy", 8, "trace")
    )
    values = [
        s.final_trace
        for s in summaries
        if (s.spec.planner, s.spec.steps, s.spec.objective) == ("greedy", 8, "trace")
    ]
    assert row["mean"] == pytest.approx(np.mean(values))

    assert main(["report", str(db), "--metric", "trace_per_state", "--baseline", "greedy"]) == 0
    text = capsys.readouterr().out
    assert "metric: trace_per_state" in text
    assert "Paired against greedy" in text
    assert "circular(index=2)" in text
