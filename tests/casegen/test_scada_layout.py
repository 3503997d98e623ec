"""The SCADA layout of generated cases: substations and the WAN tree."""

from __future__ import annotations

import pytest

from gridresponder.casegen.scada_layout import substations, wan_uplinks
from gridresponder.cases import load_case
from gridresponder.errors import InputError


@pytest.mark.parametrize("name", ["case118", "illinois200", "ieee24"])
def test_substations_partition_the_buses(name: str) -> None:
    case = load_case(name)
    subs = substations(case, 8)
    buses = [b for _, group in subs for b in group]
    assert sorted(buses) == sorted(int(b) for b in case.bus_numbers)  # each bus exactly once
    assert max(len(g) for _, g in subs) <= 12  # 1.5 x 8 after folding small groups in
    net = case.net
    of = {b: k for k, (_, g) in enumerate(subs) for b in g}
    for hv, lv in zip(net.trafo.hv_bus, net.trafo.lv_bus, strict=True):
        assert of[int(hv) + 1] == of[int(lv) + 1]  # a transformer's two ends are one site
    with pytest.raises(InputError, match="substation_buses"):
        substations(case, 0)


def test_the_wan_tree_follows_the_grid_from_the_slack_substation() -> None:
    wscc9 = load_case("wscc9")
    # by hand: A = {1, 4} holds the slack, B = {2, 8}, C = {3, 6}; buses 5, 7, 9 are in no
    # substation and join A-C (Lines 4-5, 5-6), C-B (6-7, 7-8) and B-A (8-9, 9-4): both B
    # and C are one hop from A
    assert dict(wan_uplinks(wscc9, wscc9.spec.substations)) == {"B": "A", "C": "A"}
    for name in ("case118", "illinois200"):  # the shipped tables are the procedure's
        case = load_case(name)
        assert wan_uplinks(case, case.spec.substations) == case.spec.wan_uplinks
