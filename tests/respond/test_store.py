"""The SQLite event store: API, decisions, feedback, concurrency and crash safety."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest

from gridresponder.errors import InputError
from gridresponder.respond.events import NotFoundError, StoreError
from gridresponder.respond.store import SCHEMA_VERSION, EventStore


@pytest.fixture
def store(tmp_path: Path) -> Iterator[EventStore]:
    s = EventStore.open(tmp_path / "gr.sqlite")
    yield s
    s.close()


def test_schema_versioned_and_wal(store: EventStore, tmp_path: Path) -> None:
    conn = sqlite3.connect(store.path)
    assert conn.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION
    assert conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    conn.close()
    # reopening keeps the data
    run = store.start_run("wscc9", "dos-battery1")
    again = EventStore.open(store.path)
    assert again.run(run).scenario == "dos-battery1"
    again.close()


def test_rejects_foreign_or_newer_file(tmp_path: Path) -> None:
    other = tmp_path / "other.sqlite"
    conn = sqlite3.connect(other)
    conn.execute("CREATE TABLE x (a)")
    conn.commit()
    conn.close()
    with pytest.raises(StoreError, match="not a GridResponder"):
        EventStore.open(other)
    newer = tmp_path / "newer.sqlite"
    EventStore.open(newer).close()
    conn = sqlite3.connect(newer)
    conn.execute(f"PRAGMA user_version={SCHEMA_VERSION + 1}")
    conn.close()
    with pytest.raises(StoreError, match="schema"):
        EventStore.open(newer)
    junk = tmp_path / "junk.sqlite"
    junk.write_bytes(b"not a database at all" * 100)
    with pytest.raises(StoreError):
        EventStore.open(junk)


def test_runs_and_events(store: EventStore) -> None:
    run = store.start_run("wscc9", "normal")
    assert store.latest_run() is not None and store.latest_run().id == run  # type: ignore[union-attr]
    e1 = store.append_event(run, 0, "measurements", {"vm_pu": [1.0], "bus_numbers": [1]})
    e2 = store.append_event(run, 0, "alert", {"source": "ids", "sid": 1, "msg": "x"})
    e3 = store.append_event(run, 1, "measurements", {"vm_pu": [0.9], "bus_numbers": [1]})
    assert e1 < e2 < e3
    latest = store.latest(run, "measurements")
    assert latest is not None and latest.id == e3 and latest.payload["vm_pu"] == [0.9]
    assert store.latest(run, "rid") is None
    assert [e.id for e in store.events_since(run, e1)] == [e2, e3]
    assert [e.id for e in store.events_since(None, 0, limit=2)] == [e1, e2]
    assert [e.id for e in store.events(run, "measurements")] == [e1, e3]
    store.update_run(run, status="finished", hour=23)
    info = store.run(run)
    assert (info.status, info.current_hour) == ("finished", 23)


def test_bad_input(store: EventStore) -> None:
    run = store.start_run("wscc9", "normal")
    with pytest.raises(InputError, match="unknown event kind"):
        store.append_event(run, 0, "bogus", {})
    with pytest.raises(InputError, match="JSON object"):
        store.append_event(run, 0, "alert", [1, 2])  # type: ignore[arg-type]
    with pytest.raises(InputError, match="finite JSON"):
        store.append_event(run, 0, "alert", {"x": float("nan")})
    with pytest.raises(NotFoundError):
        store.append_event(run + 99, 0, "alert", {})
    with pytest.raises(NotFoundError):
        store.run(run + 99)
    with pytest.raises(InputError, match="run status"):
        store.update_run(run, status="exploded")
    assert len(store.events(run)) == 0


def test_users_and_sessions(store: EventStore) -> None:
    store.add_user("alice", "correct horse")
    with pytest.raises(InputError, match="exists"):
        store.add_user("alice", "another pass")
    with pytest.raises(InputError):
        store.add_user("bob", "short")
    with pytest.raises(InputError):
        store.add_user(" bob", "long enough")
    assert store.verify_user("alice", "correct horse")
    assert not store.verify_user("alice", "wrong horse!")
    assert not store.verify_user("nobody", "correct horse")
    conn = sqlite3.connect(store.path)
    (pw_hash,) = conn.execute("SELECT pw_hash FROM users").fetchone()
    (tok_hash,) = conn.execute("SELECT count(*) FROM sessions").fetchone()
    conn.close()
    assert b"correct horse" not in pw_hash and tok_hash == 0
    token, sess = store.create_session("alice", ttl_s=60)
    got = store.session(token)
    assert got is not None and got.user == "alice" and got.csrf == sess.csrf
    assert store.session(token + "x") is None
    store.delete_session(token)
    assert store.session(token) is None
    old, _ = store.create_session("alice", ttl_s=-1)
    assert store.session(old) is None


def test_concurrent_readers_during_writes(store: EventStore) -> None:
    run = store.start_run("wscc9", "normal")
    errors: list[BaseException] = []
    stop = threading.Event()

    def reader() -> None:
        try:
            last = 0
            while not stop.is_set():
                for ev in store.events_since(run, last):
                    assert ev.id > last
                    last = ev.id
        except BaseException as exc:  # noqa: BLE001
            errors.append(exc)

    threads = [threading.Thread(target=reader) for _ in range(4)]
    for t in threads:
        t.start()
    for h in range(200):
        store.append_event(run, h % 24, "measurements", {"vm_pu": [1.0], "i": h})
    stop.set()
    for t in threads:
        t.join(10)
    assert errors == []
    assert len(store.events(run)) == 200


CHILD = textwrap.dedent(
    """
    import sys
    from gridresponder.respond.events import PlanItem, PredictedEffect, Why
    from gridresponder.respond.store import EventStore
    s = EventStore.open(sys.argv[1])
    run = s.start_run("wscc9", "dos-battery1")
    eff = PredictedEffect((0.93,) * 24, (0.97,) * 24, 5.0, 4.0, 1, 0)
    i = 0
    while True:
        s.append_event(run, i, "measurements", {"vm_pu": [1.0] * 24, "pad": "x" * 4000})
        item = PlanItem("tap1", float(i), "r", eff, Why("critical", 1.0))
        plan = s.add_plan(run, i, [item], eff, offered=True, check="ok")
        if i % 2:
            s.decide_plan(plan.id, False, "op", f"reason {i}")
            print("rejected", plan.id, flush=True)
        else:
            s.decide_plan(plan.id, True, "op", "")
            print("approved", plan.id, flush=True)
            (cmd,) = s.command_intents(plan.id, [r.id for r in s.plan_recommendations(plan.id)])
            s.command_outcome(cmd.id, "delivered", 3.0)
            print("applied", plan.id, flush=True)
        i += 1
    """
)


def test_sigkill_mid_write_loses_nothing_committed(tmp_path: Path) -> None:
    db = tmp_path / "crash.sqlite"
    proc = subprocess.Popen(
        [sys.executable, "-c", CHILD, str(db)], stdout=subprocess.PIPE, text=True, env=os.environ
    )
    seen: dict[str, set[int]] = {"approved": set(), "rejected": set(), "applied": set()}
    try:
        assert proc.stdout is not None
        n = 0
        for line in proc.stdout:
            what, plan = line.split()
            seen[what].add(int(plan))
            n += 1
            if n >= 60:
                break
        proc.send_signal(signal.SIGKILL)  # kill mid-run, most likely inside a transaction
    finally:
        proc.kill()
        proc.wait(10)
    assert proc.returncode == -signal.SIGKILL
    s = EventStore.open(db)
    try:
        assert s.integrity_ok()
        run = s.latest_run()
        assert run is not None
        for plan in seen["approved"]:
            assert s.plan(plan).status in ("approved", "applied")
        for plan in seen["applied"]:
            assert s.plan(plan).status == "applied"
            (rec,) = s.plan_recommendations(plan)
            assert [c.state for c in s.commands(rec_id=rec.id)] == ["delivered"]
        fb = {f.rec_id: f.reason for f in s.feedback_rows()}
        for plan in seen["rejected"]:
            assert s.plan(plan).status == "rejected"
            assert {r.id for r in s.plan_recommendations(plan)} <= set(fb)
        # every decided plan has its approval event (same transaction)
        approvals = {e.payload["plan_id"] for e in s.events(run.id, "approval")}
        decided = {p.id for p in s.plans(run.id) if p.status not in ("pending", "superseded")}
        assert decided == approvals
        # the store is writable again after the crash
        s.append_event(run.id, 0, "error", {"msg": "engine restarted"})
    finally:
        s.close()
