"""Where a sweep's cases run: an embedded Dask cluster, or an existing one by address.

:func:`start_local`: a ``distributed.LocalCluster`` of single-threaded worker processes
(one per core by default) on 127.0.0.1, without dashboard, its logs silent (a worker's
death is in the rows; the logs would repeat it),
the workers immune to the terminal's Ctrl-C (the sweep process stops them itself, with
bounded waits). :func:`connect`: a client of a running scheduler (``dask scheduler`` and
``dask worker`` processes, dask-jobqueue, Kubernetes), given up after
:data:`CONNECT_TIMEOUT_S`. Either way every worker imports the case function's module
once before the first case (:func:`prepare_worker`): a worker without the project
installed is an error before any flight, not a failed row per case.
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

__all__ = ["CLOSE_TIMEOUT_S", "CONNECT_TIMEOUT_S", "Cluster", "ClusterError", "connect",
           "default_workers", "prepare_worker", "start_local"]

CONNECT_TIMEOUT_S = 5.0
"""How long a scheduler may take to answer [s]."""
CLOSE_TIMEOUT_S = 10.0
"""Bound of each wait when the client and the embedded cluster close [s]."""


LOCAL_CONFIG = {"distributed.scheduler.worker-saturation": 1.0,
                "distributed.worker.profile.enabled": False,
                "distributed.admin.system-monitor.gil.enabled": False}
"""Dask settings of the embedded cluster. A worker holds only the case it flies (Dask's
default, 1.1, gives a single-threaded worker a second one in waiting): when a case kills
its worker, only that case counts the death (Dask's ``allowed-failures``), not the case
that waited behind it; the cost is one scheduler round trip (about a millisecond)
between two cases of a second or more. The worker's statistical profiler is off: it
takes the interpreter lock every 10 ms to walk the stack of the case being flown (a
deep pure-Python stack), which made each case slower on the cluster than in one
process; so is the monitor of the interpreter lock (sampled every millisecond where
its package is installed)."""


class ClusterError(RuntimeError):
    """The cluster cannot run the sweep (no answer, workers without the project); one
    line."""


def default_workers() -> int:
    """The cores this process may run on (the embedded cluster's worker count)."""
    with contextlib.suppress(AttributeError):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


@dataclass
class Cluster:
    """A Dask client and, for the embedded cluster, the cluster it owns.

    Attributes
    ----------
    client : distributed.Client
    local : distributed.LocalCluster or None
        The embedded cluster (closed with the client), None for an existing scheduler.
    address : str
        The scheduler's address.
    """

    client: Any
    local: Any
    address: str

    def threads(self) -> int:
        """The worker threads the scheduler knows now (each runs one case at a time)."""
        return sum(self.client.nthreads().values())

    def close(self) -> None:
        """Close the client, and the embedded cluster with its worker processes; each
        wait bounded by :data:`CLOSE_TIMEOUT_S`. Errors of a scheduler already gone
        are ignored."""
        with contextlib.suppress(Exception):
            self.client.close(timeout=CLOSE_TIMEOUT_S)
        if self.local is not None:
            with contextlib.suppress(Exception):
                self.local.close(timeout=CLOSE_TIMEOUT_S)


def start_local(workers: int, fly: Callable[..., Any]) -> Cluster:
    """An embedded cluster of ``workers`` single-threaded worker processes, each having
    imported ``fly``'s module."""
    import dask
    from distributed import Client, LocalCluster

    local = None
    try:
        with dask.config.set(LOCAL_CONFIG):
            local = LocalCluster(
                n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                dashboard_address=None, silence_logs=logging.CRITICAL,
                # no dashboard, and the scheduler's HTTP routes on a free port, not 8787
                scheduler_kwargs={"dashboard": False, "dashboard_address": "127.0.0.1:0"})
        client = Client(local, set_as_default=False)
        cluster = Cluster(client, local, local.scheduler_address)
        client.run(prepare_worker, fly, True)
    except BaseException:
        if local is not None:
            with contextlib.suppress(Exception):
                local.close(timeout=CLOSE_TIMEOUT_S)
        raise
    return cluster


def connect(address: str, fly: Callable[..., Any],
            timeout_s: float = CONNECT_TIMEOUT_S) -> Cluster:
    """A client of the scheduler at ``address`` (e.g. ``tcp://10.0.0.5:8786``), its
    workers having imported ``fly``'s module.

    Raises
    ------
    ClusterError
        Nothing answers at ``address`` within ``timeout_s``, the address is not one, or
        a worker cannot import the case function (the project is not installed there).
    """
    from distributed import Client

    _check_address(address)
    logging.getLogger("distributed").setLevel(logging.CRITICAL)
    try:
        client = Client(address, timeout=timeout_s, set_as_default=False)
    except (OSError, TimeoutError) as exc:
        why = "" if "timed out" in str(exc).lower() else f" ({_first_line(exc)})"
        raise ClusterError(f"the Dask scheduler at {address} does not answer within "
                           f"{timeout_s:g} s{why}: start one with `dask scheduler` and "
                           "workers with `dask worker ADDRESS`") from None
    cluster = Cluster(client, None, address)
    try:
        client.run(prepare_worker, fly, False)
    except Exception as exc:
        cluster.close()
        raise ClusterError(f"a worker of {address} cannot run the cases "
                           f"({_first_line(exc)}): install the project on every worker "
                           "(pip install quadsitl)") from None
    return cluster


def _check_address(address: str) -> None:
    """Refuse what is not a scheduler address before a client is made of it (a client
    that failed on a bad address would hold the process at its exit)."""
    from distributed.comm import get_address_host_port, parse_address
    from distributed.comm.registry import get_backend

    try:
        get_backend(parse_address(address)[0])
        get_address_host_port(address)
    except (ValueError, TypeError) as exc:
        raise ClusterError(f"--scheduler {address!r} is not a scheduler address "
                           f"({_first_line(exc)}); e.g. tcp://HOST:8786") from None


def prepare_worker(fly: Callable[..., Any], ignore_sigint: bool) -> None:
    """Run on each worker before the first case: ``fly`` arrives (so its module is
    imported); with ``ignore_sigint`` the worker process ignores SIGINT (the embedded
    cluster's workers share the terminal of the sweep, which stops them itself)."""
    if ignore_sigint:
        with contextlib.suppress(ValueError):  # not the main thread: leave it
            signal.signal(signal.SIGINT, signal.SIG_IGN)
    del fly


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__
