"""Login, sessions and CSRF: unauthenticated or forged requests change nothing."""

from __future__ import annotations

import re

import pytest
from fastapi.testclient import TestClient
from hmi_fakerun import PASSWORD, USER, FakeRun

from gridresponder.respond.store import EventStore

API_GETS = [
    "/api/status",
    "/api/runs",
    "/api/grid",
    "/api/cyber",
    "/api/alerts",
    "/api/assessment",
    "/api/rid",
    "/api/recommendations",
    "/api/plans",
    "/api/plans/1",
    "/api/events",
    "/api/events/stream",
    "/api/auth/me",
]
PAGES = ["/", "/grid", "/cyber", "/alerts", "/assessment", "/rid", "/recommendations"]


def snapshot(store: EventStore, fake: FakeRun) -> tuple:
    return (
        [(r.id, r.status, r.operator, r.reason) for r in store.recommendations(fake.run_id)],
        [(p.id, p.status, p.operator, p.reason, p.dropped) for p in store.plans(fake.run_id)],
        store.last_event_id(),
        len(store.feedback_rows()),
        len(store.commands()),
    )


@pytest.mark.parametrize("path", API_GETS)
def test_api_needs_login(client: TestClient, path: str) -> None:
    r = client.get(path)
    assert r.status_code == 401
    assert r.json() == {"detail": "login required"}


@pytest.mark.parametrize("path", PAGES)
def test_pages_redirect_to_login(client: TestClient, path: str) -> None:
    r = client.get(path + "?run=1")
    assert r.status_code == 303
    assert r.headers["location"].startswith("/login?next=" + path)


def test_unauthenticated_decisions_change_nothing(
    client: TestClient, store: EventStore, fake: FakeRun
) -> None:
    before = snapshot(store, fake)
    r = client.post(f"/api/plans/{fake.plan_id}/decision", json={"approve": True})
    assert r.status_code == 401
    r = client.post(f"/api/plans/{fake.plan_id}/decision", json={"approve": "bad"})
    assert r.status_code == 401  # auth before payload validation
    r = client.post(f"/api/recommendations/{fake.rec_tap}/decision", json={"approve": True})
    assert r.status_code == 401  # the old endpoint (410 Gone) is behind login too
    r = client.post(
        f"/plans/{fake.plan_id}/decision",
        data={"action": "reject", "reason": "x", "csrf_token": "x"},
    )
    assert r.status_code == 303 and r.headers["location"].startswith("/login")
    # a forged cookie is not a session
    client.cookies.set("gr_session", "forged.0123456789abcdef0123456789abcdef")
    assert client.get("/api/status").status_code == 401
    assert snapshot(store, fake) == before


def test_login_logout(client: TestClient, store: EventStore) -> None:
    page = client.get("/login")
    assert page.status_code == 200 and 'name="password"' in page.text
    bad = client.post("/login", data={"username": USER, "password": "wrong password"})
    assert bad.status_code == 401 and "invalid user name or password" in bad.text
    assert "gr_session" not in client.cookies
    r = client.post("/login", data={"username": USER, "password": PASSWORD, "next": "/grid"})
    assert r.status_code == 303 and r.headers["location"] == "/grid"
    cookie = r.headers["set-cookie"].lower()
    assert "httponly" in cookie and "samesite=strict" in cookie and "path=/" in cookie
    me = client.get("/api/auth/me").json()
    assert me["user"] == USER and len(me["csrf_token"]) > 20
    assert client.get("/login").status_code == 303  # already logged in
    assert client.post("/logout", data={"csrf_token": "wrong"}).status_code == 403
    assert client.post("/logout", data={"csrf_token": me["csrf_token"]}).status_code == 303
    assert client.get("/api/status").status_code == 401


def test_open_redirect_refused(client: TestClient) -> None:
    r = client.post(
        "/login", data={"username": USER, "password": PASSWORD, "next": "//evil.example/x"}
    )
    assert r.headers["location"] == "/"


def test_json_login(client: TestClient) -> None:
    assert (
        client.post("/api/auth/login", json={"username": USER, "password": "nope"}).status_code
        == 401
    )
    r = client.post("/api/auth/login", json={"username": USER, "password": PASSWORD})
    assert r.status_code == 200 and r.json()["user"] == USER
    assert client.get("/api/status").status_code == 200
    assert client.post("/api/auth/login", json={"username": USER}).status_code == 422
    csrf = r.json()["csrf_token"]
    assert client.post("/api/auth/logout").status_code == 403
    assert client.post("/api/auth/logout", headers={"X-CSRF-Token": csrf}).status_code == 204
    assert client.get("/api/status").status_code == 401


@pytest.mark.parametrize("token", [None, "", "wrong-token"])
def test_csrf_missing_or_wrong_api(
    authed: TestClient, store: EventStore, fake: FakeRun, token: str | None
) -> None:
    before = snapshot(store, fake)
    headers = {} if token is None else {"X-CSRF-Token": token}
    r = authed.post(f"/api/plans/{fake.plan_id}/decision", json={"approve": True}, headers=headers)
    assert r.status_code == 403 and "CSRF" in r.json()["detail"]
    assert snapshot(store, fake) == before


@pytest.mark.parametrize("token", [None, "", "wrong-token"])
def test_csrf_missing_or_wrong_form(
    authed: TestClient, store: EventStore, fake: FakeRun, token: str | None
) -> None:
    before = snapshot(store, fake)
    data = {"action": "reject", "reason": "looks wrong"}
    if token is not None:
        data["csrf_token"] = token
    r = authed.post(f"/plans/{fake.plan_id}/decision", data=data)
    assert r.status_code == 403 and "CSRF" in r.text
    assert snapshot(store, fake) == before


def test_other_sessions_token_refused(
    authed: TestClient, client: TestClient, store: EventStore, fake: FakeRun
) -> None:
    _, other = store.create_session(USER)
    before = snapshot(store, fake)
    r = authed.post(
        f"/api/plans/{fake.plan_id}/decision",
        json={"approve": True},
        headers={"X-CSRF-Token": other.csrf},
    )
    assert r.status_code == 403
    assert snapshot(store, fake) == before


def test_cross_origin_refused_even_with_token(
    authed: TestClient, store: EventStore, fake: FakeRun
) -> None:
    before = snapshot(store, fake)
    for headers in (
        {"Origin": "http://evil.example"},
        {"Sec-Fetch-Site": "cross-site"},
        {"Referer": "http://evil.example/page"},
    ):
        r = authed.post(
            f"/api/plans/{fake.plan_id}/decision",
            json={"approve": True},
            headers={"X-CSRF-Token": authed.csrf, **headers},
        )  # type: ignore[attr-defined]
        assert r.status_code == 403, headers
    assert snapshot(store, fake) == before
    ok = authed.post(
        f"/api/plans/{fake.plan_id}/decision",
        json={"approve": True},
        headers={
            "X-CSRF-Token": authed.csrf,  # type: ignore[attr-defined]
            "Origin": "http://testserver",
            "Sec-Fetch-Site": "same-origin",
        },
    )
    assert ok.status_code == 200


def test_pages_embed_csrf_token(authed: TestClient) -> None:
    html = authed.get("/recommendations").text
    tokens = set(re.findall(r'name="csrf_token" value="([^"]+)"', html))
    assert tokens == {authed.csrf}  # type: ignore[attr-defined]


def test_secret_signs_cookies(db, fake: FakeRun) -> None:  # noqa: ANN001
    from gridresponder.hmi import create_app

    def app(secret: str):  # the test client talks to "testserver"
        return create_app(db, secret=secret, allowed_hosts=("testserver",))

    with TestClient(app("first secret"), follow_redirects=False) as c1:
        r = c1.post("/api/auth/login", json={"username": USER, "password": PASSWORD})
        assert r.status_code == 200 and c1.get("/api/status").status_code == 200
        cookie = c1.cookies["gr_session"]
    with TestClient(app("other secret"), follow_redirects=False) as c2:
        c2.cookies.set("gr_session", cookie)
        assert c2.get("/api/status").status_code == 401  # rotating the secret logs out
    with TestClient(app("first secret"), follow_redirects=False) as c3:
        c3.cookies.set("gr_session", cookie)
        assert c3.get("/api/status").status_code == 200
