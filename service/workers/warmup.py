"""Preloaded by the forkserver: compile or load every kernel once, before any job process.

Each job process is forked from the forkserver with the kernels in memory. The
summary line of the warm-up is kept for ``entry.send_warmup`` (see ``readiness``).
Never import this module in the API process: importing it is the warm-up.
"""

from __future__ import annotations

import gc


def _warm_up() -> str:
    from slicer_core.kernels import warm_up

    try:
        return warm_up().summary()
    except Exception as error:  # a failed warm-up means slower jobs, never a dead pool
        return f"warm-up failed ({type(error).__name__}: {error}); jobs compile on first use"


SUMMARY = _warm_up()
# the preload's and the warm-up's objects live as long as the forkserver: out of the
# collector's passes, each job's first full collection does not walk (and copy) them
gc.collect()
gc.freeze()
