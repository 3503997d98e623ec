"""ieee24-sized: ieee24 plus the sizing that makes UC1 / UC2 feasible (docs/feasibility.md)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandapower as pp
import pytest

from gridresponder.cases import load_case
from gridresponder.cases.profiles import day_profile
from gridresponder.cases.scenarios import get_scenario, resolve
from gridresponder.grid.operating import DayInjections

# UC2, day 351 (the annual peak), 17:00 (load x 1.3), every load at the top of its hourly
# variation (x 1.05): a setting examples/uc_feasibility.py found
# (--case ieee24-sized --idle-p --quick --top-load).
DAY, HOUR = 351, 17
CAP_ON = [1, 1, 1, 1, 1, 1, 1, 1, 1, 0, 1]  # Capacitor 6 ... Capacitor 19, Capacitor 3
TAPS = [-16, -16, -16, -16, -3]  # OLTC 24-3 (out of service), 11-9, 12-9, 11-10, 12-10
BATTERY_P_MW = [0.0, 0.0, 0.0, 0.0]  # idle: the hour does not lean on stored energy
BATTERY_Q_MVAR = [0.0, 0.0, 0.0, -30.0]  # generator convention: Battery 22 absorbs 30 MVAr


def test_sized_differs_from_ieee24_by_the_two_changes() -> None:
    base, sized = load_case("ieee24").spec, load_case("ieee24-sized").spec
    assert sized.capacitors[:-1] == base.capacitors
    extra = sized.capacitors[-1]
    assert (extra.name, extra.bus, extra.q_mvar) == ("Capacitor 3", 3, 70.0)
    assert sized.oltcs == base.oltcs
    changed = [(a, b) for a, b in zip(base.batteries, sized.batteries, strict=True) if a != b]
    assert [(a.name, a.q_max_mvar, b.q_max_mvar) for a, b in changed] == [
        ("Battery 22", 25.0, 30.0)
    ]
    assert dataclasses.replace(changed[0][1], q_max_mvar=25.0) == changed[0][0]
    assert (sized.profile, sized.substations) == (base.profile, base.substations)
    assert (sized.vm_min_pu, sized.vm_max_pu) == (base.vm_min_pu, base.vm_max_pu)


def _uc2_hour_net(battery_q_mvar: list[float]) -> pp.pandapowerNet:
    """The UC2 hour at the found settings, written straight into a pandapower net."""
    case = load_case("ieee24-sized")
    # the uc2 file lists ieee24 and ieee24-rid only; it resolves against the variant unchanged
    scen = resolve(get_scenario("ieee24", "uc2"), case)
    prof = day_profile(case.spec.profile, DAY, len(case.net.load), rng=None)
    top = np.full_like(prof.bus_factors, 1.0 + case.spec.profile.bus_variation)
    inj = DayInjections.of(case, dataclasses.replace(prof, bus_factors=top), scen)
    net = case.copy_net()
    for c, on in zip(case.capacitors, CAP_ON, strict=True):
        net.shunt.at[c.shunt_index, "in_service"] = bool(on)
    for o, t in zip(case.oltcs, TAPS, strict=True):
        net.trafo.at[o.trafo_index, "tap_pos"] = t
    for b, p, q in zip(case.batteries, BATTERY_P_MW, battery_q_mvar, strict=True):
        net.storage.at[b.storage_index, "p_mw"] = -p  # storage: load convention
        net.storage.at[b.storage_index, "q_mvar"] = -q
    net.load["p_mw"] = inj.load_p_mw[HOUR]
    net.load["q_mvar"] = inj.load_q_mvar[HOUR]
    net.gen["p_mw"] = inj.gen_p_mw[HOUR]
    net.sgen["p_mw"] = inj.sgen_p_mw[HOUR]
    assert scen.outages[HOUR] == {("gen", 8), ("trafo", 0)}  # gen at bus 22, trafo 24-3
    for element, idx in scen.outages[HOUR]:
        net[element].at[idx, "in_service"] = False
    pp.runpp(net, init="flat", tolerance_mva=1e-9, numba=False)
    return net


def test_uc2_peak_hour_in_band_at_the_found_settings() -> None:
    net = _uc2_hour_net(BATTERY_Q_MVAR)
    band = load_case("ieee24-sized").spec.band
    vm = net.res_bus.vm_pu.to_numpy()
    assert band.violations(vm, nan_violates=True) == 0, dict(enumerate(vm.round(4), start=1))
    assert vm[2] == pytest.approx(0.95, abs=0.02)  # bus 3, the binding bus, near its limit


def test_uc2_needs_battery_22_reactive_power() -> None:
    # with Q = 0 (all VoltVarEnv commands) bus 22 rises above the band, as in ieee24
    vm = _uc2_hour_net([0.0, 0.0, 0.0, 0.0]).res_bus.vm_pu.to_numpy()
    assert vm[21] > 1.055


def test_a_switched_reactor_at_bus_22_lets_the_search_hold_uc2() -> None:
    # what battery Q does above, a 30 MVAr shunt reactor (a capacitor of negative rating) does
    # as a switched device the env can command: under UC2 on the annual peak the greedy search
    # then keeps every bus within 0.001 pu of the band, where without it bus 22 stays ~0.01 pu
    # above (what it leaves with the reactor are bus-hours at the band's edge)
    from gridresponder.agents.baselines import GreedyPolicy
    from gridresponder.agents.evaluate import run_day
    from gridresponder.cases.registry import case_from_spec
    from gridresponder.cases.spec import CapacitorSpec
    from gridresponder.env.voltvar import VoltVarEnv

    sized = load_case("ieee24-sized")
    reactor = CapacitorSpec("Reactor 22", 22, -30.0)
    with_reactor = case_from_spec(
        dataclasses.replace(sized.spec, capacitors=(*sized.spec.capacitors, reactor))
    )
    got = {}
    for name, case in (("sized", sized), ("reactor", with_reactor)):
        env = VoltVarEnv(case, get_scenario("ieee24-sized", "uc2"), comms="ideal")
        got[name] = run_day(env, GreedyPolicy(), DAY, seed=0)["max_dev_pu"]  # |vm - 1|
    edge = sized.spec.vm_max_pu - 1.0  # the band is 1 +- 0.05 pu
    assert got["sized"] > edge + 0.01 and got["reactor"] < edge + 0.001, got
