"""Pages and JSON views over a fake run; plan decisions; bad payloads; the SSE stream."""

from __future__ import annotations

import json
import re
import threading
import time

import pytest
from fastapi.testclient import TestClient
from hmi_fakerun import (
    BUSES,
    CHECK_FAILED,
    CHECK_HELD,
    CHECK_OK,
    USER,
    VM_DOS,
    FakeRun,
    engine_applies,
    engine_check_fails,
    engine_plans,
)

from gridresponder.respond.store import EventStore

OTHER, OTHER_PASSWORD = "bob", "tangerine submarine 42"


def decide(c: TestClient, plan: int, body: object, **kw: object):  # noqa: ANN201
    """POST a decision on a plan through the JSON API (with the session's CSRF token)."""
    token: str = c.csrf  # type: ignore[attr-defined]
    return c.post(f"/api/plans/{plan}/decision", json=body, headers={"X-CSRF-Token": token}, **kw)


def decide_form(c: TestClient, plan: int, **fields: str):  # noqa: ANN201
    """POST the plan form as a browser without JavaScript does."""
    token: str = c.csrf  # type: ignore[attr-defined]
    return c.post(f"/plans/{plan}/decision", data={"csrf_token": token, **fields})


def test_pages_render(authed: TestClient, fake: FakeRun) -> None:
    pages = {
        "/": ["DoS flood detected on battery1", "ABNORMAL", "raise tap1", f"#plan-{fake.plan_id}"],
        "/grid": ["fig-heatmap", "<svg", "bus 9", "0.9300"],
        "/cyber": ["battery1", "down", "12.5", "master → battery1", "fig-rtt"],
        "/alerts": ["DoS flood detected on battery1", "1000001"],
        "/assessment": ["cyber_physical", "battery1 timed out", "0.935"],
        "/rid": ["essential", "tap1", "cap1", "battery1", "rank"],
        "/recommendations": [
            "raise tap1 by 2 steps",
            "switch in cap1 step 1",
            "essential",
            "Approve",
            "Reject",
            f'name="drop_{fake.rec_tap}"',
            CHECK_OK,  # the whole plan's check line
            "4.700",  # the whole plan's predicted losses
            "4.800",  # tap1's alone
            "Held by the engine, never offered: " + CHECK_HELD,
            "Superseded by hour 1",
            "/static/plans.js",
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


def test_static_served_locally(authed: TestClient) -> None:
    # the charts are server-side SVG: no plotly.js (it needs eval) is served any more
    assert authed.get("/static/plotly.min.js").status_code == 404
    for name in ("hmi.js", "hmi.css", "plans.js", "plans.css"):
        assert authed.get(f"/static/{name}").status_code == 200, name
    js = authed.get("/static/plans.js").text
    assert "eval(" not in js and "innerHTML" not in js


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
    st = authed.get("/api/status").json()
    assert st["pending"] == 2 and st["n_violations"] == 2 and st["normal"] is False
    assert authed.get("/api/runs").json()[0]["id"] == fake.run_id
    evs = authed.get("/api/events", params={"kind": "alert"}).json()
    assert [e["kind"] for e in evs] == ["alert"]


def test_plans_api(authed: TestClient, fake: FakeRun) -> None:
    view = authed.get("/api/plans", params={"run": fake.run_id}).json()
    assert view["current_id"] == fake.plan_id and view["check_failed"] == []
    # the current plan first, then the others newest first
    assert [(p["id"], p["status"]) for p in view["plans"]] == [
        (fake.plan_id, "pending"),
        (fake.plan_held, "held"),
        (fake.plan_old, "superseded"),
    ]
    cur = view["plans"][0]
    assert cur["current"] and cur["check"] == CHECK_OK and cur["hour"] == 2
    assert cur["effect"]["violations_before"] == 2 and cur["effect"]["violations_after"] == 0
    assert cur["effect"]["losses_after_mw"] == 4.7
    tap, cap = cur["commands"]
    assert (tap["id"], tap["device"], tap["value"], tap["status"]) == (
        fake.rec_tap,
        "tap1",
        2.0,
        "pending",
    )
    assert tap["effect"]["losses_after_mw"] == 4.8 and tap["rid_role"] == "essential"
    assert cap["effect"]["violations_after"] == 2 and cap["command"] is None
    assert view["plans"][2]["note"] == "superseded by hour 1's plan (never sent)"
    one = authed.get(f"/api/plans/{fake.plan_held}").json()
    assert one["status"] == "held" and one["check"] == CHECK_HELD and not one["current"]
    # the read-only recommendation list: pending first, with plan ids and statuses
    recs = authed.get("/api/recommendations").json()["items"]
    assert [(r["id"], r["plan_id"], r["status"]) for r in recs] == [
        (fake.rec_tap, fake.plan_id, "pending"),
        (fake.rec_cap, fake.plan_id, "pending"),
        (fake.rec_held, fake.plan_held, "held"),
        (fake.rec_old, fake.plan_old, "superseded"),
    ]
    one_rec = authed.get(f"/api/recommendations/{fake.rec_tap}").json()
    assert one_rec["plan_id"] == fake.plan_id and one_rec["effect"]["violations_after"] == 0


def test_no_such_plan_404(authed: TestClient, fake: FakeRun) -> None:
    assert authed.get("/api/plans/9999").status_code == 404
    r = decide(authed, 9999, {"approve": True})
    assert r.status_code == 404 and "no plan 9999" in r.json()["detail"]
    assert decide_form(authed, 9999, action="approve").status_code == 404
    assert authed.get("/api/recommendations/9999").status_code == 404
    assert authed.get("/api/plans?run=999").status_code == 404


def test_approve_then_deliver(authed: TestClient, store: EventStore, fake: FakeRun) -> None:
    r = decide(authed, fake.plan_id, {"approve": True})
    assert r.status_code == 200
    plan = r.json()
    assert (plan["status"], plan["operator"], plan["dropped"]) == ("approved", USER, [])
    assert {c["status"] for c in plan["commands"]} == {"approved"}
    assert decide(authed, fake.plan_id, {"approve": True}).status_code == 200  # same: idempotent
    assert authed.get("/api/status").json()["pending"] == 0
    page = authed.get("/recommendations").text
    assert "No plan is waiting for a decision." in page and "waiting to be sent" in page
    engine_applies(store, fake, 3, lost=("cap1",))
    plan = authed.get(f"/api/plans/{fake.plan_id}").json()
    assert plan["status"] == "applied"
    tap, cap = plan["commands"]
    assert tap["status"] == "applied" and tap["command"]["state"] == "delivered"
    assert tap["command"]["rtt_ms"] == 13.2 and tap["command"]["delivered"]
    assert cap["status"] == "failed" and cap["command"]["state"] == "lost"
    page = authed.get("/recommendations").text
    assert "delivered (13.2 ms)" in page and "lost (not confirmed)" in page
    assert "Approved by alice" in page and "all buses within band" in page
    # applied later is still the same decision: repeating it is a no-op
    assert decide(authed, fake.plan_id, {"approve": True}).json()["status"] == "applied"


def test_reconciled_and_resent_outcomes_shown(
    authed: TestClient, store: EventStore, fake: FakeRun
) -> None:
    store.decide_plan(fake.plan_id, True, USER)
    tap, cap = store.command_intents(fake.plan_id, [fake.rec_tap, fake.rec_cap])
    store.command_outcome(tap.id, "reconciled", None)  # after a crash: the device held it
    store.command_outcome(cap.id, "delivered", 20.5, resent=True)
    plan = authed.get(f"/api/plans/{fake.plan_id}").json()
    outcomes = [(c["command"]["state"], c["command"]["resent"]) for c in plan["commands"]]
    assert outcomes == [("reconciled", False), ("delivered", True)]
    page = authed.get("/recommendations").text
    assert "reconciled (the device already held it)" in page
    assert "data-resent>resent</span>" in page and "delivered (20.5 ms)" in page


def test_approve_with_a_drop(authed: TestClient, store: EventStore, fake: FakeRun) -> None:
    r = decide(authed, fake.plan_id, {"approve": True, "drop": [fake.rec_cap]})
    assert r.status_code == 422 and "reason" in r.json()["detail"]  # a drop needs a reason
    body = {"approve": True, "drop": [fake.rec_cap], "reason": "cap1 is under maintenance"}
    r = decide(authed, fake.plan_id, body)
    assert r.status_code == 200
    plan = r.json()
    assert plan["status"] == "approved" and plan["dropped"] == [fake.rec_cap]
    assert plan["reason"] == "cap1 is under maintenance"
    assert [c["status"] for c in plan["commands"]] == ["approved", "dropped"]
    assert store.recommendation(fake.rec_cap).status == "dropped"
    (fb,) = store.feedback_rows()  # one feedback row per refused command
    assert (fb.rec_id, fb.reason, fb.operator) == (fake.rec_cap, body["reason"], USER)
    page = authed.get("/recommendations").text
    assert "less 1 dropped command: “cap1 is under maintenance”" in page
    # what the engine would send: only what was not dropped
    engine_applies(store, fake, 3)
    assert [c.device for c in store.commands(run_id=fake.run_id)] == ["tap1"]


def test_bad_drops_422(authed: TestClient, store: EventStore, fake: FakeRun) -> None:
    reason = {"approve": True, "reason": "no"}
    r = decide(authed, fake.plan_id, {**reason, "drop": [fake.rec_held]})  # another plan's
    assert r.status_code == 422 and f"no command [{fake.rec_held}]" in r.json()["detail"]
    r = decide(authed, fake.plan_id, {**reason, "drop": [fake.rec_tap, fake.rec_cap]})
    assert r.status_code == 422 and "reject it instead" in r.json()["detail"]
    r = decide(authed, fake.plan_id, {"approve": False, "reason": "no", "drop": [fake.rec_cap]})
    assert r.status_code == 422 and "rejection refuses them all" in r.json()["detail"]
    assert decide(authed, fake.plan_id, {**reason, "drop": [0]}).status_code == 422
    assert decide(authed, fake.plan_id, {**reason, "drop": ["x"]}).status_code == 422
    assert store.plan(fake.plan_id).status == "pending" and store.feedback_rows() == []


def test_form_approve_with_drop(authed: TestClient, store: EventStore, fake: FakeRun) -> None:
    drop = {f"drop_{fake.rec_tap}": "1"}
    r = decide_form(authed, fake.plan_id, action="approve", **drop)
    assert r.status_code == 422 and "reason" in r.text
    r = decide_form(authed, fake.plan_id, action="approve", reason="tap1 stuck", **drop)
    assert r.status_code == 303
    assert r.headers["location"] == f"/recommendations?run={fake.run_id}#plan-{fake.plan_id}"
    plan = store.plan(fake.plan_id)
    assert plan.status == "approved" and plan.dropped == (fake.rec_tap,)
    assert store.recommendation(fake.rec_cap).status == "approved"


def test_reject_form_stores_feedback(authed: TestClient, store: EventStore, fake: FakeRun) -> None:
    r = decide_form(authed, fake.plan_id, action="reject")
    assert r.status_code == 422 and "reason" in r.text  # a rejection needs a reason
    # ticked drop boxes do not count for a rejection: it refuses every command
    extra = {f"drop_{fake.rec_cap}": "1"}
    r = decide_form(authed, fake.plan_id, action="reject", reason="crew on site", **extra)
    assert r.status_code == 303
    assert r.headers["location"] == f"/recommendations?run={fake.run_id}#plan-{fake.plan_id}"
    rows = sorted(store.feedback_rows(), key=lambda f: f.rec_id)
    assert [(f.rec_id, f.reason, f.operator) for f in rows] == [
        (fake.rec_tap, "crew on site", USER),
        (fake.rec_cap, "crew on site", USER),
    ]
    assert rows[0].state["measurements"]["vm_pu"] == VM_DOS
    assert [f.action["device"] for f in rows] == ["tap1", "cap1"]
    plan = store.plan(fake.plan_id)
    assert (plan.status, plan.reason, plan.dropped) == ("rejected", "crew on site", ())
    page = authed.get("/recommendations").text
    assert "Rejected by alice: “crew on site”" in page


def test_stale_approval_refused(authed: TestClient, store: EventStore, fake: FakeRun) -> None:
    r = decide(authed, fake.plan_old, {"approve": True})
    assert r.status_code == 409
    detail = r.json()["detail"]
    assert f"plan {fake.plan_old} of hour 0 was superseded by hour 1's plan" in detail
    assert f"the current plan is #{fake.plan_id}, hour 2" in detail
    r = decide_form(authed, fake.plan_old, action="approve")
    assert r.status_code == 409 and "superseded" in r.text
    assert store.plan(fake.plan_old).status == "superseded"
    assert store.plan(fake.plan_id).status == "pending"
    # the operator had hour 2's plan open when the engine made hour 3's
    newer = engine_plans(store, fake, 3)
    r = decide(authed, fake.plan_id, {"approve": True})
    assert r.status_code == 409
    detail = r.json()["detail"]
    assert "superseded by hour 3's plan" in detail and f"current plan is #{newer.id}" in detail
    assert [c.status for c in store.plan_recommendations(fake.plan_id)] == ["superseded"] * 2
    assert authed.get("/api/plans").json()["current_id"] == newer.id
    assert decide(authed, newer.id, {"approve": True}).status_code == 200


def test_held_plan_cannot_be_decided(authed: TestClient, store: EventStore, fake: FakeRun) -> None:
    r = decide(authed, fake.plan_held, {"approve": True})
    assert r.status_code == 409 and CHECK_HELD in r.json()["detail"]
    assert store.plan(fake.plan_held).status == "held"


def test_check_failed_shown(authed: TestClient, store: EventStore, fake: FakeRun) -> None:
    assert decide(authed, fake.plan_id, {"approve": True}).status_code == 200
    cursor = store.last_event_id()
    engine_check_fails(store, fake)
    (ev,) = authed.get("/api/events", params={"after": cursor, "kind": "plan"}).json()
    assert ev["payload"] == {"plan_id": fake.plan_id, "status": "check_failed", "msg": CHECK_FAILED}
    view = authed.get("/api/plans").json()
    assert view["check_failed"] == [fake.plan_id] and view["current_id"] is None
    plan = view["plans"][0]
    assert plan["status"] == "check_failed" and plan["check"] == CHECK_FAILED
    assert {c["status"] for c in plan["commands"]} == {"held"}
    for path in ("/recommendations", "/"):
        page = authed.get(path).text
        assert f'data-check-failed="{fake.plan_id}"' in page, path
        assert "was <b>not sent</b>: its re-check failed: " + CHECK_FAILED in page, path
    history = authed.get("/recommendations").text
    assert "Re-check failed, nothing was sent: " + CHECK_FAILED in history
    assert store.commands(run_id=fake.run_id) == []
    # the approval stands as it was: repeating it is a no-op, the other decision a conflict
    assert decide(authed, fake.plan_id, {"approve": True}).status_code == 200
    assert decide(authed, fake.plan_id, {"approve": False, "reason": "x"}).status_code == 409


def login_other(authed: TestClient, store: EventStore) -> None:
    """Log the client in as a second operator (its session and CSRF token replace alice's)."""
    store.add_user(OTHER, OTHER_PASSWORD)
    authed.cookies.clear()
    r = authed.post("/login", data={"username": OTHER, "password": OTHER_PASSWORD})
    assert r.status_code == 303
    authed.csrf = authed.get("/api/auth/me").json()["csrf_token"]  # type: ignore[attr-defined]


def test_double_decision_conflict(authed: TestClient, store: EventStore, fake: FakeRun) -> None:
    assert decide(authed, fake.plan_id, {"approve": False, "reason": "no"}).status_code == 200
    assert decide(authed, fake.plan_id, {"approve": False, "reason": "no"}).status_code == 200
    r = decide(authed, fake.plan_id, {"approve": True})
    assert r.status_code == 409 and "already rejected" in r.json()["detail"]
    r = decide(authed, fake.plan_id, {"approve": False, "reason": "another reason"})
    assert r.status_code == 409
    r = decide_form(authed, fake.plan_id, action="approve")
    assert r.status_code == 409 and "already rejected" in r.text
    # a second operator's different decision (even the same verdict) is a conflict too
    login_other(authed, store)
    r = decide(authed, fake.plan_id, {"approve": False, "reason": "no"})
    assert r.status_code == 409 and "already rejected" in r.json()["detail"]
    plan = store.plan(fake.plan_id)
    assert (plan.status, plan.operator, plan.reason) == ("rejected", USER, "no")
    assert len(store.feedback_rows()) == 2  # one per command of the plan, once


def test_old_per_recommendation_decision_is_gone(
    authed: TestClient, store: EventStore, fake: FakeRun
) -> None:
    r = authed.post(
        f"/api/recommendations/{fake.rec_tap}/decision",
        json={"approve": True},
        headers={"X-CSRF-Token": authed.csrf},  # type: ignore[attr-defined]
    )
    assert r.status_code == 410
    assert f"POST /api/plans/{fake.plan_id}/decision" in r.json()["detail"]
    r = authed.post(
        f"/recommendations/{fake.rec_tap}/decision",
        data={"csrf_token": authed.csrf, "action": "approve"},  # type: ignore[attr-defined]
    )
    assert r.status_code == 410 and f"plan {fake.plan_id}" in r.text
    assert store.plan(fake.plan_id).status == "pending"


@pytest.mark.parametrize(
    ("body", "status", "needle"),
    [
        ({"approve": "maybe"}, 422, "approve"),
        ({}, 422, "approve"),
        ({"approve": True, "extra": 1}, 422, "extra"),
        ({"approve": False}, 422, "reason"),
        ({"approve": False, "reason": "   "}, 422, "reason"),
        ({"approve": True, "reason": "x" * 3000}, 422, "reason"),
        ({"approve": True, "drop": "3"}, 422, "drop"),
        ({"approve": True, "reason": "r", "drop": [1] * 201}, 422, "drop"),
        ([1, 2], 422, "body"),
    ],
)
def test_invalid_payloads(
    authed: TestClient, store: EventStore, fake: FakeRun, body: object, status: int, needle: str
) -> None:
    r = decide(authed, fake.plan_id, body)
    assert r.status_code == status
    detail = r.json()["detail"]
    assert isinstance(detail, str) and "\n" not in detail and needle in detail
    assert store.plan(fake.plan_id).status == "pending"


def test_other_bad_requests(authed: TestClient, store: EventStore, fake: FakeRun) -> None:
    h = {"X-CSRF-Token": authed.csrf, "content-type": "application/json"}  # type: ignore[attr-defined]
    r = authed.post(f"/api/plans/{fake.plan_id}/decision", content=b"{not json", headers=h)
    assert r.status_code == 422 and isinstance(r.json()["detail"], str)
    assert authed.get("/api/grid?run=abc").status_code == 422
    assert authed.get("/api/grid?run=999").status_code == 404
    assert authed.get("/api/events?kind=nope").status_code == 422
    assert decide_form(authed, fake.plan_id, action="explode").status_code == 422
    r = decide_form(authed, fake.plan_id, action="approve", reason="r", drop_x="1")
    assert r.status_code == 422 and "drop_x" in r.text
    r = authed.post(
        f"/plans/{fake.plan_id}/decision",
        json={"action": "approve"},
        headers={"X-CSRF-Token": authed.csrf},  # type: ignore[attr-defined]
    )
    assert r.status_code == 415
    r = decide_form(authed, fake.plan_id, action="approve", reason="x" * 70_000)
    assert r.status_code == 413
    assert store.plan(fake.plan_id).status == "pending"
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
