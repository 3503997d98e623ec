"""Typed power-flow results."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt


@dataclass(frozen=True, slots=True)
class BranchInfo:
    """Static description of the case's branches: lines first, then transformers.

    Attributes:
        names: (n_branch,) ``"Line 4-5"``, ``"OLTC 1-4"``, ``"Transformer 24-3"``.
        from_bus: (n_branch,) 1-based from (line) / HV (transformer) bus numbers.
        to_bus: (n_branch,) 1-based to / LV bus numbers.
        kind: (n_branch,) ``"line"`` or ``"trafo"``.
        index: (n_branch,) pandapower row index within its table.
    """

    names: tuple[str, ...]
    from_bus: npt.NDArray[np.int64]
    to_bus: npt.NDArray[np.int64]
    kind: tuple[str, ...]
    index: npt.NDArray[np.int64]


@dataclass(frozen=True, slots=True)
class PowerFlowResult:
    """One AC power-flow solution. When ``converged`` is False every array is NaN.

    Attributes:
        converged: the Newton-Raphson solve met its tolerance.
        vm_pu: (n_bus,) voltage magnitudes, p.u.
        va_degree: (n_bus,) voltage angles, degrees (slack at its set angle).
        i_ka: (n_branch,) branch current, the larger of the two ends, kA.
        loading_percent: (n_branch,) current as % of the rating (pandapower's definition).
        p_from_mw: (n_branch,) active power entering at the from / HV end, MW.
        q_from_mvar: (n_branch,) reactive power entering at the from / HV end, MVAr.
        losses_mw: total active losses in branches, MW.
        load_mw: total active demand of in-service loads, MW.
        branches: the static branch table the arrays refer to.
        bus_numbers: (n_bus,) 1-based bus numbers.
        v: (n_bus,) complex voltages (for warm starts and sensitivities), p.u.
    """

    converged: bool
    vm_pu: npt.NDArray[np.float64]
    va_degree: npt.NDArray[np.float64]
    i_ka: npt.NDArray[np.float64]
    loading_percent: npt.NDArray[np.float64]
    p_from_mw: npt.NDArray[np.float64]
    q_from_mvar: npt.NDArray[np.float64]
    losses_mw: float
    load_mw: float
    branches: BranchInfo
    bus_numbers: npt.NDArray[np.int64]
    v: npt.NDArray[np.complex128]

    def violations(self, vm_min_pu: float, vm_max_pu: float, tol_pu: float = 1e-6) -> int:
        """Number of buses outside ``[vm_min_pu, vm_max_pu]`` (beyond ``tol_pu``).

        ``tol_pu`` keeps a PV bus held exactly at the band edge (RTS units at 1.05) from
        counting; a diverged solve counts every bus.
        """
        if not self.converged:
            return len(self.vm_pu)
        return int(np.sum((self.vm_pu < vm_min_pu - tol_pu) | (self.vm_pu > vm_max_pu + tol_pu)))

    def to_dict(self) -> dict[str, Any]:
        """The JSON shape of ``gridresponder powerflow --json``."""

        def f(x: float) -> float | None:
            return None if not np.isfinite(x) else float(x)

        b = self.branches
        return {
            "converged": self.converged,
            "buses": [
                {"bus": int(n), "vm_pu": f(vm), "va_degree": f(va)}
                for n, vm, va in zip(self.bus_numbers, self.vm_pu, self.va_degree, strict=True)
            ],
            "branches": [
                {
                    "name": b.names[k],
                    "from_bus": int(b.from_bus[k]),
                    "to_bus": int(b.to_bus[k]),
                    "i_ka": f(self.i_ka[k]),
                    "loading_percent": f(self.loading_percent[k]),
                    "p_from_mw": f(self.p_from_mw[k]),
                }
                for k in range(len(b.names))
            ],
            "losses_mw": f(self.losses_mw),
            "load_mw": f(self.load_mw),
        }
