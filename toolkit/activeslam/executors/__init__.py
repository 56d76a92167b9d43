"""Running sweeps: runs over an executor, each outcome stored as soon as it is there.

:func:`run_sweep` skips the keys already in the store and runs the rest on a local pool
of worker processes by default (short runs travel several together; a run over its time
limit is stopped, a run whose worker dies is tried again, and either way the worker is
replaced), or over any ``concurrent.futures.Executor``, such as a ``dask.distributed``
client (:func:`dask_executor`), which retries a task whose worker died on another worker.
Runs never execute in the driving process unless asked (``in_process``, for debugging).
Each finished run is stored at once, by this process only.

One module per job, every name importable from here as before:

- :mod:`~activeslam.executors.sweep`: :func:`execute`, :func:`run_all`, :func:`run_sweep`
  and what they return;
- :mod:`~activeslam.executors.pool`: the local pool of worker processes;
- :mod:`~activeslam.executors.dask_cluster`: :func:`dask_executor`.

Errors name this library's parameters (``workers``, ``timeout``, ``address``), not the
command line's flags; the command line adds those where it catches them.
"""

from __future__ import annotations

from .dask_cluster import LOCAL as LOCAL
from .dask_cluster import LOCAL_CLUSTER_CONFIG as LOCAL_CLUSTER_CONFIG
from .dask_cluster import dask_executor
from .pool import CHUNK_SECONDS as CHUNK_SECONDS
from .pool import DEFAULT_RETRIES as DEFAULT_RETRIES
from .sweep import SweepResult, execute, run_all, run_sweep, summaries_or_error

__all__ = ["SweepResult", "dask_executor", "execute", "run_all", "run_sweep", "summaries_or_error"]
