"""Dask clusters for sweeps: a local one for a notebook, or an address for many machines.

:func:`cluster` starts a :class:`distributed.LocalCluster` on this machine (worker
*processes*, one thread each: a flexible-joint run is one sequential loop, and the
compiled kernels and Pinocchio are not shared across threads) and makes it the cluster
that :func:`fjr_pin.studies.sweep` uses inside the ``with`` block::

    with fp.cluster(workers=2):
        a = fp.sweep(run, fp.grid(kp=[100.0, 200.0]))
        b = fp.sweep(run, fp.grid(kd=[10.0, 20.0]))   # the same workers, already warm

``fp.cluster(scheduler="tcp://host:8786")`` connects to a cluster started elsewhere
(``dask scheduler`` and ``dask worker`` processes, see the README) instead.

Everything binds 127.0.0.1 with ports chosen by the system (scheduler, and the
dashboard, which is on but never on a fixed port), so several users of one machine
never collide. The worker processes are children of this process: they exit when it
exits, even when it is killed (distributed's nanny keeps a pipe to each worker
process, and a worker exits as soon as that pipe closes).
"""

from __future__ import annotations

import logging
import os
from collections.abc import Iterator
from contextlib import contextmanager

from fjr_pin.errors import ParameterError

__all__ = ["active_client", "cluster", "connect"]

#: The clients of the ``with fp.cluster(...)`` blocks that are open (innermost last).
_ACTIVE: list = []


def active_client():
    """The client of the innermost open :func:`cluster` block, or None."""
    return _ACTIVE[-1] if _ACTIVE else None


def _check_workers(workers) -> int:
    if workers is None:
        return max(1, os.cpu_count() or 1)
    if not isinstance(workers, int) or isinstance(workers, bool) or workers < 1:
        raise ParameterError(
            f"workers: expected an integer >= 1 (worker processes), got {workers!r}. "
            "Fix: e.g. workers=2."
        )
    return workers


def connect(workers: int | None = None, scheduler: str | None = None):
    """A ``distributed.Client``: to ``scheduler`` if given, else to a new LocalCluster.

    The caller closes it with :func:`close`. A LocalCluster has ``workers`` processes
    (default: one per CPU) with one thread each, on 127.0.0.1, random ports.
    """
    from distributed import Client, LocalCluster

    if scheduler is not None:
        if not isinstance(scheduler, str) or "://" not in scheduler:
            raise ParameterError(
                f"scheduler: expected a Dask scheduler address such as 'tcp://10.0.0.5:8786', "
                f"got {scheduler!r}. Fix: start one with `dask scheduler` (it prints its "
                "address) and pass that."
            )
        try:
            return Client(scheduler, timeout="10s", set_as_default=False)
        except OSError as exc:
            raise ParameterError(
                f"scheduler: no Dask scheduler answers at {scheduler} ({exc}). Fix: start "
                "`dask scheduler` there and `dask worker ADDRESS` processes, or leave "
                "scheduler out to run on this machine."
            ) from None
    import dask

    n = _check_workers(workers)
    with dask.config.set({"distributed.nanny.pre-spawn-environ": worker_environ()}):
        local = LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            scheduler_port=0,
            dashboard_address="127.0.0.1:0",
            worker_dashboard_address=None,
            silence_logs=logging.ERROR,
        )
    return Client(local, set_as_default=False)


#: distributed's default ``MALLOC_TRIM_THRESHOLD_`` for the worker processes it spawns.
DISTRIBUTED_TRIM_DEFAULT = 65536


def worker_environ() -> dict:
    """The environment a LocalCluster of :func:`cluster` sets in its worker processes:
    distributed's ``distributed.nanny.pre-spawn-environ`` (one BLAS/OpenMP thread each)
    without its default ``MALLOC_TRIM_THRESHOLD_=65536``. Setting that variable at all
    turns off glibc's adaptive mmap threshold, so every array over 64 KiB is mapped and
    zero-filled afresh: a collision campaign's run took 37 instead of 27 ms of CPU in a
    worker (and in a plain process with the variable set). A value other than
    distributed's default — your own configuration — is kept."""
    import dask

    env = dict(dask.config.get("distributed.nanny.pre-spawn-environ", {}) or {})
    if str(env.get("MALLOC_TRIM_THRESHOLD_")) == str(DISTRIBUTED_TRIM_DEFAULT):
        del env["MALLOC_TRIM_THRESHOLD_"]
    return env


def _worker_pids(local) -> list[int]:
    pids = []
    for nanny in getattr(local, "workers", {}).values():
        proc = getattr(getattr(nanny, "process", None), "process", None)
        pid = getattr(proc, "pid", None)
        if pid:
            pids.append(pid)
    return pids


def close(client, *, now: bool = False) -> None:
    """Close ``client``, and its LocalCluster when it started one (its workers stop).

    ``now=True`` (after Ctrl-C): the worker processes of that LocalCluster are killed
    first (a worker inside a run would otherwise finish it), so the call returns in a
    second or two. A shutdown that does not finish in time (a loaded machine) kills
    the workers too; closing never raises: the results are already in.
    """
    import signal
    from contextlib import suppress

    local = client.cluster

    def kill():
        for pid in _worker_pids(local) if local is not None else ():
            with suppress(OSError):
                os.kill(pid, signal.SIGKILL)

    if now:
        kill()
    try:
        client.close(timeout=10)
        if local is not None:
            local.close(timeout=2 if now else 20)
    except Exception:  # e.g. a TimeoutError of the graceful shutdown
        kill()
        if local is not None:
            with suppress(Exception):
                local.close(timeout=2)


@contextmanager
def cluster(workers: int | None = None, *, scheduler: str | None = None) -> Iterator:
    """A Dask cluster that :func:`fjr_pin.studies.sweep` uses inside the ``with`` block.

    Parameters
    ----------
    workers : int, optional
        Worker processes of a new LocalCluster (default: one per CPU), one thread each.
    scheduler : str, optional
        Address of a running Dask scheduler (``"tcp://host:port"``) to use instead of
        starting a LocalCluster.

    Yields
    ------
    distributed.Client
        Its ``dashboard_link`` shows the cluster's dashboard.
    """
    client = connect(workers, scheduler)
    _ACTIVE.append(client)
    try:
        yield client
    except BaseException:
        _ACTIVE.remove(client)
        close(client, now=True)
        raise
    _ACTIVE.remove(client)
    close(client)
