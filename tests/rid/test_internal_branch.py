"""Branch indices into pandapower's internal arrays when some branch is out of service."""

import numpy as np
import pandapower as pp

from gridresponder.cases import load_case
from gridresponder.grid import Setpoints
from gridresponder.grid.reference import apply_to_net
from gridresponder.rid.case_rid import rid_for_case
from gridresponder.rid.from_pandapower import internal_branch, internal_bus


def test_internal_index_skips_out_of_service_branches():
    case = load_case("ieee24")
    out_trafo, out_line = case.oltcs[0].trafo_index, int(case.net.line.index[3])
    sp = Setpoints.neutral(case).with_(
        outages=frozenset({("trafo", out_trafo), ("line", out_line)})
    )
    net = apply_to_net(case, sp)
    pp.runpp(net, numba=False)
    ppci = net._ppc["internal"]["branch"]
    for element, (a, b) in (("line", ("from_bus", "to_bus")), ("trafo", ("hv_bus", "lv_bus"))):
        ks = internal_branch(net, element, net[element].index.to_numpy())
        for idx, k in zip(net[element].index, ks, strict=True):
            if not net[element].in_service.at[idx]:
                assert k == -1
                continue
            f = internal_bus(net, int(net[element].at[idx, a]))[0]
            t = internal_bus(net, int(net[element].at[idx, b]))[0]
            assert {int(ppci[k, 0].real), int(ppci[k, 1].real)} == {int(f), int(t)}
    assert np.count_nonzero(internal_branch(net, "trafo", net.trafo.index.to_numpy()) < 0) == 1


def test_rid_with_taps_under_uc1_leaves_out_the_tripped_transformer():
    r = rid_for_case(load_case("ieee24"), "uc1", include_taps=True)
    names = set(r.psi.controller_names)
    assert "OLTC 24-3" not in names
    assert {"OLTC 11-9", "OLTC 12-9", "OLTC 11-10", "OLTC 12-10"} <= names
