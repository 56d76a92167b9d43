"""Running sweeps: runs over an executor, each outcome stored as soon as it is there.

:func:`run_sweep` skips the keys already in the store and runs the rest on a local pool
of worker processes by default (short runs travel several together; a run over its time
limit is stopped, a run whose worker dies is tried again, and either way the worker is
replaced), or over any ``concurrent.futures.Executor``, such as a ``dask.distributed``
client (:func:`dask_executor`), which retries a task whose worker died on another worker.
Runs never execute in the driving process unless asked (``in_process``, for debugging).
Each finished run is stored at once, by this process only.
"""

from __future__ import annotations

import importlib.util
import multiprocessing
import multiprocessing.connection
import os
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import BrokenExecutor, CancelledError, Executor, Future, as_completed
from contextlib import ExitStack, contextmanager, suppress
from dataclasses import dataclass, field
from typing import Any

from tqdm.auto import tqdm

from .errors import ActiveSlamError, ConfigurationError, ExecutorError, StoreError
from .lookahead import compiled_kernels
from .options import integer, real_number
from .registry import default_registry
from .runs import (
    Outcome,
    RunFailure,
    RunSpec,
    RunSummary,
    attempt,
    canonical_json,
    pin_blas_threads,
    timed_out,
    worker_name,
)
from .store import ResultStore
from .sweepfile import MAX_SEED, Sweep

DEFAULT_RETRIES = 2
"""Times a run whose worker process died is submitted again before it is recorded failed."""


class _Progress:
    """A bar with runs done, failed and left, and tqdm's estimate of the time left."""

    def __init__(self, total: int, *, enabled: bool, desc: str) -> None:
        self.failed = 0
        self.left = total
        self.bar = tqdm(total=total, desc=desc, unit="run", disable=not enabled, dynamic_ncols=True)
        self.bar.set_postfix_str(self._postfix(), refresh=False)

    def _postfix(self) -> str:
        return f"failed {self.failed}, left {self.left}"

    def done(self, outcome: Outcome) -> None:
        self.failed += isinstance(outcome, RunFailure)
        self.left -= 1
        self.bar.set_postfix_str(self._postfix(), refresh=False)  # shown by the update
        self.bar.update()

    def close(self) -> None:
        self.bar.close()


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


def execute(
    specs: Sequence[RunSpec],
    record: Callable[[Outcome], None],
    *,
    executor: Executor | None = None,
    workers: int | None = None,
    progress: bool = False,
    retries: int = DEFAULT_RETRIES,
    timeout: float | None = None,
    in_process: bool = False,
    desc: str = "runs",
) -> None:
    """Run every spec once and hand each outcome to ``record`` as soon as it is there.

    ``executor`` given: everything is submitted to it at once (a Dask client schedules and
    retries itself). Otherwise a local pool of ``workers`` processes (default: the CPU
    count; one is a pool too: runs never execute in the driver), or with ``in_process``
    this process itself, for debugging (a debugger stops in the run; an exception other
    than an ``Exception``, a ``SystemExit`` say, ends the sweep). A run of the pool whose
    process dies is submitted again, and recorded as failed (``WorkerDied``) once it has
    died more than ``retries`` times. ``timeout``: seconds a run may take, from its own
    start; a run over it is recorded as failed (``RunTimeout``) and, in the pool, its
    worker is killed and replaced.
    """
    if workers is not None:
        workers = integer("workers", workers, minimum=1)
    if timeout is not None:
        timeout = real_number("timeout", timeout, strictly_positive=True)
    if in_process and executor is not None:
        raise ConfigurationError("in_process runs in this process; it takes no executor")
    shown = _Progress(len(specs), enabled=progress, desc=desc)

    def finish(outcome: Outcome) -> None:
        record(outcome)
        shown.done(outcome)

    try:
        if not specs:
            return
        if executor is not None:
            _run_on(executor, specs, finish, timeout)
        elif in_process:
            from threadpoolctl import threadpool_limits

            with threadpool_limits(limits=1):
                for spec in specs:
                    finish(attempt(spec, timeout, catching=Exception))
        else:
            _run_on_pool(workers or os.cpu_count() or 1, specs, finish, retries, timeout)
    finally:
        shown.close()


def _error(future: Future[Any], spec: RunSpec) -> str | None:
    """A finished future's error as the failure of its run(s) (``None`` when it succeeded);
    infrastructure errors other than a dead worker (Dask's ``KilledWorker``, say) count as
    the run's, a cancelled future or a broken executor raises."""
    if future.cancelled():
        raise ExecutorError(f"the executor cancelled run {spec.key[:12]} ({spec.planner} on {spec.scenario})")
    error = future.exception()
    if error is None:
        return None
    if isinstance(error, CancelledError):
        raise ExecutorError(f"the executor cancelled run {spec.key[:12]}: {error}")
    if isinstance(error, BrokenExecutor | OSError):
        raise ExecutorError(f"the executor failed: {type(error).__name__}: {error}")
    return f"{type(error).__name__}: {error}"


def _result(future: Future[Outcome], spec: RunSpec) -> Outcome:
    """The outcome of a finished future of one run."""
    error = _error(future, spec)
    return future.result() if error is None else RunFailure(spec=spec, error=error)


def _results(future: Future[list[Outcome]], chunk: Sequence[RunSpec]) -> list[Outcome]:
    """The outcomes of a finished future of a chunk: the chunk's error is each run's."""
    error = _error(future, chunk[0])
    return future.result() if error is None else [RunFailure(spec=spec, error=error) for spec in chunk]


def _run_on(
    executor: Executor, specs: Sequence[RunSpec], finish: Callable[[Outcome], None], timeout: float | None
) -> None:
    """Every run submitted at once; the time limit is kept by each run in its worker
    (:func:`~activeslam.runs.time_limit`)."""
    futures = {executor.submit(attempt, spec, timeout): spec for spec in specs}
    try:
        for future in as_completed(futures):
            finish(_result(future, futures.pop(future)))
    finally:
        for future in futures:
            future.cancel()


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


def run_all(
    specs: Sequence[RunSpec],
    *,
    executor: Executor | None = None,
    workers: int | None = None,
    progress: bool = False,
) -> list[RunSummary]:
    """Every spec run, in the order given, with no store (see :func:`execute`).

    A run that failed raises :class:`~activeslam.errors.ActiveSlamError` with its message.
    """
    scenarios: dict[str, RunSpec] = {}
    resolved = []
    for spec in specs:
        if not spec.tables:
            known = scenarios.get(spec.scenario) or spec.resolved()
            scenarios[spec.scenario] = known
            spec = RunSpec(
                known.scenario,
                spec.planner,
                spec.options,
                spec.steps,
                spec.seed,
                spec.objective,
                known.tables,
            )
        resolved.append(spec)
    outcomes: dict[str, Outcome] = {}
    unique = list({spec.key: spec for spec in resolved}.values())
    execute(
        unique,
        lambda o: outcomes.__setitem__(o.spec.key, o),
        executor=executor,
        workers=workers,
        progress=progress,
    )
    return summaries_or_error([outcomes[spec.key] for spec in resolved], "the batch")


def summaries_or_error(outcomes: Sequence[Outcome], what: str) -> list[RunSummary]:
    """The summaries of ``outcomes``; if any run failed, an error naming how many of
    ``what`` failed and the first failure."""
    failures = [o for o in outcomes if isinstance(o, RunFailure)]
    if failures:
        first = failures[0]
        raise ActiveSlamError(
            f"{len(failures)} of {len(outcomes)} runs of {what} failed; first: {first.spec.planner} on "
            f"{first.spec.scenario}, seed {first.spec.seed}: {first.error}"
        )
    return [o for o in outcomes if isinstance(o, RunSummary)]


@dataclass(frozen=True)
class SweepResult:
    """What one call of :func:`run_sweep` did."""

    name: str
    runs: int
    """Runs in the sweep."""
    already_stored: int
    ran: int
    failed: int
    """Runs of this call that were recorded as failed."""
    failed_in_store: int
    """The sweep's runs stored as failed, after this call."""
    seconds: float
    left_to_others: Mapping[str, int] = field(default_factory=dict)
    """Runs another live sweep on the store had claimed, by its ``host:pid``: it runs them."""
    taken_over: Mapping[str, int] = field(default_factory=dict)
    """Runs claimed by a sweep that had died, by its ``host:pid``: this call ran them."""

    def to_dict(self) -> dict[str, Any]:
        """The JSON object of ``activeslam sweep --json``."""
        return {
            "sweep": self.name,
            "runs": self.runs,
            "already_stored": self.already_stored,
            "ran": self.ran,
            "failed": self.failed,
            "failed_in_store": self.failed_in_store,
            "seconds": self.seconds,
            "left_to_others": dict(self.left_to_others),
            "taken_over": dict(self.taken_over),
        }


def run_sweep(
    sweep: Sweep,
    store: ResultStore,
    *,
    executor: Executor | None = None,
    workers: int | None = None,
    progress: bool = False,
    retry_failed: bool = False,
    timeout: float | None = None,
    in_process: bool = False,
) -> SweepResult:
    """Run the sweep's runs that ``store`` lacks (and its failed ones with ``retry_failed``),
    storing each outcome as it arrives; see :func:`execute` for ``executor``, ``workers``,
    ``in_process`` and ``timeout`` (default: the sweep file's).

    The runs are claimed in the store first (:meth:`~activeslam.store.ResultStore.claim`):
    a run another live sweep has claimed is left to it, and when that leaves nothing to
    run, :class:`~activeslam.errors.StoreError` names the other sweep and nothing runs.
    The claims of a sweep that died are taken over; this call's are released at its end."""
    started = time.perf_counter()
    for spec in sweep.runs:  # what the store cannot keep fails now, not once it has run
        integer(f"run {spec.key[:12]}: seed", spec.seed, minimum=0, maximum=MAX_SEED)
    claim = store.claim([spec.key for spec in sweep.runs], retry_failed=retry_failed)
    try:
        if not claim.mine and claim.others:
            owners = ", ".join(f"{owner} ({count} runs)" for owner, count in claim.others.items())
            raise StoreError(
                f"{store.path}: the {sum(claim.others.values())} runs of sweep {sweep.name} left to run "
                f"are being run by another sweep on this store: {owners}; wait for it to end"
            )
        store.record_sweep(sweep.name, sweep.source, sweep.document, len(sweep.runs))
        mine = set(claim.mine)
        todo = [spec for spec in sweep.runs if spec.key in mine]
        failed = 0

        def record(outcome: Outcome) -> None:
            nonlocal failed
            store.put(outcome, keep_paths=sweep.keep_paths)
            failed += isinstance(outcome, RunFailure)

        execute(
            todo,
            record,
            executor=executor,
            workers=workers,
            progress=progress,
            timeout=sweep.timeout if timeout is None else timeout,
            in_process=in_process,
            desc=sweep.name,
        )
    finally:
        store.release()
    now = store.stored()
    return SweepResult(
        name=sweep.name,
        runs=len(sweep.runs),
        already_stored=claim.stored,
        ran=len(todo),
        failed=failed,
        failed_in_store=sum(now.get(spec.key) == "failed" for spec in sweep.runs),
        seconds=time.perf_counter() - started,
        left_to_others=claim.others,
        taken_over=claim.taken_over,
    )


LOCAL = "local"
"""``--dask local``: a ``LocalCluster`` of worker processes on this machine (loopback)."""

LOCAL_CLUSTER_CONFIG = {
    "distributed.deploy.lost-worker-timeout": "3650d",
    "distributed.scheduler.allowed-failures": DEFAULT_RETRIES,
    "distributed.scheduler.worker-saturation": 1.0,
}
"""Dask settings while a ``--dask local`` cluster runs. ``lost-worker-timeout``: by
default a ``LocalCluster`` closes a worker's nanny for good when, 15 s after the worker
was lost, no worker of its name is back, which a run that kills each new worker on
start makes likely, and a cluster with no nanny left waits for ever; the nannies restart
their workers themselves, so never. ``allowed-failures``: a task is retried as the local
pool retries a run. ``worker-saturation`` 1.0: a worker holds only the task it runs, so
its death is charged to that task alone."""


def _local_security() -> Any:
    """TLS with a certificate and key made for one ``LocalCluster``, held by its processes only."""
    if importlib.util.find_spec("cryptography") is None:  # distributed makes the credentials with it
        raise ConfigurationError(
            "--dask local needs the 'cryptography' package for TLS: pip install 'activeslam[dask]'"
        )
    from distributed.security import Security

    return Security.temporary()


@contextmanager
def dask_executor(address: str, *, workers: int | None = None, timeout: float = 30.0) -> Iterator[Executor]:
    """A ``concurrent.futures`` executor on a Dask cluster: the scheduler at ``address``
    (``tcp://host:8786``), or for ``"local"`` a ``LocalCluster`` of ``workers``
    single-threaded processes (default: the CPU count) listening on 127.0.0.1 over TLS with
    credentials made for it (``security=True``: no other client can connect). For an
    address, ``distributed.Client`` takes its TLS settings from Dask's configuration
    (``distributed.comm.tls.*``, or ``DASK_DISTRIBUTED__COMM__TLS__…`` variables)."""
    try:
        import dask.config
        from distributed import Client, LocalCluster
    except ImportError:
        raise ConfigurationError(
            "--dask needs the 'distributed' package: pip install 'activeslam[dask]'"
        ) from None
    with ExitStack() as stack:
        if address == LOCAL:
            count = integer("workers", workers if workers is not None else (os.cpu_count() or 1), minimum=1)
            stack.enter_context(dask.config.set(LOCAL_CLUSTER_CONFIG))
            cluster = LocalCluster(
                n_workers=count,
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                dashboard_address="127.0.0.1:0",  # loopback too, on a free port (8787 may be taken)
                security=_local_security(),
            )
            stack.callback(cluster.close)
            client = Client(cluster)
        else:
            if workers is not None:
                raise ConfigurationError(
                    "--workers sizes the local pool or --dask local; "
                    "an existing Dask cluster has its own workers"
                )
            try:
                client = Client(address, timeout=timeout)
            except (OSError, TimeoutError, ValueError) as exc:
                raise ExecutorError(f"cannot reach the Dask scheduler at {address!r}: {exc}") from None
        stack.callback(client.close)
        yield client.get_executor(pure=False)
