"""GridSimulator behind live DNP3 outstations: poll, operate, re-solve, poll again."""

from __future__ import annotations

import asyncio
import json
import os
import signal
import subprocess
import sys
import threading
from collections.abc import Iterator

import numpy as np
import pytest

from gridresponder.cases.profiles import day_profile
from gridresponder.cases.scenarios import get_scenario, resolve
from gridresponder.cli.commands_dnp3 import _poll, _remote_map
from gridresponder.cyber.dnp3.objects import CommandStatus
from gridresponder.cyber.live import OutstationServer
from gridresponder.cyber.sim_channel import Dnp3Channel
from gridresponder.env.gridsim import GridSimulator
from gridresponder.errors import InputError
from gridresponder.grid import PowerFlow, Setpoints
from gridresponder.grid.operating import DayConditions

HOUR = 12


def independent_vm(sim: GridSimulator, cap_on: list[bool], bus: int) -> float:
    """Solve the same setpoints with a fresh PowerFlow: the voltage at ``bus``."""
    case = sim.case
    prof = day_profile(case.spec.profile, sim.day, len(case.net.load))
    hc = DayConditions(case, prof, resolve(get_scenario(case.name, "normal"), case))[HOUR]
    sp = Setpoints.neutral(case).with_(
        load_p_mw=hc.load_p_mw,
        load_q_mvar=hc.load_q_mvar,
        gen_p_mw=hc.gen_p_mw,
        cap_on=np.array(cap_on),
    )
    r = PowerFlow(case).solve(sp)
    assert r.converged
    return float(r.vm_pu[list(case.bus_numbers).index(bus)])


@pytest.fixture(scope="module")
def served() -> Iterator[tuple[GridSimulator, int]]:
    """The wscc9 simulator's outstations on a free loopback port, in a background thread."""
    sim = GridSimulator("wscc9", hour=HOUR)
    loop = asyncio.new_event_loop()
    server = OutstationServer(sim.outstations, port=0)
    loop.run_until_complete(server.start())
    thread = threading.Thread(target=loop.run_forever, daemon=True)
    thread.start()
    try:
        yield sim, server.port
    finally:
        asyncio.run_coroutine_threadsafe(server.stop(), loop).result(5)
        loop.call_soon_threadsafe(loop.stop)
        thread.join(5)


def poll(port: int, address: int, operate: list[str] | None = None) -> dict:  # type: ignore[type-arg]
    omap = _remote_map(address, "wscc9", None)
    return asyncio.run(asyncio.wait_for(_poll(port, address, operate or [], 2.0, omap), 10))


def test_poll_operate_capacitor_changes_status_and_voltage(served) -> None:  # type: ignore[no-untyped-def]
    sim, port = served
    cap = sim.case.capacitors[0]  # Capacitor 1 at bus 7
    cap_om = sim.outstation_of(cap.name).map
    bus_om = sim.outstation_of(f"Bus {cap.bus}").map
    before = poll(port, cap_om.address)
    assert not before["timed_out"] and before["points"][cap.name]["status"] == 0.0
    v0 = poll(port, bus_om.address)["points"][f"Bus {cap.bus}"]["vm_pu"]
    assert v0 == pytest.approx(independent_vm(sim, [False, False], cap.bus), abs=1e-6)
    res = poll(port, cap_om.address, ["status=1"])
    (cmd,) = res["commands"]
    assert cmd["status"] == 0 and cmd["device"] == cap.name and not cmd["timed_out"]
    after = poll(port, cap_om.address)
    assert after["points"][cap.name]["status"] == 1.0
    assert after["points"][cap.name]["q_mvar"] > 0.0
    v1 = poll(port, bus_om.address)["points"][f"Bus {cap.bus}"]["vm_pu"]
    assert v1 > v0 + 1e-4  # switching the capacitor in raises its bus voltage
    assert v1 == pytest.approx(independent_vm(sim, [True, False], cap.bus), abs=1e-6)
    poll(port, cap_om.address, ["crob:0=0"])  # the index form still works
    assert poll(port, cap_om.address)["points"][cap.name]["status"] == 0.0


def test_battery_and_tap_commands_by_name(served) -> None:  # type: ignore[no-untyped-def]
    sim, port = served
    bat = sim.outstation_of("Battery 1").map
    res = poll(port, bat.address, ["setpoint_mw=20"])
    assert res["commands"][0]["status"] == 0
    assert poll(port, bat.address)["points"]["Battery 1"]["p_mw"] == pytest.approx(20.0)
    res = poll(port, bat.address, ["setpoint_mw=1000"])  # beyond p_max_mw
    assert res["commands"][0]["status"] == CommandStatus.OUT_OF_RANGE
    oltc = sim.outstation_of("OLTC 1-4").map
    assert poll(port, oltc.address, ["tap_pos=2"])["commands"][0]["status"] == 0
    assert sim.setpoints.tap_pos[0] == 2
    poll(port, bat.address, ["setpoint_mw=0"])
    poll(port, oltc.address, ["tap_pos=0"])
    with pytest.raises(InputError):
        poll(port, oltc.address, ["status=1"])  # an OLTC has no status command


def test_in_process_channel_bound_to_simulator() -> None:
    sim = GridSimulator("wscc9", hour=HOUR)
    ch = Dnp3Channel.for_devices(sim.devices, 0)
    ch.reset([d[0] for d in sim.devices], np.random.default_rng(0))
    sim.bind(ch)
    out = ch.send({"Capacitor 2": 1.0})
    assert out["Capacitor 2"].delivered and bool(sim.setpoints.cap_on[1])
    tel = ch.poll(sim.truth(), 1.0)
    assert tel["Capacitor 2"].values["status"] == 1.0
    assert tel["Bus 9"].values["vm_pu"] == pytest.approx(sim.bus_vm_pu(9), abs=1e-6)
    assert sim.command("OLTC 1-4", "tap_pos", 99) == CommandStatus.OUT_OF_RANGE
    assert sim.command("Bus 9", "vm_pu", 1.0) == CommandStatus.NOT_SUPPORTED
    with pytest.raises(InputError):
        GridSimulator("wscc9", hour=24)


def test_cli_server_subprocess_poll_and_sigterm() -> None:
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    cli = [sys.executable, "-m", "gridresponder.cli.main", "dnp3"]
    proc = subprocess.Popen(
        [*cli, "outstation", "--case", "wscc9", "--port", "0"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        assert proc.stdout is not None
        info = json.loads(proc.stdout.readline())
        assert info["case"] == "wscc9" and len(info["outstations"]) == 9
        cap = next(o for o in info["outstations"] if o["name"].endswith("/Capacitor 1"))
        p = subprocess.run(
            [*cli, "poll", "--port", str(info["port"]), "--address", str(cap["address"])]
            + ["--case", "wscc9", "--operate", "status=1", "--json"],
            capture_output=True,
            text=True,
            timeout=60,
            check=False,
        )
        assert p.returncode == 0, p.stderr
        d = json.loads(p.stdout)
        assert d["points"]["Capacitor 1"]["status"] == 0.0 and d["commands"][0]["status"] == 0
        assert d["rtt_ms"] > 0
    finally:
        proc.send_signal(signal.SIGTERM)
        rc = proc.wait(15)
    assert rc == 0
