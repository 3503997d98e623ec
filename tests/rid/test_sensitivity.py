"""RID.md §7 'sens' row: every sensitivity against central finite differences of a FULL AC
power flow (pandapower runpp, tolerance_mva=1e-10, Q limits enforced)."""

from __future__ import annotations

import copy
from collections.abc import Callable

import numpy as np
import pandapower as pp
import pandapower.networks as pn
import pytest
from pandapower.pypower.idx_brch import BR_B, BR_R, BR_X, TAP
from pandapower.pypower.makePTDF import makePTDF

from gridresponder.rid.from_pandapower import (
    internal_branch,
    operating_point_from_pandapower,
    solve_pandapower,
)
from gridresponder.rid.sensitivity import (
    dpf_dp_ac,
    dpf_dq_ac,
    dvdp,
    dvdq,
    dvdq_schur,
    dvdtap,
    dvdvset,
    factorize,
    jacobian,
    ptdf_dc,
)

CASES = {"case9": pn.case9, "case24": pn.case24_ieee_rts}


@pytest.fixture(scope="module", params=list(CASES))
def solved(request: pytest.FixtureRequest) -> pp.pandapowerNet:
    net = CASES[request.param]()
    solve_pandapower(net)
    return net


def vm_after(net: pp.pandapowerNet, mutate: Callable[[pp.pandapowerNet], None]) -> np.ndarray:
    n2 = copy.deepcopy(net)
    mutate(n2)
    solve_pandapower(n2)
    return n2.res_bus.vm_pu.to_numpy()


def central(net: pp.pandapowerNet, make: Callable[[float], Callable], h: float) -> np.ndarray:
    return (vm_after(net, make(+h)) - vm_after(net, make(-h))) / (2 * h)


def rel_err(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


def test_operating_point_consistent(solved: pp.pandapowerNet) -> None:
    op = operating_point_from_pandapower(solved)
    it = solved._ppc["internal"]
    yf, yt = op.yf_yt()
    assert abs(yf - it["Yf"]).max() < 1e-12
    assert abs(yt - it["Yt"]).max() < 1e-12
    np.testing.assert_allclose(np.abs(op.v), solved.res_bus.vm_pu.to_numpy(), atol=1e-12)
    # the power-flow equations hold at the operating point (P at pv∪pq, Q at pq)
    s_calc = op.v * np.conj(op.ybus @ op.v)
    mis = s_calc - it["Sbus"]
    assert np.max(np.abs(mis.real[op.pvpq])) < 1e-9
    assert np.max(np.abs(mis.imag[op.pq])) < 1e-9
    assert jacobian(op).shape[0] == op.pvpq.size + op.pq.size


def test_case9_matches_matpower_solution() -> None:
    net = pn.case9()
    solve_pandapower(net)
    matpower_vm = [1.0, 1.0, 1.0, 0.987, 0.975, 1.003, 0.986, 0.996, 0.958]  # runpf(case9)
    np.testing.assert_allclose(net.res_bus.vm_pu.to_numpy(), matpower_vm, atol=6e-4)


def test_schur_equals_full_jacobian_block(solved: pp.pandapowerNet) -> None:
    op = operating_point_from_pandapower(solved)
    a = dvdq_schur(op, op.pq, op.pq)
    b = dvdq(op, op.pq, op.pq)
    assert rel_err(a, b) < 1e-10
    # PV / REF columns and rows are exactly zero
    z = dvdq(op, np.concatenate([op.pv, op.ref]), op.pq)
    assert np.all(z == 0.0)


def test_dvdq_fd(solved: pp.pandapowerNet) -> None:
    op = operating_point_from_pandapower(solved)
    buses = op.pq[:3]
    S = dvdq(op, buses, np.arange(op.nb))
    for j, b in enumerate(buses):
        pb = int(op.bus_ids[b])

        def make(dq: float, pb: int = pb) -> Callable:
            return lambda n: pp.create_sgen(n, pb, p_mw=0.0, q_mvar=dq)

        fd = central(solved, make, 0.5)
        assert rel_err(S[:, j], fd[op.bus_ids]) < 1e-4


def test_dvdp_and_ac_flow_fd(solved: pp.pandapowerNet) -> None:
    op = operating_point_from_pandapower(solved)
    b = int(op.pq[0])
    pb = int(op.bus_ids[b])
    nline = len(solved.line)
    lines = internal_branch(solved, "line", solved.line.index.to_numpy())
    dv = dvdp(op, np.array([b]), np.arange(op.nb))[:, 0]
    dpf = dpf_dp_ac(op, lines, np.array([b]))[:, 0]
    dqf = dpf_dq_ac(op, lines, np.array([b]))[:, 0]
    res = {}
    for kind in ("p", "q"):
        for sgn in (+1, -1):
            n2 = copy.deepcopy(solved)
            kw = {"p_mw": 0.0, "q_mvar": 0.0}
            kw[f"{kind}_{'mw' if kind == 'p' else 'mvar'}"] = sgn * 0.5
            pp.create_sgen(n2, pb, **kw)
            solve_pandapower(n2)
            res[kind, sgn] = (n2.res_bus.vm_pu.to_numpy(), n2.res_line.p_from_mw.to_numpy())
    fd_v = (res["p", 1][0] - res["p", -1][0]) / 1.0
    fd_pf = (res["p", 1][1] - res["p", -1][1]) / 1.0
    fd_qf = (res["q", 1][1] - res["q", -1][1]) / 1.0
    assert rel_err(dv, fd_v[op.bus_ids]) < 1e-4
    assert rel_err(dpf, fd_pf[:nline]) < 1e-4
    assert rel_err(dqf, fd_qf[:nline]) < 1e-4


def test_dvdvset_fd(solved: pp.pandapowerNet) -> None:
    op = operating_point_from_pandapower(solved)
    b = int(op.pv[0])
    gi = solved.gen.index[solved.gen.bus == op.bus_ids[b]]
    S = dvdvset(op, np.array([b]), np.arange(op.nb))[:, 0]

    def make(h: float) -> Callable:
        def f(n: pp.pandapowerNet) -> None:
            n.gen.loc[gi, "vm_pu"] += h

        return f

    fd = central(solved, make, 1e-4)
    assert rel_err(S, fd[op.bus_ids]) < 1e-4


def test_dvdtap_fd() -> None:
    net = pn.case24_ieee_rts()
    solve_pandapower(net)
    op = operating_point_from_pandapower(net)
    ti = net.trafo.index[1]
    k = int(internal_branch(net, "trafo", ti)[0])
    S = dvdtap(op, np.array([k]), np.arange(op.nb))[:, 0]
    runs = []
    for sgn in (+1, -1):
        n2 = copy.deepcopy(net)
        n2.trafo.loc[ti, "tap_step_percent"] += sgn * 1e-2  # Δτ = 1e-4 (tap_pos = 1)
        solve_pandapower(n2)
        br = n2._ppc["internal"]["branch"]
        base = net._ppc["internal"]["branch"]
        for col in (BR_R, BR_X, BR_B):
            np.testing.assert_allclose(np.real(br[:, col]), np.real(base[:, col]), rtol=1e-12)
        runs.append((np.real(br[k, TAP]), n2.res_bus.vm_pu.to_numpy()))
    (t1, v1), (t2, v2) = runs
    assert t1 - t2 == pytest.approx(2e-4, rel=1e-9)
    fd = (v1 - v2) / (t1 - t2)
    assert rel_err(S, fd[op.bus_ids]) < 1e-5


def test_ptdf_matches_pandapower_makeptdf(solved: pp.pandapowerNet) -> None:
    op = operating_point_from_pandapower(solved)
    it = solved._ppc["internal"]
    ref = makePTDF(it["baseMVA"], it["bus"], it["branch"], slack=int(op.ref[0]))
    ours = ptdf_dc(op, np.arange(op.nl), np.arange(op.nb))
    np.testing.assert_allclose(ours, ref, atol=1e-10)
    assert np.all(ours[:, op.ref[0]] == 0)
    # distributed slack: PTDF_w = PTDF_s (I − w 1ᵀ); injections with Σ = 0 are slack-free
    w = np.ones(op.nb) / op.nb
    dist = ptdf_dc(op, np.arange(op.nl), np.arange(op.nb), slack_weights=w)
    np.testing.assert_allclose(dist, ours @ (np.eye(op.nb) - np.outer(w, np.ones(op.nb))))
    assert np.allclose(dist @ w, 0.0)
    other = ptdf_dc(op, np.arange(op.nl), np.arange(op.nb), slack=1)
    np.testing.assert_allclose(other[:, 3] - other[:, 5], ours[:, 3] - ours[:, 5], atol=1e-12)


def test_factor_reuse(solved: pp.pandapowerNet) -> None:
    op = operating_point_from_pandapower(solved)
    fac = factorize(op)
    np.testing.assert_allclose(dvdq(op, op.pq, op.pq, fac), dvdq(op, op.pq, op.pq))


def test_bus_ids_with_non_contiguous_index() -> None:
    net = pn.case9()
    net.bus.index = net.bus.index + 100
    for tab, cols in (("line", ["from_bus", "to_bus"]), ("load", ["bus"]), ("gen", ["bus"]),
                      ("ext_grid", ["bus"])):  # fmt: skip
        getattr(net, tab)[cols] += 100
    solve_pandapower(net)
    op = operating_point_from_pandapower(net)
    assert sorted(op.bus_ids.tolist()) == list(range(100, 109))
    np.testing.assert_allclose(
        np.abs(op.v), net.res_bus.vm_pu.loc[op.bus_ids].to_numpy(), atol=1e-12
    )
