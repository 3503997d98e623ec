"""The RID sensitivity heat map: one cell per state and channel, sign in colour and text."""

from __future__ import annotations

import re

from gridresponder.cases import load_case
from gridresponder.hmi.rid_heatmap import sensitivity_svg
from gridresponder.hmi.rid_views import rid_tables
from gridresponder.rid.case_report import case_rid_report
from gridresponder.rid.case_rid import rid_for_case


def test_heat_map_of_a_real_rid_report() -> None:
    report = case_rid_report(rid_for_case(load_case("wscc9"), "dos-battery1", hour=12))
    block = report["sensitivity"]
    n_s, n_c = len(block["states"]), len(block["channels"])
    assert n_s > 0 and n_c > 0 and len(block["values"]) == n_s
    svg = str(sensitivity_svg(report))
    cells = re.findall(r'<g data-state="([^"]+)" data-channel="([^"]+)"', svg)
    assert len(cells) == n_s * n_c and len(set(cells)) == n_s * n_c
    # the strongest cell of each row carries its sign in text, not only in colour
    assert svg.count(">+</text>") + svg.count(">−</text>") >= n_s - sum(
        1 for row in block["values"] if not any(row)
    )
    facts = {r.label for r in rid_tables(report).facts}
    assert "sensitivity" not in facts  # drawn, never dumped as a raw dict


def test_no_block_no_picture() -> None:
    assert sensitivity_svg({}) is None
    assert sensitivity_svg({"sensitivity": {"states": [], "channels": [], "values": []}}) is None
