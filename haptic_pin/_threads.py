"""One BLAS thread for small matrices: the identification's regressors, the stability analysis's
linearised loops.

A ground floor (it imports nothing of the package): the identification and the stability analysis
both stand on it. The identification's regressors are a few hundred rows by tens of columns;
OpenBLAS's threads cost more than they save on such sizes, and on a loaded two-core machine they
spin: a 125 x 85 SVD took 130 ms with the default threads and 3 ms with one (measured). The heavy
numerical entry points run inside :func:`single_blas_thread`.
"""

from __future__ import annotations

from threadpoolctl import threadpool_limits

__all__ = ["single_blas_thread"]


def single_blas_thread():
    """A context manager limiting BLAS/LAPACK to one thread (threadpoolctl: a dependency)."""
    return threadpool_limits(limits=1, user_api="blas")
