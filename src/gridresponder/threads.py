"""One BLAS thread for the engine, the plant and the data work (numpy's and scipy's OpenBLAS).

OpenBLAS starts a thread per core and its threads spin after each call. On a machine whose
other cores are busy (the 2-core machines here, under the test suite, a second job or a
worker pool) they fight the process's own thread for the cores: a 400 × 400 Cholesky, the
state estimator's gain matrix on illinois200, took 250 ms on two threads beside a second
job against 1.1 ms on one, and the engine's whole hour there went from 719 to 260 ms.
The work here is many small factorisations and Python between them, which one thread serves
best; torch has its own setting (``torch_threads`` of the training config).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import numpy  # noqa: F401 - loads numpy's BLAS, so that the limit reaches it
import scipy.linalg  # noqa: F401 - and scipy's (a library loaded after a limit keeps its own)
from threadpoolctl import threadpool_limits

#: BLAS threads of the engine's, the plant's and the data generators' processes.
BLAS_THREADS = 1


@contextmanager
def one_blas_thread() -> Iterator[None]:
    """BLAS on :data:`BLAS_THREADS` thread(s) inside the block (the setting is process-wide)."""
    with threadpool_limits(limits=BLAS_THREADS, user_api="blas"):
        yield


def limit_blas_threads() -> None:
    """BLAS on :data:`BLAS_THREADS` thread(s) for the rest of the process (a pool initializer)."""
    threadpool_limits(limits=BLAS_THREADS, user_api="blas")
