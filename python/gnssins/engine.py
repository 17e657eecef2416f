"""The distributed engine: Dask distributed, on a local cluster of processes or on the
cluster at a scheduler's address, the same code path either way. Used by ``batch``,
``montecarlo`` and ``tune``'s parallel evaluations. Nothing is shared between tasks but
their arguments and files; the local cluster listens on 127.0.0.1 only."""

from __future__ import annotations

import contextlib
import logging
import os
from collections.abc import Iterator
from typing import Any

from gnssins.errors import InputError

#: Dask settings of the local cluster's workers: no statistical profiler (it samples
#: every thread's stack each 10 ms, which took a fifth of a flight's time) and no GIL
#: monitor.
WORKER_CONFIG = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.system-monitor.gil.enabled": False,
}


def default_workers() -> int:
    """One worker process per CPU."""
    return max(1, os.cpu_count() or 1)


@contextlib.contextmanager
def client(workers: int | None = None, scheduler: str | None = None) -> Iterator[Any]:
    """A ``distributed.Client``: connected to ``scheduler`` (an address such as
    ``tcp://10.0.0.5:8786``) when given, else to a new ``LocalCluster`` of ``workers``
    single-threaded worker processes on 127.0.0.1 (closed on exit)."""
    import dask
    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            c = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as e:
            raise InputError(f"--scheduler {scheduler}: cannot connect ({e})") from None
        try:
            yield c
        finally:
            c.close()
        return
    with dask.config.set(WORKER_CONFIG):
        cluster = LocalCluster(
            n_workers=workers or default_workers(),
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            # The scheduler's HTTP routes (health, metrics) on a free local port.
            dashboard_address="127.0.0.1:0",
            silence_logs=logging.CRITICAL,
        )
    c = Client(cluster)
    try:
        yield c
    finally:
        c.close()
        cluster.close()
