"""Running on Dask: :func:`~activeslam.executors.dask_executor`, a ``concurrent.futures``
executor on an existing Dask cluster or on a ``LocalCluster`` started for the sweep.

Its errors name its own parameters (``address``, ``workers``); the command line, which
fills them from its flags, names those.
"""

from __future__ import annotations

import importlib.util
import os
from collections.abc import Iterator
from concurrent.futures import Executor
from contextlib import ExitStack, contextmanager
from typing import Any

from ..errors import ConfigurationError, ExecutorError
from ..options import integer
from .pool import DEFAULT_RETRIES

LOCAL = "local"
"""The address that makes :func:`~activeslam.executors.dask_executor` start a ``LocalCluster``
of worker processes on this machine (loopback)."""

LOCAL_CLUSTER_CONFIG = {
    "distributed.deploy.lost-worker-timeout": "3650d",
    "distributed.scheduler.allowed-failures": DEFAULT_RETRIES,
    "distributed.scheduler.worker-saturation": 1.0,
}
"""Dask settings while a local cluster (address :data:`LOCAL`) runs. ``lost-worker-timeout``: by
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
            "a local Dask cluster needs the 'cryptography' package for TLS: pip install 'activeslam[dask]'"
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
            "running on Dask needs the 'distributed' package: pip install 'activeslam[dask]'"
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
                    f"workers sizes a local cluster (address {LOCAL!r}) only; "
                    "an existing Dask cluster has its own workers"
                )
            try:
                client = Client(address, timeout=timeout)
            except (OSError, TimeoutError, ValueError) as exc:
                raise ExecutorError(f"cannot reach the Dask scheduler at {address!r}: {exc}") from None
        stack.callback(client.close)
        yield client.get_executor(pure=False)
