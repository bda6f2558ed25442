"""One BLAS thread for the identification's small matrices.

The regressors here are a few hundred rows by tens of columns; OpenBLAS's threads cost more than
they save on such sizes, and on a loaded two-core machine they spin: a 125 x 85 SVD took 130 ms
with the default threads and 3 ms with one (measured). The heavy numerical entry points run inside
:func:`single_blas_thread`.
"""

from __future__ import annotations

import contextlib


def single_blas_thread():
    """A context manager limiting BLAS/LAPACK to one thread (a no-op without threadpoolctl)."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover
        return contextlib.nullcontext()
    return threadpool_limits(limits=1, user_api="blas")
