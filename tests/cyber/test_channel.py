"""Dnp3Channel on the simulated network: CommChannel contract, DoS, injection, topology."""

from __future__ import annotations

import numpy as np
import pytest

from gridresponder.cyber.attacks import CommandInjection, DosAttack
from gridresponder.cyber.channel import CommChannel
from gridresponder.cyber.netsim import CALIBRATED_FLOOD
from gridresponder.cyber.points import WSCC9_DEMO_DEVICES
from gridresponder.cyber.sim_channel import Dnp3Channel
from gridresponder.errors import InputError

NAMES = [d[0] for d in WSCC9_DEMO_DEVICES]
TRUTH = {
    "OLTC 1-4": {"tap_pos": 2.0, "p_mw": 10.0, "q_mvar": 1.0},
    "Battery 1": {"p_mw": 1.5, "q_mvar": 0.0, "soc": 0.5},
    "Capacitor 1": {"q_mvar": 10.0, "status": 1.0},
}


def make(seed: int = 0) -> Dnp3Channel:
    ch = Dnp3Channel.for_devices(WSCC9_DEMO_DEVICES, seed)
    ch.reset(NAMES, np.random.default_rng(seed))
    return ch


def test_protocol_and_topology_has_21_nodes() -> None:
    ch = make()
    assert isinstance(ch, CommChannel)
    assert sum(n.role != "attacker" for n in ch.topology.nodes) == 21


def test_poll_and_send_normal() -> None:
    ch = make()
    tel = ch.poll(TRUTH, 1.0)
    assert set(tel) == set(NAMES)
    b = tel["Battery 1"]
    assert not b.timed_out and b.age_s == 0.0 and b.values["soc"] == pytest.approx(0.5)
    assert 5.0 < b.rtt_ms < 40.0
    assert tel["Capacitor 1"].values["status"] == 1.0
    out = ch.send({"Battery 1": 2.0, "Capacitor 2": 1.0, "OLTC 1-4": 1.0})
    assert all(o.delivered and not o.timed_out for o in out.values())
    assert ch.outstation("C").values()["Capacitor 2"]["status"] == 1.0
    assert ch.drain_alerts() == []
    with pytest.raises(InputError):
        ch.send({"Nope": 1.0})


def test_dos_makes_outstation_unreachable_and_alerts() -> None:
    ch = make()
    ch.poll(TRUTH, 1.0)
    ch.set_attacked(["Battery 1"])
    tel = ch.poll(TRUTH, 1.0)
    outs = [ch.send({"Battery 1": 1.0})["Battery 1"] for _ in range(20)]
    assert sum(o.timed_out for o in outs) >= 15
    assert tel["OLTC 1-4"].timed_out is False
    alerts = ch.drain_alerts()
    assert any(a.sid == 5000001 for a in alerts)
    ch.set_attacked([])
    assert not ch.poll(TRUTH, 1.0)["Battery 1"].timed_out


def test_calibrated_dos_rtt_bimodal() -> None:
    ch = make(3)
    ch.schedule(DosAttack(outstation="C", flood=CALIBRATED_FLOOD))
    rtts = np.array([ch.poll(TRUTH, 1.0)["Battery 1"].rtt_ms for _ in range(400)])
    med = float(np.median(rtts))
    assert 120.0 < med < 170.0
    assert 0.02 < float(np.mean(rtts > 1000.0)) < 0.15


def test_command_injection_executes_and_is_detected() -> None:
    ch = make()
    seen = []
    ch.outstation("C").on_command = lambda d, p, v: seen.append((d, p, v)) or 0
    ch.schedule(CommandInjection("Capacitor 1", 0.0, at_s=0.5))
    ch.poll(TRUTH, 1.0)
    assert seen == [("Capacitor 1", "status", 0.0)]
    alerts = ch.drain_alerts()
    assert [a.sid for a in alerts] == [5000010]
    assert "10.0.0.66" in alerts[0].to_fast_alert()


def test_reproducible_with_seed() -> None:
    a = [make(7).poll(TRUTH, 1.0)["Battery 1"].rtt_ms for _ in range(1)]
    b = [make(7).poll(TRUTH, 1.0)["Battery 1"].rtt_ms for _ in range(1)]
    assert a == b


def test_fast_paths_send_real_frames() -> None:
    """Learned plans and the user-data hand-off give the same octets as the generic path."""
    from gridresponder.cyber.dnp3 import decode_frame
    from gridresponder.cyber.outstation import Outstation

    ch = make()
    st = ch._stations["C"]
    ref = Outstation(st.map)  # generic path only (handle_datagram), same inputs
    ref.handle_datagram(st.session.integrity_poll().frames[0], 0.0)  # mirror the start-up
    ref.handle_datagram(st.session.clear_restart().frames[0], 0.0)
    for k in range(160):
        truth = {"Battery 1": {"p_mw": k * 0.5, "q_mvar": -1.0, "soc": 0.5}}
        st.outstation.update_many(truth)
        ref.update_many(truth)
        req = (
            st.session.class0_poll()
            if k % 2
            else st.session.direct_operate_commands(
                {"Battery 1": float(k % 8), "Capacitor 1": float(k % 16 < 8)}
            )
        )
        (f,) = req.frames
        pairs = st.outstation.respond(f, float(k))
        assert [rf for rf, _ in pairs] == ref.handle_datagram(f, float(k))
        for rf, ud in pairs:
            assert ud is None or decode_frame(rf).user_data == ud
    assert st.outstation.stats.requests == ref.stats.requests
    assert st.outstation.stats.responses == ref.stats.responses
    assert st.outstation.values() == ref.values()


def test_ids_alerts_every_injected_frame() -> None:
    ch = make()
    ch.schedule(CommandInjection("Capacitor 1", 0.0, at_s=0.5))
    ch.schedule(CommandInjection("Capacitor 1", 0.0, at_s=1.5))
    ch.poll(TRUTH, 1.0)
    ch.poll(TRUTH, 1.0)
    assert [a.sid for a in ch.drain_alerts()] == [5000010, 5000010]
    recs = ch.records
    assert recs and all(not r.timed_out for r in recs)
