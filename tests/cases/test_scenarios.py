import re

import pytest

from gridresponder.cases import load_case
from gridresponder.cases.scenarios import (
    DeviceUnreachable,
    LoadLoss,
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
    with pytest.raises(InputError, match="unknown scenario 'zzz'"):
        get_scenario("wscc9", "zzz")
    with pytest.raises(InputError, match="defined for ieee24, ieee24-rid, not wscc9"):
        get_scenario("wscc9", "uc1")
