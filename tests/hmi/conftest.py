from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from hmi_fakerun import PASSWORD, USER, FakeRun, fill

from gridresponder.hmi import create_app
from gridresponder.respond.store import EventStore


@pytest.fixture
def db(tmp_path: Path) -> Path:
    return tmp_path / "hmi.sqlite"


@pytest.fixture
def store(db: Path) -> Iterator[EventStore]:
    s = EventStore.open(db)
    s.add_user(USER, PASSWORD)
    yield s
    s.close()


@pytest.fixture
def fake(store: EventStore) -> FakeRun:
    return fill(store)


@pytest.fixture
def client(db: Path, fake: FakeRun) -> Iterator[TestClient]:
    app = create_app(db, sse_heartbeat_s=0.1, sse_poll_s=0.05, allowed_hosts=("testserver",))
    with TestClient(app, base_url="http://testserver", follow_redirects=False) as c:
        yield c


@pytest.fixture
def authed(client: TestClient) -> TestClient:
    r = client.post("/login", data={"username": USER, "password": PASSWORD, "next": "/"})
    assert r.status_code == 303, r.text
    csrf = client.get("/api/auth/me").json()["csrf_token"]
    client.csrf = csrf  # type: ignore[attr-defined]
    return client
