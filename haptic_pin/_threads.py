"""One BLAS thread for small matrices: the identification's regressors, the stability analysis's
linearised loops.

A ground floor (it imports nothing of the package): the identification and the stability analysis
both stand on it. The identification's regressors are a few hundred rows by tens of columns;
OpenBLAS's threads cost more than they save on such sizes, and on a loaded two-core machine they
spin: a 125 x 85 SVD took 130 ms with the default threads and 3 ms with one (measured). The heavy
numerical entry points run inside :func:`single_blas_thread`.
"""

from __future__ import annotations

import sys

from threadpoolctl import ThreadpoolController

__all__ = ["single_blas_thread"]

_CONTROLLER: list = [None, -1]
"""[threadpoolctl's ThreadpoolController, len(sys.modules) when it was made]: finding the loaded
BLAS libraries costs 2-5 ms (it walks the process's shared objects), more than a linearisation's
small matrices gain; it is redone only after imports (a new extension may bring its own BLAS)."""


def single_blas_thread():
    """A context manager limiting BLAS/LAPACK to one thread (threadpoolctl: a dependency)."""
    if _CONTROLLER[0] is None or _CONTROLLER[1] != len(sys.modules):
        _CONTROLLER[:] = [ThreadpoolController(), len(sys.modules)]
    return _CONTROLLER[0].limit(limits=1, user_api="blas")
