"""The operator's pictures from stored events: diagram, network, plain words, history, RID."""

from __future__ import annotations

from pathlib import Path

from fastapi.testclient import TestClient
from hmi_fakerun import FakeRun, measurements

from gridresponder.band import VoltageBand
from gridresponder.cases.diagram import layout_for
from gridresponder.hmi.config import HmiSettings
from gridresponder.hmi.diagram_views import branch_states, diagram_view
from gridresponder.hmi.network_views import ids_targets, network_view, poll_state
from gridresponder.hmi.plan_models import EffectOut
from gridresponder.hmi.plan_views import history_groups, plans_view
from gridresponder.hmi.plan_words import effect_words
from gridresponder.hmi.rid_views import rid_tables, words
from gridresponder.respond.events import Event
from gridresponder.respond.store import EventStore

BAND = VoltageBand(0.95, 1.05, 1e-6)


def _effect(before: list[float], after: list[float], lb: float = 5.0, la: float = 5.0) -> EffectOut:
    n = len(before)
    bad = lambda vs: sum(v < 0.95 or v > 1.05 for v in vs)  # noqa: E731
    return EffectOut(
        bus_numbers=list(range(1, n + 1)),
        vm_before=before,
        vm_after=after,
        losses_before_mw=lb,
        losses_after_mw=la,
        violations_before=bad(before),
        violations_after=bad(after),
    )


def test_effect_words_name_the_bus_brought_back() -> None:
    e = _effect([1.0, 0.943, 0.949], [1.0, 0.958, 0.952], 4.9, 4.8)
    assert effect_words(e, BAND) == (
        "raises bus 2 from 0.943 to 0.958 pu, back inside the band (and 1 more bus); "
        "losses 4.90 → 4.80 MW"
    )
    e = _effect([1.06, 1.0], [1.055, 1.0])
    assert effect_words(e, BAND) == "lowers bus 1 from 1.060 to 1.055 pu, towards the band"
    e = _effect([1.0, 1.0], [1.0001, 1.0])
    assert effect_words(e, BAND).startswith("barely moves the voltages")
    e = _effect([0.94, 1.04], [0.96, 1.052])
    assert effect_words(e, BAND) == (
        "raises bus 1 from 0.940 to 0.960 pu, back inside the band; "
        "but pushes bus 2 to 1.052 pu, above the band"
    )
    nan = EffectOut(
        bus_numbers=[1],
        vm_before=[1.0],
        vm_after=[None],
        losses_before_mw=1.0,
        losses_after_mw=None,
        violations_before=0,
        violations_after=1,
    )
    assert "could not be predicted" in effect_words(nan, BAND)


def test_an_outage_opens_its_branch_and_a_parallel_name_stays_unknown() -> None:
    layout = layout_for("ieee24")
    states = branch_states(layout, {"outaged_elements": ["OLTC 24-3", "Line 15-21"]})
    trafo = next(b.id for b in layout.branches if b.name == "OLTC 24-3")
    parallel = [b.id for b in layout.branches if b.name == "Line 15-21"]
    assert states[trafo] == "open"
    assert len(parallel) == 2 and {states[i] for i in parallel} == {"unknown"}
    rest = set(states) - {trafo, *parallel}
    assert {states[i] for i in rest} == {"in-service"}
    # an assessment that does not list outaged elements says nothing of any breaker
    assert set(branch_states(layout, {"normal": True}).values()) == {"unknown"}
    assert set(branch_states(layout, None).values()) == {"unknown"}


def test_poll_state() -> None:
    ok = {"rtt_ms": 18.0, "timed_out": False, "reachable": True}
    assert poll_state([ok], 100.0) == ("reachable", 18.0)
    assert poll_state([{**ok, "rtt_ms": 150.0}], 100.0) == ("slow", 150.0)
    assert poll_state([{**ok, "reachable": False}], 100.0)[0] == "slow"  # a degraded link
    down = {"rtt_ms": 5000.0, "timed_out": True, "reachable": False}
    assert poll_state([down], 100.0) == ("timed-out", None)
    assert poll_state([], 100.0) == ("unknown", None)


def _alert(line: str, source: str = "ids") -> Event:
    payload = {"source": source, "sid": 5000001, "msg": "TCP SYN flood", "line": line}
    return Event(1, 1, 7, "alert", payload, 0.0)


def test_ids_alerts_are_pinned_by_destination() -> None:
    nodes = {"10.0.3.10": "C/Battery 1-rtu", "10.0.0.1": "wan-router"}
    line = "[**] [1:5000001:1] TCP SYN flood [**] {TCP} 10.0.0.66:40512 -> 10.0.3.10:20000"
    pinned, flows, loose = ids_targets(
        [_alert(line), _alert("{TCP} 10.9.9.9:1 -> 10.9.9.8:2"), _alert("x", "master")], nodes
    )
    assert pinned == {"C/Battery 1-rtu": ["[5000001] TCP SYN flood from 10.0.0.66"]}
    assert flows == [("", "C/Battery 1-rtu")]  # the source is no node of the network
    assert loose == ["[5000001] TCP SYN flood from 10.9.9.9"]


def test_network_view_of_a_dos(tmp_path: Path) -> None:
    store = EventStore.open(tmp_path / "s.sqlite")
    run = store.start_run("wscc9", "dos-battery1")
    m = measurements([1.0] * 9, dos=False)
    m["cyber"]["outstations"] = {
        "Battery 1": {"rtt_ms": 5000.0, "timed_out": True, "reachable": False},
        "Capacitor 1": {"rtt_ms": 150.0, "timed_out": False, "reachable": True},
        "OLTC 1-4": {"rtt_ms": 17.0, "timed_out": False, "reachable": True},
        "OLTC 3-6": {"rtt_ms": 16.0, "timed_out": False, "reachable": True},
    }
    store.append_event(run, 7, "measurements", m)
    line = "{TCP} 10.0.0.66:40512 -> 10.0.3.10:20000"
    store.append_event(run, 7, "alert", {"source": "ids", "sid": 1, "msg": "flood", "line": line})
    view = network_view(store, store.run(run), HmiSettings(db_path=tmp_path / "s.sqlite"))
    by = {n.outstation: n for n in view.nodes if n.role == "rtu"}
    assert by["C/Battery 1"].state == "attacked" and by["C/Battery 1"].poll_state == "timed-out"
    assert by["B/Capacitor 1"].state == "slow" and by["A/OLTC 1-4"].state == "reachable"
    assert by["A/buses"].state == "unknown"  # the engine records no poll of the bus RTUs
    attacked = {(ln.a, ln.b) for ln in view.links if ln.attacked}
    assert attacked == {
        ("wan-router", "C-router"),
        ("C-router", "C-firewall"),
        ("C-firewall", "C-switch"),
        ("C-switch", "C/Battery 1-rtu"),
    }
    link = {(ln.a, ln.b): ln for ln in view.links}
    assert link[("C-switch", "C/Battery 1-rtu")].state == "timed-out"
    # C's WAN link still carries OLTC 3-6's answers: the best state behind it, and its RTT
    assert link[("wan-router", "C-router")].state == "reachable"
    assert link[("wan-router", "C-router")].rtt_ms == 16.0
    assert link[("A-switch", "A/buses-rtu")].state == "unknown"
    store.close()


def test_diagram_view_reads_the_hour(tmp_path: Path) -> None:
    store = EventStore.open(tmp_path / "s.sqlite")
    run = store.start_run("wscc9", "line-outage")
    m = measurements([1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.93], dos=False)
    m["devices"] = {
        "Battery 1": {"setting": -2.5, "soc": 0.4},
        "OLTC 1-4": {"setting": 3.0},
        "Capacitor 1": {"setting": 1.0},
    }
    store.append_event(run, 6, "measurements", m)
    store.append_event(
        run,
        6,
        "assessment",
        {
            "normal": False,
            "outaged_elements": ["Line 6-7"],
            "overloaded_branches": [["Line 4-5", 104.0]],
        },
    )
    s = HmiSettings(db_path=tmp_path / "s.sqlite")
    view = diagram_view(store, store.run(run), s)
    assert view.hour == 6 and len(view.buses) == 9 and len(view.branches) == 9
    bus9 = next(b for b in view.buses if b.bus == 9)
    assert (bus9.vm_pu, bus9.state) == (0.93, "low")
    by = {b.name: b for b in view.branches}
    assert by["Line 6-7"].state == "open" and not by["Line 6-7"].overloaded
    assert by["Line 4-5"].overloaded and by["Line 4-5"].loading_percent == 104.0
    dev = {d.name: d for d in view.devices}
    assert dev["Battery 1"].text == "P -2.5 MW (charging), SoC 40 %"
    assert dev["OLTC 1-4"].text == "tap +3" and dev["Capacitor 1"].text == "on"
    assert dev["Capacitor 2"].text == "no report"
    assert diagram_view(store, store.run(run), s, hour=3).hour is None  # no such hour
    store.close()


def test_history_groups_superseded_runs(store: EventStore, fake: FakeRun) -> None:
    view = plans_view(store, store.run(fake.run_id))
    groups = history_groups(view)
    assert [g.status for g in groups] == ["held", "superseded"]
    assert all(not p.current for g in groups for p in g.plans)
    fixes = [c.fixes for c in view.plans[0].commands]
    assert fixes[0].startswith("raises bus")  # tap1's: 2 -> 0 violations


def test_rid_tables_have_no_raw_dicts() -> None:
    t = rid_tables(
        {
            "essential": ["Battery 1", "Capacitor 1"],
            "critical": ["Battery 1"],
            "redundant": ["Capacitor 2"],
            "groups": [["Capacitor 1", "Capacitor 2", "Battery 1"]],
            "rank": 2,
            "dos": {"unreachable": [], "lost": ["Battery 1"]},
            "channels": {"substitutes": {"Capacitor 1": ["Capacitor 2"]}},
            "settings": {"include_taps": False},
        }
    )
    assert [(r.device, r.role, r.groups) for r in t.roles] == [
        ("Battery 1", "critical", [1]),
        ("Capacitor 1", "essential", [1]),
        ("Capacitor 2", "redundant", [1]),
    ]
    texts = [r.text for r in (*t.facts, *t.dos, *t.channels, *t.settings)]
    assert not any("{" in x or "[" in x for x in texts), texts
    assert words({"Capacitor 1": ["Capacitor 2"]}) == "Capacitor 1: Capacitor 2"


def test_pages_and_apis(authed: TestClient, fake: FakeRun) -> None:
    for path in ("/grid", "/cyber", "/timeline", "/rid", "/recommendations"):
        r = authed.get(f"{path}?run={fake.run_id}")
        assert r.status_code == 200, path
    page = authed.get(f"/grid?run={fake.run_id}").text
    assert page.count("data-bus=") >= 2 * 9 and 'id="fig-oneline"' in page
    d = authed.get("/api/diagram", params={"run": fake.run_id}).json()
    assert len(d["buses"]) == 9 and len({b["id"] for b in d["branches"]}) == 9
    assert authed.get("/api/diagram", params={"hour": 24}).status_code == 422
    n = authed.get("/api/network").json()
    assert {x["outstation"] for x in n["nodes"] if x["role"] == "rtu"} >= {"C/Battery 1"}
    t = authed.get("/api/timeline").json()
    assert [h["hour"] for h in t["hours"]] == sorted(h["hour"] for h in t["hours"])
    rid = authed.get("/rid").text
    assert "<code>" not in rid and "essential" in rid
