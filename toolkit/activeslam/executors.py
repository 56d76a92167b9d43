"""Running sweeps: runs over an executor, each outcome stored as soon as it is there.

:func:`run_sweep` skips the keys already in the store and runs the rest over any
``concurrent.futures.Executor``: a local process pool by default (short runs travel
several to a task; the runs of a worker that dies are resubmitted), or a
``dask.distributed`` client (:func:`dask_executor`), which retries a task whose worker
died on another worker. Each finished run is stored at once, by this process only.
"""

from __future__ import annotations

import atexit
import multiprocessing
import multiprocessing.connection
import os
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import (
    FIRST_COMPLETED,
    BrokenExecutor,
    CancelledError,
    Executor,
    Future,
    as_completed,
    wait,
)
from concurrent.futures.process import ProcessPoolExecutor
from contextlib import contextmanager, suppress
from dataclasses import dataclass, field
from typing import Any

from tqdm.auto import tqdm

from .errors import ActiveSlamError, ConfigurationError, ExecutorError, StoreError
from .lookahead import compiled_kernels
from .options import integer
from .registry import default_registry
from .runs import (
    Outcome,
    RunFailure,
    RunSpec,
    RunSummary,
    attempt,
    canonical_json,
    outcome_of,
    pin_blas_threads,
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


def local_pool(workers: int) -> ProcessPoolExecutor:
    """A pool of ``workers`` fresh processes (spawned: no state inherited from this one)
    that end with the process that made them, even when it is killed, and start warm."""
    return ProcessPoolExecutor(
        max_workers=workers, mp_context=multiprocessing.get_context("spawn"), initializer=_start_worker
    )


def _start_worker() -> None:
    """In a new pool worker: watch the parent, leave quickly at the end, pin BLAS to one
    thread, and load the plugins and the engine's compiled backend so that the first run
    does not pay for them (an error there is left to the runs, which record it as theirs)."""
    _exit_with_parent()
    atexit.register(_leave)
    pin_blas_threads()
    with suppress(Exception):
        default_registry()
        compiled_kernels()


def _leave() -> None:
    """A pool worker's exit, once the pool has shut it down: flush and go, without tearing
    numpy, scipy and numba down first (a fifth of a second a worker, which the sweep waits)."""
    for stream in (sys.stdout, sys.stderr):
        with suppress(Exception):
            stream.flush()
    os._exit(0)


def _exit_with_parent() -> None:
    """In a pool worker: exit as soon as the parent is gone (a killed sweep leaves no worker
    behind; its queues' pipes would keep an orphan waiting for ever)."""
    parent = multiprocessing.parent_process()
    if parent is None:
        return
    sentinel = parent.sentinel

    def watch() -> None:
        multiprocessing.connection.wait([sentinel])
        os._exit(1)

    threading.Thread(target=watch, name="activeslam-parent-watch", daemon=True).start()


def _died(spec: RunSpec, times: int) -> RunFailure:
    return RunFailure(
        spec=spec,
        error=f"WorkerDied: the worker process died while running this run ({times} times, "
        f"the last ones with no other run beside it)",
    )


def execute(
    specs: Sequence[RunSpec],
    record: Callable[[Outcome], None],
    *,
    executor: Executor | None = None,
    workers: int | None = None,
    progress: bool = False,
    retries: int = DEFAULT_RETRIES,
    desc: str = "runs",
) -> None:
    """Run every spec once and hand each outcome to ``record`` as soon as it is there.

    ``executor`` given: everything is submitted to it at once (a Dask client schedules and
    retries itself). Otherwise a local process pool of ``workers`` (default: the CPU
    count), or this process for ``workers=1``. When a pool process dies, the runs it may
    have held are submitted again, one at a time, to a new pool; a run whose process
    dies more than ``retries`` times is recorded as failed.
    """
    if workers is not None:
        workers = integer("workers", workers, minimum=1)
    shown = _Progress(len(specs), enabled=progress, desc=desc)

    def finish(outcome: Outcome) -> None:
        record(outcome)
        shown.done(outcome)

    try:
        if not specs:
            return
        if executor is not None:
            _run_on(executor, specs, finish)
        elif (workers or os.cpu_count() or 1) <= 1:
            from threadpoolctl import threadpool_limits

            with threadpool_limits(limits=1):
                for spec in specs:
                    finish(outcome_of(spec))
        else:
            _run_on_pool(workers or os.cpu_count() or 1, specs, finish, retries)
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


def _run_on(executor: Executor, specs: Sequence[RunSpec], finish: Callable[[Outcome], None]) -> None:
    futures = {executor.submit(attempt, spec): spec for spec in specs}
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


def _attempt_chunk(chunk: Sequence[RunSpec]) -> list[Outcome]:
    """In a pool worker: :func:`~activeslam.runs.attempt` on each run of a chunk."""
    return [attempt(spec) for spec in chunk]


def _run_on_pool(
    workers: int, specs: Sequence[RunSpec], finish: Callable[[Outcome], None], retries: int
) -> None:
    """Up to ``2 × workers`` chunks of runs (see :class:`_RunQueue`) in flight, each outcome
    handed on as its chunk returns. When a process dies the pool breaks and every run of every chunk
    in flight is a suspect, charged with the death on its own: suspects then run alone in a
    new pool, so a run that kills its worker is charged with it and the others complete."""
    pending = _RunQueue(specs)
    suspects = _RunQueue(chunked=False)
    deaths: dict[str, int] = {}
    in_flight: dict[Future[list[Outcome]], list[RunSpec]] = {}
    fruitless = 0

    def hand_on(outcomes: Sequence[Outcome]) -> None:
        for outcome in outcomes:
            pending.timed(outcome)
            finish(outcome)

    pool = local_pool(workers)
    try:
        while pending or suspects or in_flight:
            isolating = bool(suspects) or any(
                spec.key in deaths for chunk in in_flight.values() for spec in chunk
            )
            queue, limit = (suspects, 1) if isolating else (pending, 2 * workers)
            broken = False
            while queue and len(in_flight) < limit:
                chunk = queue.next()
                try:
                    in_flight[pool.submit(_attempt_chunk, chunk)] = chunk
                except BrokenExecutor:
                    queue.put_back(chunk)
                    broken = True
                    break
            if not broken:
                done, _ = wait(in_flight, return_when=FIRST_COMPLETED)
                for future in done:
                    if isinstance(future.exception(), BrokenExecutor):
                        broken = True
                    else:
                        hand_on(_results(future, in_flight.pop(future)))
                        fruitless = 0
            if not broken:
                continue
            lost = []
            for future, chunk in in_flight.items():
                if _succeeded(future):
                    hand_on(future.result())
                else:
                    lost.extend(chunk)
            in_flight.clear()
            for spec in lost:
                deaths[spec.key] = deaths.get(spec.key, 0) + 1
                if deaths[spec.key] > retries:
                    finish(_died(spec, deaths[spec.key]))
                else:
                    suspects.append(spec)
            fruitless = 0 if lost else fruitless + 1
            if fruitless > retries:
                raise ExecutorError("the local process pool keeps breaking before it runs anything")
            pool.shutdown(wait=True, cancel_futures=True)
            pool = local_pool(workers)
    except BaseException:  # an interrupt, or the store failing: do not wait for the runs in flight
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


def _succeeded(future: Future[Any]) -> bool:
    return future.done() and not future.cancelled() and future.exception() is None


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
) -> SweepResult:
    """Run the sweep's runs that ``store`` lacks (and its failed ones with ``retry_failed``),
    storing each outcome as it arrives; see :func:`execute` for ``executor`` and ``workers``.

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

        execute(todo, record, executor=executor, workers=workers, progress=progress, desc=sweep.name)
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


@contextmanager
def dask_executor(address: str, *, workers: int | None = None, timeout: float = 30.0) -> Iterator[Executor]:
    """A ``concurrent.futures`` executor on a Dask cluster: the scheduler at ``address``
    (``tcp://host:8786``), or for ``"local"`` a ``LocalCluster`` of ``workers``
    single-threaded processes (default: the CPU count) listening on 127.0.0.1."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise ConfigurationError(
            "--dask needs the 'distributed' package: pip install 'activeslam[dask]'"
        ) from None
    cluster = None
    try:
        if address == LOCAL:
            count = integer("workers", workers if workers is not None else (os.cpu_count() or 1), minimum=1)
            cluster = LocalCluster(
                n_workers=count,
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                dashboard_address="127.0.0.1:0",  # loopback too, on a free port (8787 may be taken)
            )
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
        try:
            yield client.get_executor(pure=False)
        finally:
            client.close()
    finally:
        if cluster is not None:
            cluster.close()
