"""One BLAS thread per process.

The rollout loop makes many small matrix products (a 50 x 4096 filter bank
against one image, a batch of reservoir states).  OpenBLAS splits the larger
of them over threads; on a 2-core machine the thread hand-offs cost more than
they save, and with one run per core (sweeps) the threads of two runs fight
for the same cores.  Every learning run, chaining task and benchmark therefore
runs with BLAS limited to one thread.  The products are split along rows, so
the numbers are the same either way; only the time changes.
"""

from __future__ import annotations

from threadpoolctl import threadpool_limits


def one_blas_thread() -> threadpool_limits:
    """Context manager: BLAS on one thread inside the ``with`` block."""
    return threadpool_limits(limits=1, user_api="blas")
