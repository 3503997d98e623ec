"""Shared fixtures: a tiny 3-bus case with one capacitor, one OLTC and one battery."""

import pandapower as pp
import pytest

import gridresponder.cases.registry as registry
from gridresponder.cases import case_from_spec, parse_spec

TINY_SPEC = {
    "name": "tiny3",
    "base": "case_tiny3",
    "vm_min_pu": 0.95,
    "vm_max_pu": 1.05,
    "capacitor": [{"name": "Capacitor 1", "bus": 3, "q_mvar": 5.0}],
    "oltc": [{"name": "OLTC 2-3", "hv_bus": 2, "lv_bus": 3}],
    "battery": [
        {
            "name": "Battery 1",
            "bus": 3,
            "p_max_mw": 10.0,
            "e_max_mwh": 40.0,
            "soc_min": 0.1,
            "soc_max": 0.9,
            "soc_init": 0.5,
            "efficiency": 0.9,
        }
    ],
    "profile": {"load_min": 1.0, "load_max": 1.0, "bus_variation": 0.0},
}


def tiny_net() -> pp.pandapowerNet:
    """Bus 1 (slack, 110 kV) - line - bus 2 (110 kV) - transformer - bus 3 (20 kV, 30 MW load)."""
    net = pp.create_empty_network(sn_mva=100.0)
    b1 = pp.create_bus(net, 110.0)
    b2 = pp.create_bus(net, 110.0)
    b3 = pp.create_bus(net, 20.0)
    pp.create_ext_grid(net, b1, vm_pu=1.0)
    pp.create_line_from_parameters(net, b1, b2, 20.0, 0.12, 0.4, 10.0, 0.6)
    pp.create_transformer_from_parameters(
        net,
        b2,
        b3,
        63.0,
        110.0,
        20.0,
        0.4,
        12.0,
        0.0,
        0.0,
        tap_side="hv",
        tap_neutral=0,
        tap_min=-16,
        tap_max=16,
        tap_step_percent=0.625,
        tap_pos=0,
        tap_phase_shifter=False,
    )
    pp.create_load(net, b3, 30.0, 10.0)
    return net


@pytest.fixture(scope="session")
def tiny_case():
    mp = pytest.MonkeyPatch()
    mp.setattr(registry, "base_network", lambda name: tiny_net())
    try:
        case = case_from_spec(parse_spec(TINY_SPEC, "tiny3"))
    finally:
        mp.undo()
    return case
