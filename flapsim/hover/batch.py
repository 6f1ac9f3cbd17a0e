"""Many flights of one vehicle at once: forks of its native simulation, in threads.

``mj_step`` releases Python's GIL and the native step runs inside it, so independent flights of one model
(each on its own MjData: :meth:`flapsim.hover.vehicle.Hummingbird.fork`) run on every core.  Each flight
must start from a reset (as the trim's and the linearisation's do), so that it does not depend on which
fork, or which earlier flight, it ran on: the results are then those of a sequential run, bit for bit
(``tests/test_batch.py``).
"""

from __future__ import annotations

import concurrent.futures
import os
import queue
from typing import Callable, Iterable

__all__ = ["run", "default_threads"]


def default_threads() -> int:
    """Threads for a batch: the CPUs this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # (not on every platform)
        return max(1, os.cpu_count() or 1)


def run(vehicle, fn: Callable, jobs: Iterable, *, threads: int | None = None) -> list:
    """``[fn(flight, job) for job in jobs]``, each ``flight`` a fork of ``vehicle``, in ``threads`` threads
    (default :func:`default_threads`).  On the Python engine, or with one thread, the jobs run one after
    another on ``vehicle`` itself."""
    jobs = list(jobs)
    n = default_threads() if threads is None else int(threads)
    if n < 1:
        raise ValueError(f"threads must be >= 1, got {threads!r}")
    if vehicle.native is None or n == 1 or len(jobs) < 2:
        return [fn(vehicle, job) for job in jobs]
    n = min(n, len(jobs))
    pool_of_forks: queue.SimpleQueue = queue.SimpleQueue()
    for _ in range(n):
        pool_of_forks.put(vehicle.fork())

    def task(job):
        flight = pool_of_forks.get()
        try:
            return fn(flight, job)
        finally:
            pool_of_forks.put(flight)

    with concurrent.futures.ThreadPoolExecutor(n) as pool:
        return list(pool.map(task, jobs))
