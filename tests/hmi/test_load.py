"""50 concurrent clients against a real uvicorn server: all succeed, server stays responsive.

Correctness only; wall-clock time is never asserted (bounded by timeouts instead).
"""

from __future__ import annotations

import threading
from pathlib import Path

import httpx
from hmi_fakerun import FakeRun
from hmi_server import serve

from gridresponder.hmi import create_app
from gridresponder.hmi.config import SESSION_COOKIE
from gridresponder.hmi.deps import sign_token
from gridresponder.respond.store import EventStore

N_CLIENTS = 50
PATHS = [
    "/api/status",
    "/api/grid",
    "/grid",
    "/api/recommendations",
    "/recommendations",
    "/api/cyber",
    "/api/events/stream?max_s=0.3",
]


def test_fifty_concurrent_clients(db: Path, store: EventStore, fake: FakeRun) -> None:
    # one operator opens all the streams here: lift the per-operator cap for this test
    app = create_app(db, sse_poll_s=0.05, sse_heartbeat_s=0.1, sse_max_streams_per_user=N_CLIENTS)
    token, sess = store.create_session("alice")
    cookie = sign_token(store.secret(), token)
    results: list[tuple[str, int, bool]] = []
    errors: list[BaseException] = []
    lock = threading.Lock()
    with serve(app) as base:
        barrier = threading.Barrier(N_CLIENTS + 1, timeout=30)

        def client(i: int) -> None:
            try:
                with httpx.Client(base_url=base, cookies={SESSION_COOKIE: cookie}, timeout=30) as c:
                    barrier.wait()
                    for path in PATHS:
                        r = c.get(path)
                        ok = ("raise tap1" in r.text) if "recommendations" in path else True
                        with lock:
                            results.append((path, r.status_code, ok))
            except BaseException as exc:  # noqa: BLE001
                with lock:
                    errors.append(exc)

        def engine() -> None:  # the engine keeps writing while the HMI is under load
            barrier.wait()
            for h in range(3, 23):
                store.append_event(fake.run_id, h, "report", {"hour": h})

        threads = [threading.Thread(target=client, args=(i,)) for i in range(N_CLIENTS)]
        writer = threading.Thread(target=engine)
        for t in [*threads, writer]:
            t.start()
        for t in [*threads, writer]:
            t.join(120)
        assert not any(t.is_alive() for t in threads), "clients hung"
        assert errors == []
        assert len(results) == N_CLIENTS * len(PATHS)
        assert {code for _, code, _ in results} == {200}
        assert all(ok for *_, ok in results)
        # still responsive, and still correct: a decision goes through
        with httpx.Client(base_url=base, cookies={SESSION_COOKIE: cookie}, timeout=10) as c:
            assert c.get("/healthz").json() == {"ok": True}
            r = c.post(
                f"/api/plans/{fake.plan_id}/decision",
                json={"approve": True},
                headers={"X-CSRF-Token": sess.csrf},
            )
            assert r.status_code == 200 and r.json()["status"] == "approved"
    assert store.plan(fake.plan_id).status == "approved"
