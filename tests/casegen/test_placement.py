"""Device placement steps on hand-built inputs and on the shipped generated cases."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pandapower.networks as pn
import pytest

from gridresponder.casegen import placement as pl
from gridresponder.casegen.generate import GenerateConfig, uncommitted_buses
from gridresponder.cases import load_case
from gridresponder.cases.spec import CapacitorSpec
from gridresponder.errors import InputError


def test_capacitor_cover_by_hand() -> None:
    # three buses; candidate A (bus 1) lifts buses 1-2, candidate B (bus 3) only bus 3
    sens = np.array([[0.002, 0.0015, 0.0], [0.0, 0.0, 0.001]])  # pu per MVAr
    deficit = np.array([0.02, 0.03, 0.005])  # pu
    caps = pl.place_capacitors((1, 3), sens, deficit, np.array([1, 2, 3]), 2, q_max_mvar=100.0)
    # A first: its area {1, 2} needs max(0.02/0.002, 0.03/0.0015) = 20 MVAr → covers 0.05 pu;
    # then B: 0.005/0.001 = 5 MVAr
    assert [(c.bus, c.q_mvar) for c in caps] == [(1, 20.0), (3, 5.0)]
    capped = pl.place_capacitors((1, 3), sens, deficit, np.array([1, 2, 3]), 1, q_max_mvar=10.0)
    assert [(c.bus, c.q_mvar) for c in capped] == [(1, 10.0)]
    none = pl.place_capacitors((1, 3), sens, np.zeros(3), np.array([1, 2, 3]), 2, q_max_mvar=1.0)
    assert none == ()


def test_uncommitted_units_are_the_zero_dispatch_buses() -> None:
    g = pn.case118().gen
    expect = {int(b) + 1 for b, grp in g.groupby("bus") if (grp.p_mw == 0).all()}
    assert set(uncommitted_buses(pn.case118())) == expect and len(expect) == 35
    assert uncommitted_buses(pn.case_illinois200()) == ()


def test_shipped_case118_carries_its_evidence() -> None:
    spec = load_case("case118").spec
    assert set(spec.remove_gen_buses) == set(uncommitted_buses(pn.case118()))
    assert "Accepted" in spec.provenance and "OPF" in spec.provenance
    assert spec.capacitors and spec.oltcs and spec.batteries and spec.substations


def test_dv_dq_matches_pandapower_with_the_probe() -> None:

    from gridresponder.cases.registry import case_from_spec
    from gridresponder.cases.scenarios import get_scenario
    from gridresponder.grid.reference import solve_reference

    spec = replace(load_case("case118").spec, capacitors=(), oltcs=(), batteries=())
    bare = case_from_spec(spec)
    sp = pl.hour_setpoints(bare, 10, 18, get_scenario("case118", "normal"))
    cands = (17, 34, 39)
    sens = pl.dv_dq(spec, cands, sp, 10.0)
    pos = {int(b): k for k, b in enumerate(bare.bus_numbers)}
    for k, b in enumerate(cands):
        assert sens[k, pos[b]] > 0 and sens[k, pos[b]] == sens[k].max()
    # independently: pandapower's own power flow with and without a 10 MVAr shunt at bus 17
    ref = solve_reference(bare, sp)
    assert ref.converged
    probe = case_from_spec(replace(spec, capacitors=(CapacitorSpec("p", 17, 10.0),)))
    on = solve_reference(probe, sp.with_(cap_on=np.array([True])))
    np.testing.assert_allclose((on.vm_pu - ref.vm_pu) / 10.0, sens[0], atol=1e-8)


def test_reactor_cover_by_hand() -> None:
    # the capacitor example mirrored: excess above the band, drop per MVAr absorbed
    drop = np.array([[0.002, 0.0015, 0.0], [0.0, 0.0, 0.001]])  # pu per MVAr
    excess = np.array([0.02, 0.03, 0.005])  # pu
    reac = pl.place_reactors((1, 3), drop, excess, np.array([1, 2, 3]), 2, q_max_mvar=100.0)
    assert [(c.name, c.bus, c.q_mvar) for c in reac] == [
        ("Reactor 1", 1, -20.0),
        ("Reactor 3", 3, -5.0),
    ]
    assert (
        pl.place_reactors((1, 3), drop, np.zeros(3), np.array([1, 2, 3]), 2, q_max_mvar=1.0) == ()
    )


def test_a_reactor_probe_gives_the_drop_pandapower_solves() -> None:
    from gridresponder.cases.registry import case_from_spec
    from gridresponder.cases.scenarios import get_scenario
    from gridresponder.grid.reference import solve_reference

    spec = replace(load_case("case118").spec, capacitors=(), oltcs=(), batteries=())
    bare = case_from_spec(spec)
    sp = pl.hour_setpoints(bare, 10, 3, get_scenario("case118", "normal"))
    drop = pl.dv_dq(spec, (17, 34), sp, -10.0)
    pos = {int(b): k for k, b in enumerate(bare.bus_numbers)}
    assert drop[0, pos[17]] > 0 and drop[0, pos[17]] == drop[0].max()
    # independently: pandapower's power flow with a 10 MVAr reactor switched in at bus 17
    ref = solve_reference(bare, sp)
    probe = case_from_spec(replace(spec, capacitors=(CapacitorSpec("r", 17, -10.0),)))
    on = solve_reference(probe, sp.with_(cap_on=np.array([True])))
    assert on.vm_pu[pos[17]] < ref.vm_pu[pos[17]] - 1e-3  # it absorbs: the bus drops
    assert float(probe.net.shunt.q_mvar.iloc[-1]) == 10.0  # pandapower counts Q drawn as > 0
    np.testing.assert_allclose((ref.vm_pu - on.vm_pu) / 10.0, drop[0], atol=1e-8)


def test_reactors_cover_the_buses_a_high_night_takes_above_the_band() -> None:
    from gridresponder.cases.registry import case_from_spec
    from gridresponder.cases.scenarios import get_scenario
    from gridresponder.cases.spec import CaseSpec, ProfileSpec
    from gridresponder.grid.reference import solve_reference

    # case14 with every generator held at 1.065 pu: at light load the load buses run high
    gens = ((1, 1.065), (2, 1.065), (3, 1.065), (6, 1.065), (8, 1.065))
    spec = CaseSpec(name="case14", base="case14", vm_setpoints=gens,
                    profile=ProfileSpec(0.4, 0.8, 0.0))  # fmt: skip
    case, normal = case_from_spec(spec), get_scenario("case14", "normal")
    nc = pl.no_control(case, (4,), normal, 0.01)
    assert nc.over.sum() > 0
    kw = {"q_max_mvar": 50.0, "probe_mvar": 10.0, "scenario": normal}
    reactors = pl.reactor_cover(spec, case, nc, 0.01, 3, **kw)
    assert reactors and all(r.q_mvar < 0 and r.name == f"Reactor {r.bus}" for r in reactors)
    pos = {int(b): k for k, b in enumerate(case.bus_numbers)}
    regulated = {b for b, _ in gens}
    assert all(nc.over[pos[r.bus]] > 0 and r.bus not in regulated for r in reactors)
    # independently, pandapower at the highest hour: switched in, they pull the top down
    sp = pl.hour_setpoints(case, *nc.highest, normal)
    with_r = case_from_spec(replace(spec, capacitors=reactors))
    off = solve_reference(with_r, sp.with_(cap_on=np.zeros(len(reactors), dtype=bool)))
    on = solve_reference(with_r, sp.with_(cap_on=np.ones(len(reactors), dtype=bool)))
    free = [k for b, k in pos.items() if b not in regulated]
    assert on.vm_pu[free].max() < off.vm_pu[free].max() - 0.005
    assert pl.reactor_cover(spec, case, nc, 0.01, 0, **kw) == ()


def test_bad_config_is_one_line() -> None:
    with pytest.raises(InputError, match="load_min"):
        GenerateConfig(load_min=2.0, load_max=1.0).validate()
    with pytest.raises(InputError, match="device counts"):
        GenerateConfig(n_capacitors=-1).validate()
    with pytest.raises(InputError, match="device counts"):
        GenerateConfig(n_reactors=-1).validate()


def test_the_opf_insets_step_down_from_the_margin_then_widen_the_band() -> None:
    assert pl.opf_insets(0.015) == (0.015, 0.0125, 0.01, 0.0075, 0.005, 0.0025, 0.0, -0.01, -0.02)
    assert pl.opf_insets(0.004) == (0.004, 0.0015, 0.0, -0.01, -0.02)  # then the band itself
    assert pl.opf_insets(0.0) == (0.0, -0.01, -0.02)


def _reference_opf(net, lo: float, hi: float, *, ratings: bool = True):
    """pandapower's OPF at light load (x0.6) within [lo, hi]: the net solved, or None."""
    import copy
    import math
    import warnings

    import pandapower as pp

    ref = copy.deepcopy(net)
    ref.load[["p_mw", "q_mvar"]] *= 0.6
    ref.gen["p_mw"] *= 0.6
    ref.gen["vm_pu"] = ref.gen.vm_pu.clip(0.96, 1.04)
    ref.ext_grid["vm_pu"] = ref.ext_grid.vm_pu.clip(0.96, 1.04)
    ref.bus["min_vm_pu"], ref.bus["max_vm_pu"] = lo, hi
    if not ratings:
        ref.line["max_loading_percent"] = math.inf
        ref.trafo["max_loading_percent"] = math.inf
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            pp.runopp(ref, numba=False, verbose=False)
        except pp.optimal_powerflow.OPFNotConverged:
            return None
    return ref


def _generator_voltages(ref) -> list[tuple[int, float]]:
    buses = [*ref.gen.bus[ref.gen.in_service], *ref.ext_grid.bus]
    return sorted((int(b) + 1, round(float(ref.res_bus.vm_pu.at[b]), 4)) for b in buses)


def test_a_margin_the_opf_cannot_hold_falls_back_to_the_first_inset_that_converges() -> None:
    from gridresponder.cases.registry import case_from_spec
    from gridresponder.cases.spec import CaseSpec, ProfileSpec

    spec = CaseSpec(name="c14", base="case14", remove_gen_buses=uncommitted_buses(pn.case14()),
                    profile=ProfileSpec(0.6, 1.3, 0.05))  # fmt: skip
    opf = pl.opf_setpoints(spec, 0.01)
    # independently: pandapower's OPF on the same light-load grid, inset by inset
    net = case_from_spec(spec).copy_net()
    for inset in pl.opf_insets(0.01):
        ref = _reference_opf(net, 0.95 + inset, 1.05 - inset)
        if ref is not None:
            break
    assert ref is not None and inset < 0.01  # case14 cannot hold [0.96, 1.04]
    assert opf.converged and opf.inset_pu == inset and opf.branch_limits
    assert opf.band_pu == pytest.approx((0.95 + inset, 1.05 - inset))
    assert list(opf.vm_setpoints) == _generator_voltages(ref)
    assert opf.cost == pytest.approx(float(ref.res_cost))


def test_branch_ratings_are_dropped_when_no_rated_band_converges(monkeypatch) -> None:
    from gridresponder.cases.registry import case_from_spec
    from gridresponder.cases.spec import CaseSpec, ProfileSpec

    def overloaded(spec):  # every line rated at 1 % of its ampacity: no dispatch meets that
        case = case_from_spec(spec)
        case.net.line["max_loading_percent"] = 1.0
        return case

    monkeypatch.setattr(pl, "case_from_spec", overloaded)
    spec = CaseSpec(name="c30", base="case30", profile=ProfileSpec(0.6, 1.3, 0.05))
    opf = pl.opf_setpoints(spec, 0.01)
    assert opf.converged and not opf.branch_limits and opf.inset_pu == 0.01
    net = overloaded(spec).copy_net()
    insets = pl.opf_insets(0.01)
    assert all(_reference_opf(net, 0.95 + x, 1.05 - x) is None for x in insets)
    ref = _reference_opf(net, 0.96, 1.04, ratings=False)
    assert ref is not None and list(opf.vm_setpoints) == _generator_voltages(ref)
