"""The cores a process may use, and one BLAS thread per process, so that parallel runs, one per core, do not
fight over the cores (the numbers are the same either way)."""

from __future__ import annotations

import os

from threadpoolctl import threadpool_limits


def available_cores() -> int:
    """The cores this process may run on (``os.sched_getaffinity``; ``os.cpu_count`` where absent)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def one_blas_thread() -> threadpool_limits:
    """Context manager: BLAS on one thread inside the ``with`` block."""
    return threadpool_limits(limits=1, user_api="blas")
