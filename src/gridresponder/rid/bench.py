"""RID scale benchmark on large pandapower cases (PEGASE 2869 / 9241).

Solve once (pandapower ``runpp`` with Q limits), then time the sensitivities (one sparse LU of
J plus 300 adjoint solves) and the Peters–Wilkinson roles, with every shunt (Q), generator
(V-set at PV/REF buses, Q where the bus is PQ) and transformer tap as candidate controllers and
the 300 worst PQ buses (largest |V − 1|) as states.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Iterable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import pandapower as pp
import pandapower.networks as pn

from gridresponder.rid.from_pandapower import (
    internal_branch,
    internal_bus,
    operating_point_from_pandapower,
)
from gridresponder.rid.jacobian import OperatingPoint, factorize
from gridresponder.rid.psi import Controller, State, build_psi
from gridresponder.rid.roles import roles

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class RidBenchResult:
    """Timings of one benchmark case (wall-clock seconds).

    Attributes:
        case: pandapower case name.
        n_bus: number of buses.
        n_controllers: candidate controllers (columns of Ψ).
        n_states: monitored states (rows of Ψ).
        rank: rank of Ψ.
        n_essential: |E|.
        n_critical: number of critical controllers.
        n_ineffective: number of ineffective controllers.
        mode: tolerance preset used for the roles.
        load_s: loading the case.
        solve_s: the reference AC power flow (not part of ``total_s``).
        sensitivity_s: Jacobian factorisation + Ψ assembly.
        roles_s: Peters–Wilkinson roles on Ψ.
        total_s: ``sensitivity_s + roles_s``.
    """

    case: str
    n_bus: int
    n_controllers: int
    n_states: int
    rank: int
    n_essential: int
    n_critical: int
    n_ineffective: int
    mode: str
    load_s: float
    solve_s: float
    sensitivity_s: float
    roles_s: float
    total_s: float


def candidate_controllers(net: pp.pandapowerNet, op: OperatingPoint) -> list[Controller]:
    """Every in-service shunt (q), generator / ext grid (vset, or q at a PQ bus) and trafo tap."""
    pq = np.zeros(op.nb, dtype=bool)
    pq[op.pq] = True
    out: list[Controller] = []
    sh = net.shunt[net.shunt.in_service]
    for idx, b in zip(sh.index, internal_bus(net, sh.bus.to_numpy()), strict=True):
        out.append(Controller(f"SH{idx}", "q", int(b)))
    for table, tag in ((net.gen, "G"), (net.ext_grid, "X")):
        t = table[table.in_service]
        for idx, b in zip(t.index, internal_bus(net, t.bus.to_numpy()), strict=True):
            out.append(Controller(f"{tag}{idx}", "q" if pq[b] else "vset", int(b)))
    tr = net.trafo[net.trafo.in_service]
    if len(tr):
        for idx, k in zip(
            tr.index, internal_branch(net, "trafo", tr.index.to_numpy()), strict=True
        ):
            out.append(Controller(f"T{idx}", "tap", int(k)))
    return out


def worst_buses(op: OperatingPoint, n_states: int = 300) -> list[State]:
    """The ``n_states`` PQ buses with the largest |V − 1| (internal indices)."""
    dev = np.abs(np.abs(op.v[op.pq]) - 1.0)
    sel = op.pq[np.argsort(-dev, kind="stable")[:n_states]]
    ids = op.bus_ids if op.bus_ids is not None else np.arange(op.nb)
    return [State(f"V{int(ids[b]) + 1}", "v", int(b)) for b in sel]


def bench_case(case_name: str, *, n_states: int = 300, mode: str = "practical") -> RidBenchResult:
    """Benchmark one pandapower case (see module docstring)."""
    t0 = time.perf_counter()
    loader = getattr(pn, case_name, None)
    if loader is None:
        raise ValueError(f"unknown pandapower case {case_name!r}")
    net = loader()
    t1 = time.perf_counter()
    pp.runpp(net, enforce_q_lims=True, numba=False)
    op = operating_point_from_pandapower(net)
    ctrls = candidate_controllers(net, op)
    states = worst_buses(op, n_states)
    t2 = time.perf_counter()
    fac = factorize(op)
    psi = build_psi(op, ctrls, states, fac=fac).psi
    t3 = time.perf_counter()
    res = roles(psi, mode=mode)
    t4 = time.perf_counter()
    out = RidBenchResult(
        case=case_name,
        n_bus=op.nb,
        n_controllers=len(ctrls),
        n_states=len(states),
        rank=res.rank,
        n_essential=len(res.essential),
        n_critical=len(res.critical),
        n_ineffective=len(res.ineffective),
        mode=mode,
        load_s=t1 - t0,
        solve_s=t2 - t1,
        sensitivity_s=t3 - t2,
        roles_s=t4 - t3,
        total_s=t4 - t2,
    )
    logger.info("RID bench %s: %s", case_name, out)
    return out


def bench_rid(
    case_names: Iterable[str] = ("case2869pegase", "case9241pegase"),
    *,
    n_states: int = 300,
    mode: str = "practical",
) -> list[RidBenchResult]:
    """Benchmark every case in ``case_names``; see :func:`bench_case`."""
    return [bench_case(c, n_states=n_states, mode=mode) for c in case_names]


def bench_rid_json(
    case_names: Iterable[str] = ("case2869pegase", "case9241pegase"),
    *,
    n_states: int = 300,
    mode: str = "practical",
    paper_cases: bool = True,
) -> dict[str, Any]:
    """JSON-ready output of ``gridresponder bench rid --json``.

    Args:
        case_names: pandapower cases for the scale benchmark (:func:`bench_case`).
        n_states: monitored PQ buses per scale case.
        mode: tolerance preset.
        paper_cases: also time the case-level pipeline (:func:`rid_for_case`) on the three
            paper tables (wscc9/dos-battery1, ieee24-rid/uc1, ieee24-rid/uc2).

    Returns:
        ``{"mode", "n_states", "cases": [timings...], "paper": [{case, scenario, hour,
        critical, seconds}...]}``; every value a plain int / float / str / list.
    """
    from gridresponder.rid.case_rid import rid_for_case

    out: dict[str, Any] = {
        "mode": mode,
        "n_states": n_states,
        "cases": [asdict(r) for r in bench_rid(case_names, n_states=n_states, mode=mode)],
        "paper": [],
    }
    if paper_cases:
        for case, scen in PAPER_TABLES:
            t0 = time.perf_counter()
            res = rid_for_case(case, scen, mode=mode)
            out["paper"].append(
                {
                    "case": case,
                    "scenario": scen,
                    "hour": res.hour,
                    "essential": list(res.essential),
                    "critical": list(res.critical),
                    "seconds": time.perf_counter() - t0,
                }
            )
    return out


#: The paper's RID tables reproduced at the case level (RID.md §8.2, §8.3).
PAPER_TABLES = (("wscc9", "dos-battery1"), ("ieee24-rid", "uc1"), ("ieee24-rid", "uc2"))
