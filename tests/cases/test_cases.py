import numpy as np
import pandapower as pp
import pandapower.networks as pn
import pytest

from gridresponder.cases import VM_TOL_PU, VoltageBand, case_names, load_case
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


def test_devices_by_name() -> None:
    """Kinds and indices by name, against the specs' own listing order."""
    w = load_case("wscc9").devices
    # wscc9.toml: Capacitor 1, Capacitor 2 | OLTC 1-4, OLTC 2-8, OLTC 3-6 | Battery 1
    assert [(w.kind_of(n), w.index_of(n), w.position(n)) for n in w.names] == [
        ("capacitor", 0, 0),
        ("capacitor", 1, 1),
        ("oltc", 0, 2),
        ("oltc", 1, 3),
        ("oltc", 2, 4),
        ("battery", 0, 5),
    ]
    assert w.names_of("oltc") == ("OLTC 1-4", "OLTC 2-8", "OLTC 3-6")
    assert w.kind_at(4) == ("oltc", 2)
    assert w.kind_at(5) == ("battery", 0)
    g = load_case("ieee24").devices
    # ieee24.toml: 10 capacitors (6, 7, 10, 11, 11b, 13, 14, 15, 16, 19), 5 OLTCs, 4 batteries
    assert (g.kind_of("Capacitor 11b"), g.index_of("Capacitor 11b")) == ("capacitor", 4)
    assert (g.kind_of("OLTC 24-3"), g.index_of("OLTC 24-3"), g.position("OLTC 24-3")) == (
        "oltc",
        0,
        10,
    )
    assert (g.kind_of("OLTC 12-10"), g.index_of("OLTC 12-10"), g.position("OLTC 12-10")) == (
        "oltc",
        4,
        14,
    )
    assert (g.kind_of("Battery 2"), g.index_of("Battery 2"), g.position("Battery 2")) == (
        "battery",
        0,
        15,
    )
    assert (g.kind_of("Battery 22"), g.index_of("Battery 22"), g.position("Battery 22")) == (
        "battery",
        3,
        18,
    )
    assert g.kind_at(9) == ("capacitor", 9)
    assert g.kind_at(18) == ("battery", 3)
    for fn in (w.kind_of, w.index_of, w.position):
        with pytest.raises(InputError, match=r"^unknown device 'Battery 2' \(devices: ") as exc:
            fn("Battery 2")
        assert "\n" not in str(exc.value)
    with pytest.raises(InputError, match="device position 6 out of range 0..5"):
        w.kind_at(6)
    with pytest.raises(InputError, match="device position -1 out of range"):
        w.kind_at(-1)


def test_voltage_band() -> None:
    """Counts with the 1e-6 pu tolerance; NaN in band unless asked; excess from the limits."""
    band = load_case("wscc9").spec.band
    assert band == VoltageBand(0.95, 1.05, 1e-6)
    assert band.tol_pu == VM_TOL_PU == 1e-6
    vm = np.array([1.05, 1.05 + 5e-7, 1.05 + 2e-6, 0.95 - 5e-7, 0.9, np.nan, 1.0, 1.1])
    np.testing.assert_array_equal(
        band.violated(vm), [False, False, True, False, True, False, False, True]
    )
    assert band.violations(vm) == 3
    assert band.violations(vm, nan_violates=True) == 4
    np.testing.assert_array_equal(band.below(vm), [0, 0, 0, 0, 1, 0, 0, 0])
    np.testing.assert_array_equal(band.above(vm), [0, 0, 1, 0, 0, 0, 0, 1])
    assert band.violated(vm.reshape(2, 4)).shape == (2, 4)
    # excess is measured from 0.95/1.05 themselves (even inside the tolerance); NaN adds 0
    expected = 5e-7 + 2e-6 + 5e-7 + 0.05 + (1.1 - 1.05)
    assert band.excess_pu(vm) == pytest.approx(expected, abs=1e-15)
    assert band.excess_pu(vm.tolist()) == band.excess_pu(vm)
    assert band.excess_pu([1.0, 0.97]) == 0.0
    assert VoltageBand(0.9, 1.1, 0.0).violations([0.9, 1.1, 1.1 + 1e-12]) == 1
    with pytest.raises(InputError, match=r"^need 0 < vm_min_pu < vm_max_pu, got 1.05, 0.95$"):
        VoltageBand(1.05, 0.95)
    with pytest.raises(InputError, match=r"^tol_pu must be >= 0, got -1.0$"):
        VoltageBand(0.95, 1.05, -1.0)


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
