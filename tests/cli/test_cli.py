"""The CLI: JSON contracts, and bad input as one line with exit code 2."""

import json
import subprocess
import sys

import pytest

from conftest import run_cli

run = run_cli


def test_powerflow_json_contract():
    p = run("powerflow", "--case", "ieee24", "--contingency", "OLTC 24-3", "--json")
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    assert set(d) == {"converged", "buses", "branches", "losses_mw", "load_mw"}
    assert d["converged"] and len(d["buses"]) == 24 and len(d["branches"]) == 38
    trafo = next(b for b in d["branches"] if b["name"] == "OLTC 24-3")
    assert trafo["i_ka"] == 0.0


def test_contingencies_json():
    p = run("contingencies", "--case", "wscc9", "--order", "2", "--top", "3", "--json")
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    assert d["n_screened"] == 10 + 45 and len(d["top"]) == 3


def test_profile_shows_violations():
    d = json.loads(run("profile", "--case", "wscc9", "--json").stdout)
    assert d["violating_hours"] >= 6 and len(d["hours"]) == 24


def test_cases_show_and_export(tmp_path):
    d = json.loads(run("cases", "show", "wscc9", "--json").stdout)
    assert [c["bus"] for c in d["capacitors"]] == [7, 9]
    out = tmp_path / "w.json"
    assert run("cases", "export", "ieee24", "--out", str(out)).returncode == 0
    import pandapower as pp

    assert len(pp.from_json(str(out)).shunt) == 11


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("powerflow", "--case", "nope"), "unknown case 'nope'"),
        (("powerflow", "--case", "wscc9", "--contingency", "Line 1-2"), "unknown contingency"),
        (("contingencies", "--order", "3"), "order must be 1 or 2"),
        (("profile", "--day", "400"), "day must be in 0..363"),
        (("powerflow", "--load-scale", "abc"), "valid number"),
    ],
)
def test_bad_input_is_one_line_exit_2(args, message):
    p = run(*args)
    assert p.returncode == 2
    assert message in p.stderr
    assert "Traceback" not in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1


def test_malformed_spec_file(tmp_path):
    spec = tmp_path / "s.toml"
    spec.write_text(
        'name = "s"\nbase = "case9"\n[[capacitor]]\nname = "C"\nbus = 42\nq_mvar = 1.0\n'
    )
    p = run("cases", "show", str(spec))
    assert p.returncode == 2 and "C: bus 42 does not exist" in p.stderr


# ---- dnp3: the plant's outstations over TCP (``dnp3 outstation --case``) and ``dnp3 poll`` ----

DNP3_HOUR = 12


def independent_vm(plant, bus, *, cap_on=(False, False), outages=frozenset()):  # type: ignore[no-untyped-def]
    """The voltage at ``bus`` from a fresh PowerFlow of the plant's hour (seed-0 load draw)."""
    import numpy as np

    from gridresponder.cases.profiles import day_profile
    from gridresponder.cases.scenarios import get_scenario, resolve
    from gridresponder.grid import PowerFlow, Setpoints
    from gridresponder.grid.operating import DayConditions

    case = plant.case
    prof = day_profile(case.spec.profile, plant.day, len(case.net.load), np.random.default_rng(0))
    scen = resolve(get_scenario(case.name, "normal"), case)
    hc = DayConditions(case, prof, scen)[DNP3_HOUR]
    sp = Setpoints.neutral(case).with_(
        load_p_mw=hc.load_p_mw,
        load_q_mvar=hc.load_q_mvar,
        gen_p_mw=hc.gen_p_mw,
        cap_on=np.array(cap_on),
        outages=frozenset(outages),
    )
    r = PowerFlow(case).solve(sp)
    assert r.converged
    return float(r.vm_pu[list(case.bus_numbers).index(bus)])


@pytest.fixture(scope="module")
def served_plant():  # type: ignore[no-untyped-def]
    """``serving_plant("wscc9")``'s outstations on a free loopback port, in a thread."""
    import asyncio
    import threading

    from gridresponder.cli.commands_dnp3 import serving_plant
    from gridresponder.cyber.live import OutstationServer

    plant = serving_plant("wscc9", hour=DNP3_HOUR)
    loop = asyncio.new_event_loop()
    server = OutstationServer(plant.outstations, port=0)
    loop.run_until_complete(server.start())
    thread = threading.Thread(target=loop.run_forever, daemon=True)
    thread.start()
    try:
        yield plant, server.port
    finally:
        asyncio.run_coroutine_threadsafe(server.stop(), loop).result(5)
        loop.call_soon_threadsafe(loop.stop)
        thread.join(5)


def dnp3_poll(port, address, operate=None):  # type: ignore[no-untyped-def]
    import asyncio

    from gridresponder.cli.commands_dnp3 import poll_outstation, remote_map

    omap = remote_map(address, "wscc9", None)
    coro = poll_outstation(port, address, operate or [], 2.0, omap)
    return asyncio.run(asyncio.wait_for(coro, 10))


def address_of(plant, outstation):  # type: ignore[no-untyped-def]
    return next(o.address for o in plant.outstations if o.map.name == outstation)


def test_dnp3_capacitor_command_changes_status_and_voltage(served_plant):  # type: ignore[no-untyped-def]
    plant, port = served_plant
    cap = plant.case.capacitors[0]  # Capacitor 1 at bus 7
    cap_at = address_of(plant, plant.scada.outstation_of(cap.name))
    bus_at = address_of(plant, plant.scada.outstation_of(f"Bus {cap.bus}"))
    before = dnp3_poll(port, cap_at)
    assert not before["timed_out"] and before["points"][cap.name]["status"] == 0.0
    v0 = dnp3_poll(port, bus_at)["points"][f"Bus {cap.bus}"]["vm_pu"]
    assert v0 == pytest.approx(independent_vm(plant, cap.bus), abs=1e-6)
    (cmd,) = dnp3_poll(port, cap_at, ["status=1"])["commands"]
    assert cmd["status"] == 0 and cmd["device"] == cap.name and not cmd["timed_out"]
    after = dnp3_poll(port, cap_at)["points"][cap.name]
    assert after["status"] == 1.0 and after["q_mvar"] > 0.0
    v1 = dnp3_poll(port, bus_at)["points"][f"Bus {cap.bus}"]["vm_pu"]
    assert v1 > v0 + 1e-4  # switching the capacitor in raises its bus voltage
    assert v1 == pytest.approx(independent_vm(plant, cap.bus, cap_on=(True, False)), abs=1e-6)
    assert after["q_mvar"] == pytest.approx(cap.q_mvar * v1 * v1, rel=1e-5)
    dnp3_poll(port, cap_at, ["crob:0=0"])  # the index form still works
    assert dnp3_poll(port, cap_at)["points"][cap.name]["status"] == 0.0


def test_dnp3_battery_and_tap_commands_by_name(served_plant):  # type: ignore[no-untyped-def]
    from gridresponder.cyber.dnp3.objects import CommandStatus
    from gridresponder.errors import InputError

    plant, port = served_plant
    bat = address_of(plant, "C/Battery 1")
    assert dnp3_poll(port, bat, ["setpoint_mw=20"])["commands"][0]["status"] == 0
    assert dnp3_poll(port, bat)["points"]["Battery 1"]["p_mw"] == pytest.approx(20.0)
    over = dnp3_poll(port, bat, ["setpoint_mw=1000"])  # beyond p_max_mw (85 MW)
    assert over["commands"][0]["status"] == CommandStatus.OUT_OF_RANGE
    assert dnp3_poll(port, bat)["points"]["Battery 1"]["p_mw"] == pytest.approx(20.0)
    oltc = address_of(plant, "A/OLTC 1-4")
    assert dnp3_poll(port, oltc, ["tap_pos=2"])["commands"][0]["status"] == 0
    assert dnp3_poll(port, oltc)["points"]["OLTC 1-4"]["tap_pos"] == 2.0
    far = dnp3_poll(port, oltc, ["ao:0=99"])  # beyond tap_max
    assert far["commands"][0]["status"] == CommandStatus.OUT_OF_RANGE
    assert dnp3_poll(port, oltc)["points"]["OLTC 1-4"]["tap_pos"] == 2.0
    dnp3_poll(port, bat, ["setpoint_mw=0"])
    dnp3_poll(port, oltc, ["tap_pos=0"])
    with pytest.raises(InputError, match="not a command point"):
        dnp3_poll(port, oltc, ["status=1"])  # an OLTC has no status command


def test_dnp3_bus_rtu_serves_branches_and_breakers(served_plant):  # type: ignore[no-untyped-def]
    plant, port = served_plant
    rtu = address_of(plant, "B/buses")
    pts = dnp3_poll(port, rtu)["points"]
    assert set(pts) == {"Bus 2", "Bus 7", "Bus 8", "Line 7-8", "Line 8-9", "OLTC 2-8 (branch)"}
    assert pts["Line 8-9"]["closed"] == 1.0 and abs(pts["Line 8-9"]["p_mw"]) > 1.0
    (cmd,) = dnp3_poll(port, rtu, ["Line 8-9.closed=0"])["commands"]
    assert cmd["status"] == 0 and cmd["device"] == "Line 8-9"
    opened = dnp3_poll(port, rtu)["points"]
    assert opened["Line 8-9"]["closed"] == 0.0
    line = next(i for i, r in plant.case.net.line.iterrows() if (r.from_bus, r.to_bus) == (7, 8))
    expect = independent_vm(plant, 8, outages={("line", int(line))})
    assert opened["Bus 8"]["vm_pu"] == pytest.approx(expect, abs=1e-6)
    assert abs(opened["Bus 8"]["vm_pu"] - pts["Bus 8"]["vm_pu"]) > 1e-4
    dnp3_poll(port, rtu, ["Line 8-9.closed=1"])
    closed = dnp3_poll(port, rtu)["points"]
    assert closed["Line 8-9"]["closed"] == 1.0
    assert closed["Bus 8"]["vm_pu"] == pytest.approx(pts["Bus 8"]["vm_pu"], abs=1e-9)


def test_dnp3_bad_input_is_one_line_exit_2():
    for args, message in (
        (("dnp3", "outstation", "--case", "wscc9", "--hour", "24"), "--hour must be in 0..23"),
        (("dnp3", "outstation", "--case", "wscc9", "--scenario", "nope"), "nope"),
        (("dnp3", "poll", "--case", "wscc9", "--address", "99"), "no outstation at DNP3 address"),
    ):
        p = run(*args)
        assert p.returncode == 2, p.stderr
        assert message in p.stderr and "Traceback" not in p.stderr
        assert len(p.stderr.strip().splitlines()) == 1


def test_dnp3_cli_server_subprocess_poll_and_sigterm():
    import os
    import signal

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
        assert info["case"] == "wscc9" and info["hour"] == 12 and len(info["outstations"]) == 9
        rtu = next(o for o in info["outstations"] if o["name"] == "A/buses")
        assert [d for d, _ in rtu["devices"]][3:] == ["Line 4-5", "Line 9-4", "OLTC 1-4 (branch)"]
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
        again = subprocess.run(
            [*cli, "poll", "--port", str(info["port"]), "--address", str(cap["address"])]
            + ["--map-json", "/dev/stdin", "--json"],
            input=json.dumps(info),
            capture_output=True,
            text=True,
            timeout=60,
            check=False,
        )
        assert again.returncode == 0, again.stderr
        assert json.loads(again.stdout)["points"]["Capacitor 1"]["status"] == 1.0
    finally:
        proc.send_signal(signal.SIGTERM)
        rc = proc.wait(15)
    assert rc == 0


def test_run_takes_a_spec_file_as_its_case(tmp_path):
    # `--case FILE.toml` is accepted wherever a case name is: the engine's run too (it had
    # passed the spec's name on, and failed as an unknown case)
    from pathlib import Path

    import gridresponder

    spec = tmp_path / "my-wscc9.toml"
    shipped = Path(gridresponder.__file__).parent / "cases" / "data" / "wscc9.toml"
    text = shipped.read_text()
    assert text.startswith('name = "wscc9"\n')
    spec.write_text(text.replace('name = "wscc9"', 'name = "my-wscc9"', 1))
    p = run("run", "--case", str(spec), "--scenario", "normal", "--auto-apply", "--day", "49",
            f"--db={tmp_path / 's.sqlite'}", f"--report={tmp_path / 'r'}", "--json")  # fmt: skip
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    assert d["case"] == "my-wscc9" and d["policy_used"] == {"greedy": 24}
    p = run("run", "--case", str(spec), "--scenario", "normal", "--policy", "agent",
            f"--db={tmp_path / 'a.sqlite'}")  # fmt: skip
    assert p.returncode == 2 and "no trained policy is shipped" in p.stderr
