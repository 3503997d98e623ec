import numpy as np
import pandapower as pp
import pandapower.networks as pn
import pytest

from gridresponder.cases import case_names, load_case
from gridresponder.errors import InputError


def test_registry():
    assert {"wscc9", "ieee24", "ieee24-rid"} <= set(case_names())
    with pytest.raises(InputError, match="unknown case 'nope'"):
        load_case("nope")


def test_wscc9_device_placement():
    case = load_case("wscc9")
    net = case.net
    # Generator 3 (bus 3) replaced by Battery 1
    assert not net.gen.loc[net.gen.bus == 2, "in_service"].any()
    (bat,) = case.batteries
    assert (bat.name, bat.bus, net.storage.at[bat.storage_index, "bus"]) == ("Battery 1", 3, 2)
    caps = {
        c.name: (c.bus, net.shunt.at[c.shunt_index, "bus"], net.shunt.at[c.shunt_index, "q_mvar"])
        for c in case.capacitors
    }
    assert caps == {"Capacitor 1": (7, 6, -4.0), "Capacitor 2": (9, 8, -4.0)}
    pairs = {
        o.name: (
            int(net.trafo.at[o.trafo_index, "hv_bus"]) + 1,
            int(net.trafo.at[o.trafo_index, "lv_bus"]) + 1,
        )
        for o in case.oltcs
    }
    assert pairs == {"OLTC 1-4": (4, 1), "OLTC 2-8": (8, 2), "OLTC 3-6": (6, 3)}
    assert all(o.positions == 33 and o.step_percent == 0.625 for o in case.oltcs)
    # the generator branches are no longer lines
    line_pairs = {
        tuple(sorted((int(r.from_bus) + 1, int(r.to_bus) + 1))) for _, r in net.line.iterrows()
    }
    assert not line_pairs & {(1, 4), (2, 8), (3, 6)}


def test_wscc9_conversion_keeps_the_physics():
    """Lines → transformers of equal impedance: same flow as case9 with the same edits."""
    case = load_case("wscc9")
    ref = pn.case9()
    ref.gen.loc[ref.gen.bus == 2, "in_service"] = False
    ref.ext_grid["vm_pu"] = 1.04
    ref.gen.loc[ref.gen.bus == 1, "vm_pu"] = 1.025
    pp.runpp(ref, numba=False, tolerance_mva=1e-10)
    mine = case.copy_net()
    pp.runpp(mine, numba=False, tolerance_mva=1e-10)
    np.testing.assert_allclose(mine.res_bus.vm_pu, ref.res_bus.vm_pu, atol=1e-9)
    np.testing.assert_allclose(mine.res_bus.va_degree, ref.res_bus.va_degree, atol=1e-7)


@pytest.mark.parametrize(
    ("name", "battery_buses"), [("ieee24", [2, 6, 21, 22]), ("ieee24-rid", [2, 13, 21, 22])]
)
def test_ieee24_device_placement(name, battery_buses):
    case = load_case(name)
    assert [c.bus for c in case.capacitors] == [6, 7, 10, 11, 11, 13, 14, 15, 16, 19]
    assert [b.bus for b in case.batteries] == battery_buses
    assert [b.name for b in case.batteries] == [f"Battery {b}" for b in battery_buses]
    assert len(case.oltcs) == 5
    for c in case.capacitors:
        assert case.net.shunt.at[c.shunt_index, "bus"] == c.bus - 1
    ref = pn.case24_ieee_rts()
    pp.runpp(ref, numba=False)
    mine = case.copy_net()
    pp.runpp(mine, numba=False)
    # taps at 0 keep the RTS ratios (1.03 / 1.02): identical voltages with devices at neutral
    np.testing.assert_allclose(mine.res_bus.vm_pu, ref.res_bus.vm_pu, atol=1e-9)


def test_export_roundtrip(tmp_path):
    case = load_case("wscc9")
    path = tmp_path / "w.json"
    pp.to_json(case.net, str(path))
    back = pp.from_json(str(path))
    assert len(back.trafo) == 3 and len(back.storage) == 1 and len(back.shunt) == 2
