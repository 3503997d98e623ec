"""The case device map (``cases.scada``): one DNP3 outstation per device, under substations.

Also the env's DNP3 channel (``comms="dnp3"``), which is built from that map's device rows.
"""

from __future__ import annotations

import numpy as np
import pytest

from gridresponder.cases import load_case
from gridresponder.cases.scada import (
    DEFAULT_SUBSTATION,
    dnp3_devices,
    substation_buses,
    substation_for_bus,
)
from gridresponder.cyber.points import build_point_map
from gridresponder.cyber.sim_channel import Dnp3Channel
from gridresponder.env.comms import make_channel
from gridresponder.errors import InputError


def test_wscc9_one_outstation_per_device() -> None:
    case = load_case("wscc9")
    rows = dnp3_devices(case, buses=False)
    names = [r[0] for r in rows]
    assert names == (
        [c.name for c in case.capacitors]
        + [o.name for o in case.oltcs]
        + [b.name for b in case.batteries]
    )
    assert len({r[2] for r in rows}) == len(rows)  # one outstation each
    by_name = {r[0]: r for r in rows}
    assert by_name["Battery 1"] == ("Battery 1", "battery", "C/Battery 1")
    assert by_name["OLTC 1-4"][2] == "A/OLTC 1-4"  # OLTC by its HV bus (4 in A)
    assert by_name["OLTC 3-6"][2] == "C/OLTC 3-6"
    assert {r[1] for r in rows} == {"capacitor", "oltc", "battery"}
    # capacitors sit on buses 7 and 9, in no substation: nearest substation in the graph
    assert {by_name[c][2].split("/")[0] for c in ("Capacitor 1", "Capacitor 2")} <= {"A", "B", "C"}


def test_wscc9_topology_21_nodes_3_substations() -> None:
    rows = dnp3_devices(load_case("wscc9"))
    ch = Dnp3Channel.for_devices(rows, 0)
    nodes = [n for n in ch.topology.nodes if n.role != "attacker"]
    assert len(nodes) == 21
    assert {n.substation for n in nodes} - {None} == {"A", "B", "C"}
    assert sum(n.role == "rtu" for n in nodes) == 9  # 6 devices + 3 bus outstations
    # each outstation's RTU hangs off its substation's switch
    for om in ch.point_map.outstations:
        sub = om.name.split("/")[0]
        rtu = ch.topology.rtu_of[om.name]
        assert ch.topology.path("scada-master", rtu)[-1] == (f"{sub}-switch", rtu)


def test_dos_battery1_cuts_off_battery_only() -> None:
    rows = dnp3_devices(load_case("wscc9"))
    ch = Dnp3Channel.for_devices(rows, 0)
    names = [r[0] for r in rows]
    ch.reset(names, np.random.default_rng(0))
    ch.set_attacked(["Battery 1"])
    tel = ch.poll({}, 1.0)
    assert tel["Battery 1"].timed_out
    assert not any(t.timed_out for d, t in tel.items() if d != "Battery 1")
    out = ch.send({"Battery 1": 1.0, "Capacitor 1": 1.0, "Capacitor 2": 1.0, "OLTC 3-6": 1.0})
    assert out["Battery 1"].timed_out or not out["Battery 1"].delivered
    assert all(out[d].delivered for d in ("Capacitor 1", "Capacitor 2", "OLTC 3-6"))


def test_bus_outstations_and_ieee24() -> None:
    case = load_case("ieee24")
    rows = dnp3_devices(case)
    subs = {s for s, _ in case.spec.substations}
    assert {r[2].split("/")[0] for r in rows} == subs
    buses = dict(substation_buses(case))
    assert sum(len(b) for b in buses.values()) == 24
    assert sum(r[1] == "bus" for r in rows) == 24
    build_point_map(rows)  # valid, unique names


def test_defaults_and_errors(tiny_case) -> None:  # type: ignore[no-untyped-def]
    rows = dnp3_devices(tiny_case)
    assert {r[2].split("/")[0] for r in rows} == {DEFAULT_SUBSTATION}
    assert dnp3_devices(tiny_case, default_substation="X")[0][2].startswith("X/")
    with pytest.raises(InputError):
        substation_for_bus(load_case("wscc9"), 99)


def test_env_dnp3_channel_serves_the_controllable_devices_one_outstation_each() -> None:
    case = load_case("wscc9")
    ch = make_channel("dnp3", case)
    assert isinstance(ch, Dnp3Channel)
    served = {(d.name, d.kind, d.outstation) for d in ch.point_map.devices}
    expected = {
        ("Capacitor 1", "capacitor", "B/Capacitor 1"),
        ("Capacitor 2", "capacitor", "A/Capacitor 2"),
    }
    expected |= {("OLTC 1-4", "oltc", "A/OLTC 1-4"), ("OLTC 2-8", "oltc", "B/OLTC 2-8")}
    expected |= {("OLTC 3-6", "oltc", "C/OLTC 3-6"), ("Battery 1", "battery", "C/Battery 1")}
    assert served == expected  # no bus RTUs: the env reads voltages from its estimator
    assert [om.name for om in ch.point_map.outstations] == sorted(o for *_, o in expected)
    with pytest.raises(InputError, match="unknown comms"):
        make_channel("tcp", case)
