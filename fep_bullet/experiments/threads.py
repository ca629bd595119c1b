"""One BLAS thread per process: every learning run, chaining task and benchmark runs with BLAS limited
to one thread, so that the runs of a sweep, one per core, do not fight over the cores.  The numbers
are the same either way; only the time changes.
"""

from __future__ import annotations

from threadpoolctl import threadpool_limits


def one_blas_thread() -> threadpool_limits:
    """Context manager: BLAS on one thread inside the ``with`` block."""
    return threadpool_limits(limits=1, user_api="blas")
