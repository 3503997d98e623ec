"""The DNP3 channel's fast path against its codec path: frame for frame, outcome for outcome.

The same sequence (reset, commands, polls, DoS via ``set_attacked``, a calibrated flood with
retries, an injected command, failing ``on_command`` hooks, a second episode) runs through a
codec channel and a fast channel with the same seed; every frame put on the simulated wire
(the ``tap``), every outcome, the master's log, the IDS alerts and each outstation's state
must be identical.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import pytest

from gridresponder.cyber.attacks import CommandInjection, DosAttack
from gridresponder.cyber.bench import IEEE24_LIKE_DEVICES
from gridresponder.cyber.master import MasterConfig
from gridresponder.cyber.netsim import CALIBRATED_FLOOD
from gridresponder.cyber.outstation import Outstation
from gridresponder.cyber.outstation_fast import FastOutstation
from gridresponder.cyber.points import KIND_POINTS, WSCC9_DEMO_DEVICES, as_specs, build_point_map
from gridresponder.cyber.sim_channel import Dnp3Channel, Dnp3ChannelConfig
from gridresponder.errors import InputError

#: One outstation per device, as the cases' SCADA spec names them (``station/device``).
PER_DEVICE = (
    ("Capacitor 1", "capacitor", "B/Capacitor 1"),
    ("Capacitor 2", "capacitor", "A/Capacitor 2"),
    ("OLTC 1-4", "oltc", "A/OLTC 1-4"),
    ("OLTC 2-8", "oltc", "B/OLTC 2-8"),
    ("OLTC 3-6", "oltc", "C/OLTC 3-6"),
    ("Battery 1", "battery", "C/Battery 1"),
)
DEVICE_LISTS = {"per-device": PER_DEVICE, "demo": WSCC9_DEMO_DEVICES, "ieee24": IEEE24_LIKE_DEVICES}


def _commands(specs: Sequence[Any], rng: np.random.Generator) -> dict[str, float]:
    """Random set-points: capacitors/breakers 0/1, taps integers, MW continuous (or NaN)."""
    out: dict[str, float] = {}
    for s in specs:
        if s.kind in ("capacitor", "breaker"):
            out[s.name] = float(rng.integers(0, 2))
        elif s.kind == "oltc":
            out[s.name] = float(rng.integers(-3, 4))
        elif s.kind in ("battery", "generator"):
            out[s.name] = float(rng.choice([-1.0, 0.0, 0.5, rng.normal(), math.nan, 1e-42]))
    return out


def _truth(specs: Sequence[Any], rng: np.random.Generator) -> dict[str, dict[str, float]]:
    out = {}
    for s in specs:
        ai, bi, _, _ = KIND_POINTS[s.kind]
        out[s.name] = {p: float(rng.normal()) for p in ai} | {
            p: float(rng.integers(0, 2)) for p in bi
        }
    return out


def _hook() -> Callable[[str, str, float], int]:
    """An ``on_command`` that refuses some commands (LOCAL): the echo with a status."""

    def handler(device: str, point: str, value: float) -> int:
        return 7 if 0.4 < value < 0.6 or value == 3.0 else 0

    return handler


def run(
    devices: Sequence[Any],
    *,
    fast: bool,
    seed: int = 0,
    steps: int = 30,
    lists: bool = False,
    config: Dnp3ChannelConfig | None = None,
) -> tuple[list[Any], list[Any], Dnp3Channel]:
    """The scenario; (wire frames, outcomes per call, channel)."""
    specs = as_specs(devices)
    base = config or Dnp3ChannelConfig()
    cfg = Dnp3ChannelConfig(
        master=base.master, dos_flood=base.dos_flood, startup=base.startup, fast=fast
    )
    ch = Dnp3Channel(devices, np.random.default_rng(seed), cfg)
    wire: list[Any] = []
    ch.tap = lambda *frame: wire.append(frame)
    names = [s.name for s in specs]
    commandable = [s for s in specs if s.kind != "bus"]
    rng = np.random.default_rng(seed + 1)
    out: list[Any] = []
    stations = [om.name for om in ch.point_map.outstations]

    def episode(k: int) -> None:
        out.append(("episode", ch.records, dict(ch.ids.counts)))  # before reset clears them
        ch.reset(names, np.random.default_rng(seed + 100 + k))
        for name in stations[::3]:
            ch.outstation(name).on_command = _hook()

    episode(0)
    for step in range(steps):
        if step == 4:
            ch.set_attacked([commandable[-1].name])  # severe DoS: timeouts
        if step == 9:
            ch.set_attacked([])
        if step == 11:
            st = stations[0]
            t0 = ch.now_s
            ch.schedule(
                DosAttack(outstation=st, start_s=t0, end_s=t0 + 8e4, flood=CALIBRATED_FLOOD)
            )
        if step == 13:
            ch.schedule(CommandInjection(commandable[0].name, 1.0, at_s=ch.now_s + 0.5))
        if step == 20:
            episode(1)  # a new episode: the fast path keeps its templates and memos
        cmds = _commands(commandable, rng)
        if lists:
            out.append(("send", ch.send_values(list(cmds), list(cmds.values()))))
        else:
            out.append(("send", repr(ch.send(cmds))))
        truth = _truth(specs, rng)
        dt = 3600.0 if step % 5 else 1.0
        if lists:
            vals, timed_out, rtt, age = ch.poll_values(list(truth), list(truth.values()), dt)
            out.append(("poll", repr((vals, timed_out, rtt, age))))
        else:
            out.append(("poll", repr(ch.poll(truth, dt))))
        out.append(("alerts", ch.drain_alerts()))
    return wire, out, ch


def _state(ch: Dnp3Channel) -> list[Any]:
    """Everything observable of a channel after a run."""
    st: list[Any] = [ch.records, dict(ch.ids.counts), repr(ch.rtt_ms), ch.now_s]
    net = ch.network
    st.append((net.frames_sent, net.frames_lost, net.octets_sent))
    for om in ch.point_map.outstations:
        o = ch.outstation(om.name)
        st.append((om.name, o.stats, repr(o.commands), repr(o.values()), o.restart, len(o.errors)))
    return st


@pytest.mark.parametrize("which", sorted(DEVICE_LISTS))
def test_fast_path_is_frame_for_frame_the_codec_path(which: str) -> None:
    devices = DEVICE_LISTS[which]
    wire0, out0, ch0 = run(devices, fast=False)
    wire1, out1, ch1 = run(devices, fast=True)
    assert len(wire0) > 200
    assert any(arr is None for *_, arr, _ in wire0)  # the DoS lost frames
    assert any(src == "attacker" for src, *_ in wire0)
    assert wire1 == wire0  # (sender, receiver, sent s, arrived s, octets) of every frame
    assert out1 == out0
    assert _state(ch1) == _state(ch0)
    sids = {a.sid for tag, *rest in out0 if tag == "alerts" for a in rest[0]}
    assert {5000001, 5000010} <= sids  # the DoS (SYN flood) and the injection were seen
    assert any("timed_out=True" in rest[0] for tag, *rest in out0 if tag == "poll")
    assert any("delivered=False" in rest[0] for tag, *rest in out0 if tag == "send")


@pytest.mark.parametrize("which", ["per-device", "demo"])
def test_fast_path_with_retries_and_without_startup(which: str) -> None:
    config = Dnp3ChannelConfig(
        master=MasterConfig(response_timeout_s=0.13, max_retries=2, retry_period_s=0.5),
        dos_flood=CALIBRATED_FLOOD,
        startup=False,
    )
    wire0, out0, ch0 = run(DEVICE_LISTS[which], fast=False, config=config, seed=5)
    wire1, out1, ch1 = run(DEVICE_LISTS[which], fast=True, config=config, seed=5)
    records = [r for tag, *rest in out0 if tag == "episode" for r in rest[0]]
    assert any(r.attempts > 1 for r in records)  # the retries were exercised
    assert any(r.timed_out for r in records)
    assert wire1 == wire0 and out1 == out0 and _state(ch1) == _state(ch0)


def test_list_calls_match_the_mapping_calls_on_both_paths() -> None:
    ref = run(PER_DEVICE, fast=False)
    for fast in (False, True):
        wire, out, ch = run(PER_DEVICE, fast=fast, lists=True)
        assert wire == ref[0]
        assert _state(ch) == _state(ref[2])
    codec_lists = run(PER_DEVICE, fast=False, lists=True)[1]
    assert run(PER_DEVICE, fast=True, lists=True)[1] == codec_lists


def test_served_outstations_on_the_fast_path() -> None:
    """Served (plant-owned, plain) outstations: the master's templates, the codec outstation."""
    pmap = build_point_map(WSCC9_DEMO_DEVICES)

    def served(fast: bool) -> tuple[list[Any], list[Any]]:
        outs = [Outstation(om) for om in pmap.outstations]
        ch = Dnp3Channel.serving(outs, np.random.default_rng(3), Dnp3ChannelConfig(fast=fast))
        wire: list[Any] = []
        ch.tap = lambda *frame: wire.append(frame)
        res = []
        for k in range(12):
            ch.advance_to(ch.now_s + 2.0)
            res.append(repr(ch.send({"Battery 1": k * 0.25, "Capacitor 1": float(k % 2)})))
            res.append(repr(ch.read()))
        return wire, res + [ch.records, [o.stats for o in outs]]

    assert served(True) == served(False)


def test_fast_path_takes_no_codec_step_in_normal_operation(monkeypatch: pytest.MonkeyPatch) -> None:
    """Non-vacuity: after warm-up the fast channel never calls the outstation's codec entry."""
    calls = {"respond": 0}
    orig = Outstation.respond

    def counting(self: Outstation, frame: bytes, now_s: float) -> Any:
        calls["respond"] += 1
        return orig(self, frame, now_s)

    monkeypatch.setattr(Outstation, "respond", counting)
    names = [d[0] for d in PER_DEVICE]
    rng = np.random.default_rng(0)
    specs = as_specs(PER_DEVICE)
    for fast in (False, True):
        ch = Dnp3Channel(PER_DEVICE, np.random.default_rng(0), Dnp3ChannelConfig(fast=fast))
        ch.reset(names, np.random.default_rng(1))
        calls["respond"] = 0
        for _ in range(10):
            ch.send(_commands(specs, rng))
            ch.poll(_truth(specs, rng), 3600.0)
        assert all(isinstance(ch.outstation(n), FastOutstation) == fast for n in ch._stations)
        assert calls["respond"] == (0 if fast else 10 * 2 * len(PER_DEVICE))


def test_fast_path_decoded_the_commands_the_outstation_applied() -> None:
    """``on_command`` and the database see the value the outstation decoded from the frame."""
    ch = Dnp3Channel(PER_DEVICE, np.random.default_rng(0), Dnp3ChannelConfig(fast=True))
    ch.reset([d[0] for d in PER_DEVICE], np.random.default_rng(1))
    seen: list[tuple[str, str, float]] = []
    ch.outstation("C/Battery 1").on_command = lambda d, p, v: seen.append((d, p, v)) or 0
    out = ch.send_values(["Battery 1", "Capacitor 1"], [0.1, 1.0])
    assert out == [True, True]
    assert seen == [("Battery 1", "setpoint_mw", float(np.float32(0.1)))]  # float32 on the wire
    assert ch.outstation("B/Capacitor 1").values()["Capacitor 1"]["status"] == 1.0
    assert ch.outstation("C/Battery 1").commands[-1].value == float(np.float32(0.1))


def test_fast_channel_rejects_what_the_codec_rejects() -> None:
    for fast in (False, True):
        ch = Dnp3Channel(PER_DEVICE, np.random.default_rng(0), Dnp3ChannelConfig(fast=fast))
        ch.reset([d[0] for d in PER_DEVICE], np.random.default_rng(1))
        with pytest.raises(InputError):
            ch.send({"Nope": 1.0})
        with pytest.raises(InputError):
            ch.send_values(["Battery 1", "Battery 1"], [1.0, 2.0])
        with pytest.raises(InputError):
            ch.send_values(["Battery 1"], [1.0, 2.0])
        with pytest.raises(InputError):
            ch.poll_values(["Nope"], [{}], 1.0)
        with pytest.raises(OverflowError):  # a set-point beyond float32, as the codec
            ch.send({"Battery 1": 1e40})
