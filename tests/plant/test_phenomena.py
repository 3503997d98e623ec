"""The new network phenomena in front of a plant: what the master, the tap and the IDS see.

Each scenario runs beside the same plant on the ``normal`` scenario (same day, seed, no noise):
the differences are the phenomenon's, and the benign ones leave the true grid as it was.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest

from gridresponder.cases import load_case
from gridresponder.cases.scenarios import (
    Congestion,
    Event,
    MaintenanceTraffic,
    OutstationRestart,
    PortScan,
    Scenario,
    TelemetryDropout,
    UnsolicitedSpoof,
)
from gridresponder.cyber.attacks import ENGINEERING_ADDRESS
from gridresponder.cyber.ids import RULES
from gridresponder.cyber.master import TransactionRecord
from gridresponder.cyber.points import MASTER_ADDRESS
from gridresponder.cyber.traffic import SYN_OCTETS, TrafficSummary
from gridresponder.plant import HourTruth, MeasurementNoise, Plant

HOURS = 6
DEVICE = "Battery 1"


@dataclass
class Hour:
    """What the control centre got in one hour (poll after ``begin_hour``), and the truth."""

    telemetry: dict[str, Any]
    records: list[TransactionRecord]
    alerts: list[Any]
    traffic: TrafficSummary
    truth: HourTruth


@pytest.fixture(scope="module")
def wscc9():  # type: ignore[no-untyped-def]
    return load_case("wscc9")


def run(case: Any, *events: Event) -> tuple[Plant, list[Hour]]:
    p = Plant(case, Scenario("x", "", events), day=9, seed=0, noise=MeasurementNoise.off())
    wire = p.wire()
    wire.drain_alerts()
    wire.traffic()  # the start-up sequence
    out = []
    for h in range(HOURS):
        p.begin_hour(h)
        n = len(wire.records)
        tel = wire.poll()
        recs = wire.records[n:]
        out.append(Hour(tel, recs, wire.drain_alerts(), wire.traffic(), p.end_hour()))
    return p, out


@pytest.fixture(scope="module")
def normal(wscc9):  # type: ignore[no-untyped-def]
    return run(wscc9)


def station_of(p: Plant, device: str) -> tuple[str, int]:
    name = p.scada.outstation_of(device)
    (o,) = [o for o in p.outstations if o.map.name == name]
    return name, o.map.address


def same_truth(a: list[Hour], b: list[Hour]) -> None:
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x.truth.vm_pu, y.truth.vm_pu)
        assert x.truth.settings == y.truth.settings
        np.testing.assert_array_equal(x.truth.soc, y.truth.soc)


def rec(hour: Hour, outstation: str, kind: str = "class0") -> list[TransactionRecord]:
    return [r for r in hour.records if r.outstation == outstation and r.kind == kind]


def test_restart_times_out_then_shows_iin17_then_is_cleared(wscc9, normal) -> None:  # type: ignore[no-untyped-def]
    p, hours = run(wscc9, OutstationRestart(DEVICE, start_hour=3, down_minutes=2.0))
    name, _ = station_of(p, DEVICE)
    (restart,) = p.attacks
    assert (restart.at_s, restart.down_s) == (3 * 3600.0, 120.0)  # type: ignore[union-attr]
    for h, hour in enumerate(hours):
        (r,) = rec(hour, name)
        assert r.timed_out == (h == 3)  # the hour's poll falls in the 2 min down time
        assert bool(r.iin1 & 0x80) == (h == 4)  # up again: DEVICE_RESTART until cleared
        clears = rec(hour, name, "clear_restart")
        assert len(clears) == (h == 4) and all(c.iin1 == 0 and not c.timed_out for c in clears)
        assert hour.telemetry[DEVICE].timed_out == (h == 3)
        assert not hour.alerts  # benign
    assert hours[3].telemetry[DEVICE].age_s == 3600.0  # the hour-2 values, stale
    # the database survived: what it answers after the restart is what it would have said
    assert dict(hours[4].telemetry[DEVICE].values) == dict(normal[1][4].telemetry[DEVICE].values)
    same_truth(hours, normal[1])


def test_dropout_times_out_without_alert_and_loses_the_answers(wscc9, normal) -> None:  # type: ignore[no-untyped-def]
    p, hours = run(wscc9, TelemetryDropout(DEVICE, start_hour=3, end_hour=5))
    name, address = station_of(p, DEVICE)
    for h, hour in enumerate(hours):
        down = h in (3, 4)
        (r,) = rec(hour, name)
        assert r.timed_out == down
        assert not hour.alerts
        # the master's request crossed the tap; the answer never came back
        sent = hour.traffic.frames_by_source[MASTER_ADDRESS]
        assert sent == normal[1][h].traffic.frames_by_source[MASTER_ADDRESS]
        assert hour.traffic.frames_by_source.get(address, 0) == (0 if down else 1)
        others = [x for x in hour.records if x.outstation != name]
        assert others and not any(x.timed_out for x in others)
    same_truth(hours, normal[1])
    out = p.wire().send({DEVICE: 10.0})  # hour 6: the link is back
    assert out[DEVICE].delivered


def test_congestion_raises_rtt_without_alert(wscc9, normal) -> None:  # type: ignore[no-untyped-def]
    p, hours = run(wscc9, Congestion(DEVICE, start_hour=2, end_hour=4))
    name, _ = station_of(p, DEVICE)
    for h, hour in enumerate(hours):
        (r,) = rec(hour, name)
        (r0,) = rec(normal[1][h], name)
        assert not r.timed_out and not hour.alerts
        if h in (2, 3):
            assert r.rtt_ms > r0.rtt_ms + 5.0  # a 20 / 60 ms queue on the access link
        else:
            assert r.rtt_ms == pytest.approx(r0.rtt_ms, abs=5.0)
        assert hour.traffic.packets == normal[1][h].traffic.packets  # no flood on the tap
    same_truth(hours, normal[1])


def test_port_scan_alerts_counts_packets_and_leaves_rtt(wscc9, normal) -> None:  # type: ignore[no-untyped-def]
    _, hours = run(wscc9, PortScan(start_hour=3, end_hour=4))
    probes = 3600 * 20  # 20 probes/s over the hour, sent when the plant begins it
    windows = 3600 // 60  # one portscan alert per 60 s window (each sees 1200 >= 25 pairs)
    for h, hour in enumerate(hours):
        base = normal[1][h]
        extra = probes if h == 3 else 0
        assert hour.traffic.packets == base.traffic.packets + extra
        assert hour.traffic.octets == base.traffic.octets + extra * SYN_OCTETS
        assert hour.traffic.frames_by_source == base.traffic.frames_by_source  # no DNP3
        assert [r.rtt_ms for r in hour.records] == [r.rtt_ms for r in base.records]
        gsr = [a.gsr for a in hour.alerts]
        assert gsr == (["122:1:1"] * windows if h == 3 else [])
    assert all(a.src.startswith("10.0.0.66") for a in hours[3].alerts)
    assert hours[3].alerts[0].timestamp_s == 3 * 3600.0


def test_unsolicited_spoof_is_counted_and_raises_the_storm(wscc9, normal) -> None:  # type: ignore[no-untyped-def]
    p, hours = run(wscc9, UnsolicitedSpoof(DEVICE, start_hour=3))
    _, address = station_of(p, DEVICE)
    for h, hour in enumerate(hours):
        base = normal[1][h].traffic
        spoofed = 10 if h == 3 else 0
        assert hour.traffic.frames_by_fc.get(0x82, 0) == spoofed
        assert hour.traffic.frames_by_source[address] == base.frames_by_source[address] + spoofed
        sids = [(a.gid, a.sid) for a in hour.alerts]
        assert sids == ([(1, 1111203)] if h == 3 else [])  # once: at the 5th within 10 s
    (storm,) = hours[3].alerts
    assert storm.timestamp_s == pytest.approx(3 * 3600 + 0.5 + 4 * 0.5, abs=0.05)
    same_truth(hours, normal[1])


def test_maintenance_reads_counted_by_workstation_address_without_alert(wscc9, normal) -> None:  # type: ignore[no-untyped-def]
    p, hours = run(wscc9, MaintenanceTraffic("Capacitor 1", start_hour=3, end_hour=5))
    _, address = station_of(p, "Capacitor 1")
    for h, hour in enumerate(hours):
        base = normal[1][h].traffic
        reads = 720 if h in (3, 4) else 0  # 0.2 reads/s over each hour
        assert hour.traffic.frames_by_source.get(ENGINEERING_ADDRESS, 0) == reads
        assert hour.traffic.frames_by_source[address] == base.frames_by_source[address] + reads
        assert hour.traffic.frames_by_fc[0x01] == base.frames_by_fc[0x01] + reads
        assert not hour.alerts
        assert not any(r.timed_out for r in hour.records)
    same_truth(hours, normal[1])


def test_every_alert_of_these_runs_is_a_listed_rule(wscc9) -> None:  # type: ignore[no-untyped-def]
    events = (PortScan(2, 3), UnsolicitedSpoof(DEVICE, 2), MaintenanceTraffic(DEVICE, 2, 3))
    _, hours = run(wscc9, *events)
    listed = {(r.gid, r.sid) for r in RULES}
    seen = {(a.gid, a.sid) for h in hours for a in h.alerts}
    assert seen == {(122, 1), (1, 1111203)} and seen <= listed
