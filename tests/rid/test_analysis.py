"""RidResult / RidDelta by name, device-level roles (T9), and Ψ assembly."""

from __future__ import annotations

import numpy as np
import pandapower.networks as pn
import pytest

from gridresponder.rid.analysis import rid_after_loss, rid_analyze
from gridresponder.rid.from_pandapower import operating_point_from_pandapower, solve_pandapower
from gridresponder.rid.psi import (
    Controller,
    State,
    branch_loading,
    build_psi,
    overloaded_branches,
)
from gridresponder.rid.sensitivity import dpf_dp_ac, dvdq, dvdtap, factorize


def test_t9_battery_device_critical() -> None:
    # states: flow F (row 0), voltage V (row 1); channels B1:P, B1:Q, cap C1 on V, B2:P on F
    psi = np.array([[1.0, 0.0, 0.0, 0.5], [0.0, 2.0, 1.0, 0.0]])
    names = ["B1:P", "B1:Q", "C1", "B2:P"]
    r = rid_analyze(psi, names, ["F", "V"])
    assert r.critical == ()
    assert r.devices.channels["B1"] == ("B1:P", "B1:Q")
    # losing both B1 channels leaves C1 and B2:P, still rank 2 -> B1 not device-critical
    assert "B1" not in r.devices.critical
    assert "B1" in r.devices.essential
    # a battery alone on both blocks: device critical though each channel has a substitute
    psi2 = np.array([[1.0, 0.0, 1.0, 0.0], [0.0, 1.0, 0.0, 1.0], [1.0, 1.0, 0.0, 0.0]])
    names2 = ["B1:P", "B1:Q", "C1", "C2"]
    r2 = rid_analyze(psi2, names2)
    d = rid_after_loss(psi2, names2, ["B1"])
    assert d.controllability_lost == ("B1" in r2.devices.critical)
    assert "B1" in r2.devices.critical


def test_result_by_name_and_dos() -> None:
    A = np.array([[1, 2], [1, 2], [0, 1]], dtype=float)  # T1
    r = rid_analyze(A.T, ["a", "b", "c"], ["x", "y"])
    assert r.essential == ("a", "c")
    assert r.critical == ("c",)
    assert r.substitutes == {"a": ("b",), "c": ()}
    assert r.pivot_states == ("y", "x")
    assert r.groups == (("a", "b"), ("c",))
    assert r.mode == "exact" and r.tolerances.ztol == 1e-8
    d = rid_after_loss(A.T, ["a", "b", "c"], ["a"], ["x", "y"])
    assert d.redundant_to_essential == ("b",)
    assert d.essential_to_critical == ()
    assert d.newly_critical == ("b",)
    assert not d.controllability_lost
    d2 = rid_after_loss(A.T, ["a", "b", "c"], ["c"])
    assert d2.controllability_lost and d2.rank_after == 1


def test_bad_names() -> None:
    with pytest.raises(ValueError):
        rid_analyze(np.eye(2), ["a"])
    with pytest.raises(ValueError):
        rid_analyze(np.eye(2), ["a", "a"])
    with pytest.raises(ValueError):
        rid_after_loss(np.eye(2), ["a", "b"], ["zz"])


def test_build_psi_blocks_case9() -> None:
    net = pn.case9()
    solve_pandapower(net)
    op = operating_point_from_pandapower(net)
    fac = factorize(op)
    ctr = [Controller("P5", "p", 4), Controller("Q7", "q", 6), Controller("G2", "vset", 1)]
    sts = [State("F0", "flow", 2), State("V5", "v", 4), State("V9", "v", 8)]
    dec = build_psi(op, ctr, sts, fac=fac)
    assert dec.psi[0, 1] == 0 and dec.psi[0, 2] == 0 and dec.psi[1, 0] == 0
    np.testing.assert_allclose(dec.psi[1:, 1], dvdq(op, np.array([6]), np.array([4, 8]))[:, 0])
    cpl = build_psi(op, ctr, sts, coupled=True, fac=fac)
    np.testing.assert_allclose(cpl.psi[0, 0], dpf_dp_ac(op, np.array([2]), np.array([4]))[0, 0])
    assert abs(cpl.psi[0, 0]) > 0.1
    np.testing.assert_allclose(cpl.psi[1:, 1:], dec.psi[1:, 1:])
    assert np.all(np.isfinite(cpl.psi))
    assert branch_loading(op).shape == (op.nl,)
    assert overloaded_branches(op, 0.0).size > 0


def test_coupled_tap_flow_direct_term_fd() -> None:
    """Coupled Ψ flow row × its own tap includes the direct ∂P_f/∂τ term."""
    import copy

    import pandapower as pp

    net = pn.case24_ieee_rts()
    solve_pandapower(net)
    op = operating_point_from_pandapower(net)
    k = 33 + 1  # trafo 1 (internal branch)
    P = build_psi(op, [Controller("T", "tap", k)], [State("F", "flow", k)], coupled=True)
    vals = []
    for sgn in (1, -1):
        n2 = copy.deepcopy(net)
        n2.trafo.loc[net.trafo.index[1], "tap_step_percent"] += sgn * 1e-2
        solve_pandapower(n2)
        vals.append(n2.res_trafo.p_hv_mw.iloc[1])
    fd = (vals[0] - vals[1]) / 2e-4
    assert P.psi[0, 0] == pytest.approx(fd, rel=1e-4)
    assert dvdtap(op, np.array([k]), op.pq).shape == (op.pq.size, 1)
    del pp
