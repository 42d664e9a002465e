"""Run independent per-layer jobs on forked worker processes, results in order."""

from __future__ import annotations

import multiprocessing
import os
import sys
from collections.abc import Callable, Generator
from concurrent.futures import ProcessPoolExecutor
from typing import Any

# The job the forked workers run: set just before the fork, inherited (never pickled).
_JOB: Callable[[int], Any] | None = None
# Jobs go to the workers in runs of about this many per worker (a few runs each evens
# out layers of unequal cost), at most ``MAX_RUN`` indices a run.
RUNS_PER_WORKER = 16
MAX_RUN = 16


def usable_cpus() -> int:
    """The CPUs this process may run on (its affinity: a cpuset or ``taskset`` narrows it;
    ``os.cpu_count`` counts the machine's)."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return os.cpu_count() or 1


def fork_available() -> bool:
    """Whether worker processes can be forked here (Linux: the fork start method)."""
    return sys.platform.startswith("linux") and "fork" in multiprocessing.get_all_start_methods()


def forked_map(
    job: Callable[[int], Any], first: int, stop: int, processes: int
) -> Generator[Any, None, None]:
    """``job(i)`` for ``i`` in ``first .. stop - 1``, computed on ``processes`` forked
    workers, yielded in order as they arrive.

    The workers are forked from this process, so they share its memory as it is at
    the call (``job`` and whatever it reads, the compiled kernels included) and
    nothing is pickled but the indices and the results. Call it only from a process
    with no other threads running (a CLI), where a fork is safe. An exception in a
    job is raised here (a worker that dies: ``BrokenProcessPool``); closing the
    iterator early drops the runs not started.
    """
    global _JOB
    count = stop - first
    run = max(1, min(MAX_RUN, count // (processes * RUNS_PER_WORKER)))
    runs = [(a, min(a + run, stop)) for a in range(first, stop, run)]
    _JOB = job
    # With the fork method the executor forks all its workers at the first submit,
    # before it starts its own thread.
    pool = ProcessPoolExecutor(processes, mp_context=multiprocessing.get_context("fork"))
    try:
        futures = [pool.submit(_run, bounds) for bounds in runs]
        for future in futures:
            yield from future.result()
    finally:
        pool.shutdown(cancel_futures=True)
        _JOB = None


def _run(bounds: tuple[int, int]) -> list[Any]:
    """In a worker: the job's results for indices ``bounds[0] .. bounds[1] - 1``."""
    assert _JOB is not None
    return [_JOB(index) for index in range(*bounds)]
