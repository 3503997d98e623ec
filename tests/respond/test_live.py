"""Live mode: the grid simulator behind DNP3 outstations on loopback TCP, the engine as master."""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np
import pytest

from gridresponder.cases import scenarios as sc
from gridresponder.respond.engine import EngineConfig, ResponseEngine
from gridresponder.respond.store import EventStore
from gridresponder.respond.testbed import LiveGrid


def _threads() -> set[str]:
    return {t.name for t in threading.enumerate() if t.name.startswith(("live-", "hmi"))}


def test_command_over_tcp_changes_the_simulator_and_telemetry() -> None:
    grid = LiveGrid("wscc9", "normal", day=8, seed=0)
    try:
        ch = grid.channel()
        names = [d.name for d in grid.sim.point_map.devices if not d.name.startswith("Bus ")]
        ch.reset(names, np.random.default_rng(0))
        truth = {n: {} for n in names}
        ch.poll(truth, 0.0)
        vm_before = ch.values["Bus 9"]["vm_pu"] if "Bus 9" in ch.values else None
        assert ch.values["Capacitor 1"]["status"] == 0.0
        out = ch.send({"Capacitor 1": 1.0})
        assert out["Capacitor 1"].delivered and not out["Capacitor 1"].timed_out
        assert grid.sim.setpoints.cap_on[0]
        assert grid.sim.history[-1].device == "Capacitor 1"
        tel = ch.poll(truth, 0.0)
        assert tel["Capacitor 1"].values["status"] == 1.0
        assert tel["Capacitor 1"].rtt_ms > 0
        vm, converged, _ = grid.state()
        assert converged
        buses = [v["vm_pu"] for d, v in ch.values.items() if d.startswith("Bus ")]
        assert buses and all(np.isfinite(buses))
        if vm_before is not None:
            assert ch.values["Bus 9"]["vm_pu"] != vm_before
    finally:
        grid.stop()
    assert not _threads()


def test_dos_is_a_bounded_flood_and_commands_time_out() -> None:
    grid = LiveGrid("wscc9", "dos-battery1", day=8, seed=0)
    try:
        ch = grid.channel()
        ch.reset(["Battery 1", "Capacitor 1"], np.random.default_rng(0))
        ch.set_attacked({"Battery 1"})
        assert 0 < ch.wait_floods() <= ch.config.flood_connections
        out = ch.send({"Battery 1": 5.0, "Capacitor 1": 1.0})
        assert out["Battery 1"].timed_out and not out["Battery 1"].delivered
        assert out["Capacitor 1"].delivered
        assert grid.sim.setpoints.battery_p_mw[0] == 0.0  # never reached the simulator
        alerts = ch.drain_alerts()
        assert any("SYN flood" in a.msg for a in alerts)
    finally:
        grid.stop()


def _engine(tmp_path: Path, scenario: str = "dos-battery1", **kw: object) -> ResponseEngine:
    store = EventStore.open(tmp_path / "live.sqlite")
    cfg = EngineConfig(
        case="wscc9",
        scenario=scenario,
        auto_apply=True,
        use_detector=False,
        policy="search",
        live=True,
        **kw,  # type: ignore[arg-type]
    )
    return ResponseEngine(cfg, store)


def test_twin_and_simulator_agree_over_the_day(tmp_path: Path) -> None:
    eng = _engine(tmp_path)
    gaps: list[float] = []

    def check(entry: dict[str, object]) -> None:
        vm, converged, _ = eng.live.state()
        assert converged
        gaps.append(float(np.max(np.abs(vm - eng.env.last_vm()))))

    try:
        s = eng.run(on_hour=check)
    finally:
        eng.close()
    assert len(gaps) == 24
    assert max(gaps) < 1e-6, gaps
    assert s.commands_delivered == s.commands_sent > 0
    assert s.violations_with_engine < s.violations_without_engine
    assert not _threads()


def test_dead_outstation_is_an_alert_not_a_crash(tmp_path: Path) -> None:
    eng = _engine(tmp_path, scenario="normal")
    victim = next(n for n in eng.live.servers if n.endswith("Capacitor 1"))

    def kill(entry: dict[str, object]) -> None:
        if entry["hour"] == 3:
            eng.live.kill_outstation(victim)

    try:
        s = eng.run(on_hour=kill)
    finally:
        eng.close()
    alerts = [e.payload["msg"] for e in eng.store.events(s.run_id, "alert")]
    assert any("not answering" in m and victim in m for m in alerts), alerts
    assert eng.store.run(s.run_id).status == "finished"


def test_diverged_power_flow_is_an_alert_not_a_crash(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    island = sc.Scenario(
        "island-5",
        "bus 5 islanded with its load",
        (sc.Outage("line", (4, 5), 6), sc.Outage("line", (5, 6), 6)),
    )
    monkeypatch.setitem(sc._LIBRARY, "island-5", {"wscc9": island})
    store = EventStore.open(tmp_path / "div.sqlite")
    cfg = EngineConfig(
        case="wscc9", scenario="island-5", auto_apply=True, use_detector=False, policy="search"
    )
    eng = ResponseEngine(cfg, store)
    s = eng.run()
    eng.close()
    alerts = [e.payload["msg"] for e in store.events(s.run_id, "alert")]
    assert any("diverged" in m for m in alerts), alerts
    assert store.run(s.run_id).status == "finished"
