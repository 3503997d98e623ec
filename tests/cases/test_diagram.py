"""The one-line layout: one place per bus, unique branch ids, geodata or a graph layout."""

from __future__ import annotations

import json

import pytest

from gridresponder.cases import load_case
from gridresponder.cases.diagram import diagram_layout, layout_for


@pytest.mark.parametrize(("name", "n_bus", "n_branch"), [("wscc9", 9, 9), ("ieee24", 24, 38)])
def test_one_place_per_bus_and_branch(name: str, n_bus: int, n_branch: int) -> None:
    case = load_case(name)
    layout = layout_for(name)
    assert layout_for(name) is layout  # computed once per case
    assert [b.bus for b in layout.buses] == [int(b) for b in case.bus_numbers]
    assert len(layout.buses) == n_bus
    ids = [b.id for b in layout.branches]
    assert len(ids) == n_branch == len(set(ids))
    assert ids == [f"line-{i}" for i in case.net.line.index] + [
        f"trafo-{i}" for i in case.net.trafo.index
    ]
    for b in layout.buses:
        assert 0.0 <= b.x <= 1.0 and 0.0 <= b.y <= 1.0
    assert layout.source == "geodata"


def test_positions_follow_the_geodata() -> None:
    case = load_case("wscc9")
    layout = diagram_layout(case)
    geo = {int(i) + 1: json.loads(g)["coordinates"] for i, g in case.net.bus.geo.items()}
    # the left-most, right-most, top and bottom buses are those of the geodata (y flipped)
    xs = {b.bus: b.x for b in layout.buses}
    ys = {b.bus: b.y for b in layout.buses}
    assert min(xs, key=xs.get) == min(geo, key=lambda b: geo[b][0])
    assert max(xs, key=xs.get) == max(geo, key=lambda b: geo[b][0])
    assert min(ys, key=ys.get) == max(geo, key=lambda b: geo[b][1])
    # distances scale uniformly (aspect kept)
    d = lambda p, q: ((p[0] - q[0]) ** 2 + (p[1] - q[1]) ** 2) ** 0.5  # noqa: E731
    ratio = d((xs[1], ys[1]), (xs[2], ys[2])) / d(geo[1], geo[2])
    assert d((xs[3], ys[3]), (xs[9], ys[9])) / d(geo[3], geo[9]) == pytest.approx(ratio)


def test_parallel_lines_are_told_apart() -> None:
    case = load_case("ieee24")
    layout = layout_for("ieee24")
    line = case.net.line
    pairs: dict[frozenset[int], list[int]] = {}
    for i, row in line.iterrows():
        pairs.setdefault(frozenset((int(row.from_bus) + 1, int(row.to_bus) + 1)), []).append(i)
    doubled = {k: v for k, v in pairs.items() if len(v) > 1}
    assert len(doubled) == 4  # the four parallel pairs of IEEE-24
    by_id = {b.id: b for b in layout.branches}
    for idx in doubled.values():
        marks = [by_id[f"line-{i}"] for i in idx]
        assert sorted(m.parallel for m in marks) == [0, 1]
        assert {m.n_parallel for m in marks} == {2}
        assert len({m.name for m in marks}) == 1  # same name: only the id tells them apart


def test_graph_layout_without_geodata() -> None:
    case = load_case("wscc9")
    net = case.copy_net()
    net.bus["geo"] = None
    bare = type(case)(case.spec, net, case.devices)
    a, b = diagram_layout(bare), diagram_layout(bare)
    assert a.source == "graph"
    assert a == b  # deterministic
    pts = {(round(p.x, 6), round(p.y, 6)) for p in a.buses}
    assert len(pts) == 9  # no two buses on one spot


def test_devices_sit_at_their_buses() -> None:
    case = load_case("wscc9")
    layout = layout_for("wscc9")
    by_name = {d.name: d for d in layout.devices}
    for c in case.capacitors:
        assert by_name[c.name].bus == c.bus
    for o in case.oltcs:
        assert by_name[o.name].branch == f"trafo-{o.trafo_index}"
    for bat in case.batteries:
        assert by_name[bat.name].kind == "battery" and by_name[bat.name].bus == bat.bus
    gens = {int(b) + 1 for b in case.net.gen.bus}
    assert {d.bus for d in layout.devices if d.kind == "generator"} == gens
