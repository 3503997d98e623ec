"""HMI hardening (issue 14): login lockout, Host check, body limits, id bounds, docs, CSP.

Each test builds its own app over an events-only store (``hmi_plain``) with the settings it
exercises; expectations come from those settings, not from the implementation.
"""

from __future__ import annotations

import logging
import re
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from hmi_plain import (
    ODD_NAME,
    OTHER,
    OTHER_PASSWORD,
    PASSWORD,
    USER,
    Clock,
    PlainRun,
    add_operators,
    fill_events,
)

from gridresponder.errors import InputError
from gridresponder.hmi import create_app
from gridresponder.hmi.config import HmiSettings
from gridresponder.respond import store_auth
from gridresponder.respond.store import EventStore

TOO_BIG = [2**63, 10**40]  # past SQLite's INTEGER; ids and cursors must not reach it
MakeClient = Callable[..., TestClient]


@pytest.fixture
def store(tmp_path: Path) -> Iterator[EventStore]:
    s = EventStore.open(tmp_path / "hmi.sqlite")
    add_operators(s)
    yield s
    s.close()


@pytest.fixture
def run(store: EventStore) -> PlainRun:
    return fill_events(store)


@pytest.fixture
def clock() -> Clock:
    return Clock()


@pytest.fixture
def make_client(store: EventStore, clock: Clock) -> Iterator[MakeClient]:
    """``make_client(**settings)``: a TestClient (Host ``testserver`` allowed) over ``store``."""
    opened: list[TestClient] = []

    def make(
        client: tuple[str, int] = ("10.0.0.1", 50000),
        base_url: str = "http://testserver",
        **settings: Any,
    ) -> TestClient:
        settings.setdefault("allowed_hosts", ("testserver",))
        app = create_app(store.path, clock=clock, **settings)
        c = TestClient(app, base_url=base_url, follow_redirects=False, client=client)
        opened.append(c.__enter__())
        return c

    yield make
    for c in opened:
        c.__exit__(None, None, None)


@pytest.fixture
def scrypt_calls(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    calls: list[str] = []
    real = store_auth._scrypt

    def counting(password: str, salt: bytes) -> bytes:
        calls.append(password)
        return real(password, salt)

    monkeypatch.setattr(store_auth, "_scrypt", counting)
    return calls


def api_login(c: TestClient, user: str = USER, password: str = PASSWORD) -> Any:
    return c.post("/api/auth/login", json={"username": user, "password": password})


def logged_in(c: TestClient, user: str = USER, password: str = PASSWORD) -> TestClient:
    r = api_login(c, user, password)
    assert r.status_code == 200, r.text
    c.headers["X-CSRF-Token"] = r.json()["csrf_token"]
    return c


# -- login lockout ------------------------------------------------------------------------------
def test_lockout_after_n_failures_then_accepted_after_the_window(
    make_client: MakeClient, clock: Clock, store: EventStore, scrypt_calls: list[str]
) -> None:
    n, lockout_s = 3, 600
    c = make_client(login_max_user_failures=n, login_lockout_s=lockout_s)
    for _ in range(n - 1):
        assert api_login(c, password="wrong password").status_code == 401
        clock.advance(1)
    r = api_login(c, password="wrong password")  # the n-th failure locks the name
    assert r.status_code == 429 and r.headers["retry-after"] == str(lockout_s)
    assert "too many failed logins" in r.json()["detail"]
    checks = len(scrypt_calls)
    clock.advance(lockout_s - 1)
    r = api_login(c)  # the right password while locked: refused, no scrypt
    assert r.status_code == 429 and r.headers["retry-after"] == "1"
    assert len(scrypt_calls) == checks
    assert "gr_session" not in c.cookies
    form = c.post("/login", data={"username": USER, "password": PASSWORD})
    assert form.status_code == 429 and "too many failed logins" in form.text
    assert form.headers["retry-after"] == "1"
    clock.advance(1)  # the lockout is over
    assert api_login(c).status_code == 200
    assert c.get("/api/auth/me").json()["user"] == USER
    (lock,) = store.lockouts()
    assert (lock.scope, lock.key, lock.failures, lock.until - lock.started) == (
        "user",
        USER,
        n,
        lockout_s,
    )


def test_lockout_is_logged(make_client: MakeClient, caplog: pytest.LogCaptureFixture) -> None:
    c = make_client(login_max_user_failures=2)
    with caplog.at_level(logging.WARNING, logger="gridresponder.respond.store_auth"):
        for _ in range(2):
            api_login(c, password="wrong password")
    assert [m for m in caplog.messages if "lockout" in m and repr(USER) in m]


def test_client_lockout_covers_every_user_name(make_client: MakeClient) -> None:
    limit = 4
    c = make_client(login_max_client_failures=limit, login_max_user_failures=100)
    for i in range(limit - 1):
        assert api_login(c, f"guess{i}", "wrong password").status_code == 401
    assert api_login(c, "guess9", "wrong password").status_code == 429
    assert api_login(c, OTHER, OTHER_PASSWORD).status_code == 429  # right, but same client
    other_client = make_client(client=("10.0.0.2", 50000))
    assert api_login(other_client, OTHER, OTHER_PASSWORD).status_code == 200


def test_lockout_holds_across_workers(make_client: MakeClient) -> None:
    worker1 = make_client(login_max_user_failures=2)
    worker2 = make_client(login_max_user_failures=2, client=("10.0.0.7", 1))
    api_login(worker1, password="wrong password")
    api_login(worker2, password="wrong password")  # the second failure, in another worker
    assert api_login(worker1).status_code == 429


def test_disabled_user_cannot_log_in(make_client: MakeClient, store: EventStore) -> None:
    c = make_client()
    store.disable_user(USER)
    r = api_login(c)
    assert r.status_code == 401 and r.json()["detail"] == "invalid user name or password"


def test_overlong_credentials_refused_without_scrypt(
    make_client: MakeClient, scrypt_calls: list[str]
) -> None:
    c = make_client()
    r = c.post("/login", data={"username": "u" * 65, "password": "whatever pw"})
    assert r.status_code == 401
    r = c.post("/login", data={"username": USER, "password": "p" * 1025})
    assert r.status_code == 401
    assert scrypt_calls == []


# -- sessions of disabled, revoked, deleted users; cookies ---------------------------------------
@pytest.mark.parametrize(
    "action",
    [
        lambda s: s.disable_user(USER),
        lambda s: s.revoke_sessions(USER),
        lambda s: s.delete_user(USER),
        lambda s: s.set_password(USER, "another long passphrase"),
    ],
    ids=["disable", "revoke", "delete", "passwd"],
)
def test_session_refused_at_once(
    make_client: MakeClient, store: EventStore, action: Callable[[EventStore], object]
) -> None:
    c = logged_in(make_client())
    bob = logged_in(make_client(client=("10.0.0.3", 1)), OTHER, OTHER_PASSWORD)
    assert c.get("/api/status").status_code == 200
    action(store)
    assert c.get("/api/status").status_code == 401
    r = c.get("/")
    assert r.status_code == 303 and r.headers["location"].startswith("/login")
    assert bob.get("/api/status").status_code == 200  # the other operator is untouched


def test_cookie_secure_flag(make_client: MakeClient) -> None:
    plain = api_login(make_client())
    assert "secure" not in plain.headers["set-cookie"].lower()
    c = make_client(cookie_secure=True, client=("10.0.0.4", 1), base_url="https://testserver")
    r = api_login(c)
    cookie = r.headers["set-cookie"].lower()
    assert "; secure" in cookie and "httponly" in cookie and "samesite=strict" in cookie
    csrf = r.json()["csrf_token"]
    out = c.post("/api/auth/logout", headers={"X-CSRF-Token": csrf})
    assert out.status_code == 204 and "; secure" in out.headers["set-cookie"].lower()


@pytest.mark.parametrize(
    ("bind_host", "warned"),
    [("127.0.0.1", False), ("::1", False), ("localhost", False), ("0.0.0.0", True)],
)
def test_plain_http_beyond_loopback_is_logged(
    store: EventStore, caplog: pytest.LogCaptureFixture, bind_host: str, warned: bool
) -> None:
    with caplog.at_level(logging.WARNING, logger="gridresponder.hmi.app"):
        create_app(store.path, bind_host=bind_host)
    assert any("plain HTTP" in m for m in caplog.messages) is warned


# -- Host header --------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("host", "status"),
    [
        ("localhost", 200),
        ("localhost:8000", 200),
        ("127.0.0.1:8000", 200),
        ("[::1]:8000", 200),
        ("LOCALHOST.", 200),
        ("evil.example", 400),
        ("evil.example:8000", 400),
        ("127.0.0.2", 400),
        ("localhost.evil.example", 400),
        ("", 400),
    ],
)
def test_host_header_checked(store: EventStore, host: str, status: int) -> None:
    with TestClient(create_app(store.path), base_url="http://localhost") as c:
        r = c.get("/healthz", headers={"host": host})
    assert r.status_code == status
    if status == 400:
        assert r.json() == {"detail": "host not allowed"}
        assert "content-security-policy" in r.headers


def test_allowed_hosts_configurable(store: EventStore) -> None:
    app = create_app(store.path, bind_host="10.1.2.3", allowed_hosts=["hmi.example", "::2"])
    with TestClient(app, base_url="http://localhost") as c:
        for host in ("hmi.example", "HMI.example:443", "10.1.2.3:8000", "[::2]", "localhost"):
            assert c.get("/healthz", headers={"host": host}).status_code == 200, host
        assert c.get("/healthz", headers={"host": "other.example"}).status_code == 400
    with TestClient(create_app(store.path, allowed_hosts=["*"])) as c:
        assert c.get("/healthz", headers={"host": "anything.example"}).status_code == 200
    with pytest.raises(InputError, match="allowed host"):
        create_app(store.path, allowed_hosts=["bad host/name"])


# -- body size ----------------------------------------------------------------------------------
LIMIT = 1024


# a declared length is refused before any route runs; a chunked body when it is read
DECLARED = ["/api/auth/login", "/login", "/logout", "/api/auth/logout", "/healthz"]
READ = ["/api/auth/login", "/login"]
KINDS = {
    "/api/auth/login": "json",
    "/login": "form",
    "/logout": "form",
    "/api/auth/logout": "text",
    "/healthz": "bytes",
}


@pytest.mark.parametrize(
    ("path", "kind", "chunked"),
    [(p, KINDS[p], False) for p in DECLARED] + [(p, KINDS[p], True) for p in READ],
)
def test_oversize_body_413(
    make_client: MakeClient, scrypt_calls: list[str], path: str, kind: str, chunked: bool
) -> None:
    c = make_client(max_body_bytes=LIMIT)
    body = {
        "json": b'{"username": "alice", "password": "' + b"x" * LIMIT + b'"}',
        "form": b"username=alice&password=" + b"x" * LIMIT,
        "text": b"y" * (LIMIT + 1),
        "bytes": bytes(LIMIT + 1),
    }[kind]
    ctype = {"json": "application/json", "form": "application/x-www-form-urlencoded"}.get(
        kind, "application/octet-stream"
    )
    if chunked:
        content: Any = iter([body[:500], body[500:]])  # no Content-Length: counted on the way
    else:
        content = body
    r = c.post(path, content=content, headers={"content-type": ctype})
    assert ("content-length" not in r.request.headers) is chunked
    assert r.status_code == 413, r.text
    assert str(LIMIT) in r.text
    assert scrypt_calls == []


def test_body_at_the_limit_passes(make_client: MakeClient) -> None:
    c = make_client(max_body_bytes=LIMIT)
    raw = b'{"username": "alice", "password": "' + PASSWORD.encode() + b'"}'
    body = raw[:-1] + b" " * (LIMIT - len(raw)) + b"}"
    assert len(body) == LIMIT
    r = c.post("/api/auth/login", content=body, headers={"content-type": "application/json"})
    assert r.status_code == 200


def test_invalid_content_length_400(make_client: MakeClient) -> None:
    c = make_client()
    r = c.post("/api/auth/login", content=b"{}", headers={"content-length": "-5"})
    assert r.status_code == 400


def test_default_body_limit_is_64_kib() -> None:
    assert HmiSettings(db_path=Path("x")).max_body_bytes == 64 * 1024


def test_settings_must_be_positive(store: EventStore) -> None:
    with pytest.raises(InputError, match="sse_max_streams_per_user"):
        create_app(store.path, sse_max_streams_per_user=0)
    with pytest.raises(InputError, match="max_body_bytes"):
        create_app(store.path, max_body_bytes=-1)


# -- integer ids and query values -----------------------------------------------------------------
def integer_parameters(app: Any) -> list[tuple[str, str, str, str]]:
    """Every integer path or query parameter of every route, from the app's OpenAPI schema."""
    out = []
    for path, item in app.openapi()["paths"].items():
        for method, op in item.items():
            for p in op.get("parameters", []):
                schemas = [p["schema"], *p["schema"].get("anyOf", [])]
                if any(s.get("type") == "integer" for s in schemas):
                    out.append((method.upper(), path, p["name"], p["in"]))
    return out


def test_every_id_and_query_int_is_bounded(make_client: MakeClient, run: PlainRun) -> None:
    c = logged_in(make_client())
    params = integer_parameters(c.app)
    # at least these (pages are in the schema too), and some integer path ids
    seen = {(m, p, n) for m, p, n, _ in params}
    for must in [
        ("GET", "/api/events", "after"),
        ("GET", "/api/events", "run"),
        ("GET", "/api/events/stream", "after"),
        ("GET", "/api/grid", "run"),
        ("GET", "/grid", "run"),
        ("GET", "/api/alerts", "limit"),
        ("GET", "/api/status", "run"),
    ]:
        assert must in seen, must
    assert any(where == "path" for *_, where in params)
    failures = []
    for method, path, name, where in params:
        for value in [*TOO_BIG, -(2**63) - 1, -1]:
            url = path.replace("{" + name + "}", str(value))
            url = re.sub(r"\{[a-z_]+\}", "1", url)  # any other path parameter
            query = {name: str(value)} if where == "query" else {}
            if path.endswith("/stream"):
                query["max_s"] = "0.05"
            kwargs: dict[str, Any] = {"params": query}
            if method == "POST":
                kwargs["json" if path.startswith("/api/") else "data"] = {"approve": True}
            r = c.request(method, url, **kwargs)
            if r.status_code not in (404, 422):
                failures.append((method, url, query, r.status_code))
    assert failures == []


@pytest.mark.parametrize("value", ["99999999999999999999999", "-1", "abc"])
def test_huge_last_event_id_is_ignored(
    make_client: MakeClient, run: PlainRun, store: EventStore, value: str
) -> None:
    c = logged_in(make_client())
    r = c.get("/api/events/stream?after=0&max_s=0.2", headers={"Last-Event-ID": value})
    assert r.status_code == 200
    ids = [int(x) for x in re.findall(r"^id: (\d+)$", r.text, flags=re.M)]
    assert ids and ids[-1] == store.last_event_id()  # replayed from ?after=0


# -- docs behind login ----------------------------------------------------------------------------
def test_docs_need_login(make_client: MakeClient) -> None:
    c = make_client()
    for path in ("/api/docs", "/api/redoc"):
        r = c.get(path)
        assert r.status_code == 303 and r.headers["location"] == f"/login?next={path}"
    r = c.get("/api/openapi.json")
    assert r.status_code == 401 and r.json() == {"detail": "login required"}
    assert c.get("/docs").status_code == 404 and c.get("/openapi.json").status_code == 404
    logged_in(c)
    schema = c.get("/api/openapi.json").json()
    assert "/api/status" in schema["paths"] and "/api/docs" not in schema["paths"]
    page = c.get("/api/docs")
    assert page.status_code == 200
    for path in schema["paths"]:
        assert f"<code>{path}</code>" in page.text
    assert c.get("/api/redoc").headers["location"] == "/api/docs"


# -- CSP and server-side charts --------------------------------------------------------------
def test_csp_has_no_eval_and_no_inline(make_client: MakeClient, run: PlainRun) -> None:
    c = logged_in(make_client())
    for path in ("/", "/grid", "/cyber", "/login", "/api/status", "/api/docs", "/nope"):
        csp = c.get(path).headers["content-security-policy"]
        directives = dict(d.strip().split(" ", 1) for d in csp.split(";"))
        assert directives["script-src"] == "'self'", path
        assert directives["style-src"] == "'self'", path
        assert "unsafe" not in csp, path
    assert c.get("/static/plotly.min.js").status_code == 404


def test_charts_are_server_side_svg(make_client: MakeClient, run: PlainRun) -> None:
    c = logged_in(make_client())
    grid = c.get(f"/grid?run={run.run_id}").text
    assert "<script" not in grid.replace('<script src="/static/hmi.js"></script>', "")
    svg = re.search(r'<div class="chart" id="fig-heatmap"><svg.*?</svg></div>', grid, re.S)
    assert svg is not None
    cells = re.findall(r"<rect [^>]*data-bus=\"(\d+)\" data-hour=\"(\d+)\"", svg.group(0))
    assert len(cells) == run.n_buses * run.n_hours
    assert "<title>bus 9, hour 2: 0.9300 pu</title>" in svg.group(0)
    cyber = c.get(f"/cyber?run={run.run_id}").text
    assert re.search(r'<div class="chart" id="fig-rtt"><svg.*?</svg></div>', cyber, re.S)
    assert "rtu&lt;7&gt;&amp;&quot;x&quot;, hour 2: 22.0 ms" in cyber  # escaped in SVG text
    assert ODD_NAME not in cyber
