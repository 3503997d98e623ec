"""pandapower's WLS iteration, its final matrices kept sparse.

pandapower's :class:`WLSAlgorithm` stores, after a converged run, the weights ``R_inv``, the
gain ``Gm`` and the Jacobian ``H`` for the bad-data tests as *dense* arrays. On
case1354pegase (7,532 measurements on 2,707 states) that is 454 MB for ``R_inv`` alone, and
the three ``toarray`` calls took about 0.55 s of a 1 s estimate. The estimator needs ``H``
(sparse, for :func:`~gridresponder.respond.hat_diagonal.hat_diagonal`) and ``h(x)`` only.

:class:`SparseWLS` runs pandapower's own iteration, the same operations in the same order
(its ``BaseAlgebra`` for ``r``, ``H`` and ``h(x)``, SuperLU for the step, the step scaled to
at most 0.35, the same stopping rule), so the state is the one pandapower's class returns,
and keeps ``H`` (m × n, CSR), ``Gm`` (n × n) and ``R_inv`` (m × m diagonal) sparse, and
``r`` as an (m, 1) array. When pandapower flags current-magnitude measurements
(``any_i_meas``, dropped at its first iteration; the engine has none) its class runs unchanged.
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
from pandapower.estimation.algorithm.base import WLSAlgorithm
from pandapower.estimation.algorithm.matrix_base import BaseAlgebra
from pandapower.estimation.ppc_conversion import ExtendedPPCI
from scipy.sparse import csr_matrix
from scipy.sparse.linalg import spsolve

_MIN_STD = 1e-5  # pandapower's floor on a measurement's standard deviation
_MAX_STEP = 0.35  # pandapower's cap on a step's largest state change (pu, rad)


class SparseWLS(WLSAlgorithm):
    """:class:`WLSAlgorithm` without the dense copies of its final matrices (module doc)."""

    def estimate(
        self, eppci: ExtendedPPCI, debug_mode: bool = False, **kwargs: Any
    ) -> ExtendedPPCI | Literal[False]:
        """Estimate the state of ``eppci`` in place; ``eppci``, or False on a LinAlgError."""
        if eppci.any_i_meas or debug_mode:
            return super().estimate(eppci, debug_mode=debug_mode, **kwargs)
        self.initialize(eppci)
        algebra = BaseAlgebra(eppci)
        eppci.r_cov[eppci.r_cov < _MIN_STD] = _MIN_STD
        weight = 1 / eppci.r_cov**2
        at = np.arange(len(weight))
        r_inv = csr_matrix((weight, (at, at)))
        state = eppci.E
        error, iterations = 100.0, 0
        r = h = gain = None
        while error > self.tolerance and iterations < self.max_iterations:
            try:
                r = csr_matrix(algebra.create_rx(state)).T
                h = csr_matrix(algebra.create_hx_jacobian(state))
                gain = h.T * (r_inv * h)
                step = spsolve(gain, h.T * (r_inv * r))
            except np.linalg.LinAlgError:
                self.logger.error("WLS: singular gain matrix")
                return False
            error = np.max(np.abs(step))
            if error > _MAX_STEP:
                step = step * _MAX_STEP / error
            state += step.ravel()
            eppci.update_E(state)
            iterations += 1
        self.check_result(error, iterations)
        self.iterations = iterations
        if self.successful and r is not None:
            self.R_inv, self.Gm, self.H = r_inv, gain, h
            self.r = r.toarray()
            self.hx = algebra.create_hx(eppci.E)
        return eppci
