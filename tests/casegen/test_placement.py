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


@pytest.mark.parametrize("name", ["case118", "illinois200", "ieee24"])
def test_substations_partition_the_buses(name: str) -> None:
    case = load_case(name)
    subs = pl.substations(case, 8)
    buses = [b for _, group in subs for b in group]
    assert sorted(buses) == sorted(int(b) for b in case.bus_numbers)  # each bus exactly once
    assert max(len(g) for _, g in subs) <= 12  # 1.5 x 8 after folding small groups in
    net = case.net
    of = {b: k for k, (_, g) in enumerate(subs) for b in g}
    for hv, lv in zip(net.trafo.hv_bus, net.trafo.lv_bus, strict=True):
        assert of[int(hv) + 1] == of[int(lv) + 1]  # a transformer's two ends are one site
    with pytest.raises(InputError, match="substation_buses"):
        pl.substations(case, 0)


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


def test_bad_config_is_one_line() -> None:
    with pytest.raises(InputError, match="load_min"):
        GenerateConfig(load_min=2.0, load_max=1.0).validate()
    with pytest.raises(InputError, match="device counts"):
        GenerateConfig(n_capacitors=-1).validate()
