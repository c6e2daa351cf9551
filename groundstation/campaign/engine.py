"""The engine of a campaign: Dask distributed. A local cluster of worker processes by default
(one thread each, ``--workers`` of them), or an existing cluster (``--scheduler
tcp://HOST:PORT``, workers started with ``dask worker``; every worker must be able to import
this project).

A job is a list of runs, flown by one call of ``fn`` on a worker, which returns their rows. A
worker that dies mid-job costs only that job: the scheduler gives it to another worker. A job
that kills its worker ``distributed.scheduler.allowed-failures`` + 1 times (default 4) comes
back as crash rows. Rows reach the caller (``on_rows``) job by job as they finish.
"""

from __future__ import annotations

import logging
import os
import secrets
from collections.abc import Callable, Sequence
from typing import Any

from groundstation.analysis import failures as F


def default_workers() -> int:
    """The CPUs this process may run on."""
    return len(os.sched_getaffinity(0))


def connect(workers: int, scheduler: str | None) -> tuple[Any, Any]:
    """A dask Client on the cluster at ``scheduler``, or on a new local cluster of ``workers``
    processes; returns (client, the local cluster or None). Raises OSError when the scheduler
    cannot be reached."""
    from distributed import Client, LocalCluster

    logging.getLogger("distributed").setLevel(logging.ERROR)
    if scheduler is not None:
        return Client(scheduler, timeout="10s"), None
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                           dashboard_address=None, silence_logs=logging.ERROR)
    return Client(cluster), cluster


def close(client: Any, cluster: Any) -> None:
    client.close()
    if cluster is not None:
        cluster.close()


def execute(client: Any, fn: Callable[[list], list[dict]], jobs: Sequence[list],
            on_rows: Callable[[list[dict]], None], crash_row: Callable[[Any, str], dict]) -> None:
    """Run every job on the cluster; ``on_rows(rows)`` as each finishes. ``crash_row(task,
    reason)`` is the row of a run whose job killed its workers."""
    from distributed import as_completed
    from distributed.scheduler import KilledWorker

    token = secrets.token_hex(4)
    futures = {client.submit(fn, job, key=f"campaign-{token}-{i}", pure=False): job
               for i, job in enumerate(jobs)}
    try:
        for fut in as_completed(futures):
            try:
                rows = fut.result()
            except KilledWorker as e:
                why = f"{F.CRASH}: the run's worker died each time it was tried ({e})"
                rows = [crash_row(task, why) for task in futures[fut]]
            on_rows(rows)
    finally:
        client.cancel(list(futures))
