"""HMI hardening against a real uvicorn server: stream caps, body limits, login floods.

Wall-clock time is never asserted; every wait is bounded by a timeout.
"""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Iterator
from contextlib import ExitStack
from pathlib import Path

import httpx
import pytest
from hmi_plain import OTHER, OTHER_PASSWORD, PASSWORD, USER, PlainRun, add_operators, fill_events
from hmi_server import serve

from gridresponder.hmi import create_app
from gridresponder.respond import store_auth
from gridresponder.respond.store import EventStore


@pytest.fixture
def store(tmp_path: Path) -> Iterator[EventStore]:
    s = EventStore.open(tmp_path / "hmi.sqlite")
    add_operators(s)
    yield s
    s.close()


@pytest.fixture
def run(store: EventStore) -> PlainRun:
    return fill_events(store)


def login(base: str, user: str, password: str) -> httpx.Client:
    c = httpx.Client(base_url=base, timeout=10)
    r = c.post("/api/auth/login", json={"username": user, "password": password})
    assert r.status_code == 200, r.text
    return c


def raw_request(base: str, head: str) -> bytes:
    """Send request headers (no body) on a socket; return what the server answers."""
    host, port = base.removeprefix("http://").split(":")
    with socket.create_connection((host, int(port)), timeout=10) as sock:
        sock.sendall(head.replace("\n", "\r\n").encode() + b"\r\n")
        data = b""
        while b"\r\n\r\n" not in data:
            chunk = sock.recv(65536)
            if not chunk:
                break
            data += chunk
        return data


def wait_until(cond: object, timeout_s: float = 10.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not cond():  # type: ignore[operator]
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.02)


def test_stream_cap_per_user(store: EventStore, run: PlainRun) -> None:
    per_user = 2
    app = create_app(store.path, sse_max_streams_per_user=per_user, sse_max_s=30, sse_poll_s=0.05)
    with serve(app) as base, ExitStack() as stack:
        alice, bob = login(base, USER, PASSWORD), login(base, OTHER, OTHER_PASSWORD)
        stack.callback(alice.close)
        stack.callback(bob.close)
        held = [stack.enter_context(alice.stream("GET", "/api/events/stream")) for _ in range(2)]
        assert [r.status_code for r in held] == [200] * per_user
        extra = alice.get("/api/events/stream?max_s=0.2")
        assert extra.status_code == 429 and int(extra.headers["retry-after"]) > 0
        assert f"at most {per_user}" in extra.json()["detail"]
        with bob.stream("GET", "/api/events/stream?max_s=0.3") as other:
            assert other.status_code == 200  # another operator is not locked out
        held[0].close()  # the browser goes away: its slot comes back
        wait_until(lambda: app.state.streams_by_user.get(USER, 0) < per_user)
        assert alice.get("/api/events/stream?max_s=0.2").status_code == 200
        held[1].close()
        wait_until(lambda: app.state.streams == 0)
    assert dict(app.state.streams_by_user) == {}


def test_body_limits_on_the_wire(store: EventStore) -> None:
    limit = 2048
    app = create_app(store.path, max_body_bytes=limit)
    with serve(app) as base:
        # a declared length over the limit is refused at once: nothing is sent after the headers
        head = raw_request(
            base,
            "POST /api/auth/login HTTP/1.1\nHost: 127.0.0.1\nContent-Type: application/json\n"
            "Content-Length: 300000000\n",
        )
        assert head.startswith(b"HTTP/1.1 413"), head[:200]

        def chunks() -> Iterator[bytes]:  # chunked: no Content-Length
            yield b'{"username": "alice", "password": "'
            for _ in range(4):
                yield b"x" * 1000
            yield b'"}'

        with httpx.Client(base_url=base, timeout=10) as c:
            r = c.post(
                "/api/auth/login", content=chunks(), headers={"content-type": "application/json"}
            )
            assert r.request.headers.get("transfer-encoding") == "chunked"
            assert r.status_code == 413 and str(limit) in r.json()["detail"]
            assert c.get("/healthz").json() == {"ok": True}


def test_foreign_host_on_the_wire(store: EventStore) -> None:
    with serve(create_app(store.path)) as base:
        assert raw_request(base, "GET /healthz HTTP/1.1\nHost: evil.example\n").startswith(
            b"HTTP/1.1 400"
        )
        port = base.rsplit(":", 1)[1]
        ok = raw_request(base, f"GET /healthz HTTP/1.1\nHost: localhost:{port}\n")
        assert ok.startswith(b"HTTP/1.1 200")


@pytest.fixture
def slow_scrypt(monkeypatch: pytest.MonkeyPatch) -> dict[str, int]:
    """Make every password check take 0.2 s longer and record the most at once."""
    seen = {"active": 0, "peak": 0, "calls": 0}
    lock = threading.Lock()
    real = store_auth._scrypt

    def slow(password: str, salt: bytes) -> bytes:
        with lock:
            seen["active"] += 1
            seen["calls"] += 1
            seen["peak"] = max(seen["peak"], seen["active"])
        try:
            time.sleep(0.2)
            return real(password, salt)
        finally:
            with lock:
                seen["active"] -= 1

    monkeypatch.setattr(store_auth, "_scrypt", slow)
    return seen


def flood(base: str, n: int) -> list[httpx.Response]:
    """``n`` simultaneous wrong logins, each for its own user name."""
    barrier = threading.Barrier(n, timeout=30)
    out: list[httpx.Response] = []
    lock = threading.Lock()

    def one(i: int) -> None:
        with httpx.Client(base_url=base, timeout=60) as c:
            barrier.wait()
            r = c.post("/api/auth/login", json={"username": f"user{i}", "password": "wrong pw!"})
            with lock:
                out.append(r)

    threads = [threading.Thread(target=one, args=(i,)) for i in range(n)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(120)
    assert not any(t.is_alive() for t in threads)
    return out


def test_login_flood_is_bounded_and_healthz_answers(
    store: EventStore, slow_scrypt: dict[str, int]
) -> None:
    concurrency, n = 2, 24
    app = create_app(
        store.path,
        login_concurrency=concurrency,
        login_queue=n,
        login_max_client_failures=10 * n,
    )
    with serve(app) as base:
        health: list[int] = []
        done = threading.Event()

        def probe() -> None:
            with httpx.Client(base_url=base, timeout=5) as c:
                while not done.is_set():
                    health.append(c.get("/healthz").status_code)
                    time.sleep(0.05)

        prober = threading.Thread(target=probe)
        prober.start()
        try:
            results = flood(base, n)
        finally:
            done.set()
            prober.join(30)
    assert sorted(r.status_code for r in results) == [401] * n
    assert slow_scrypt["calls"] == n
    assert slow_scrypt["peak"] <= concurrency  # never more checks at once than allowed
    assert health and set(health) == {200}  # answered within 5 s each, all through the flood


def test_login_queue_full_is_503(store: EventStore, slow_scrypt: dict[str, int]) -> None:
    concurrency, queue, n = 1, 2, 10
    app = create_app(
        store.path,
        login_concurrency=concurrency,
        login_queue=queue,
        login_max_client_failures=10 * n,
    )
    with serve(app) as base:
        results = flood(base, n)
    codes = [r.status_code for r in results]
    assert set(codes) <= {401, 503} and codes.count(503) >= 1
    assert codes.count(401) == slow_scrypt["calls"]
    assert all(r.headers["retry-after"] == "1" for r in results if r.status_code == 503)
    assert slow_scrypt["peak"] == 1
