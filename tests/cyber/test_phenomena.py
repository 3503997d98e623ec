"""Scheduled network phenomena on the simulated channel: timing, IDS, tap, both paths."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from gridresponder.cyber.attacks import (
    CommandInjection,
    Congestion,
    DosAttack,
    MaintenanceTraffic,
    OutstationRestart,
    PortScan,
    TelemetryDropout,
    UnsolicitedSpoof,
)
from gridresponder.cyber.dnp3.link import decode_frame, encode_frame
from gridresponder.cyber.ids import RULES, Ids, IdsConfig
from gridresponder.cyber.netsim import CALIBRATED_FLOOD
from gridresponder.cyber.outstation import Outstation
from gridresponder.cyber.points import WSCC9_DEMO_DEVICES, as_specs, build_point_map
from gridresponder.cyber.sim_channel import Dnp3Channel, Dnp3ChannelConfig
from gridresponder.cyber.traffic import TCP_IP_OCTETS, TrafficCounter
from gridresponder.errors import InputError

PMAP = build_point_map(WSCC9_DEMO_DEVICES)
STATION = PMAP.outstations[0].name


def served(**config: Any) -> tuple[Dnp3Channel, list[Outstation]]:
    outs = [Outstation(om) for om in PMAP.outstations]
    return Dnp3Channel.serving(outs, np.random.default_rng(1), Dnp3ChannelConfig(**config)), outs


def read_at(ch: Dnp3Channel, t_s: float) -> list[Any]:
    ch.advance_to(t_s)
    ch.deliver_injections(t_s)
    n = len(ch.records)
    ch.read()
    return ch.records[n:]


def test_restart_is_down_for_down_s_then_iin17_until_the_master_clears_it() -> None:
    ch, outs = served()
    (o,) = [x for x in outs if x.map.name == STATION]
    o.update_device(o.map.devices[0].name, {"vm_pu": 1.02})
    before = o.values()
    ch.schedule(OutstationRestart(STATION, at_s=100.0, down_s=50.0))

    def mine(recs: list[Any]) -> list[tuple[str, bool, int]]:
        return [(r.kind, r.timed_out, r.iin1) for r in recs if r.outstation == STATION]

    assert mine(read_at(ch, 99.0)) == [("class0", False, 0)]
    assert not o.restart
    for t in (100.0, 120.0, 149.9):
        assert mine(read_at(ch, t)) == [("class0", True, 0)]
    assert o.restart and o.values() == before  # restarting keeps the database
    assert mine(read_at(ch, 150.0)) == [("class0", False, 0x80), ("clear_restart", False, 0)]
    assert not o.restart
    assert mine(read_at(ch, 151.0)) == [("class0", False, 0)]
    assert not ch.drain_alerts()


def test_without_the_startup_sequence_the_master_leaves_iin17() -> None:
    ch, outs = served(startup=False)
    ch.schedule(OutstationRestart(STATION, at_s=10.0, down_s=1.0))
    for t in (20.0, 30.0):
        recs = [r for r in read_at(ch, t) if r.outstation == STATION]
        assert [(r.kind, r.iin1) for r in recs] == [("class0", 0x80)]


def test_injection_into_a_restarting_outstation_reaches_nothing() -> None:
    ch, outs = served()
    dev = PMAP.outstations[0].devices[0].name
    ch.schedule(OutstationRestart(STATION, at_s=0.0, down_s=60.0))
    ch.schedule(CommandInjection(dev, 1.0, at_s=10.0))
    ch.advance_to(5.0)
    (oc,) = ch.deliver_injections(20.0)
    assert not oc.reached
    assert not any(o.commands for o in outs)


def test_dropout_and_congestion_no_syn_alert_while_a_dos_alerts() -> None:
    ch, _ = served()
    b = PMAP.outstations[1].name
    ch.schedule(TelemetryDropout(STATION, 10.0, 20.0))
    ch.schedule(Congestion(outstation=b, start_s=10.0, end_s=20.0))
    base = {r.outstation: r.rtt_ms for r in read_at(ch, 5.0)}
    recs = {r.outstation: r for r in read_at(ch, 15.0)}
    assert recs[STATION].timed_out
    assert not recs[b].timed_out and recs[b].rtt_ms > base[b] + 5.0
    assert not ch.drain_alerts()
    ch.schedule(DosAttack(outstation=b, start_s=16.0, end_s=30.0, flood=CALIBRATED_FLOOD))
    read_at(ch, 19.0)
    read_at(ch, 25.0)
    assert {a.sid for a in ch.drain_alerts()} == {5000001}
    after = {r.outstation: r for r in read_at(ch, 40.0)}
    assert not any(r.timed_out for r in after.values())


def test_congestion_on_a_dos_link_keeps_the_worse_flood() -> None:
    ch, _ = served()
    ch.schedule(DosAttack(outstation=STATION, start_s=0.0, end_s=100.0))  # severe: 98 % drop
    ch.schedule(Congestion(outstation=STATION, start_s=0.0, end_s=100.0))
    ch.advance_to(1.0)
    ((link,),) = [ch.network.flooded_links()]
    assert link == (ch.topology.switch_of[STATION], ch.topology.rtu_of[STATION])
    recs = [r for r in read_at(ch, 2.0) if r.outstation == STATION]
    assert recs[0].timed_out or recs[0].rtt_ms > 1000.0


def test_spoof_frames_are_real_unsolicited_responses_from_the_attacker() -> None:
    ch, outs = served()
    wire: list[Any] = []
    ch.tap = lambda *f: wire.append(f)
    ch.schedule(UnsolicitedSpoof(STATION, at_s=50.0, count=4, interval_s=1.0))
    ch.advance_to(10.0)
    ch.deliver_injections(52.5)
    spoofs = [f for f in wire if f[0] == "attacker"]
    assert [f[2] for f in spoofs] == [50.0, 51.0, 52.0]  # the 4th is due at 53 s
    address = next(o.map.address for o in outs if o.map.name == STATION)
    for *_, frame in spoofs:
        lf = decode_frame(frame)
        assert (lf.source, lf.destination) == (address, 1)
        assert lf.user_data[2] == 0x82 and lf.user_data[1] & 0x10  # fc, UNS
    assert not ch.drain_alerts()  # 3 < 5 per 10 s
    ch.deliver_injections(60.0)
    assert [a.sid for a in ch.drain_alerts()] == []  # 4 < 5
    t = ch.drain_traffic()
    assert t.frames_by_fc[0x82] == 4


def test_scan_sweeps_distinct_pairs_and_a_slow_scan_evades() -> None:
    ch, _ = served()
    ch.drain_traffic()  # the start-up sequence's frames
    ch.schedule(PortScan(start_s=0.0, end_s=10.0, rate_pps=2.0))  # 20 probes in a window
    ch.advance_to(0.0)
    ch.deliver_injections(100.0)
    assert not ch.drain_alerts()
    t = ch.drain_traffic()
    assert (t.packets, t.octets, t.frames) == (20, 20 * 60, 0)
    ch2, _ = served()
    ch2.schedule(PortScan(start_s=0.0, end_s=2.0, rate_pps=12.5))  # 25 probes, 25 pairs
    ch2.advance_to(0.0)
    ch2.deliver_injections(1.0)  # probes at 0..1 s: 13
    assert not ch2.drain_alerts()
    ch2.deliver_injections(5.0)  # the other 12: the 25th pair within the window
    (alert,) = ch2.drain_alerts()
    assert (alert.gid, alert.sid, alert.priority) == (122, 1, 2)
    assert alert.timestamp_s == 13 / 12.5


def test_ids_portscan_rule_counts_distinct_pairs_per_window() -> None:
    ids = Ids(IdsConfig(scan_count=5, scan_window_s=10.0))
    ids.observe_probes(0.0, "a", ["x:1"] * 50)  # one pair, many SYNs: no scan
    ids.observe_probes(1.0, "a", ["x:2", "x:3", "y:1"])
    assert not ids.drain()
    ids.observe_probes(2.0, "b", ["z:9"])  # another source has its own window
    ids.observe_probes(3.0, "a", ["y:2", "y:3", "y:4"])
    (alert,) = ids.drain()
    assert (alert.src, alert.dst, alert.timestamp_s) == ("a", "y:2", 3.0)
    ids.observe_probes(4.0, "a", [f"q:{p}" for p in range(100)])
    assert not ids.drain()  # once per window
    ids.observe_probes(10.0, "a", ["x:1", "x:2", "x:3", "x:4"])  # a new window: 4 pairs
    assert not ids.drain()
    ids.observe_probes(11.0, "a", ["x:5"])
    assert len(ids.drain()) == 1
    assert (122, 1) in {(r.gid, r.sid) for r in RULES}


def test_maintenance_reads_answered_to_the_workstation() -> None:
    ch, outs = served()
    wire: list[Any] = []
    ch.tap = lambda *f: wire.append(f)
    ch.schedule(MaintenanceTraffic(STATION, 0.0, 20.0, reads_per_s=0.5, source_address=7))
    ch.drain_traffic()
    ch.advance_to(0.0)
    ch.deliver_injections(30.0)
    reads = [f for f in wire if f[0] == "cc-switch"]
    answers = [f for f in wire if f[1] == "cc-switch"]
    assert [f[2] for f in reads] == [2.0 * k for k in range(10)]
    assert len(answers) == 10 and all(f[3] is not None for f in answers)
    assert all(decode_frame(f[4]).destination == 7 for f in answers)
    t = ch.drain_traffic()
    assert t.frames_by_source[7] == 10 and t.frames_by_fc[0x01] == 10
    assert t.frames_by_fc[0x81] == 10
    assert not ch.drain_alerts()  # a READ: the IDS has nothing to say even off its list


def test_traffic_counter_rules() -> None:
    c = TrafficCounter({"master"}, start_s=5.0)
    read = encode_frame(0xC4, 10, 1, bytes((0xC0, 0xC0, 0x01, 60, 1, 6)))
    ack = encode_frame(0x00, 1, 10)
    c.on_wire("master", "rtu", 6.0, None, read)  # sent from the CC side: counted, lost or not
    c.on_wire("rtu", "master", 6.0, None, ack)  # lost on its way to the CC: not counted
    c.on_wire("rtu", "master", 6.0, 6.1, ack)
    c.syn(3)
    s = c.drain(15.0)
    assert s.span_s == 10.0 and s.frames == 2
    assert dict(s.frames_by_fc) == {0x01: 1}  # the ACK has no application function code
    assert dict(s.frames_by_source) == {1: 1, 10: 1}
    assert s.packets == 5
    assert s.octets == len(read) + len(ack) + 2 * TCP_IP_OCTETS + 3 * 60
    assert s.packets_per_s == 0.5
    empty = c.drain(20.0)
    assert (empty.span_s, empty.packets, dict(empty.frames_by_fc)) == (5.0, 0, {})
    both = s.merged(empty)
    assert both.packets == 5 and both.span_s == 10.0


def test_counting_is_off_on_the_envs_channels_unless_asked() -> None:
    for fast in (True, False):
        ch = Dnp3Channel.for_devices(WSCC9_DEMO_DEVICES, 0, Dnp3ChannelConfig(fast=fast))
        assert ch.traffic is None
        with pytest.raises(InputError, match="traffic counting is off"):
            ch.drain_traffic()
    assert served()[0].traffic is not None
    on = Dnp3Channel.for_devices(
        WSCC9_DEMO_DEVICES, 0, Dnp3ChannelConfig(fast=True, count_traffic=True)
    )
    codec = Dnp3Channel.for_devices(WSCC9_DEMO_DEVICES, 0, Dnp3ChannelConfig(count_traffic=True))
    for ch in (on, codec):
        ch.reset([s.name for s in as_specs(WSCC9_DEMO_DEVICES)], np.random.default_rng(0))
        ch.poll({}, 1.0)
    a, b = on.drain_traffic(), codec.drain_traffic()
    n = len(PMAP.outstations)  # an integrity poll and a class-0 READ each, one WRITE each
    assert a == b and (a.frames_by_fc[0x01], a.frames_by_fc[0x02]) == (2 * n, n)


def _day(fast: bool) -> tuple[list[Any], list[Any]]:
    names = [s.name for s in as_specs(WSCC9_DEMO_DEVICES)]
    cfg = Dnp3ChannelConfig(fast=fast, count_traffic=True)
    ch = Dnp3Channel.for_devices(WSCC9_DEMO_DEVICES, 3, cfg)
    wire: list[Any] = []
    ch.tap = lambda *f: wire.append(f)
    ch.reset(names, np.random.default_rng(4))
    b, c = PMAP.outstations[1].name, PMAP.outstations[2].name
    for p in (
        PortScan(30.0, 90.0),
        UnsolicitedSpoof(b, 40.0),
        OutstationRestart(c, 50.0, 20.0),
        Congestion(outstation=b, start_s=60.0, end_s=80.0),
        MaintenanceTraffic(STATION, 10.0, 100.0, reads_per_s=0.3),
        TelemetryDropout(STATION, 70.0, 75.0),
    ):
        ch.schedule(p)
    out: list[Any] = []
    for step in range(20):
        out.append(repr(ch.send({"Battery 1": float(step), "Capacitor 1": float(step % 2)})))
        out.append(repr(ch.poll({}, 5.0)))
        out.append((ch.drain_alerts(), ch.drain_traffic()))
    out.append((ch.records, dict(ch.ids.counts)))
    return wire, out


def test_fast_path_sees_the_phenomena_frame_for_frame() -> None:
    w0, o0 = _day(fast=False)
    w1, o1 = _day(fast=True)
    assert w1 == w0 and o1 == o0  # every frame, outcome, alert and count
    records, counts = o0[-1]
    assert "clear_restart" in {r.kind for r in records} and any(r.iin1 & 0x80 for r in records)
    assert any(r.timed_out for r in records)
    assert {"122:1:1", "1:1111203:1"} <= set(counts)
    taps = [x[1] for x in o0[:-1] if isinstance(x, tuple)]
    assert sum(t.frames_by_source.get(2, 0) for t in taps) == 27  # 0.3/s over 90 s


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: PortScan(0.0, rate_pps=0.0), "rate_pps"),
        (lambda: PortScan(10.0, 5.0), "before it starts"),
        (lambda: PortScan(math.nan), "finite"),
        (lambda: UnsolicitedSpoof("A", 0.0, count=0), "count"),
        (lambda: UnsolicitedSpoof("", 0.0), "outstation"),
        (lambda: UnsolicitedSpoof("A", 0.0, interval_s=-1.0), "interval_s"),
        (lambda: OutstationRestart("A", 0.0, down_s=0.0), "down_s"),
        (lambda: OutstationRestart("A", math.inf), "at_s"),
        (lambda: Congestion(start_s=0.0, end_s=1.0), "exactly one"),
        (lambda: Congestion(outstation="A", link=("a", "b")), "exactly one"),
        (lambda: MaintenanceTraffic("A", 0.0, 1.0, reads_per_s=math.inf), "reads_per_s"),
        (lambda: MaintenanceTraffic("A", 0.0, 1.0, source_address=70000), "source_address"),
        (lambda: TelemetryDropout("A", 5.0, 1.0), "before it starts"),
    ],
)
def test_bad_phenomena_are_one_line_input_errors(make: Any, match: str) -> None:
    with pytest.raises(InputError, match=match) as exc:
        make()
    assert "\n" not in str(exc.value)


def test_schedule_checks_outstations_and_links() -> None:
    ch, _ = served()
    for p in (
        OutstationRestart("nope", 0.0),
        UnsolicitedSpoof("nope", 0.0),
        TelemetryDropout("nope", 0.0, 1.0),
        MaintenanceTraffic("nope", 0.0, 1.0),
        Congestion(outstation="nope"),
        Congestion(link=("nope", "cc-switch")),
    ):
        with pytest.raises(InputError, match="nope"):
            ch.schedule(p)
