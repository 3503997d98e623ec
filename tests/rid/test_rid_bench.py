"""Scale benchmark: a quick case118 variant in the normal suite, PEGASE marked slow."""

from __future__ import annotations

import pandapower as pp
import pandapower.networks as pn
import pytest

from gridresponder.rid.bench import bench_case, bench_rid, candidate_controllers, worst_buses
from gridresponder.rid.from_pandapower import operating_point_from_pandapower
from gridresponder.rid.matroid import matroid_roles
from gridresponder.rid.psi import build_psi
from gridresponder.rid.roles import roles


def test_bench_case118_quick() -> None:
    res = bench_case("case118", n_states=300, mode="exact")
    assert res.n_controllers > 50
    assert 0 < res.rank <= res.n_states
    assert res.total_s < 5.0


def test_case118_roles_practical_mode() -> None:
    """Full-network AC Ψ: exact mode is ill-posed (graded spectrum), practical is stable.

    In practical mode the P–W zero test (ztol = 1e-3 on Ĉ) is coarser than the §5 rank test,
    so every matroid coloop is P–W critical, and complete / partial pivoting agree.
    """
    net = pn.case118()
    pp.runpp(net, enforce_q_lims=True, numba=False)
    op = operating_point_from_pandapower(net)
    P = build_psi(op, candidate_controllers(net, op), worst_buses(op, 300))
    comp = roles(P.psi, mode="practical")
    part = roles(P.psi, mode="practical", pivoting="partial")
    mat = matroid_roles(P.psi, mode="practical")
    assert comp.rank == part.rank == mat.rank
    assert comp.critical == part.critical
    assert set(mat.critical) <= set(comp.critical)


def test_bench_unknown_case() -> None:
    with pytest.raises(ValueError):
        bench_case("case_does_not_exist")


@pytest.mark.slow
def test_bench_pegase_under_10s() -> None:
    for res in bench_rid(("case2869pegase", "case9241pegase"), mode="exact"):
        assert res.n_states == 300
        assert res.total_s < 10.0, res


def test_bench_rid_json_small() -> None:
    import json

    from gridresponder.rid.bench import bench_rid_json

    out = bench_rid_json(("case9",), n_states=3, paper_cases=True)
    json.dumps(out)
    assert out["cases"][0]["case"] == "case9"
    crit = {(p["case"], p["scenario"]): p["critical"] for p in out["paper"]}
    assert crit[("wscc9", "dos-battery1")] == ["Capacitor 1", "Capacitor 2"]
    assert crit[("ieee24-rid", "uc1")] == ["Battery 2"]
