"""Running a set of runs, each outcome handed on (or stored) as soon as it is there.

:func:`execute` runs specs over an executor, the local pool (:mod:`~activeslam.executors.pool`)
or this process; :func:`run_all` runs them with no store; :func:`run_sweep` runs the runs a
results store lacks, claiming them first, and stores each outcome.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import BrokenExecutor, CancelledError, Executor, Future, as_completed
from dataclasses import dataclass, field
from typing import Any

from tqdm.auto import tqdm

from ..errors import ActiveSlamError, ConfigurationError, ExecutorError, StoreError
from ..options import integer, real_number
from ..runs import (
    Outcome,
    RunFailure,
    RunSpec,
    RunSummary,
    attempt,
)
from ..store import ResultStore
from ..sweepfile import MAX_SEED, Sweep
from .pool import DEFAULT_RETRIES, _run_on_pool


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
    retries itself); a future that fails for the executor's sake, not its run's
    (:func:`_failed_by_executor`), is submitted again, up to ``retries`` times. Otherwise
    a local pool of ``workers`` processes (default: the CPU count; one is a pool too: runs
    never execute in the driver), or with ``in_process``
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
            _run_on(executor, specs, finish, retries, timeout)
        elif in_process:
            from threadpoolctl import threadpool_limits

            with threadpool_limits(limits=1):
                for spec in specs:
                    finish(attempt(spec, timeout, catching=Exception))
        else:
            _run_on_pool(workers or os.cpu_count() or 1, specs, finish, retries, timeout)
    finally:
        shown.close()


ENDS_THE_SWEEP = (CancelledError, BrokenExecutor, OSError)
"""A future's errors that end the sweep (:func:`_error`): a cancelled future, a broken executor."""


def _error(future: Future[Any], spec: RunSpec) -> str | None:
    """A finished future's error as the failure of its run(s) (``None`` when it succeeded);
    other executor errors (Dask's ``KilledWorker``, or one still there after the retries of
    :func:`_failed_by_executor`) count as the run's; :data:`ENDS_THE_SWEEP` raises."""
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


def _failed_by_executor(future: Future[Any]) -> bool:
    """Whether a finished future failed for its executor's sake, not its run's: a run's own
    errors come back as its outcome (:func:`~activeslam.runs.attempt` records them), so an
    exception is the executor's; but Dask's ``KilledWorker`` (every worker that took the run
    died) is the run's, and :data:`ENDS_THE_SWEEP` ends the sweep (:func:`_error`). Dask's
    ``concurrent.futures`` adapter fails a future with a ``TypeError`` when the worker
    holding its finished result dies as the result is fetched."""
    if future.cancelled():
        return False
    error = future.exception()
    return (
        error is not None and not isinstance(error, ENDS_THE_SWEEP) and type(error).__name__ != "KilledWorker"
    )


def _result(future: Future[Outcome], spec: RunSpec) -> Outcome:
    """The outcome of a finished future of one run."""
    error = _error(future, spec)
    return future.result() if error is None else RunFailure(spec=spec, error=error)


def _run_on(
    executor: Executor,
    specs: Sequence[RunSpec],
    finish: Callable[[Outcome], None],
    retries: int,
    timeout: float | None,
) -> None:
    """Every run submitted at once, and a run whose future failed for the executor's sake
    (:func:`_failed_by_executor`) again, up to ``retries`` times; the time limit is kept by
    each run in its worker (:func:`~activeslam.runs.time_limit`)."""
    futures = {executor.submit(attempt, spec, timeout): spec for spec in specs}
    resubmitted = dict.fromkeys((spec.key for spec in specs), 0)
    try:
        while futures:
            for future in as_completed(list(futures)):
                spec = futures.pop(future)
                if _failed_by_executor(future) and resubmitted[spec.key] < retries:
                    resubmitted[spec.key] += 1
                    futures[executor.submit(attempt, spec, timeout)] = spec
                    break  # wait on the new future too
                finish(_result(future, spec))
    finally:
        for future in futures:
            future.cancel()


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
