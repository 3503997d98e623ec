"""The SCADA WAN as a tree of substation hops: paths, RTTs that add up per hop, bad uplinks."""

from __future__ import annotations

import numpy as np
import pytest

from gridresponder.cases import load_case
from gridresponder.cases.scada import ScadaSpec
from gridresponder.cases.scenarios import get_scenario
from gridresponder.cases.spec import parse_spec
from gridresponder.cyber.points import build_point_map
from gridresponder.cyber.topology import WAN_LINK, build_topology
from gridresponder.errors import InputError
from gridresponder.plant import Plant


def _wan_hops(uplinks: dict[str, str], sub: str) -> int:
    """WAN links from the control centre to ``sub``, walking the uplinks by hand."""
    n = 1
    while sub in uplinks:
        sub = uplinks[sub]
        n += 1
    return n


def test_a_message_crosses_one_wan_link_per_substation_on_the_way():
    case = load_case("case118")
    spec = ScadaSpec.of(case)
    up = dict(spec.wan_uplinks)
    assert up  # the shipped case118 has a WAN tree
    topo = build_topology(build_point_map(spec.device_rows()), uplinks=up)
    wan = {frozenset((a, b)) for a, b, p in topo.links if p == WAN_LINK}
    depths = set()
    for om, rtu in topo.rtu_of.items():
        sub = om.split("/")[0]
        path = topo.path(topo.master, rtu)
        n_wan = sum(frozenset(h) in wan for h in path)
        assert n_wan == _wan_hops(up, sub)
        depths.add(n_wan)
    assert max(depths) >= 3  # a tree, not a star
    star = build_topology(build_point_map(spec.device_rows()))
    assert all(
        sum(frozenset(h) in {frozenset((a, b)) for a, b, p in star.links if p == WAN_LINK}
            for h in star.path(star.master, rtu)) == 1
        for rtu in star.rtu_of.values()
    )  # fmt: skip


def test_poll_rtts_grow_by_a_round_trip_per_wan_hop():
    case = load_case("case118")
    plant = Plant(case, get_scenario("case118", "normal"), day=49, seed=0)
    plant.begin_hour(0)
    tel = dict(plant.wire().poll())
    spec = ScadaSpec.of(case)
    up = dict(spec.wan_uplinks)
    by_hops: dict[int, list[float]] = {}
    for device, t in tel.items():
        sub = spec.outstation_of(device).split("/")[0]
        by_hops.setdefault(_wan_hops(up, sub), []).append(t.rtt_ms)
    med = {h: float(np.median(v)) for h, v in by_hops.items()}
    lo, hi = min(med), max(med)
    per_hop_ms = (med[hi] - med[lo]) / (hi - lo)
    # a WAN hop is 5 ms each way, with 1.5 ms of jitter and a frame's serialization
    assert per_hop_ms == pytest.approx(2 * WAN_LINK.latency_s * 1e3, abs=2.0)


def _spec(uplinks: str) -> dict:
    import tomllib

    return tomllib.loads(
        'name = "t"\nbase = "case9"\n[substations]\nA = [1, 2]\nB = [3]\nC = [4]\n'
        f"[wan_uplinks]\n{uplinks}\n"
    )


@pytest.mark.parametrize(
    ("uplinks", "says"),
    [
        ('A = "Z"', "'Z', which is no substation"),
        ('A = "B"\nB = "A"', "loop through"),
        ('C = "C"', "loop through"),
        ("A = 3", "must map substation names"),
    ],
)
def test_bad_uplinks_are_refused(uplinks: str, says: str):
    with pytest.raises(InputError, match=says):
        parse_spec(_spec(uplinks), "t.toml")


def test_good_uplinks_parse_and_build_a_tree():
    spec = parse_spec(_spec('B = "A"\nC = "B"'), "t.toml")
    assert spec.wan_uplinks == (("B", "A"), ("C", "B"))
    pmap = build_point_map([("Capacitor 1", "capacitor", "A/Capacitor 1"),
                            ("Capacitor 2", "capacitor", "B/Capacitor 2")])  # fmt: skip
    with pytest.raises(InputError, match="loop"):
        build_topology(pmap, uplinks={"A": "B", "B": "A"})
    with pytest.raises(InputError, match="has no outstations"):
        build_topology(pmap, uplinks={"A": "Z"})
    topo = build_topology(pmap, uplinks={"B": "A"})
    assert ("A-router", "B-router", WAN_LINK) in topo.links
