"""RID.md §8.2 (augmented WSCC-9) and §8.3 (IEEE RTS-24 UC1 / UC2) structural findings.

Names use the case's own 1-based bus numbers (pandapower index + 1).
"""

from __future__ import annotations

import numpy as np
import pandapower as pp
import pandapower.networks as pn
import pytest

from gridresponder.rid.analysis import rid_after_loss, rid_analyze
from gridresponder.rid.from_pandapower import (
    internal_branch,
    internal_bus,
    operating_point_from_pandapower,
    solve_pandapower,
)
from gridresponder.rid.psi import Controller, State, build_psi, violated_buses
from gridresponder.rid.roles import criticality_index


def ib(net: pp.pandapowerNet, bus_number: int) -> int:
    return int(internal_bus(net, bus_number - 1)[0])


# --------------------------------------------------------------------------- §8.2 WSCC-9
def wscc9(load_scale: float) -> pp.pandapowerNet:
    net = pn.case9()
    net.gen = net.gen.drop(net.gen.index[net.gen.bus == 2])  # G3 -> PQ battery at bus 3
    pp.create_sgen(net, 2, p_mw=85.0, q_mvar=0.0, name="Battery 1")
    net.load[["p_mw", "q_mvar"]] *= load_scale
    solve_pandapower(net)
    return net


def wscc9_psi(net: pp.pandapowerNet):  # noqa: ANN201
    op = operating_point_from_pandapower(net)
    ctr = [
        Controller("Capacitor 1", "q", ib(net, 7)),  # constant-Q injection
        Controller("Capacitor 2", "q", ib(net, 9)),
        Controller("Battery 1:P", "p", ib(net, 3)),
        Controller("Battery 1:Q", "q", ib(net, 3)),
    ]
    vb = violated_buses(op, 0.95, 1.05)
    sts = [State(f"V{int(op.bus_ids[b]) + 1}", "v", int(b)) for b in vb]
    return build_psi(op, ctr, sts)


def test_wscc9_x13_dos_battery1() -> None:
    P = wscc9_psi(wscc9(1.3))
    assert P.state_names == ("V5", "V9")
    before = rid_analyze(P.psi, P.controller_names, P.state_names)
    assert set(before.essential) == {"Capacitor 2", "Battery 1:Q"}
    assert before.critical == ()
    assert before.fully_controllable
    d = rid_after_loss(P.psi, P.controller_names, ["Battery 1"], P.state_names)
    assert d.lost == ("Battery 1:P", "Battery 1:Q")
    assert d.after.critical == ("Capacitor 1", "Capacitor 2")
    assert not d.controllability_lost
    assert d.redundant_to_essential == ("Capacitor 1",)
    assert d.essential_to_critical == ("Capacitor 2",)


def test_wscc9_x14_everything_critical() -> None:
    P = wscc9_psi(wscc9(1.4))
    assert P.state_names == ("V5", "V7", "V9")
    before = rid_analyze(P.psi, P.controller_names, P.state_names)
    assert set(before.critical) == {"Capacitor 1", "Capacitor 2", "Battery 1:Q"}
    d = rid_after_loss(P.psi, P.controller_names, ["Battery 1"], P.state_names)
    assert d.after.critical == ("Capacitor 1", "Capacitor 2")
    assert not d.after.fully_controllable and d.after.rank == 2


def test_wscc9_battery_pv_makes_caps_critical_before() -> None:
    """§8.2 condition 2: a PV battery has a zero dV/dQ column (ineffective Q)."""
    net = pn.case9()
    net.load[["p_mw", "q_mvar"]] *= 1.4
    solve_pandapower(net)  # G3 still PV at bus 3
    P = wscc9_psi(net)
    assert P.state_names == ("V5", "V9")  # condition 1: at least 2 violated buses
    r = rid_analyze(P.psi, P.controller_names, P.state_names)
    assert "Battery 1:Q" in r.ineffective
    assert set(r.critical) == {"Capacitor 1", "Capacitor 2"}


# --------------------------------------------------------------------------- §8.3 RTS-24
def rts24(*, gen22_out: bool = False, q_setup: str | None = None) -> pp.pandapowerNet:
    net = pn.case24_ieee_rts()
    t = net.trafo.index[(net.trafo.hv_bus == 23) & (net.trafo.lv_bus == 2)]
    net.trafo.loc[t, "in_service"] = False  # transformer 3-24 out
    if gen22_out:
        net.gen.loc[net.gen.bus == 21, "in_service"] = False
    if q_setup is not None:
        # pandapower's RTS-24 units at 1, 2, 7, 23 hit their small Q limits; the paper's
        # setting has them regulating (capacitor 7 sits at a PV bus, RID.md §8.3)
        for b in (1, 2, 7, 23):
            net.gen.loc[net.gen.bus == b - 1, ["min_q_mvar", "max_q_mvar"]] = (-999.0, 999.0)
        if q_setup == "16PQ":
            net.gen.loc[net.gen.bus == 15, "max_q_mvar"] = 50.0  # bus 16 at its Q limit
    solve_pandapower(net)
    return net


def line(net: pp.pandapowerNet, a: int, b: int) -> int:
    fb, tb = net.line.from_bus, net.line.to_bus
    sel = ((fb == a - 1) & (tb == b - 1)) | ((fb == b - 1) & (tb == a - 1))
    return int(internal_branch(net, "line", net.line.index[sel][0])[0])


@pytest.fixture(scope="module")
def uc1():  # noqa: ANN201
    net = rts24()
    op = operating_point_from_pandapower(net)
    ctr = [Controller(f"B{b}:P", "p", ib(net, b)) for b in (2, 13, 21, 22)]
    sts = [State("F14-16", "flow", line(net, 14, 16)), State("F6-10", "flow", line(net, 6, 10))]
    return net, op, ctr, sts


@pytest.mark.parametrize("slack", [19, 20])
def test_uc1_dc_slack_19_20(uc1, slack: int) -> None:  # noqa: ANN001
    net, op, ctr, sts = uc1
    P = build_psi(op, ctr, sts, slack=ib(net, slack))
    for piv in ("complete", "partial"):
        r = rid_analyze(P.psi, P.controller_names, P.state_names, pivoting=piv)
        assert r.essential == ("B2:P", "B13:P")
        assert r.critical == ("B2:P",)
    # Wheatstone bridge: PTDF(6-10) = 0 exactly for injections inside the 230-kV area
    assert np.all(np.abs(P.psi[1, 1:]) < 1e-12)
    np.testing.assert_allclose(P.psi[0, 2], P.psi[0, 3])  # B21 ∥ B22 behind bus 16


@pytest.mark.parametrize(
    ("slack", "essential", "ineffective"),
    [(13, ("B21:P", "B2:P"), ("B13:P",)), (23, ("B2:P", "B21:P"), ()), (14, ("B21:P", "B2:P"), ())],
)
def test_uc1_dc_other_slacks(uc1, slack, essential, ineffective) -> None:  # noqa: ANN001
    net, op, ctr, sts = uc1
    P = build_psi(op, ctr, sts, slack=ib(net, slack))
    r = rid_analyze(P.psi, P.controller_names, P.state_names)
    assert r.essential == essential
    assert r.critical == ("B2:P",)
    assert r.ineffective == ineffective


def test_uc1_distributed_slack_breaks_bridge(uc1) -> None:  # noqa: ANN001
    net, op, ctr, sts = uc1
    w = np.zeros(op.nb)
    for _, g in net.gen[net.gen.in_service].iterrows():
        w[ib(net, int(g.bus) + 1)] += float(g.max_p_mw)
    P = build_psi(op, ctr, sts, slack_weights=w)
    r = rid_analyze(P.psi, P.controller_names, P.state_names)
    assert r.critical == ()


def test_uc1_ac_practical(uc1) -> None:  # noqa: ANN001
    net, op, ctr, sts = uc1
    P = build_psi(op, ctr, sts, flow_model="ac")
    assert rid_analyze(P.psi, P.controller_names, P.state_names, mode="practical").critical == (
        "B2:P",
    )
    kappa = criticality_index(P.psi)
    assert kappa[0] < 1e-2


def uc2_psi(net: pp.pandapowerNet):  # noqa: ANN201
    op = operating_point_from_pandapower(net)
    ctr, names = [], []
    for b in (6, 7, 10, 11, 11, 13, 14, 15, 16, 19):  # two capacitors at bus 11
        nm = f"C{b}" if f"C{b}" not in names else f"C{b}b"
        names.append(nm)
        ctr.append(Controller(nm, "q", ib(net, b)))
    sts = [State(f"V{b}", "v", ib(net, b)) for b in (3, 6, 10, 15)]
    return op, build_psi(op, ctr, sts)


@pytest.mark.parametrize("mode", ["exact", "practical"])
def test_uc2_capacitors_bus16_pq(mode: str) -> None:
    op, P = uc2_psi(rts24(gen22_out=True, q_setup="16PQ"))
    pv = set((op.bus_ids[op.pv] + 1).tolist())
    assert 15 not in pv and 16 not in pv and 7 in pv  # 15, 16 at Q limits (PQ)
    r = rid_analyze(P.psi, P.controller_names, P.state_names, mode=mode)
    assert r.essential == ("C6", "C10", "C15", "C11")
    assert r.critical == ("C6", "C10")
    assert {"C7", "C13", "C14"} <= set(r.ineffective)


def test_uc2_capacitors_bus16_pv() -> None:
    _, P = uc2_psi(rts24(gen22_out=True, q_setup="16PV"))
    r = rid_analyze(P.psi, P.controller_names, P.state_names)
    assert r.essential == ("C6", "C10", "C15", "C11")
    assert r.critical == ("C6", "C10", "C15")
    assert "C16" in r.ineffective
