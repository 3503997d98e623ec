"""The live plant: its outstations over TCP on loopback, DoS as dropped frames."""

from __future__ import annotations

import time

import pytest

from gridresponder.cases import load_case
from gridresponder.cases.scenarios import get_scenario
from gridresponder.plant import LivePlant, MeasurementNoise, Plant


def test_live_and_simulated_wire_agree_and_dos_times_out() -> None:
    case = load_case("wscc9")
    plant = Plant(
        case, get_scenario("wscc9", "dos-battery1"), day=9, seed=0, noise=MeasurementNoise.off()
    )
    live = LivePlant(plant)
    try:
        wire = live.master_wire()
        sim = plant.wire()
        live.begin_hour(0)
        a, b = sim.poll(), wire.poll()
        assert a.keys() == b.keys()
        for dev in a:
            assert not b[dev].timed_out and b[dev].rtt_ms >= 15.0  # emulated WAN RTT
            assert dict(a[dev].values) == pytest.approx(dict(b[dev].values), abs=0, nan_ok=True)
        assert wire.send({"Capacitor 2": 1.0})["Capacitor 2"].delivered
        assert live.end_hour().settings["Capacitor 2"] == 1.0
        for h in range(1, 7):
            live.begin_hour(h)
            if h < 6:
                live.end_hour()
        t0 = time.monotonic()
        out = wire.send({"Battery 1": 30.0})
        tel = wire.poll()
        assert time.monotonic() - t0 < 3.0  # short live timeouts
        assert out["Battery 1"].timed_out and tel["Battery 1"].timed_out
        assert not tel["Bus 3"].timed_out
        assert live.end_hour().settings["Battery 1"] == 0.0
        rec = plant.log.commands[-1]
        assert (rec.device, rec.reached, rec.applied) == ("Battery 1", False, False)
        assert live.servers["C/Battery 1"].dropped_frames > 0
        assert any(r.timed_out and r.outstation == "C/Battery 1" for r in wire.records)
        live.begin_hour(7)  # an hour of flood SYNs on the plant's network tap
        assert any(
            "SYN" in a.msg or a.classification == "attempted-dos" for a in wire.drain_alerts()
        )
    finally:
        live.close()


def test_live_wire_sees_dropout_restart_and_the_plants_tap() -> None:
    from gridresponder.cases.scenarios import (
        OutstationRestart,
        PortScan,
        Scenario,
        TelemetryDropout,
    )

    case = load_case("wscc9")
    events = (
        TelemetryDropout("Battery 1", 1, 2),
        OutstationRestart("Capacitor 2", 2),
        PortScan(3, 4),
    )
    plant = Plant(case, Scenario("x", "", events), day=9, seed=0, noise=MeasurementNoise.off())
    live = LivePlant(plant)
    try:
        wire = live.master_wire()
        wire.traffic()  # the plant's simulated start-up sequence at its construction
        n_out = len(plant.outstations)
        got = []
        for h in range(5):
            live.begin_hour(h)
            n = len(wire.records)
            tel = wire.poll()
            got.append((tel, wire.records[n:], wire.traffic(), wire.drain_alerts()))
            live.end_hour()
        cap = plant.scada.outstation_of("Capacitor 2")
        for h, (tel, recs, traffic, alerts) in enumerate(got):
            assert tel["Battery 1"].timed_out == (h == 1)
            assert tel["Capacitor 2"].timed_out == (h == 2)
            (r,) = [r for r in recs if r.outstation == cap]
            assert bool(r.iin1 & 0x80) == (h >= 3)  # the live master does not clear it
            assert traffic.frames_by_fc[0x01] == n_out  # the live master's class-0 READs
            answered = n_out - (h in (1, 2))
            assert traffic.frames_by_fc.get(0x81, 0) == answered
            scan = 3600 * 20 if h == 3 else 0  # the plant's simulated tap adds the probes
            assert traffic.packets == n_out + answered + scan
            assert {a.gsr for a in alerts} == ({"122:1:1"} if h == 3 else set())
    finally:
        live.close()
