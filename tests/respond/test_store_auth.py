"""Operators of the event store: accounts, sessions, login lockout, file mode, password policy."""

from __future__ import annotations

import logging
import os
import sqlite3
import stat
from collections.abc import Iterator
from pathlib import Path

import pytest

from gridresponder.errors import InputError
from gridresponder.respond import store_auth
from gridresponder.respond.events import NotFoundError
from gridresponder.respond.passwords import check_password, common_passwords
from gridresponder.respond.store import EventStore
from gridresponder.respond.store_auth import LoginPolicy

ALICE, ALICE_PW = "alice", "correct horse battery"
BOB, BOB_PW = "bob", "tangerine submarine 42"
T0 = 1_000_000.0  # an arbitrary UNIX time: every throttling call gets an explicit now_s


@pytest.fixture
def store(tmp_path: Path) -> Iterator[EventStore]:
    s = EventStore.open(tmp_path / "auth.sqlite")
    s.add_user(ALICE, ALICE_PW)
    s.add_user(BOB, BOB_PW)
    yield s
    s.close()


@pytest.fixture
def scrypt_calls(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """Every password scrypt hashes (so a test can tell whether a check ran)."""
    calls: list[str] = []
    real = store_auth._scrypt

    def counting(password: str, salt: bytes) -> bytes:
        calls.append(password)
        return real(password, salt)

    monkeypatch.setattr(store_auth, "_scrypt", counting)
    return calls


# -- file mode ------------------------------------------------------------------------------
def test_store_files_are_0600(tmp_path: Path) -> None:
    old = os.umask(0o022)  # the usual umask, which gives 0644 to a plain create
    try:
        s = EventStore.open(tmp_path / "new.sqlite")
        s.add_user("carol", "violet umbrella 7")  # a write: -wal and -shm exist now
        files = {p.name: stat.S_IMODE(p.stat().st_mode) for p in tmp_path.iterdir()}
        s.close()
    finally:
        os.umask(old)
    assert files == {"new.sqlite": 0o600, "new.sqlite-wal": 0o600, "new.sqlite-shm": 0o600}


def test_wider_existing_file_is_warned_not_changed(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    path = tmp_path / "shared.sqlite"
    EventStore.open(path).close()
    path.chmod(0o640)
    with caplog.at_level(logging.WARNING, logger="gridresponder.respond.store_auth"):
        EventStore.open(path).close()
    assert stat.S_IMODE(path.stat().st_mode) == 0o640
    assert any("0640" in r.getMessage() and "chmod 600" in r.getMessage() for r in caplog.records)


# -- accounts ---------------------------------------------------------------------------------
def test_disable_enable(store: EventStore) -> None:
    token, _ = store.create_session(ALICE)
    assert store.session(token) is not None
    assert store.disable_user(ALICE) == 1  # its one session ended
    assert store.session(token) is None
    assert not store.verify_user(ALICE, ALICE_PW)
    rows = {u.name: u for u in store.user_list()}
    assert rows[ALICE].disabled and not rows[BOB].disabled and rows[ALICE].sessions == 0
    store.enable_user(ALICE)
    assert store.verify_user(ALICE, ALICE_PW)
    with pytest.raises(NotFoundError, match="no user 'nobody'"):
        store.disable_user("nobody")
    with pytest.raises(NotFoundError):
        store.enable_user("nobody")


def test_session_of_a_disabled_user_is_refused_even_if_still_stored(store: EventStore) -> None:
    token, _ = store.create_session(ALICE)
    with sqlite3.connect(store.path) as conn:  # disabled behind the store's back
        conn.execute("UPDATE users SET disabled=1 WHERE name=?", (ALICE,))
    assert store.session(token) is None


def test_set_password_revokes_sessions(store: EventStore) -> None:
    t1, _ = store.create_session(ALICE)
    t2, _ = store.create_session(ALICE)
    tb, _ = store.create_session(BOB)
    assert store.set_password(ALICE, "a much newer passphrase") == 2
    assert store.session(t1) is None and store.session(t2) is None
    assert store.session(tb) is not None
    assert not store.verify_user(ALICE, ALICE_PW)
    assert store.verify_user(ALICE, "a much newer passphrase")
    with pytest.raises(InputError, match="at least 8"):
        store.set_password(ALICE, "short")
    with pytest.raises(NotFoundError):
        store.set_password("nobody", "a fine long password")


def test_revoke_sessions(store: EventStore) -> None:
    tokens = [store.create_session(ALICE)[0] for _ in range(3)]
    tb, _ = store.create_session(BOB)
    assert store.revoke_sessions(ALICE) == 3
    assert all(store.session(t) is None for t in tokens)
    assert store.session(tb) is not None
    assert store.verify_user(ALICE, ALICE_PW)  # the account itself is untouched
    assert store.revoke_sessions(ALICE) == 0
    with pytest.raises(NotFoundError):
        store.revoke_sessions("nobody")


def test_delete_user(store: EventStore) -> None:
    token, _ = store.create_session(ALICE)
    store.delete_user(ALICE)
    assert store.users() == [BOB]
    assert store.session(token) is None
    assert not store.verify_user(ALICE, ALICE_PW)
    with pytest.raises(NotFoundError):
        store.delete_user(ALICE)
    store.add_user(ALICE, "a brand new passphrase")  # the name can be reused
    assert store.verify_user(ALICE, "a brand new passphrase")


def test_deleting_a_user_cannot_touch_decision_history(store: EventStore) -> None:
    """Decisions keep the operator as text: no table but sessions refers to users."""
    conn = sqlite3.connect(store.path)
    tables = [r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type='table'")]
    refs = {
        (t, r[3], r[2])  # (table, column, referenced table)
        for t in tables
        for r in conn.execute(f"PRAGMA foreign_key_list({t})")
    }
    conn.close()
    assert {(t, col) for t, col, to in refs if to == "users"} == {("sessions", "user")}


def test_user_list(store: EventStore) -> None:
    store.create_session(BOB)
    store.create_session(BOB)
    rows = store.user_list()
    assert [u.name for u in rows] == [ALICE, BOB]
    assert [u.sessions for u in rows] == [0, 2]
    assert all(u.locked_until is None and not u.disabled for u in rows)


# -- login throttling ---------------------------------------------------------------------------
def test_user_lockout_after_n_failures(
    store: EventStore, scrypt_calls: list[str], caplog: pytest.LogCaptureFixture
) -> None:
    policy = LoginPolicy(max_user_failures=3, max_client_failures=100, window_s=60, lockout_s=300)
    for i in range(2):
        r = store.check_login(ALICE, "wrong password", "10.0.0.1", policy, T0 + i)
        assert (r.ok, r.retry_after_s, r.checked) == (False, 0.0, True)
    with caplog.at_level(logging.WARNING, logger="gridresponder.respond.store_auth"):
        r = store.check_login(ALICE, "wrong password", "10.0.0.1", policy, T0 + 2)
    assert (r.ok, r.retry_after_s, r.checked) == (False, 300.0, True)  # the 3rd locks it
    (lock,) = store.lockouts()
    assert (lock.scope, lock.key, lock.started, lock.until, lock.failures, lock.ended) == (
        "user",
        ALICE,
        T0 + 2,
        T0 + 302,
        3,
        None,
    )
    assert any("'alice'" in m and "3 failed logins" in m for m in caplog.messages)
    n_checks = len(scrypt_calls)
    # the right password, from another client, while locked: refused without scrypt
    r = store.check_login(ALICE, ALICE_PW, "10.0.0.9", policy, T0 + 301)
    assert (r.ok, r.retry_after_s, r.checked) == (False, 1.0, False)
    assert len(scrypt_calls) == n_checks
    assert store.user_list(now_s=T0 + 301)[0].locked_until == T0 + 302
    # another user name is not locked
    assert store.check_login(BOB, BOB_PW, "10.0.0.1", policy, T0 + 10).ok
    # after the lockout: accepted
    r = store.check_login(ALICE, ALICE_PW, "10.0.0.1", policy, T0 + 302)
    assert (r.ok, r.retry_after_s, r.checked) == (True, 0.0, True)
    assert store.lockouts(active_at_s=T0 + 302) == []


def test_failures_outside_the_window_do_not_count(store: EventStore) -> None:
    policy = LoginPolicy(max_user_failures=3, max_client_failures=100, window_s=60, lockout_s=300)
    for t in (0, 1):
        store.check_login(ALICE, "wrong password", "c", policy, T0 + t)
    r = store.check_login(ALICE, "wrong password", "c", policy, T0 + 61.5)  # the two are stale
    assert r.retry_after_s == 0
    r = store.check_login(ALICE, "wrong password", "c", policy, T0 + 62)
    assert r.retry_after_s == 0
    r = store.check_login(ALICE, "wrong password", "c", policy, T0 + 63)
    assert r.retry_after_s == 300  # three within 60 s now


def test_success_resets_the_user_count_not_the_client_count(store: EventStore) -> None:
    policy = LoginPolicy(max_user_failures=3, max_client_failures=5, window_s=60, lockout_s=300)
    for t in (0, 1):
        store.check_login(ALICE, "wrong password", "c", policy, T0 + t)
    assert store.check_login(ALICE, ALICE_PW, "c", policy, T0 + 2).ok
    for t in (3, 4):
        assert store.check_login(ALICE, "wrong password", "c", policy, T0 + t).retry_after_s == 0
    # the client has failed 4 times; the 5th (any user name) locks the client
    r = store.check_login("mallory", "wrong password", "c", policy, T0 + 5)
    assert r.retry_after_s == 300
    assert {(x.scope, x.key) for x in store.lockouts()} == {("client", "c")}
    r = store.check_login(BOB, BOB_PW, "c", policy, T0 + 6)  # right password, locked client
    assert (r.ok, r.checked) == (False, False)
    assert store.check_login(BOB, BOB_PW, "d", policy, T0 + 6).ok  # another client


def test_unknown_user_names_lock_too(store: EventStore, scrypt_calls: list[str]) -> None:
    policy = LoginPolicy(max_user_failures=2, max_client_failures=100, window_s=60, lockout_s=60)
    for t in (0, 1):
        assert store.check_login("ghost", "whatever pw", f"c{t}", policy, T0 + t).checked
    assert len(scrypt_calls) == 2  # as slow as a real user
    assert not store.check_login("ghost", "whatever pw", "c9", policy, T0 + 2).checked


def test_unlock(store: EventStore) -> None:
    policy = LoginPolicy(max_user_failures=2, max_client_failures=100, window_s=60, lockout_s=600)
    for t in (0, 1):
        store.check_login(ALICE, "wrong password", "c", policy, T0 + t)
    assert store.login_retry_after_s(ALICE, "c", T0 + 2) == 599
    assert store.unlock(ALICE, now_s=T0 + 3) == 1
    assert store.login_retry_after_s(ALICE, "c", T0 + 3) == 0
    (lock,) = store.lockouts()
    assert lock.ended == T0 + 3  # the record stays, marked as lifted
    # the failures before the unlock no longer count
    assert store.check_login(ALICE, "wrong password", "c", policy, T0 + 4).retry_after_s == 0
    assert store.check_login(ALICE, ALICE_PW, "c", policy, T0 + 5).ok
    assert store.unlock(ALICE, now_s=T0 + 6) == 0


def test_lockout_holds_across_store_instances(store: EventStore, tmp_path: Path) -> None:
    """Throttling state is in the file: another worker (or a restart) sees it."""
    policy = LoginPolicy(max_user_failures=2, max_client_failures=100, window_s=60, lockout_s=60)
    for t in (0, 1):
        store.check_login(ALICE, "wrong password", "c", policy, T0 + t)
    other = EventStore.open(store.path)
    try:
        r = other.check_login(ALICE, ALICE_PW, "c", policy, T0 + 2)
        assert (r.ok, r.checked, r.retry_after_s) == (False, False, 59)
    finally:
        other.close()


# -- password policy ----------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("password", "message"),
    [
        ("short", "at least 8 characters"),
        ("1234567", "at least 8 characters"),
        (" " * 12, "only whitespace"),
        ("\t\n  \t\n  ", "only whitespace"),
        ("x" * 1025, "at most 1024"),
        ("password", "commonest"),
        ("PassWord1", "commonest"),
        ("qwertyuiop", "commonest"),
        ("  12345678 ", "commonest"),
        ("operator", "commonest"),
    ],
)
def test_password_policy_refuses(password: str, message: str) -> None:
    with pytest.raises(InputError, match=message):
        check_password(password, "someone")


def test_password_equal_to_user_name_refused(store: EventStore) -> None:
    with pytest.raises(InputError, match="user name"):
        check_password("Maximilian", "maximilian")
    with pytest.raises(InputError, match="user name"):
        store.add_user("maximilian", "MAXIMILIAN")
    with pytest.raises(InputError, match="user name"):
        store.set_password("maximilian", " maximilian ")


@pytest.mark.parametrize(
    "password", ["correct horse battery", "x" * 8, "ab cd ef gh", "é" * 8, "y" * 1024]
)
def test_password_policy_accepts(password: str) -> None:
    check_password(password, "someone")


def test_common_list_is_shipped_and_refused_by_the_store(store: EventStore) -> None:
    common = common_passwords()
    assert 150 <= len(common) <= 1000
    assert {"password", "123456789", "qwerty123", "iloveyou"} <= common
    assert all(p == p.lower() and p.strip() == p for p in common)
    with pytest.raises(InputError, match="commonest"):
        store.add_user("dave", "Welcome123")
    assert "dave" not in store.users()
