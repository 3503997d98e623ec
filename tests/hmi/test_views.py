"""Pages and JSON views over a fake run; decisions; bad payloads; the SSE stream."""

from __future__ import annotations

import json
import re
import threading
import time

import pytest
from fastapi.testclient import TestClient
from hmi_fakerun import BUSES, VM_DOS, FakeRun, engine_applies

from gridresponder.respond.store import EventStore


def decide(c: TestClient, rec: int, body: object, **kw: object):  # noqa: ANN201
    return c.post(
        f"/api/recommendations/{rec}/decision", json=body, headers={"X-CSRF-Token": c.csrf}, **kw
    )  # type: ignore[attr-defined]


def test_pages_render(authed: TestClient, fake: FakeRun) -> None:
    pages = {
        "/": ["DoS flood detected on battery1", "ABNORMAL", "raise tap1"],
        "/grid": ["fig-heatmap", "bus 9", "0.9300", "/static/plotly.min.js"],
        "/cyber": ["battery1", "down", "12.5", "master → battery1", "fig-rtt"],
        "/alerts": ["DoS flood detected on battery1", "1000001"],
        "/assessment": ["cyber_physical", "battery1 timed out", "0.935"],
        "/rid": ["essential", "tap1", "cap1", "battery1", "rank"],
        "/recommendations": [
            "raise tap1 by 2 steps",
            "essential",
            "Approve",
            "Reject",
            "battery1 unreachable (DoS)",
            "5.200",
            "4.800",
        ],
    }
    for path, needles in pages.items():
        r = authed.get(f"{path}?run={fake.run_id}")
        assert r.status_code == 200, path
        for n in needles:
            assert n in r.text, (path, n)
        # everything is local: no CDN, no external script/style/link
        assert not re.search(r'(src|href)="(https?:)?//', r.text), path
        assert "content-security-policy" in r.headers


def test_plotly_served_locally(authed: TestClient) -> None:
    r = authed.get("/static/plotly.min.js")
    assert r.status_code == 200 and len(r.content) > 1_000_000
    assert authed.get("/static/hmi.js").status_code == 200
    assert authed.get("/static/hmi.css").status_code == 200


def test_json_views(authed: TestClient, fake: FakeRun) -> None:
    grid = authed.get("/api/grid").json()
    assert grid["bus_numbers"] == BUSES and grid["hours"] == [0, 1, 2]
    assert [row[-1] for row in grid["vm"]] == VM_DOS
    assert {b["bus"]: b["state"] for b in grid["latest"]}[9] == "low"
    cyber = authed.get("/api/cyber").json()
    states = {o["name"]: o["state"] for o in cyber["outstations"]}
    assert states == {"tap1": "ok", "cap1": "ok", "battery1": "down"}
    assert cyber["rtt_history"]["battery1"] == [14.0, 14.0, None]
    alerts = authed.get("/api/alerts").json()["alerts"]
    assert alerts[0]["sid"] == 1000001 and alerts[0]["source"] == "ids"
    a = authed.get("/api/assessment").json()
    assert a["assessment"]["normal"] is False and a["assessment"]["unreachable"] == ["battery1"]
    rid = authed.get("/api/rid").json()
    assert rid["essential"] == ["tap1"] and rid["extra"] == {"rank": 2}
    recs = authed.get("/api/recommendations").json()["items"]
    assert [r["status"] for r in recs] == ["pending", "pending", "held"]
    tap = authed.get(f"/api/recommendations/{fake.rec_tap}").json()
    assert tap["rid_role"] == "essential" and tap["effect"]["violations_after"] == 0
    st = authed.get("/api/status").json()
    assert st["pending"] == 2 and st["n_violations"] == 2 and st["normal"] is False
    assert authed.get("/api/runs").json()[0]["id"] == fake.run_id
    evs = authed.get("/api/events", params={"kind": "alert"}).json()
    assert [e["kind"] for e in evs] == ["alert"]


def test_approve_then_deliver(authed: TestClient, store: EventStore, fake: FakeRun) -> None:
    r = decide(authed, fake.rec_tap, {"approve": True})
    assert r.status_code == 200 and r.json()["status"] == "approved"
    assert r.json()["operator"] == "alice"
    assert [x.id for x in store.approved_unapplied(fake.run_id)] == [fake.rec_tap]
    assert decide(authed, fake.rec_tap, {"approve": True}).status_code == 200  # same: idempotent
    engine_applies(store, fake, fake.rec_tap, 3)
    tap = authed.get(f"/api/recommendations/{fake.rec_tap}").json()
    assert tap["status"] == "applied" and tap["delivered"] and tap["commands"][0]["rtt_ms"] == 13.2
    page = authed.get("/recommendations").text
    assert "delivered (13.2 ms)" in page and "all buses within band" in page


def test_reject_form_stores_feedback(authed: TestClient, store: EventStore, fake: FakeRun) -> None:
    r = authed.post(
        f"/recommendations/{fake.rec_cap}/decision",
        data={
            "csrf_token": authed.csrf,
            "action": "reject",  # type: ignore[attr-defined]
            "reason": "cap1 is under maintenance",
        },
    )
    assert r.status_code == 303
    assert r.headers["location"] == f"/recommendations?run={fake.run_id}#rec-{fake.rec_cap}"
    (fb,) = store.feedback_rows()
    assert (fb.rec_id, fb.reason, fb.operator) == (
        fake.rec_cap,
        "cap1 is under maintenance",
        "alice",
    )
    assert fb.state["measurements"]["vm_pu"] == VM_DOS
    assert fb.action["device"] == "cap1"
    assert "Rejected by alice" in authed.get("/recommendations").text


def test_double_decision_conflict(authed: TestClient, store: EventStore, fake: FakeRun) -> None:
    assert decide(authed, fake.rec_cap, {"approve": False, "reason": "no"}).status_code == 200
    r = decide(authed, fake.rec_cap, {"approve": True})
    assert r.status_code == 409 and "already rejected" in r.json()["detail"]
    r = authed.post(
        f"/recommendations/{fake.rec_cap}/decision",
        data={"csrf_token": authed.csrf, "action": "approve"},
    )  # type: ignore[attr-defined]
    assert r.status_code == 409 and "already rejected" in r.text
    assert decide(authed, fake.rec_held, {"approve": True}).status_code == 409  # held back
    assert store.recommendation(fake.rec_cap).status == "rejected"
    assert len(store.feedback_rows()) == 1


@pytest.mark.parametrize(
    ("body", "status", "needle"),
    [
        ({"approve": "maybe"}, 422, "approve"),
        ({}, 422, "approve"),
        ({"approve": True, "extra": 1}, 422, "extra"),
        ({"approve": False}, 422, "reason"),
        ({"approve": False, "reason": "   "}, 422, "reason"),
        ({"approve": True, "reason": "x" * 3000}, 422, "reason"),
        ([1, 2], 422, "body"),
    ],
)
def test_invalid_payloads(
    authed: TestClient, store: EventStore, fake: FakeRun, body: object, status: int, needle: str
) -> None:
    r = decide(authed, fake.rec_tap, body)
    assert r.status_code == status
    detail = r.json()["detail"]
    assert isinstance(detail, str) and "\n" not in detail and needle in detail
    assert store.recommendation(fake.rec_tap).status == "pending"


def test_other_bad_requests(authed: TestClient, store: EventStore, fake: FakeRun) -> None:
    h = {"X-CSRF-Token": authed.csrf, "content-type": "application/json"}  # type: ignore[attr-defined]
    r = authed.post(
        f"/api/recommendations/{fake.rec_tap}/decision", content=b"{not json", headers=h
    )
    assert r.status_code == 422 and isinstance(r.json()["detail"], str)
    assert decide(authed, 9999, {"approve": True}).status_code == 404
    assert authed.get("/api/grid?run=abc").status_code == 422
    assert authed.get("/api/grid?run=999").status_code == 404
    assert authed.get("/api/events?kind=nope").status_code == 422
    form = {"csrf_token": authed.csrf}  # type: ignore[attr-defined]
    assert (
        authed.post(
            f"/recommendations/{fake.rec_tap}/decision", data={**form, "action": "explode"}
        ).status_code
        == 422
    )
    assert (
        authed.post(
            f"/recommendations/{fake.rec_tap}/decision", data={**form, "action": "reject"}
        ).status_code
        == 422
    )  # no reason
    r = authed.post(
        f"/recommendations/{fake.rec_tap}/decision",
        json={"action": "approve"},
        headers={"X-CSRF-Token": authed.csrf},
    )  # type: ignore[attr-defined]
    assert r.status_code == 415
    r = authed.post(
        f"/recommendations/{fake.rec_tap}/decision",
        data={**form, "action": "approve", "reason": "x" * 70_000},
    )
    assert r.status_code == 413
    assert store.recommendation(fake.rec_tap).status == "pending"
    assert store.feedback_rows() == []


def sse_events(text: str) -> list[dict]:
    return [json.loads(line[6:]) for line in text.splitlines() if line.startswith("data: ")]


def test_sse_stream_yields_new_events(authed: TestClient, store: EventStore, fake: FakeRun) -> None:
    start = store.last_event_id()

    def engine() -> None:
        time.sleep(0.3)
        store.append_event(fake.run_id, 3, "alert", {"source": "state", "msg": "late alert"})

    t = threading.Thread(target=engine)
    t.start()
    with authed.stream("GET", f"/api/events/stream?after={start}&max_s=1.2") as r:
        assert r.status_code == 200
        assert r.headers["content-type"].startswith("text/event-stream")
        text = "".join(r.iter_text())
    t.join()
    evs = sse_events(text)
    assert [e["payload"]["msg"] for e in evs] == ["late alert"]
    assert f"id: {evs[0]['id']}" in text and ": ping" in text and "retry:" in text
    # replay from a cursor, and Last-Event-ID wins over ?after
    r = authed.get(f"/api/events/stream?after={start - 2}&max_s=0.2")
    assert [e["id"] for e in sse_events(r.text)] == [start - 1, start, start + 1]
    r = authed.get("/api/events/stream?after=0&max_s=0.2", headers={"Last-Event-ID": str(start)})
    assert [e["id"] for e in sse_events(r.text)] == [start + 1]
    assert authed.get("/api/events/stream?max_s=0").status_code == 422
