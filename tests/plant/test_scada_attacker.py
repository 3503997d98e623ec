"""The SCADA spec (one device map) and the scenario's cyber trace; breaker trips."""

from __future__ import annotations

from gridresponder.cases import load_case
from gridresponder.cases.scada import ScadaSpec, dnp3_devices
from gridresponder.cases.scenarios import get_scenario
from gridresponder.cyber.attacks import CommandInjection, DosAttack
from gridresponder.cyber.points import build_point_map
from gridresponder.grid import PowerFlow
from gridresponder.plant import MeasurementNoise, Plant, cyber_trace


def test_wscc9_spec_layout() -> None:
    case = load_case("wscc9")
    spec = ScadaSpec.of(case)
    assert len(spec.outstations) == 9
    rows = spec.device_rows()
    assert tuple(r for r in rows if r[1] != "branch") == dnp3_devices(case)  # one map
    names = PowerFlow.branch_names(case)
    for r in spec.of_kind("branch"):
        assert r.device.removesuffix(" (branch)") == names[r.element]
        # measured at the RTU of its from bus
        assert spec.row(f"Bus {r.bus}").outstation == r.outstation
    assert {r.device for r in spec.of_kind("bus")} == {f"Bus {b}" for b in (1, 2, 3, 4, 6, 7, 8, 9)}
    first = spec.of_kind("branch")[0]
    assert spec.branch_device(*first.element) == first.device == "Line 4-5"
    assert spec.branch_device("line", 999) is None
    assert spec.row("OLTC 1-4").element == ("oltc", 0)
    assert spec.row("Bus 4").element == ("bus", 4)
    build_point_map(spec.device_rows())  # valid, unique device names


def test_ieee24_spec_serves_every_bus_and_branch() -> None:
    case = load_case("ieee24")
    spec = ScadaSpec.of(case)
    assert len(spec.outstations) == 21
    assert len(spec.of_kind("bus")) == 24
    assert {r.element for r in spec.of_kind("branch")} == set(PowerFlow.branch_names(case))


def test_cyber_trace_one_mapping() -> None:
    w9 = load_case("wscc9")
    (dos,) = cyber_trace(get_scenario("wscc9", "dos-battery1"), w9, ScadaSpec.of(w9))
    assert isinstance(dos, DosAttack) and dos.outstation == "C/Battery 1"
    assert (dos.start_s, dos.end_s) == (6 * 3600.0, 24 * 3600.0)
    assert cyber_trace(get_scenario("wscc9", "line-outage"), w9, ScadaSpec.of(w9)) == ()
    i24 = load_case("ieee24")
    (trip,) = cyber_trace(get_scenario("ieee24", "uc1"), i24, ScadaSpec.of(i24))
    assert isinstance(trip, CommandInjection)
    assert (trip.device, trip.value, trip.at_s) == ("OLTC 24-3 (branch)", 0.0, 6 * 3600 + 0.5)


def test_breaker_trip_is_a_frame_and_an_outage() -> None:
    case = load_case("ieee24")
    p = Plant(case, get_scenario("ieee24", "uc1"), day=9, seed=0, noise=MeasurementNoise.off())
    wire = p.wire()
    for h in range(7):
        p.begin_hour(h)
        tel = wire.poll()
        closed = tel["OLTC 24-3 (branch)"].values["closed"]
        assert closed == (1.0 if h < 6 else 0.0)
        p.end_hour()
    rec = [c for c in p.log.commands if c.source == "attacker"]
    assert [(c.device, c.point, c.reached, c.applied, c.hour) for c in rec] == [
        ("OLTC 24-3 (branch)", "closed", True, True, 6)
    ]
    # the operator cannot close it while the scenario holds the transformer out
    out = wire.send({"OLTC 24-3 (branch)": 1.0})
    assert not out["OLTC 24-3 (branch)"].delivered and p.log.commands[-1].status == 6


def test_cyber_trace_maps_the_network_events_to_their_outstations() -> None:
    from gridresponder.cases import scenarios as sc
    from gridresponder.cyber import attacks as ca

    w9 = load_case("wscc9")
    spec = ScadaSpec.of(w9)
    events = (
        sc.PortScan(2, 4),
        sc.UnsolicitedSpoof("Battery 1", 7),
        sc.OutstationRestart("Bus 4", 8, 3.0),
        sc.Congestion("Capacitor 1", 2, 4),
        sc.MaintenanceTraffic("OLTC 2-8", 9, 11),
        sc.TelemetryDropout("Line 4-5", 12),
    )
    trace = cyber_trace(sc.Scenario("n", "", events), w9, spec)
    assert trace == (
        ca.PortScan(7200.0, 14400.0),
        ca.UnsolicitedSpoof("C/Battery 1", 7 * 3600 + 0.5),
        ca.OutstationRestart(spec.outstation_of("Bus 4"), 8 * 3600.0, 180.0),
        ca.Congestion(outstation=spec.outstation_of("Capacitor 1"), start_s=7200.0, end_s=14400.0),
        ca.MaintenanceTraffic(spec.outstation_of("OLTC 2-8"), 9 * 3600.0, 11 * 3600.0),
        ca.TelemetryDropout(spec.outstation_of("Line 4-5"), 12 * 3600.0, 24 * 3600.0),
    )
    assert spec.outstation_of("Line 4-5") == spec.outstation_of("Bus 4")  # its from-bus RTU
    p = Plant(w9, sc.Scenario("n", "", events), day=9, seed=0, noise=MeasurementNoise.off())
    assert p.attacks == trace
    for h in range(9):
        p.begin_hour(h)
        p.end_hour()
    kinds = [(o.kind, o.hour) for o in p.log.onsets]
    assert kinds == [
        ("PortScan", 2), ("Congestion", 2), ("UnsolicitedSpoof", 7), ("OutstationRestart", 8),
    ]  # fmt: skip
