"""The Dask cluster of the study commands, set up in one place.

``sweep``, ``calibrate`` and ``reproduce`` run their cases either on a local cluster of
single-thread worker processes (:func:`local_cluster`) or on the workers of an existing
scheduler (``--scheduler ADDRESS``, checked first by :func:`check_scheduler`).
:func:`scheduler_address` gives the address the cases' sweeps connect to: the one given,
or that of one local cluster kept for the whole command (not one per sweep);
:func:`client` connects one sweep to it.
"""

from __future__ import annotations

import logging
import os
import signal
import socket
import threading
from contextlib import contextmanager
from typing import Iterator

from ..scenario.settings import SolverSettings

__all__ = ["ClusterError", "NEEDS_DISTRIBUTED", "CONNECT_TIMEOUT_S", "default_workers", "check_scheduler",
           "local_cluster", "scheduler_address", "client"]

NEEDS_DISTRIBUTED = "percussion sweep needs dask.distributed: pip install 'percussion[sweep]'"
CONNECT_TIMEOUT_S = 15  # for a scheduler that answers the TCP connection but not yet Dask


class ClusterError(ValueError):
    """No scheduler at the address given (the message names it and what went wrong)."""


def default_workers() -> int:
    """One Dask worker per as many cores as a case runs starts in parallel (the default
    starts of :class:`~percussion.scenario.settings.SolverSettings`: two), at least one."""
    return max(1, (os.cpu_count() or 1) // len(SolverSettings().starts))


def check_scheduler(address: str, timeout: float = 5.0) -> None:
    """Refuse, at once, an address with no scheduler behind it: one Dask cannot parse, or
    (``tcp://``) a host and port where nothing accepts a connection. Raises
    :class:`ClusterError`; nothing else is tried (the Dask handshake is :func:`client`'s)."""
    from distributed.comm import parse_address
    from distributed.comm.addressing import parse_host_port
    from distributed.comm.registry import get_backend

    hint = "is `dask scheduler` running there?"
    try:
        protocol, location = parse_address(address)
        get_backend(protocol)
        host, port = parse_host_port(location) if protocol == "tcp" else (None, None)
    except ValueError as exc:
        raise ClusterError(f"--scheduler {address}: not a scheduler address ({exc}); give e.g. "
                           "tcp://host:8786") from None
    if protocol != "tcp":
        return
    if port is None:
        raise ClusterError(f"--scheduler {address}: no port; give e.g. tcp://{host}:8786")
    try:
        with socket.create_connection((host, int(port)), timeout=timeout):
            pass
    except OSError as exc:
        raise ClusterError(f"--scheduler {address}: cannot connect ({exc.strerror or exc}); {hint}") from None


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


@contextmanager
def local_cluster(workers: int):
    """A ``LocalCluster`` of ``workers`` single-thread worker processes (no dashboard, no
    memory limit: a case's memory is its own process's). The worker processes (and the
    cases' processes they start) inherit an ignored SIGINT: Ctrl-C at a terminal reaches
    the whole process group, and only this process is to handle it (closing the cluster
    ends the cases; their checkpoints stay)."""
    from distributed import LocalCluster

    previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if _main_thread() else None
    try:
        # no dashboard; the scheduler's own HTTP routes on a free port (not 8787, which may be taken)
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                               scheduler_kwargs={"dashboard_address": ":0"}, silence_logs=logging.ERROR,
                               memory_limit=0)
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)
    with cluster:
        yield cluster


@contextmanager
def scheduler_address(workers: int, scheduler: str | None) -> Iterator[str]:
    """The address the command's sweeps use: ``scheduler`` (checked), or that of one
    :func:`local_cluster` of ``workers`` processes kept while the block runs."""
    if scheduler:
        check_scheduler(scheduler)
        yield scheduler
        return
    with local_cluster(workers) as cluster:
        yield cluster.scheduler_address


@contextmanager
def client(workers: int, scheduler: str | None) -> Iterator:
    """A Dask ``Client`` of ``scheduler`` (checked, then connected within
    :data:`CONNECT_TIMEOUT_S`), or of a :func:`local_cluster` of ``workers`` processes
    closed with it."""
    from distributed import Client

    if scheduler:
        check_scheduler(scheduler)
        try:
            c = Client(scheduler, timeout=f"{CONNECT_TIMEOUT_S}s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise ClusterError(f"--scheduler {scheduler}: cannot connect ({exc}); is `dask scheduler` running "
                               "there?") from None
        with c:
            yield c
        return
    with local_cluster(workers) as cluster, Client(cluster) as c:
        yield c
