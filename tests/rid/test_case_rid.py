"""Case-level RID (rid_for_case): the paper's tables from the case / scenario pipeline.

The modelling choices live in the cases' ``[rid]`` tables (cases/data/*.toml, docs/cases.md);
these tests only name the case and the scenario.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from gridresponder.cases import case_from_spec, load_case
from gridresponder.cases.spec import RidSpec
from gridresponder.errors import InputError
from gridresponder.rid.case_report import case_rid_report, reductions
from gridresponder.rid.case_rid import CaseRidResult, rid_for_case


@pytest.fixture(scope="module")
def wscc9_dos() -> CaseRidResult:
    return rid_for_case("wscc9", "dos-battery1")


@pytest.fixture(scope="module")
def uc1() -> CaseRidResult:
    return rid_for_case("ieee24-rid", "uc1")


@pytest.fixture(scope="module")
def uc2() -> CaseRidResult:
    return rid_for_case("ieee24-rid", "uc2")


def caps(names: tuple[str, ...]) -> set[str]:
    return {n for n in names if n.startswith("Capacitor")}


def test_wscc9_dos_battery1_table(wscc9_dos: CaseRidResult) -> None:
    """RID.md §8.2: after the DoS on Battery 1 both capacitors are critical.

    [rid] of wscc9: day 8, the most severe DoS hour (17:00) at 1.05 × the profile, which puts
    buses 5 and 9 below 0.95 pu (two violated states are needed). Battery 1 is a PQ storage
    unit, so its Q channel gives voltage support before the DoS.
    """
    r = wscc9_dos
    assert r.hour == 17 and r.mode == "practical"
    assert r.critical == ("Capacitor 1", "Capacitor 2")
    assert set(r.essential) == {"Capacitor 1", "Capacitor 2"}
    assert r.states[:2] == ("V bus 5", "V bus 9")
    assert r.dos is not None and r.dos.lost == ("Battery 1:P", "Battery 1:Q")
    rep = case_rid_report(r)["dos"]
    assert rep["lost"] == ["Battery 1"]
    assert set(rep["before"]["essential"]) == {"Capacitor 2", "Battery 1"}
    assert rep["redundant_to_essential"] == ["Capacitor 1"]
    assert rep["essential_to_critical"] == ["Capacitor 2"]


def test_wscc9_before_dos_differs_only_by_the_overloaded_transformers(
    wscc9_dos: CaseRidResult,
) -> None:
    """Before the DoS the paper has critical = ∅; here Battery 1 is critical before.

    At 17:00 × 1.05 the generator transformers OLTC 1-4 and 2-8 (rated at the line's 250 MVA)
    are overloaded, and Battery 1:P is the only P channel on those flow rows. The voltage
    block alone matches the paper: {Capacitor 2, Battery 1:Q} essential, nothing critical.
    """
    d = wscc9_dos.dos
    assert d is not None
    assert wscc9_dos.states[2:] == ("P OLTC 1-4", "P OLTC 2-8")
    assert d.before.critical == ("Battery 1:P",)
    assert set(d.before.essential) == {"Capacitor 2", "Battery 1:Q", "Battery 1:P"}


def test_uc1_table(uc1: CaseRidResult) -> None:
    """RID.md §8.3 UC1: essential Batteries 2, 13; critical Battery 2 (DC GSF, slack 19).

    [rid] of ieee24-rid: slack 19, wide Q limits for the units at 1, 2, 7, 23; the overloads
    of the 17:00 peak are exactly 14-16 and 6-10. [rid.scenario.uc1] monitors no voltage
    (the paper's UC1 is a flow study, rank 2): see test_uc1_with_voltage_rows.
    """
    assert uc1.hour == 17
    assert uc1.states == ("P Line 6-10", "P Line 14-16")
    assert uc1.essential == ("Battery 2", "Battery 13")
    assert uc1.critical == ("Battery 2",)
    assert uc1.result.rank == 2 and uc1.fully_controllable


def test_uc1_with_voltage_rows() -> None:
    """Without the uc1 override the violated 138-kV buses add Capacitors 6 and 10 as critical.

    At 17:00 with 24-3 out, buses 3, 4, 9 (fed through 9) and 22 are outside the band: the
    138-kV island has three states and Capacitors 6, 10, 11, 11b, so 6 and 10 are coloops.
    The battery result (critical = Battery 2) is unchanged.
    """
    case = load_case("ieee24-rid")
    rid = dataclasses.replace(case.spec.rid, scenarios=())
    r = rid_for_case(case_from_spec(dataclasses.replace(case.spec, rid=rid)), "uc1")
    assert r.states[:4] == ("V bus 3", "V bus 4", "V bus 9", "V bus 22")
    assert r.critical == ("Capacitor 6", "Capacitor 10", "Battery 2")


def test_uc2_capacitor_table(uc2: CaseRidResult) -> None:
    """RID.md §8.3 UC2: essential capacitors 6, 10, 11, 15; critical capacitors 6, 10.

    Modelling choices ([rid.scenario.uc2]): bus 16 at its Q limit (PQ), and the monitored
    voltages {3, 6, 10, 15}. The monitored set is GIVEN, not derived: the paper's violated
    set is not published, and the automatic selection at 17:00 gives {3, 4, 9, 22}, where 3
    and 4 are voltage-equivalent (not a robust configuration, RID.md §8.3).

    Not reproduced: the paper's UC2 battery part (B2, B13 essential, B2 NOT critical). The
    overloads here are 6-10 and 14-16 again, so B2 stays critical (RID.md §8.3).
    """
    assert uc2.states[:4] == ("V bus 3", "V bus 6", "V bus 10", "V bus 15")
    assert caps(uc2.essential) == {"Capacitor 6", "Capacitor 10", "Capacitor 11", "Capacitor 15"}
    assert caps(uc2.critical) == {"Capacitor 6", "Capacitor 10"}
    assert {"Capacitor 7", "Capacitor 13", "Capacitor 14"} <= set(uc2.ineffective)
    assert "Capacitor 11b" in uc2.redundant
    assert "Battery 2" in uc2.critical  # the battery part that is NOT reproduced


def test_default_hour_is_most_severe_active_hour(wscc9_dos: CaseRidResult) -> None:
    sev = np.array(wscc9_dos.severity_by_hour)
    assert np.all(np.isnan(sev[:6]))  # the DoS starts at 06:00
    assert int(np.nanargmax(sev)) == wscc9_dos.hour  # nanargmax: first of ties
    r = rid_for_case("wscc9", "normal")
    sev = np.array(r.severity_by_hour)
    assert not np.any(np.isnan(sev))
    assert r.hour == int(np.argmax(sev)) and r.dos is None


def test_explicit_hour_and_errors() -> None:
    r = rid_for_case("wscc9", "dos-battery1", 3)  # before the DoS: nothing lost
    assert r.hour == 3 and r.dos is None and r.unreachable == ()
    with pytest.raises(InputError):
        rid_for_case("wscc9", "dos-battery1", 24)
    with pytest.raises(InputError):
        rid_for_case("wscc9", "uc1")
    with pytest.raises(InputError):
        rid_for_case("wscc9", "normal", mode="fuzzy")


def test_reductions_hand_count(wscc9_dos: CaseRidResult, uc1: CaseRidResult) -> None:
    # wscc9: 6 devices (2 capacitors, 3 OLTCs, 1 battery), 2 act; 9 buses, 9 branches, 4 states
    assert wscc9_dos.acting == ("Capacitor 2", "Capacitor 1")
    assert math.isclose(wscc9_dos.action_space_reduction_percent, 100 * (1 - 2 / 6))
    assert math.isclose(wscc9_dos.state_space_reduction_percent, 100 * (1 - (4 + 2) / 24))
    # ieee24-rid: 19 devices (10 + 5 + 4), 24 buses, 38 branches; UC1: 2 states, 2 act
    assert (uc1.n_devices, uc1.n_bus, uc1.n_branch) == (19, 24, 38)
    assert math.isclose(uc1.action_space_reduction_percent, 100 * (1 - 2 / 19))
    assert math.isclose(uc1.state_space_reduction_percent, 100 * (1 - 4 / 81))
    assert reductions(0, 0, 0, 0, 0) == (0.0, 0.0)


def test_taps_and_generators_as_controllers() -> None:
    case = load_case("wscc9")
    rid = dataclasses.replace(case.spec.rid, controllable_gens=(2,))
    c = case_from_spec(dataclasses.replace(case.spec, rid=rid))
    r = rid_for_case(c, "dos-battery1", include_taps=True)
    names = r.psi.controller_names
    assert {"OLTC 1-4", "OLTC 2-8", "OLTC 3-6", "Generator 2:P", "Generator 2:V"} <= set(names)
    assert r.n_devices == 7
    # OLTC 1-4 (slack side) and a PV-bus V set-point give the capacitors substitutes
    assert r.critical != ("Capacitor 1", "Capacitor 2")


def test_report_keys(uc2: CaseRidResult) -> None:
    rep = case_rid_report(uc2)
    for key in ("essential", "critical", "redundant", "ineffective", "groups",
                "fully_controllable", "states", "action_space_reduction_percent",
                "state_space_reduction_percent", "hour", "mode", "dos"):  # fmt: skip
        assert key in rep
    assert rep["groups"][0] == ["Capacitor 6"]


def test_rid_spec_defaults() -> None:
    assert load_case("ieee24").spec.rid == RidSpec()
