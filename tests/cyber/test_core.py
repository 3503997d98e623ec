"""Sans-IO outstation and master: polls, commands, SBO, link services, IIN handling, IDS."""

from __future__ import annotations

import pytest

from gridresponder.cyber.dnp3 import decode_apdu, decode_frame, encode_frame
from gridresponder.cyber.dnp3.transport import segment_apdu
from gridresponder.cyber.ids import Alert, Ids
from gridresponder.cyber.master import MasterSession
from gridresponder.cyber.outstation import Outstation
from gridresponder.cyber.points import WSCC9_DEMO_DEVICES, build_point_map
from gridresponder.errors import InputError

PMAP = build_point_map(WSCC9_DEMO_DEVICES)
C = PMAP.outstations[2]


def roundtrip(o: Outstation, m: MasterSession, req, now: float = 0.0):
    out = []
    for f in req.frames:
        out += o.handle_bytes(f, now)
    apdus = [m.feed_frame(decode_frame(f)) for f in out]
    return [a for a in apdus if a is not None]


def test_point_map_addresses_and_points() -> None:
    assert [o.name for o in PMAP.outstations] == ["A", "B", "C"]
    assert [o.address for o in PMAP.outstations] == [10, 11, 12]
    assert [(p.device, p.point) for p in C.ao] == [
        ("OLTC 3-6", "tap_pos"),
        ("Battery 1", "setpoint_mw"),
    ]
    assert [p.device for p in C.crob] == ["Capacitor 1", "Capacitor 2"]
    with pytest.raises(InputError):
        build_point_map([("X", "nuclear", "A")])
    with pytest.raises(InputError):
        build_point_map([("X", "bus", "A"), ("X", "bus", "B")])


def test_class0_poll_returns_values_and_restart_iin() -> None:
    o, m = Outstation(C), MasterSession(C)
    o.update_many({"Battery 1": {"soc": 0.75, "p_mw": -2.5}, "Capacitor 1": {"status": 1.0}})
    (resp,) = roundtrip(o, m, m.class0_poll())
    assert resp.iin1 & 0x80
    meas = m.measurements(resp)
    assert meas["Battery 1"]["soc"] == pytest.approx(0.75)
    assert meas["Battery 1"]["p_mw"] == pytest.approx(-2.5)
    assert meas["Capacitor 1"]["status"] == 1.0 and meas["Capacitor 2"]["status"] == 0.0
    frag = segment_apdu(resp.encode(), 0)[0][1:]
    assert m.fast_measurements(frag) == meas
    (resp,) = roundtrip(o, m, m.clear_restart())
    (resp,) = roundtrip(o, m, m.integrity_poll())
    assert resp.iin1 == 0 and resp.iin2 == 0


def test_direct_operate_applies_through_callback() -> None:
    seen = []
    o = Outstation(C, on_command=lambda d, p, v: seen.append((d, p, v)) or 0)
    m = MasterSession(C)
    objs = m.command_points({"Battery 1": 1.25, "Capacitor 2": 1.0, "Capacitor 1": 0.0})
    (resp,) = roundtrip(o, m, m.direct_operate(objs))
    assert m.command_statuses(resp) == {"Battery 1": 0, "Capacitor 2": 0, "Capacitor 1": 0}
    assert sorted(seen) == [
        ("Battery 1", "setpoint_mw", 1.25),
        ("Capacitor 1", "status", 0.0),
        ("Capacitor 2", "status", 1.0),
    ]
    assert o.values()["Capacitor 2"]["status"] == 1.0


def test_select_before_operate_and_timeout() -> None:
    o, m = Outstation(C), MasterSession(C)
    objs = m.command_points({"OLTC 3-6": 3.0})
    (sel,) = roundtrip(o, m, m.select(objs), now=0.0)
    assert m.command_statuses(sel) == {"OLTC 3-6": 0} and o.stats.commands_applied == 0
    (op,) = roundtrip(o, m, m.operate(objs), now=1.0)
    assert m.command_statuses(op) == {"OLTC 3-6": 0} and o.stats.commands_applied == 1
    roundtrip(o, m, m.select(objs), now=10.0)
    (late,) = roundtrip(o, m, m.operate(objs), now=21.0)  # > 10 s select timeout
    assert m.command_statuses(late) == {"OLTC 3-6": 2}  # NO_SELECT
    (no_sel,) = roundtrip(o, m, m.operate(objs), now=22.0)
    assert m.command_statuses(no_sel) == {"OLTC 3-6": 2}


def test_unsupported_function_sets_iin2_01() -> None:
    o = Outstation(C)
    frame = encode_frame(0xC4, C.address, 1, segment_apdu(bytes.fromhex("C3 0D"), 0)[0])
    (resp,) = o.handle_bytes(frame, 0.0)
    a = decode_apdu(decode_frame(resp).user_data[1:])
    assert a.iin2 == 0x01 and a.control.seq == 3


def test_link_reset_ack_and_link_status() -> None:
    o = Outstation(C)
    (ack,) = o.handle_bytes(encode_frame(0xC0, C.address, 1), 0.0)
    assert ack == encode_frame(0x00, 1, C.address)
    (st,) = o.handle_bytes(encode_frame(0xC9, C.address, 1), 0.0)
    assert decode_frame(st).control == 0x0B
    assert o.handle_bytes(encode_frame(0xC9, 99, 1), 0.0) == []  # not our address


def test_injected_operate_is_executed_and_alerted() -> None:
    o, evil = (
        Outstation(C),
        MasterSession(
            C,
            __import__("gridresponder.cyber.master", fromlist=["MasterConfig"]).MasterConfig(
                address=66
            ),
        ),
    )
    ids = Ids()
    req = evil.direct_operate(evil.command_points({"Capacitor 1": 0.0}))
    for f in req.frames:
        ids.inspect_frame(5.0, "10.0.0.66:40513", "10.0.3.10:20000", f)
        o.handle_bytes(f, 5.0)
    assert o.commands[-1].source == 66 and o.commands[-1].device == "Capacitor 1"
    (alert,) = ids.drain()
    assert (alert.gid, alert.sid, alert.priority) == (1, 5000010, 1)
    line = alert.to_fast_alert()
    assert line.startswith("01/01-00:00:05.000000  [**] [1:5000010:1] SCADA_IDS: DNP3 - Operate")
    assert line.endswith("[Priority: 1] {TCP} 10.0.0.66:40513 -> 10.0.3.10:20000")


def test_ids_syn_threshold_and_function_rules() -> None:
    ids = Ids()
    for i in range(19):
        ids.observe_syn(i * 0.1, "a:1", "b:20000")
    assert ids.drain() == []
    ids.observe_syn(2.0, "a:1", "b:20000")
    (a,) = ids.drain()
    assert a.gsr == "1:5000001:1"
    assert a.to_fast_alert() == (
        "01/01-00:00:02.000000  [**] [1:5000001:1] TCP SYN flood attack detected [**] "
        "[Classification: Attempted Denial of Service] [Priority: 2] {TCP} a:1 -> b:20000"
    )
    for fc, sid in ((0x15, 1111201), (0x0D, 5000011), (0x0E, 5000012)):
        f = encode_frame(0xC4, 10, 1, segment_apdu(bytes((0xC0, fc)), 0)[0])
        ids.inspect_frame(3.0, "m", "o", f)
        assert [x.sid for x in ids.drain()] == [sid]
    bad = bytearray(encode_frame(0xC4, 10, 1, b"\xc0\xc0\x01\x3c\x01\x06"))
    bad[-1] ^= 0xFF
    ids.inspect_frame(4.0, "m", "o", bytes(bad))
    assert [(x.gid, x.sid) for x in ids.drain()] == [(145, 1)]
    assert isinstance(Alert(0, 1, 2, 3, "m", 1, "a", "b"), Alert)
