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
class BranchRaw:
    """Raw per-end branch results as lightsim2grid returns them (lines, then transformers).

    Attributes:
        p1_mw, q1_mvar, a1_ka: from / HV end active power, reactive power and current.
        p2_mw, a2_ka: to / LV end active power and current.
        rating_ka: (n_line,) line thermal rating, kA.
        trafo_sn_mva, trafo_vn_hv_kv, trafo_vn_lv_kv: (n_trafo,) transformer ratings.
    """

    p1_mw: npt.NDArray[np.float64]
    q1_mvar: npt.NDArray[np.float64]
    a1_ka: npt.NDArray[np.float64]
    p2_mw: npt.NDArray[np.float64]
    a2_ka: npt.NDArray[np.float64]
    n_line: int
    rating_ka: npt.NDArray[np.float64]
    trafo_sn_mva: npt.NDArray[np.float64]
    trafo_vn_hv_kv: npt.NDArray[np.float64]
    trafo_vn_lv_kv: npt.NDArray[np.float64]


@dataclass(frozen=True)
class PowerFlowResult:
    """One AC power-flow solution. When ``converged`` is False every array is NaN.

    Branch quantities are computed on first access (the env's hot path needs only voltages
    and losses).

    Attributes:
        converged: the Newton-Raphson solve met its tolerance.
        v: (n_bus,) complex voltages, p.u. (for warm starts and sensitivities).
        vm_pu: (n_bus,) voltage magnitudes, p.u.
        losses_mw: total active losses in branches, MW.
        load_mw: total active demand of in-service loads, MW.
        branches: the static branch table the branch arrays refer to.
        bus_numbers: (n_bus,) 1-based bus numbers.
        raw: per-end branch results, or None when computed from a reference solver.
        branch_values: precomputed branch arrays (reference solver) instead of ``raw``.
        islanded: not solved because the outages split the network into islands.
    """

    converged: bool
    v: npt.NDArray[np.complex128]
    vm_pu: npt.NDArray[np.float64]
    losses_mw: float
    load_mw: float
    branches: BranchInfo
    bus_numbers: npt.NDArray[np.int64]
    raw: BranchRaw | None = None
    branch_values: dict[str, npt.NDArray[np.float64]] | None = None
    islanded: bool = False

    def _branch(self, key: str) -> npt.NDArray[np.float64]:
        if self.branch_values is not None:
            return self.branch_values[key]
        cache = self.__dict__.setdefault("_cache", {})
        if key not in cache:
            cache.update(self._compute_branch())
        return cache[key]  # type: ignore[no-any-return]

    def _compute_branch(self) -> dict[str, npt.NDArray[np.float64]]:
        n = len(self.branches.names)
        if not self.converged or self.raw is None:
            nan = np.full(n, np.nan)
            return {k: nan for k in ("i_ka", "loading_percent", "p_from_mw", "q_from_mvar")}
        r, nl = self.raw, self.raw.n_line
        i_ka = np.maximum(r.a1_ka, r.a2_ka)
        loading = np.empty(n)
        loading[:nl] = 100.0 * i_ka[:nl] / r.rating_ka
        loading[nl:] = (
            100.0
            * np.sqrt(3.0)
            * np.maximum(r.a1_ka[nl:] * r.trafo_vn_hv_kv, r.a2_ka[nl:] * r.trafo_vn_lv_kv)
            / r.trafo_sn_mva
        )
        return {
            "i_ka": i_ka,
            "loading_percent": loading,
            "p_from_mw": r.p1_mw,
            "q_from_mvar": r.q1_mvar,
        }

    @property
    def va_degree(self) -> npt.NDArray[np.float64]:
        """(n_bus,) voltage angles, degrees."""
        return np.degrees(np.angle(self.v)) if self.converged else np.full(len(self.v), np.nan)

    @property
    def i_ka(self) -> npt.NDArray[np.float64]:
        """(n_branch,) branch current, the larger of the two ends, kA."""
        return self._branch("i_ka")

    @property
    def loading_percent(self) -> npt.NDArray[np.float64]:
        """(n_branch,) current as % of rating (pandapower's definition for lines and trafos)."""
        return self._branch("loading_percent")

    @property
    def p_from_mw(self) -> npt.NDArray[np.float64]:
        """(n_branch,) active power entering at the from / HV end, MW."""
        return self._branch("p_from_mw")

    @property
    def q_from_mvar(self) -> npt.NDArray[np.float64]:
        """(n_branch,) reactive power entering at the from / HV end, MVAr."""
        return self._branch("q_from_mvar")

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
