"""One BLAS thread per process, so that parallel runs, one per core, do not fight over the cores (the numbers
are the same either way)."""

from __future__ import annotations

from threadpoolctl import threadpool_limits


def one_blas_thread() -> threadpool_limits:
    """Context manager: BLAS on one thread inside the ``with`` block."""
    return threadpool_limits(limits=1, user_api="blas")
