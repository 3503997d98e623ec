"""The reference solver: the same setpoints applied to a pandapower net and ``pandapower.runpp``.

Slow (20–25 ms a solve: pandas bookkeeping), so it is the yardstick in tests and benchmarks,
never the inner loop.
"""

from __future__ import annotations

import logging

import numpy as np
import pandapower as pp

from gridresponder.cases import Case
from gridresponder.grid.powerflow import branch_info
from gridresponder.grid.results import PowerFlowResult
from gridresponder.grid.setpoints import Setpoints

logger = logging.getLogger(__name__)


def apply_to_net(
    case: Case, sp: Setpoints, net: pp.pandapowerNet | None = None
) -> pp.pandapowerNet:
    """Write ``sp`` into (a copy of) the case's pandapower network."""
    net = case.copy_net() if net is None else net
    for o, pos in zip(case.oltcs, sp.tap_pos, strict=True):
        net.trafo.at[o.trafo_index, "tap_pos"] = int(pos)
    for c, on in zip(case.capacitors, sp.cap_on, strict=True):
        net.shunt.at[c.shunt_index, "in_service"] = bool(on)
    for b, p, q in zip(case.batteries, sp.battery_p_mw, sp.battery_q_mvar, strict=True):
        net.storage.at[b.storage_index, "p_mw"] = -float(p)
        net.storage.at[b.storage_index, "q_mvar"] = -float(q)
    net.load["p_mw"] = sp.load_p_mw
    net.load["q_mvar"] = sp.load_q_mvar
    net.gen["p_mw"] = sp.gen_p_mw
    if len(sp.sgen_p_mw):
        net.sgen["p_mw"] = sp.sgen_p_mw
    for table in ("line", "trafo", "gen", "load"):
        base = case.net[table].in_service
        net[table]["in_service"] = base
    for element, idx in sp.outages:
        net[element].at[idx, "in_service"] = False
    return net


def solve_reference(case: Case, sp: Setpoints, *, tol_mva: float = 1e-9) -> PowerFlowResult:
    """Solve ``sp`` with ``pandapower.runpp`` (Newton-Raphson, no Q limits, flat init)."""
    net = apply_to_net(case, sp)
    info = branch_info(case)
    nb = len(net.bus)
    try:
        pp.runpp(net, tolerance_mva=tol_mva, numba=False, init="flat", max_iteration=30)
    except pp.LoadflowNotConverged:
        load = float(net.load.p_mw[net.load.in_service].sum())
        return PowerFlowResult(
            False,
            np.full(nb, np.nan + 0j),
            np.full(nb, np.nan),
            float("nan"),
            load,
            info,
            case.bus_numbers,
        )
    rl, rt = net.res_line, net.res_trafo
    vm = net.res_bus.vm_pu.to_numpy(dtype=float)
    va = net.res_bus.va_degree.to_numpy(dtype=float)
    i_ka = np.concatenate(
        [np.maximum(rl.i_from_ka, rl.i_to_ka), np.maximum(rt.i_hv_ka, rt.i_lv_ka)]
    )
    branch_values = {
        "i_ka": np.nan_to_num(i_ka),
        "loading_percent": np.nan_to_num(np.concatenate([rl.loading_percent, rt.loading_percent])),
        "p_from_mw": np.nan_to_num(np.concatenate([rl.p_from_mw, rt.p_hv_mw])),
        "q_from_mvar": np.nan_to_num(np.concatenate([rl.q_from_mvar, rt.q_hv_mvar])),
    }
    return PowerFlowResult(
        True,
        vm * np.exp(1j * np.radians(va)),
        vm,
        float(np.nansum(rl.pl_mw) + np.nansum(rt.pl_mw)),
        float(net.load.p_mw[net.load.in_service].sum()),
        info,
        case.bus_numbers,
        branch_values=branch_values,
    )
