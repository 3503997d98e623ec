"""The true grid for the control-centre tests: the case net with device settings, solved by
pandapower (independent of the code under test: no ``grid.reference.apply_to_net``)."""

from __future__ import annotations

import numpy as np
import pandapower as pp

from gridresponder.cases import Case
from gridresponder.respond.estimate_types import DeviceSettings


def plant_truth(
    case: Case,
    s: DeviceSettings,
    load_scale: np.ndarray | float = 1.0,
    open_lines: tuple[int, ...] = (),
) -> pp.pandapowerNet:
    """The true grid: loads scaled (per load row or all), devices as ``s``, solved."""
    net = case.copy_net()
    for o, pos in zip(case.oltcs, s.tap_pos, strict=True):
        net.trafo.at[o.trafo_index, "tap_pos"] = pos
    for c, on in zip(case.capacitors, s.cap_on, strict=True):
        net.shunt.at[c.shunt_index, "in_service"] = on
    for b, p, q in zip(case.batteries, s.battery_p_mw, s.battery_q_mvar, strict=True):
        net.storage.at[b.storage_index, "p_mw"] = -p
        net.storage.at[b.storage_index, "q_mvar"] = -q
    net.load["p_mw"] *= load_scale
    net.load["q_mvar"] *= load_scale
    for idx in open_lines:
        net.line.at[idx, "in_service"] = False
    pp.runpp(net, tolerance_mva=1e-10, numba=False, init="flat")
    return net
