"""The plant: commands only through outstations, seeded noise, deadbands, SoC, the log."""

from __future__ import annotations

import numpy as np
import pytest

from gridresponder.cases import load_case
from gridresponder.cases.profiles import day_profile
from gridresponder.cases.scenarios import (
    DeviceUnreachable,
    MeasurementInjection,
    Scenario,
    SetpointInjection,
    get_scenario,
    resolve,
)
from gridresponder.cyber.attacks import ATTACKER_ADDRESS
from gridresponder.cyber.points import MASTER_ADDRESS
from gridresponder.errors import InputError
from gridresponder.grid import PowerFlow, Setpoints
from gridresponder.grid.operating import DayConditions
from gridresponder.plant import MeasurementNoise, Plant

OFF = MeasurementNoise.off()


@pytest.fixture(scope="module")
def wscc9():  # type: ignore[no-untyped-def]
    return load_case("wscc9")


def vm_reported(tel, bus: int) -> float:  # type: ignore[no-untyped-def]
    return float(tel[f"Bus {bus}"].values["vm_pu"])


def test_public_api_has_no_direct_command(wscc9) -> None:  # type: ignore[no-untyped-def]
    p = Plant(wscc9, get_scenario("wscc9", "normal"), day=9, seed=0)
    public = {n for n in dir(p) if not n.startswith("_")}
    assert public == {
        "attacks", "begin_hour", "case", "day", "end_hour", "flooded", "hour", "hour_open", "log",
        "now_s", "outstations", "scada", "scenario", "tap", "wire",
    }  # fmt: skip
    wire = p.wire()
    assert {n for n in dir(wire) if not n.startswith("_")} == {
        "drain_alerts", "poll", "records", "send", "traffic",
    }  # fmt: skip
    assert not hasattr(wire, "__dict__")  # slots only: nothing else hangs off it


def test_flooded_outstation_is_not_commanded_reachable_one_is(wscc9) -> None:  # type: ignore[no-untyped-def]
    p = Plant(wscc9, get_scenario("wscc9", "dos-battery1"), day=9, seed=0, noise=OFF)
    wire = p.wire()
    for h in range(7):
        p.begin_hour(h)
        if h < 6:
            p.end_hour()
    out = wire.send({"Battery 1": 20.0, "Capacitor 1": 1.0})
    assert out["Battery 1"].timed_out and not out["Battery 1"].delivered
    assert out["Capacitor 1"].delivered
    truth = p.end_hour()
    assert truth.settings["Battery 1"] == 0.0  # never reached its outstation
    assert truth.settings["Capacitor 1"] == 1.0
    bat, cap = p.log.commands[-2:]
    assert (bat.device, bat.reached, bat.applied, bat.status) == ("Battery 1", False, False, -1)
    assert (cap.device, cap.reached, cap.applied, cap.source) == (
        "Capacitor 1",
        True,
        True,
        "master",
    )
    assert p.log.unreached() == (bat,)
    assert [(o.kind, o.hour) for o in p.log.onsets] == [("DeviceUnreachable", 6)]
    tel = wire.poll()
    assert tel["Battery 1"].timed_out and not tel["Capacitor 1"].timed_out


def test_attacker_injection_arrives_from_attacker_address(wscc9) -> None:  # type: ignore[no-untyped-def]
    scen = Scenario(
        "inj", "attacker closes Capacitor 2", (SetpointInjection("Capacitor 2", 1.0, 3),)
    )
    p = Plant(wscc9, scen, day=9, seed=0, noise=OFF)
    for h in range(3):
        p.begin_hour(h)
        assert p.end_hour().settings["Capacitor 2"] == 0.0
    p.begin_hour(3)
    station = next(o for o in p.outstations if o.map.name == p.scada.outstation_of("Capacitor 2"))
    (ev,) = station.commands
    assert ev.source == ATTACKER_ADDRESS != MASTER_ADDRESS
    assert ev.time_s == pytest.approx(3 * 3600 + 0.5, abs=0.1)
    assert p.end_hour().settings["Capacitor 2"] == 1.0
    (rec,) = p.log.commands
    assert (rec.source, rec.reached, rec.applied, rec.hour) == ("attacker", True, True, 3)
    assert p.wire().drain_alerts()  # the IDS on the tap saw a non-master DIRECT_OPERATE


def test_oltc_out_of_range_refused_and_battery_limited_by_soc(wscc9, caplog) -> None:  # type: ignore[no-untyped-def]
    p = Plant(wscc9, get_scenario("wscc9", "normal"), day=9, seed=0, noise=OFF)
    wire = p.wire()
    p.begin_hour(0)
    with caplog.at_level("WARNING", logger="gridresponder.plant.plant"):
        out = wire.send({"OLTC 1-4": 99.0})
    assert not out["OLTC 1-4"].delivered and p.log.commands[-1].status == 12  # OUT_OF_RANGE
    o = wscc9.oltcs[0]
    want = f"OLTC 1-4.tap_pos = 99 refused: out of range (taps {o.tap_min}..{o.tap_max})"
    assert any(want in r.getMessage() for r in caplog.records)
    assert wire.send({"OLTC 1-4": 2.0})["OLTC 1-4"].delivered
    assert p.end_hour().settings["OLTC 1-4"] == 2.0
    # 85 MW for an hour from SoC 0.5 of 340 MWh at 95 %: the controller limits it
    b = wscc9.batteries[0]
    p.begin_hour(1)
    assert wire.send({"Battery 1": 85.0})["Battery 1"].delivered
    t = p.end_hour()
    hi = (b.soc_init - b.soc_min) * b.e_max_mwh * b.efficiency
    assert t.settings["Battery 1"] == pytest.approx(min(85.0, hi))


def test_soc_integration_matches_hand_computation(wscc9) -> None:  # type: ignore[no-untyped-def]
    b = wscc9.batteries[0]
    p = Plant(wscc9, get_scenario("wscc9", "normal"), day=9, seed=0, noise=OFF)
    wire = p.wire()
    soc = b.soc_init
    for h, mw in enumerate((20.0, -30.0, 0.0, 10.0)):
        p.begin_hour(h)
        wire.send({"Battery 1": mw})
        truth = p.end_hour()
        soc = (
            soc - mw / (b.efficiency * b.e_max_mwh)
            if mw >= 0
            else soc - b.efficiency * mw / b.e_max_mwh
        )
        assert truth.soc[0] == pytest.approx(soc, abs=1e-12)
    p.begin_hour(4)
    assert wire.poll()["Battery 1"].values["soc"] == pytest.approx(soc, abs=1e-6)


def _day_errors(case, seed: int, noise: MeasurementNoise):  # type: ignore[no-untyped-def]
    p = Plant(case, get_scenario(case.name, "normal"), day=9, seed=seed, noise=noise)
    buses = [r.bus for r in p.scada.of_kind("bus")]
    pos = {int(b): k for k, b in enumerate(case.bus_numbers)}
    rep, err = [], []
    for h in range(24):
        p.begin_hour(h)
        tel = p.wire().poll()
        t = p.end_hour()
        vals = [vm_reported(tel, b) for b in buses]
        rep.append(vals)
        err.append([v - t.vm_pu[pos[b]] for v, b in zip(vals, buses, strict=True)])
    return np.array(rep), np.array(err)


def test_noise_is_seeded_with_the_configured_sigma() -> None:
    case = load_case("ieee24")
    noise = MeasurementNoise(vm_sigma_pu=0.004, vm_deadband_pu=0.0)
    a, err = _day_errors(case, 3, noise)
    b, _ = _day_errors(case, 3, noise)
    c, _ = _day_errors(case, 4, noise)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert err.size == 24 * 24
    assert np.std(err) == pytest.approx(0.004, rel=0.12)
    assert abs(np.mean(err)) < 3 * 0.004 / np.sqrt(err.size)


def test_deadband_holds_small_changes(wscc9) -> None:  # type: ignore[no-untyped-def]
    held = MeasurementNoise(0.0, 0.0, 0.0, vm_deadband_pu=1.0, pq_deadband_mw=0.0)
    rep, err = _day_errors(wscc9, 0, held)
    assert np.all(rep == rep[0])  # every change of the day is within 1 pu: nothing moves
    assert np.ptp(err, axis=0).max() > 1e-3  # while the truth did move
    _, err0 = _day_errors(wscc9, 0, OFF)
    assert np.abs(err0).max() < 1e-6  # no deadband, no noise: the solved value (float32)


def _day_angles(case, noise: MeasurementNoise):  # type: ignore[no-untyped-def]
    """(24, n_rtu_bus) the angles the bus RTUs report each hour of day 9, degrees."""
    p = Plant(case, get_scenario(case.name, "normal"), day=9, seed=0, noise=noise)
    buses = [r.bus for r in p.scada.of_kind("bus")]
    out = []
    for h in range(24):
        p.begin_hour(h)
        tel = p.wire().poll()
        out.append([float(tel[f"Bus {b}"].values["va_deg"]) for b in buses])
        p.end_hour()
    return np.array(out)


def test_angles_have_their_own_deadband_not_the_flows(wscc9) -> None:  # type: ignore[no-untyped-def]
    solved = _day_angles(wscc9, OFF)
    assert np.ptp(solved, axis=0).max() > 1.0  # the angles move over the day
    # a flow deadband, however wide, does not hold an angle (it did: degrees read as MW)
    wide_mw = MeasurementNoise(0.0, 0.0, 0.0, vm_deadband_pu=0.0, pq_deadband_mw=1e3,
                               va_deadband_deg=0.0)  # fmt: skip
    np.testing.assert_allclose(_day_angles(wscc9, wide_mw), solved, atol=1e-4)
    wide_deg = MeasurementNoise(0.0, 0.0, 0.0, vm_deadband_pu=0.0, pq_deadband_mw=0.0,
                                va_deadband_deg=1e3)  # fmt: skip
    held = _day_angles(wscc9, wide_deg)
    assert np.all(held == held[0])  # the angle deadband holds every angle at its first report
    assert MeasurementNoise().va_deadband_deg < MeasurementNoise().va_sigma_deg


def test_measurement_injection_offsets_that_bus_only(wscc9) -> None:  # type: ignore[no-untyped-def]
    scen = Scenario("mitm", "bus 6 reads high", (MeasurementInjection(6, 0.05, 2, 4),))
    p = Plant(wscc9, scen, day=9, seed=0, noise=OFF)
    q = Plant(wscc9, get_scenario("wscc9", "normal"), day=9, seed=0, noise=OFF)
    for h in range(5):
        p.begin_hour(h)
        q.begin_hour(h)
        tp, tq = p.wire().poll(), q.wire().poll()
        for r in p.scada.of_kind("bus"):
            d = vm_reported(tp, r.bus) - vm_reported(tq, r.bus)
            want = 0.05 if (r.bus == 6 and 2 <= h < 4) else 0.0
            assert d == pytest.approx(want, abs=1e-6), (h, r.bus)
        np.testing.assert_array_equal(p.end_hour().vm_pu, q.end_hour().vm_pu)  # no physics


def test_hours_in_order_and_errors(wscc9) -> None:  # type: ignore[no-untyped-def]
    p = Plant(wscc9, get_scenario("wscc9", "normal"), day=9, seed=0)
    with pytest.raises(InputError):
        p.end_hour()
    p.begin_hour(2)
    with pytest.raises(InputError):
        p.begin_hour(1)
    with pytest.raises(InputError):
        Plant(wscc9, get_scenario("wscc9", "normal"), day=400, seed=0)
    with pytest.raises(InputError):
        Plant(wscc9, Scenario("x", "", (DeviceUnreachable("Battery 9"),)), day=9, seed=0)


class _CountingFlow(PowerFlow):
    """A PowerFlow that counts its solves (the plant owns it through ``flow=``)."""

    solves = 0

    def solve(self, sp):  # type: ignore[no-untyped-def]
        _CountingFlow.solves += 1
        return super().solve(sp)


def test_a_batch_of_commands_costs_one_solve_and_reads_see_it(wscc9) -> None:  # type: ignore[no-untyped-def]
    p = Plant(wscc9, get_scenario("wscc9", "normal"), day=9, seed=0, noise=OFF,
              flow=_CountingFlow(wscc9))  # fmt: skip
    wire = p.wire()
    p.begin_hour(12)
    _CountingFlow.solves = 0
    batch = {"Capacitor 1": 1.0, "Capacitor 2": 1.0, "OLTC 1-4": -3.0, "OLTC 2-8": 2.0}
    assert all(o.delivered for o in wire.send(batch).values())
    assert _CountingFlow.solves == 0  # nobody has looked yet
    tel = wire.poll()
    assert _CountingFlow.solves == 1  # the first READ brought every database up to date
    wire.poll()
    assert _CountingFlow.solves == 1
    # what the RTUs report is the grid with all four commands applied, solved independently
    truth = p.end_hour()
    ref = PowerFlow(wscc9)
    sp = Setpoints.neutral(wscc9)
    profile = day_profile(wscc9.spec.profile, 9, len(wscc9.net.load), np.random.default_rng(0))
    cond = DayConditions(wscc9, profile, resolve(get_scenario("wscc9", "normal"), wscc9))
    sp = cond[12].apply(sp).with_(cap_on=np.array([True, True]), tap_pos=np.array([-3, 2, 0]))
    vm = ref.solve(sp).vm_pu
    np.testing.assert_allclose(truth.vm_pu, vm, atol=1e-9)
    for k, bus in enumerate(wscc9.bus_numbers):
        if f"Bus {bus}" in tel:
            assert vm_reported(tel, int(bus)) == pytest.approx(vm[k], abs=1e-6)  # float32
