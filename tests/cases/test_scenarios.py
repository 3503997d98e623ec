import re
import typing

import numpy as np
import pytest

from gridresponder.cases import load_case
from gridresponder.cases.scenarios import (
    BreakerTrip,
    DeviceUnreachable,
    LoadLoss,
    MeasurementInjection,
    Outage,
    Scenario,
    get_scenario,
    resolve,
    scenario_names,
)
from gridresponder.errors import InputError


def test_predefined_names():
    assert set(scenario_names("wscc9")) == {"normal", "dos-battery1", "line-outage", "load-loss"}
    assert set(scenario_names("ieee24")) == {"normal", "uc1", "uc2", "line-outage", "load-loss"}


def test_dos_battery1_timeline():
    case = load_case("wscc9")
    r = resolve(get_scenario("wscc9", "dos-battery1"), case)
    assert r.unreachable[5] == frozenset() and r.unreachable[6] == {"Battery 1"}
    assert r.unreachable[23] == {"Battery 1"}
    assert all(o == frozenset() for o in r.outages)


def test_uc1_uc2_outages():
    case = load_case("ieee24")
    net = case.net
    t = next(i for i, row in net.trafo.iterrows() if {row.hv_bus, row.lv_bus} == {23, 2})
    g = next(i for i, row in net.gen.iterrows() if row.bus == 21)
    uc1 = resolve(get_scenario("ieee24", "uc1"), case)
    uc2 = resolve(get_scenario("ieee24", "uc2"), case)
    assert uc1.outages[6] == {("trafo", t)} and uc1.outages[0] == frozenset()
    assert uc2.outages[6] == {("trafo", t), ("gen", g)}
    assert get_scenario("ieee24", "uc2").cyber


def test_load_loss_factor():
    case = load_case("wscc9")
    r = resolve(Scenario("x", "", (LoadLoss(7, 0.6, 6, 10),)), case)
    row = int((case.net.load.bus == 6).to_numpy().nonzero()[0][0])
    assert r.load_factor[6, row] == pytest.approx(0.4) and r.load_factor[10, row] == 1.0


@pytest.mark.parametrize(
    ("scenario", "message"),
    [
        (Scenario("x", "", (Outage("line", (1, 9)),)), "has no line at bus(es) 1-9"),
        (Scenario("x", "", (DeviceUnreachable("Battery 7"),)), "has no device 'Battery 7'"),
        (Scenario("x", "", (LoadLoss(1, 0.5),)), "need a load at bus 1"),
        (Scenario("x", "", (DeviceUnreachable("Battery 1", 5, 3),)), "start_hour < end_hour"),
    ],
)
def test_bad_events(scenario, message):
    with pytest.raises(InputError, match=re.escape(message)):
        resolve(scenario, load_case("wscc9"))


def test_unknown_or_misplaced_scenario():
    with pytest.raises(InputError, match="unknown scenario 'zzz'") as err:
        get_scenario("wscc9", "zzz")
    known = str(err.value).split("known for wscc9: ")[1].rstrip(")").split(", ")
    assert known == list(scenario_names("wscc9"))  # the case's own, not every case's
    assert "uc1" not in known  # an ieee24 scenario
    with pytest.raises(InputError, match="defined for ieee24, ieee24-rid, ieee24-sized, not wscc9"):
        get_scenario("wscc9", "uc1")


def test_names_keep_their_order_and_cover_every_case():
    assert scenario_names("wscc9") == ("normal", "dos-battery1", "line-outage", "load-loss")
    assert scenario_names("ieee24-rid") == ("normal", "uc1", "uc2", "line-outage", "load-loss")
    assert scenario_names("case14") == ("normal",)
    assert scenario_names("case118") == (
        "normal",
        "dos-capacitor-1",
        "dos-capacitor-15",
        "n1-line-26-30",
        "n1-transformer-30-17",
    )  # generated with the case (gridresponder cases generate --scenarios-out)
    shipped = ("normal", "dos-battery1", "uc1", "uc2", "line-outage", "load-loss")
    assert [n for n in scenario_names() if n in shipped] == list(shipped)
    for case in ("wscc9", "ieee24", "case118", "illinois200"):
        assert set(scenario_names(case)) <= set(scenario_names())


def test_predefined_scenarios_equal_the_published_definitions():
    """The shipped files hold exactly the scenarios the docs describe (written out here)."""
    expect = {
        ("wscc9", "dos-battery1"): (DeviceUnreachable("Battery 1", 6),),
        ("wscc9", "line-outage"): (Outage("line", (6, 7), 6),),
        ("wscc9", "load-loss"): (LoadLoss(7, 0.6, 6),),
        ("ieee24", "uc1"): (BreakerTrip("trafo", (24, 3), 6),),
        ("ieee24", "uc2"): (BreakerTrip("gen", (22,), 6), BreakerTrip("trafo", (24, 3), 6)),
        ("ieee24", "line-outage"): (Outage("line", (3, 9), 6),),
        ("ieee24", "load-loss"): (LoadLoss(18, 0.6, 6),),
    }
    for (case, name), events in expect.items():
        s = get_scenario(case, name)
        assert s.name == name and s.events == events and s.description
        if case == "ieee24":
            assert get_scenario("ieee24-rid", name) == s
    assert get_scenario("case14", "normal") == Scenario("normal", "No event: a normal day.")


def test_measurement_injection_is_cyber_and_resolves_per_hour():
    case = load_case("wscc9")
    s = Scenario(
        "mitm",
        "",
        (MeasurementInjection(9, 0.04, 12), MeasurementInjection(9, -0.01, 20, 22)),
    )
    assert s.cyber and not Scenario("x", "", (LoadLoss(7, 0.5),)).cyber
    r = resolve(s, case)
    assert r.measurement_offsets[11] == {} and r.measurement_offsets[12] == {9: 0.04}
    assert r.measurement_offsets[20] == {9: pytest.approx(0.03)}
    assert r.measurement_offsets[23] == {9: 0.04}
    assert all(o == frozenset() for o in r.outages) and (r.load_factor == 1.0).all()
    assert all(u == frozenset() for u in r.unreachable) and all(i == {} for i in r.injections)


@pytest.mark.parametrize(
    ("event", "message"),
    [
        (MeasurementInjection(10, 0.04), "need a bus of case wscc9 (got 10)"),
        (MeasurementInjection(0, 0.04), "need a bus of case wscc9 (got 0)"),
        (MeasurementInjection(9, float("nan")), "a finite offset_pu"),
    ],
)
def test_bad_measurement_injection(event, message):
    with pytest.raises(InputError, match=re.escape(message)):
        resolve(Scenario("x", "", (event,)), load_case("wscc9"))


def test_get_scenario_reads_a_file(tmp_path, monkeypatch):
    f = tmp_path / "mine.toml"
    f.write_text(
        'name = "mine"\ndescription = "d"\n[[event]]\nkind = "load_loss"\nbus = 5\n'
        "fraction = 0.5\nstart_hour = 3\n"
    )
    assert get_scenario("wscc9", str(f)) == Scenario("mine", "d", (LoadLoss(5, 0.5, 3),))
    plain = tmp_path / "plain"  # no .toml suffix: read because it is an existing file
    plain.write_text(f.read_text())
    assert get_scenario("ieee24", str(plain)).name == "mine"
    monkeypatch.chdir(tmp_path)
    (tmp_path / "uc1").write_text(f.read_text())  # a predefined name wins over a file
    assert get_scenario("ieee24", "uc1").name == "uc1"
    with pytest.raises(InputError, match="cannot read scenario file nothere.toml"):
        get_scenario("wscc9", "nothere.toml")


def test_a_file_limited_to_other_cases_is_refused(tmp_path):
    f = tmp_path / "x.toml"
    f.write_text('name = "x"\ncases = ["ieee24"]\n')
    with pytest.raises(InputError, match=r"x\.toml is for ieee24, not wscc9"):
        get_scenario("wscc9", str(f))
    assert get_scenario("ieee24", str(f)).events == ()


def test_every_event_class_has_its_nature():
    from gridresponder.cases import scenarios as sc

    want = {
        sc.DeviceUnreachable: "cyber",
        sc.MeasurementInjection: "cyber",
        sc.PortScan: "cyber",
        sc.UnsolicitedSpoof: "cyber",
        sc.SetpointInjection: "cyber_physical",
        sc.BreakerTrip: "cyber_physical",
        sc.Outage: "physical",
        sc.LoadLoss: "physical",
        sc.OutstationRestart: "benign",
        sc.Congestion: "benign",
        sc.MaintenanceTraffic: "benign",
        sc.TelemetryDropout: "benign",
    }
    assert set(want) == set(typing.get_args(sc.Event))
    for cls, nature in want.items():
        assert cls.nature == nature and nature in sc.NATURES


def test_network_events_change_nothing_physical_and_benign_ones_are_not_cyber():
    from gridresponder.cases import scenarios as sc

    case = load_case("wscc9")
    benign = (
        sc.OutstationRestart("Battery 1", 3, 200.0),
        sc.Congestion("Capacitor 1", 2, 4),
        sc.MaintenanceTraffic("Bus 4", 9, 11),
        sc.TelemetryDropout("Line 4-5", 12),
    )
    attacks = (sc.PortScan(1, 3), sc.UnsolicitedSpoof("OLTC 2-8", 7))
    quiet = resolve(sc.Scenario("q", ""), case)
    for events, cyber in ((benign, False), (attacks, True), (benign + attacks, True)):
        s = sc.Scenario("n", "", events)
        assert s.cyber is cyber
        r = resolve(s, case)
        assert r.outages == quiet.outages and r.unreachable == quiet.unreachable
        assert r.injections == quiet.injections
        assert r.measurement_offsets == quiet.measurement_offsets
        np.testing.assert_array_equal(r.load_factor, quiet.load_factor)
    assert sc.Scenario("d", "", (sc.DeviceUnreachable("Battery 1", 1),)).cyber
    assert [e.end_hour for e in benign] == [7, 4, 11, 24]  # 200 min down: hours 3..6


@pytest.mark.parametrize(
    ("event", "message"),
    [
        (
            lambda sc: sc.Congestion("Nope 1", 2, 4),
            "event 1: case wscc9 has no SCADA device 'Nope 1'",
        ),
        (lambda sc: sc.UnsolicitedSpoof("Nope 2", 2), "has no SCADA device 'Nope 2'"),
        (lambda sc: sc.OutstationRestart("Bus 4", 2, -1.0), "down_minutes must be a finite"),
        (lambda sc: sc.PortScan(5, 5), "need 0 <= start_hour < end_hour <= 24"),
    ],
)
def test_bad_network_events(event, message):
    from gridresponder.cases import scenarios as sc

    with pytest.raises(InputError, match=re.escape(message)) as err:
        resolve(sc.Scenario("bad", "", (event(sc),)), load_case("wscc9"))
    assert "\n" not in str(err.value)
