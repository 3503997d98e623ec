"""One thread for BLAS (and torch) in the processes that run the engine, the plant and data work.

OpenBLAS (numpy's and scipy's) starts a thread per core and its threads spin after each
call. On a machine whose other cores are busy (the 2-core machines here, under the test
suite, a second job or a worker pool) they fight the process's own thread for the cores.
Measured on illinois200 (2 cores): beside a case generation, itself on two BLAS threads, a
400 × 400 Cholesky (the state estimator's gain) took 250 ms on two threads against 1.1 ms on
one, and the engine's hour with the greedy planner 719 against 260 ms; beside a pure-Python
busy loop the hour was 360 against 261 ms (a lone Cholesky's median hardly moves there, its
worst case does). Idle, one thread costs nothing there (249 against 256 ms). The work is many
small factorisations and Python between them, which one thread serves best. torch (the
policy's forward pass) gets one thread for the same reason; training sets its own
(``torch_threads`` of the training config).

The setting is for the rest of the process, not a block: threadpoolctl's OpenBLAS limit is
process-wide and only one Python thread may change it (the first to try), so a limit set and
restored around each call would race between threads (the engine runs in a worker thread
under the HMI's testbed). numpy and scipy are imported here first: a library loaded after a
limit keeps its own setting.
"""

from __future__ import annotations

import numpy  # noqa: F401 - loads numpy's BLAS, so that the limit reaches it
import scipy.linalg  # noqa: F401 - and scipy's
from threadpoolctl import threadpool_limits

#: BLAS and torch threads of the engine's, the plant's and the data generators' processes.
THREADS = 1


def limit_threads(*, torch: bool = True) -> None:
    """BLAS, and with ``torch`` torch too, on :data:`THREADS` thread(s) for the rest of the process.

    Called by the CLI at start (``torch=False``: importing it costs a second, and the commands
    that use it set it themselves), by ``sim.run.run_day``, by the dataset generator and as
    the worker pools' initializer.
    """
    threadpool_limits(limits=THREADS, user_api="blas")
    if torch:
        import torch as torch_

        torch_.set_num_threads(THREADS)
