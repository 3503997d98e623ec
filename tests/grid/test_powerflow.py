"""The engine against pandapower.runpp, the reference solver."""

import numpy as np
import pytest

from gridresponder.cases import load_case
from gridresponder.errors import InputError
from gridresponder.grid import PowerFlow, Setpoints
from gridresponder.grid.bench import random_setpoints
from gridresponder.grid.reference import solve_reference

# (random points, of which at least this many must converge and be compared): ≥ 200 in all;
# the generated cases have fixed transformer taps, line charging on transformers and a slack
# angle other than 0 (case118: 30°), which the engine must all convert as pandapower does
N_PER_CASE = {"wscc9": (200, 90), "ieee24": (130, 110), "case118": (16, 8), "illinois200": (16, 8)}


def _random_case_points(case, n, rng):
    base = Setpoints.neutral(case)
    branches = [("line", int(i)) for i in case.net.line.index] + [
        ("trafo", int(i)) for i in case.net.trafo.index
    ]
    gens = [("gen", int(i)) for i in case.net.gen.index[case.net.gen.in_service]]
    out = []
    for k, sp in enumerate(random_setpoints(case, n, rng)):
        sp = sp.with_(
            tap_pos=rng.integers(-16, 17, len(case.oltcs)),
            gen_p_mw=base.gen_p_mw * rng.uniform(0.7, 1.1),
        )
        if k % 3 == 1:
            sp = sp.with_(outages=frozenset({branches[rng.integers(len(branches))]}))
        elif k % 3 == 2 and gens:
            pair = {gens[rng.integers(len(gens))], branches[rng.integers(len(branches))]}
            sp = sp.with_(outages=frozenset(pair))
        out.append(sp)
    return out


@pytest.mark.parametrize("name", sorted(N_PER_CASE))
def test_engine_matches_pandapower(name):
    case = load_case(name)
    rng = np.random.default_rng(42)
    pf = PowerFlow(case)
    compared = 0
    n_points, n_compared = N_PER_CASE[name]
    for sp in _random_case_points(case, n_points, rng):
        a = pf.solve(sp)
        b = solve_reference(case, sp)
        if b.converged and np.isnan(b.vm_pu).any():  # pandapower de-energized an island
            assert not a.converged and a.islanded, sp.outages
            continue
        assert a.converged == b.converged, sp.outages
        if not a.converged:
            assert np.all(np.isnan(a.vm_pu))
            continue
        compared += 1
        np.testing.assert_allclose(a.vm_pu, b.vm_pu, atol=1e-6, rtol=0)
        np.testing.assert_allclose(a.va_degree, b.va_degree, atol=1e-4, rtol=0)
        assert abs(a.losses_mw - b.losses_mw) <= 1e-4
        np.testing.assert_allclose(a.i_ka, b.i_ka, atol=1e-6, rtol=1e-7)  # 37 kA at 13.8 kV
        np.testing.assert_allclose(a.loading_percent, b.loading_percent, atol=1e-4, rtol=0)
        np.testing.assert_allclose(a.p_from_mw, b.p_from_mw, atol=1e-4, rtol=0)
        assert a.load_mw == pytest.approx(b.load_mw)
    assert compared >= n_compared


def test_losses_equal_injection_surplus():
    """Physics invariant: generation − load = branch losses (no shunt conductance here)."""
    case = load_case("ieee24")
    pf = PowerFlow(case)
    sp = Setpoints.neutral(case)
    r = pf.solve(sp)
    ref_net = __import__("gridresponder.grid.reference", fromlist=["apply_to_net"]).apply_to_net(
        case, sp
    )
    import pandapower as pp

    pp.runpp(ref_net, numba=False)
    # pandapower's res_bus.p_mw is the net consumption at each bus: its sum is minus the losses
    assert r.losses_mw == pytest.approx(-ref_net.res_bus.p_mw.sum(), abs=1e-5)
    assert r.losses_mw > 0


def test_divergence_is_data_not_exception():
    case = load_case("wscc9")
    pf = PowerFlow(case)
    base = Setpoints.neutral(case)
    scale, converged = 1.0, True
    for _ in range(12):
        scale *= 1.5
        r = pf.solve(
            base.with_(load_p_mw=base.load_p_mw * scale, load_q_mvar=base.load_q_mvar * scale)
        )
        converged = r.converged
        if not converged:
            break
    assert not converged
    assert np.isnan(r.losses_mw) and np.all(np.isnan(r.loading_percent))
    # and the engine recovers at a normal point afterwards
    assert pf.solve(base).converged


def test_islanding_outage_is_a_diverged_result():
    case = load_case("wscc9")
    oltc = case.oltcs[0]
    r = PowerFlow(case).solve(
        Setpoints.neutral(case).with_(outages=frozenset({("trafo", oltc.trafo_index)}))
    )
    assert not r.converged and r.islanded


def test_outage_cleared_restores_base():
    case = load_case("ieee24")
    pf = PowerFlow(case)
    base = Setpoints.neutral(case)
    before = pf.solve(base).vm_pu.copy()
    t = case.oltcs[0].trafo_index
    out = pf.solve(base.with_(outages=frozenset({("trafo", t)})))
    assert out.converged and out.i_ka[len(case.net.line) + 0] == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_allclose(pf.solve(base).vm_pu, before, atol=1e-10)


def test_bad_setpoints_raise_input_error():
    case = load_case("wscc9")
    pf = PowerFlow(case)
    base = Setpoints.neutral(case)
    with pytest.raises(InputError, match=r"OLTC 1-4: tap position 17 outside \[-16, 16\]"):
        pf.solve(base.with_(tap_pos=np.array([17, 0, 0])))
    with pytest.raises(InputError, match=r"setpoints.cap_on: expected shape \(2,\)"):
        pf.solve(base.with_(cap_on=np.zeros(3, dtype=bool)))
    with pytest.raises(InputError, match="outage of unknown element kind 'bus'"):
        pf.solve(base.with_(outages=frozenset({("bus", 1)})))


def test_to_dict_shape():
    case = load_case("wscc9")
    d = PowerFlow(case).solve(Setpoints.neutral(case)).to_dict()
    assert set(d) == {"converged", "buses", "branches", "losses_mw", "load_mw"}
    assert [b["bus"] for b in d["buses"]] == list(range(1, 10))
    assert {"name", "from_bus", "to_bus", "i_ka", "loading_percent", "p_from_mw"} == set(
        d["branches"][0]
    )
    assert {b["name"] for b in d["branches"]} >= {"OLTC 1-4", "OLTC 2-8", "OLTC 3-6"}


def test_resistive_shunts_draw_power_and_the_balance_losses_leave_it_out() -> None:
    import dataclasses

    import pandapower as pp

    from gridresponder.grid.batch import BatchPowerFlow
    from gridresponder.grid.reference import apply_to_net

    base = load_case("wscc9")
    net = base.copy_net()  # the registry caches its cases: never mutate one
    # two resistive shunts, one rated at another voltage than its bus (a (230/220)² scale)
    pp.create_shunt(net, bus=int(net.bus.index[4]), q_mvar=0.0, p_mw=3.0)
    pp.create_shunt(net, bus=int(net.bus.index[6]), q_mvar=-2.0, p_mw=1.5,
                    vn_kv=float(net.bus.vn_kv.iloc[6]) * 220 / 230)  # fmt: skip
    case = dataclasses.replace(base, net=net)
    sp = Setpoints.neutral(case)
    flow = PowerFlow(case)
    res = flow.solve(sp)
    lists = [x.tolist() for x in (sp.tap_pos, sp.cap_on, sp.battery_p_mw, sp.battery_q_mvar,
                                  sp.load_p_mw, sp.load_q_mvar, sp.gen_p_mw)]  # fmt: skip
    _, lean_losses = flow.solve_lean(*lists, sgen_p_mw=sp.sgen_p_mw.tolist())
    # the reference: pandapower's own Newton on the same network at neutral settings
    ref = apply_to_net(case, sp)
    pp.runpp(ref, tolerance_mva=1e-10, numba=False, init="flat")
    branch_mw = float(ref.res_line.pl_mw.sum() + ref.res_trafo.pl_mw.sum())
    shunt_mw = float(ref.res_shunt.p_mw.sum())
    assert shunt_mw > 4.0  # they draw: without their term the losses would be this much off
    np.testing.assert_allclose(res.vm_pu, ref.res_bus.vm_pu.to_numpy(), atol=1e-8)
    assert res.losses_mw == pytest.approx(branch_mw, abs=1e-6)
    assert lean_losses == pytest.approx(branch_mw, abs=1e-3)  # float32 injections
    n = 2
    sol = BatchPowerFlow(case, n).solve(
        None,
        np.zeros((n, len(case.capacitors) + len(case.oltcs))),
        np.zeros((n, len(case.batteries))),
        np.tile(sp.load_p_mw, (n, 1)).astype(np.float32),
        np.tile(sp.load_q_mvar, (n, 1)).astype(np.float32),
        np.tile(sp.gen_p_mw, (n, 1)).astype(np.float32),
        np.tile(sp.sgen_p_mw, (n, 1)).astype(np.float32),
        [frozenset()] * n,
    )
    np.testing.assert_allclose(sol.losses_mw, branch_mw, atol=1e-3)
