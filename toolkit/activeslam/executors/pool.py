"""The local pool: worker processes spawned for a sweep, each given a chunk of runs at a time.

A worker says when each run starts and sends its outcome; a run over its time limit is
stopped, a run whose worker dies is tried again, and either way the worker is replaced.
:func:`~activeslam.executors.execute` runs on it unless given an executor.
"""

from __future__ import annotations

import multiprocessing
import multiprocessing.connection
import os
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from contextlib import suppress

from tqdm.auto import tqdm

from ..errors import ExecutorError
from ..lookahead import compiled_kernels
from ..registry import default_registry
from ..runs import (
    Outcome,
    RunFailure,
    RunSpec,
    attempt,
    canonical_json,
    pin_blas_threads,
    timed_out,
    worker_name,
)

DEFAULT_RETRIES = 2
"""Times a run whose worker process died is submitted again before it is recorded failed."""


def _start_worker() -> None:
    """In a new pool worker: ignore SIGINT (Ctrl-C in a terminal reaches the whole process
    group; the driver ends the workers), watch the parent, leave quickly at the end, pin
    BLAS to one thread, and load the plugins and the engine's compiled backend so that the
    first run does not pay for them (an error there is left to the runs, which record it)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    tqdm.set_lock(threading.RLock())  # not tqdm's default, a semaphore that a killed worker would leak
    _exit_with_parent()
    pin_blas_threads()
    with suppress(Exception):
        default_registry()
        compiled_kernels()


def _leave() -> None:
    """A pool worker's exit once the driver closed its pipe: flush and go, without tearing
    numpy, scipy and numba down first (a fifth of a second a worker, which the sweep waits)."""
    for stream in (sys.stdout, sys.stderr):
        with suppress(Exception):
            stream.flush()
    os._exit(0)


def _exit_with_parent() -> None:
    """In a pool worker: exit as soon as the parent is gone (a killed sweep leaves no worker
    behind, even one busy in a run that never ends)."""
    parent = multiprocessing.parent_process()
    if parent is None:
        return
    sentinel = parent.sentinel

    def watch() -> None:
        multiprocessing.connection.wait([sentinel])
        os._exit(1)

    threading.Thread(target=watch, name="activeslam-parent-watch", daemon=True).start()


def _serve(connection: multiprocessing.connection.Connection) -> None:
    """A pool worker's loop: take a chunk of runs, and for each run send its start time
    (``time.monotonic()``, one clock for every process of the machine), then its outcome;
    leave when the driver closes the pipe."""
    _start_worker()
    while True:
        try:
            chunk: list[RunSpec] = connection.recv()
        except EOFError:
            _leave()
        for spec in chunk:
            connection.send(time.monotonic())
            connection.send(attempt(spec))


class _Worker:
    """One spawned worker process of the local pool, the pipe to it, and the runs it holds:
    ``runs[0]`` is running since ``started`` (``None`` until the worker says it started)."""

    def __init__(self) -> None:
        context = multiprocessing.get_context("spawn")  # fresh: no state inherited from the driver
        self.connection, theirs = context.Pipe()
        self.process = context.Process(target=_serve, args=(theirs,), name="activeslam-worker", daemon=True)
        self.process.start()
        theirs.close()
        self.runs: deque[RunSpec] = deque()
        self.started: float | None = None

    @property
    def name(self) -> str:
        return worker_name(self.process.pid)

    def give(self, chunk: Sequence[RunSpec]) -> None:
        """Hand the worker a chunk (if it died meanwhile, its death is found next round)."""
        self.runs.extend(chunk)
        with suppress(OSError):
            self.connection.send(list(chunk))

    def receive(self) -> list[Outcome]:
        """The outcomes the worker has sent (noting the start of the next run); at its
        death, the last ones it sent are read too."""
        outcomes = []
        with suppress(EOFError, OSError):
            while self.connection.poll():
                message = self.connection.recv()
                if isinstance(message, float):
                    self.started = message
                else:
                    self.runs.popleft()
                    self.started = None
                    outcomes.append(message)
        return outcomes

    def dead(self) -> bool:
        return self.process.exitcode is not None

    def stop(self) -> None:
        """End the worker now, whatever it is doing (SIGKILL), and reap it."""
        self.process.kill()
        self.process.join(timeout=5)
        self.connection.close()

    def close(self) -> None:
        """Let an idle worker leave by itself (it sees the pipe close)."""
        self.connection.close()


def _died(spec: RunSpec, times: int) -> RunFailure:
    return RunFailure(
        spec=spec, error=f"WorkerDied: the worker process died while running this run ({times} times)"
    )


CHUNK_SECONDS = 0.25
"""Work one task of the local pool carries, at most: short runs go several to a task, so
that each pays a share of one round trip (a kill loses the chunks in flight)."""


def _kind(spec: RunSpec) -> str:
    """What runs alike in all but the seed share (their times are alike too)."""
    alike = [spec.scenario, spec.tables, spec.planner, spec.options, spec.objective, spec.steps]
    return canonical_json(alike)


class _RunQueue:
    """Runs waiting for the pool, taken a chunk at a time: a run and the runs of its kind
    right after it, as many as fit :data:`CHUNK_SECONDS` by the mean time of the kind's
    finished runs; alone while its kind has none, or when the queue is not ``chunked``."""

    def __init__(self, specs: Sequence[RunSpec] = (), *, chunked: bool = True) -> None:
        self.waiting = deque(specs)
        self.chunked = chunked
        self.timings: dict[str, tuple[float, int]] = {}
        """Per kind: the summed seconds and the number of its finished runs."""

    def __bool__(self) -> bool:
        return bool(self.waiting)

    def append(self, spec: RunSpec) -> None:
        self.waiting.append(spec)

    def timed(self, outcome: Outcome) -> None:
        """Count a finished run's time towards its kind's mean."""
        kind = _kind(outcome.spec)
        total, count = self.timings.get(kind, (0.0, 0))
        self.timings[kind] = (total + outcome.seconds, count + 1)

    def size(self, spec: RunSpec) -> int:
        """How many runs of ``spec``'s kind go in one chunk."""
        total, count = self.timings.get(_kind(spec), (0.0, 0))
        if not self.chunked or total <= 0:
            return 1
        return max(1, int(CHUNK_SECONDS * count / total))

    def next(self) -> list[RunSpec]:
        """The next chunk (the queue must not be empty)."""
        chunk = [self.waiting.popleft()]
        kind, size = _kind(chunk[0]), self.size(chunk[0])
        while self.waiting and len(chunk) < size and _kind(self.waiting[0]) == kind:
            chunk.append(self.waiting.popleft())
        return chunk

    def put_back(self, chunk: Sequence[RunSpec]) -> None:
        """Return a chunk that could not be submitted to the front of the queue."""
        self.waiting.extendleft(reversed(chunk))


def _run_on_pool(
    workers: int,
    specs: Sequence[RunSpec],
    finish: Callable[[Outcome], None],
    retries: int,
    timeout: float | None,
) -> None:
    """``workers`` processes, each given a chunk of runs (see :class:`_RunQueue`) at a time,
    the next as soon as it has sent the last outcome. A worker says when each run starts,
    so the driver knows which run it is in: a run over ``timeout`` seconds from its own
    start is recorded as ``RunTimeout``; a worker that dies charges the run it was in, which
    is queued again until it has died more than ``retries`` times (then ``WorkerDied``).
    Either way the worker is killed and replaced, and the rest of its chunk queued again,
    uncharged; the other workers go on. On any exception (an interrupt, the store failing)
    every worker is killed at once."""
    pending = _RunQueue(specs)
    deaths: dict[str, int] = {}
    fruitless = 0
    pool = [_Worker() for _ in range(min(workers, len(specs)))]
    try:
        while True:
            for worker in pool:
                if not worker.runs and pending:
                    worker.give(pending.next())
            busy = [worker for worker in pool if worker.runs]
            if not busy:
                break
            starts = [worker.started for worker in busy if worker.started is not None]
            left = None
            if timeout is not None and starts:
                left = max(0.0, min(starts) + timeout - time.monotonic())
            multiprocessing.connection.wait(
                [w.connection for w in busy] + [w.process.sentinel for w in busy], timeout=left
            )
            for worker in list(pool):
                dead = worker.dead()  # before reading: a dead worker's last messages are all in the pipe
                outcomes = worker.receive()
                started = worker.started
                over = timeout is not None and started is not None and time.monotonic() - started > timeout
                if dead or over:
                    worker.stop()
                    lost = list(worker.runs)
                    if started is None:  # between runs: nobody to charge
                        fruitless += 1
                        if fruitless > retries:
                            raise ExecutorError("the local pool's workers die before they run anything")
                    else:
                        fruitless = 0
                        spec = lost.pop(0)
                        if over:
                            assert timeout is not None
                            outcomes.append(timed_out(spec, timeout, time.monotonic() - started, worker.name))
                        else:
                            deaths[spec.key] = deaths.get(spec.key, 0) + 1
                            if deaths[spec.key] > retries:
                                outcomes.append(_died(spec, deaths[spec.key]))
                            else:
                                lost.insert(0, spec)
                    pending.put_back(lost)
                    pool.remove(worker)
                    if pending:
                        pool.append(_Worker())
                elif not worker.runs and pending:
                    worker.give(pending.next())  # before storing: the worker does not wait for the store
                for outcome in outcomes:
                    pending.timed(outcome)
                    finish(outcome)
    except BaseException:  # an interrupt, or the store failing: the runs in flight are abandoned
        for worker in pool:
            worker.stop()
        raise
    for worker in pool:
        worker.close()
