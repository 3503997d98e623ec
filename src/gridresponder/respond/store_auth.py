"""Operators, sessions and login throttling: a mixin of :class:`~.store.EventStore`.

Passwords are stored as scrypt hashes (n = 2^14, per-user 16-byte salt) and must pass
:func:`~gridresponder.respond.passwords.check_password`; a session cookie's token is stored
only as an HMAC under the store's own random secret. A disabled operator cannot log in and
has no live session.

Login throttling lives in the store, so it holds across HMI workers and restarts: every
failed login is a row of ``login_failures`` keyed by the user name tried and by the client
address; too many in a window (:class:`LoginPolicy`) writes a ``lockouts`` row (kept as the
admin's record, and logged) and refuses that user name or client until it ends, without
checking any password. Times are UNIX seconds.
"""

from __future__ import annotations

import hashlib
import hmac
import logging
import os
import secrets
import sqlite3
import stat
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from gridresponder.errors import InputError
from gridresponder.respond.events import NotFoundError, SessionInfo
from gridresponder.respond.passwords import check_password
from gridresponder.respond.store_base import StoreBase

logger = logging.getLogger(__name__)

#: The operator tables (part of the store's schema; statements split on ``;``).
AUTH_SCHEMA = """
CREATE TABLE users (name TEXT PRIMARY KEY, salt BLOB NOT NULL, pw_hash BLOB NOT NULL,
  created REAL NOT NULL, disabled INTEGER NOT NULL DEFAULT 0, pw_changed REAL NOT NULL);
CREATE TABLE sessions (token_hash TEXT PRIMARY KEY,
  user TEXT NOT NULL REFERENCES users(name) ON DELETE CASCADE, csrf TEXT NOT NULL,
  expires REAL NOT NULL);
CREATE INDEX sessions_user ON sessions(user);
CREATE TABLE login_failures (id INTEGER PRIMARY KEY AUTOINCREMENT, scope TEXT NOT NULL,
  key TEXT NOT NULL, ts REAL NOT NULL);
CREATE INDEX login_failures_key ON login_failures(scope, key, ts);
CREATE TABLE lockouts (id INTEGER PRIMARY KEY AUTOINCREMENT, scope TEXT NOT NULL,
  key TEXT NOT NULL, started REAL NOT NULL, until REAL NOT NULL, failures INTEGER NOT NULL,
  ended REAL);
CREATE INDEX lockouts_key ON lockouts(scope, key, until);
"""

_SCRYPT = {"n": 2**14, "r": 8, "p": 1, "maxmem": 64 * 1024 * 1024, "dklen": 32}
_WARNED_MODES: set[str] = set()

LockScope = Literal["user", "client"]


def _scrypt(password: str, salt: bytes) -> bytes:
    return hashlib.scrypt(password.encode(), salt=salt, **_SCRYPT)  # type: ignore[arg-type]


def create_private(path: Path) -> None:
    """Create the store file with mode 0600 if it is missing (SQLite gives -wal/-shm its mode).

    An existing file readable or writable by group or others is left as it is (the engine
    and the HMI may share a group on purpose) and logged once as a warning. A path that
    cannot be created is left to SQLite to report.
    """
    if str(path) == ":memory:" or str(path).startswith("file:"):
        return
    try:
        os.close(os.open(path, os.O_CREAT | os.O_EXCL | os.O_RDWR, 0o600))
    except FileExistsError:
        try:
            mode = stat.S_IMODE(path.stat().st_mode)
        except OSError:
            return
        if mode & 0o077 and str(path) not in _WARNED_MODES:
            _WARNED_MODES.add(str(path))
            logger.warning(
                "event store %s has mode %04o; it holds password hashes and the session "
                "secret: chmod 600 it",
                path,
                mode,
            )
    except OSError:
        return


@dataclass(frozen=True, slots=True)
class LoginPolicy:
    """When failed logins lock a user name or a client address out.

    Attributes:
        max_user_failures: failures of one user name within ``window_s`` that lock it.
        max_client_failures: failures from one client address within ``window_s`` that
            lock it.
        window_s: how far back failures count, seconds.
        lockout_s: how long a lockout lasts, seconds.
    """

    max_user_failures: int = 5
    max_client_failures: int = 20
    window_s: float = 900.0
    lockout_s: float = 900.0


@dataclass(frozen=True, slots=True)
class Lockout:
    """One lockout (the admin's record; kept after it ends).

    Attributes:
        id: row id.
        scope: ``"user"`` (a user name) or ``"client"`` (a client address).
        key: the user name or client address.
        started: when it began, UNIX s.
        until: when it ends by itself, UNIX s.
        failures: failed logins in the window that caused it.
        ended: when an admin lifted it early (None if not).
    """

    id: int
    scope: str
    key: str
    started: float
    until: float
    failures: int
    ended: float | None


@dataclass(frozen=True, slots=True)
class LoginResult:
    """Outcome of a throttled login (:meth:`OperatorsMixin.check_login`).

    Attributes:
        ok: the password was right (and the user enabled).
        retry_after_s: seconds until the user name or client may try again (0 when not
            locked out); above 0 either because a lockout was active (no password was
            checked) or because this failure started one.
        checked: whether the password was checked (scrypt ran).
    """

    ok: bool
    retry_after_s: float
    checked: bool


@dataclass(frozen=True, slots=True)
class UserRow:
    """One operator account, as an admin lists it.

    Attributes:
        name: user name.
        created: when it was made, UNIX s.
        disabled: whether it is disabled (cannot log in).
        sessions: live sessions now.
        locked_until: end of an active lockout of the name, UNIX s (None if none).
    """

    name: str
    created: float
    disabled: bool
    sessions: int
    locked_until: float | None


class OperatorsMixin(StoreBase):
    """Users, sessions and login throttling; needs the store's ``_conn``, ``_tx``, ``_one``."""

    # -- accounts -------------------------------------------------------------------------
    def add_user(self, name: str, password: str) -> None:
        """Create an operator (scrypt hash, per-user salt).

        Raises:
            InputError: an invalid or taken name, or a password the policy refuses.
        """
        if not name or not name.isprintable() or len(name) > 64 or name.strip() != name:
            raise InputError(f"invalid user name {name!r}")
        check_password(password, name)
        salt = secrets.token_bytes(16)
        now = time.time()
        try:
            with self._tx() as conn:
                conn.execute(
                    "INSERT INTO users(name, salt, pw_hash, created, pw_changed) "
                    "VALUES (?, ?, ?, ?, ?)",
                    (name, salt, _scrypt(password, salt), now, now),
                )
        except sqlite3.IntegrityError:
            raise InputError(f"user {name!r} already exists") from None

    def users(self) -> list[str]:
        """Return the operator names (disabled ones too)."""
        return [r[0] for r in self._conn().execute("SELECT name FROM users ORDER BY name")]

    def user_list(self, now_s: float | None = None) -> list[UserRow]:
        """Return every operator with its state (at ``now_s``, default now), by name."""
        now = time.time() if now_s is None else now_s
        rows = self._conn().execute(
            "SELECT u.name, u.created, u.disabled, "
            "(SELECT count(*) FROM sessions s WHERE s.user=u.name AND s.expires>=?), "
            "(SELECT max(until) FROM lockouts l WHERE l.scope='user' AND l.key=u.name "
            "AND l.ended IS NULL AND l.until>?) FROM users u ORDER BY u.name",
            (now, now),
        )
        return [UserRow(r[0], r[1], bool(r[2]), r[3], r[4]) for r in rows]

    def set_password(self, name: str, password: str) -> int:
        """Give an operator a new password and end all its sessions; return how many.

        Raises:
            InputError: the policy refuses the password.
            NotFoundError: no such operator.
        """
        check_password(password, name)
        salt = secrets.token_bytes(16)
        pw_hash = _scrypt(password, salt)
        with self._tx() as conn:
            cur = conn.execute(
                "UPDATE users SET salt=?, pw_hash=?, pw_changed=? WHERE name=?",
                (salt, pw_hash, time.time(), name),
            )
            if cur.rowcount == 0:
                raise NotFoundError(f"no user {name!r}")
            return conn.execute("DELETE FROM sessions WHERE user=?", (name,)).rowcount

    def _set_disabled(self, name: str, disabled: bool) -> int:
        with self._tx() as conn:
            cur = conn.execute("UPDATE users SET disabled=? WHERE name=?", (int(disabled), name))
            if cur.rowcount == 0:
                raise NotFoundError(f"no user {name!r}")
            if not disabled:
                return 0
            return conn.execute("DELETE FROM sessions WHERE user=?", (name,)).rowcount

    def disable_user(self, name: str) -> int:
        """Disable an operator: no login, and its sessions end now; return how many ended.

        Raises:
            NotFoundError: no such operator.
        """
        return self._set_disabled(name, True)

    def enable_user(self, name: str) -> None:
        """Let a disabled operator log in again.

        Raises:
            NotFoundError: no such operator.
        """
        self._set_disabled(name, False)

    def delete_user(self, name: str) -> None:
        """Delete an operator and its sessions.

        Decisions and feedback keep the operator's name as text, so history is not lost;
        its lockout records stay too.

        Raises:
            NotFoundError: no such operator.
        """
        with self._tx() as conn:
            conn.execute("DELETE FROM sessions WHERE user=?", (name,))
            if conn.execute("DELETE FROM users WHERE name=?", (name,)).rowcount == 0:
                raise NotFoundError(f"no user {name!r}")
            conn.execute("DELETE FROM login_failures WHERE scope='user' AND key=?", (name,))

    def revoke_sessions(self, name: str) -> int:
        """End every session of an operator (log it out everywhere); return how many.

        Raises:
            NotFoundError: no such operator.
        """
        with self._tx() as conn:
            if conn.execute("SELECT 1 FROM users WHERE name=?", (name,)).fetchone() is None:
                raise NotFoundError(f"no user {name!r}")
            return conn.execute("DELETE FROM sessions WHERE user=?", (name,)).rowcount

    def verify_user(self, name: str, password: str) -> bool:
        """Check a password (constant time, as slow for an unknown or disabled user)."""
        row = self._one("SELECT salt, pw_hash, disabled FROM users WHERE name=?", (name,))
        salt, want = (row[0], row[1]) if row else (b"\0" * 16, b"")
        got = _scrypt(password, salt)
        return row is not None and not row[2] and hmac.compare_digest(got, want)

    # -- login throttling -------------------------------------------------------------------
    def login_retry_after_s(self, name: str, client: str, now_s: float | None = None) -> float:
        """Seconds until ``name`` and ``client`` may try to log in (0: now); no scrypt."""
        now = time.time() if now_s is None else now_s
        row = self._one(
            "SELECT max(until) FROM lockouts WHERE ended IS NULL AND until>? AND "
            "((scope='user' AND key=?) OR (scope='client' AND key=?))",
            (now, name, client),
        )
        return 0.0 if row is None or row[0] is None else float(row[0]) - now

    def check_login(
        self,
        name: str,
        password: str,
        client: str,
        policy: LoginPolicy,
        now_s: float | None = None,
    ) -> LoginResult:
        """Log in with throttling: refuse while locked out (without scrypt), else verify.

        A failure is recorded for the user name and for the client; one that reaches the
        policy's limit starts a lockout (a ``lockouts`` row and a warning in the log). A
        success clears the user name's failures (not the client's).

        Args:
            name: the user name tried.
            password: the password tried.
            client: the client's address (as the HMI keys it).
            policy: the limits.
            now_s: the time, UNIX s (default now; injectable for tests).
        """
        now = time.time() if now_s is None else now_s
        wait_s = self.login_retry_after_s(name, client, now)
        if wait_s > 0:
            return LoginResult(ok=False, retry_after_s=wait_s, checked=False)
        if self.verify_user(name, password):
            with self._tx() as conn:
                conn.execute("DELETE FROM login_failures WHERE scope='user' AND key=?", (name,))
            return LoginResult(ok=True, retry_after_s=0.0, checked=True)
        locks = self._record_failure(name, client, policy, now)
        wait_s = max((lock.until - now for lock in locks), default=0.0)
        return LoginResult(ok=False, retry_after_s=wait_s, checked=True)

    def _record_failure(
        self, name: str, client: str, policy: LoginPolicy, now: float
    ) -> list[Lockout]:
        scopes: tuple[tuple[LockScope, str, int], ...] = (
            ("user", name, policy.max_user_failures),
            ("client", client, policy.max_client_failures),
        )
        locks: list[Lockout] = []
        with self._tx() as conn:
            for scope, key, limit in scopes:
                conn.execute(
                    "INSERT INTO login_failures(scope, key, ts) VALUES (?, ?, ?)",
                    (scope, key, now),
                )
                last = conn.execute(
                    "SELECT max(max(started, coalesce(ended, 0))) FROM lockouts "
                    "WHERE scope=? AND key=?",
                    (scope, key),
                ).fetchone()[0]
                since = now - policy.window_s if last is None else max(now - policy.window_s, last)
                n = conn.execute(
                    "SELECT count(*) FROM login_failures WHERE scope=? AND key=? AND ts>?",
                    (scope, key, since),
                ).fetchone()[0]
                if n < limit:
                    continue
                until = now + policy.lockout_s
                cur = conn.execute(
                    "INSERT INTO lockouts(scope, key, started, until, failures) "
                    "VALUES (?, ?, ?, ?, ?)",
                    (scope, key, now, until, n),
                )
                locks.append(Lockout(int(cur.lastrowid or 0), scope, key, now, until, n, None))
            conn.execute("DELETE FROM login_failures WHERE ts<?", (now - policy.window_s,))
        for lock in locks:
            logger.warning(
                "login lockout %d: %s %r locked for %.0f s after %d failed logins in %.0f s",
                lock.id,
                lock.scope,
                lock.key,
                policy.lockout_s,
                lock.failures,
                policy.window_s,
            )
        return locks

    def lockouts(self, *, active_at_s: float | None = None, limit: int = 100) -> list[Lockout]:
        """Return lockouts, newest first (only those active at ``active_at_s`` if given)."""
        sql = "SELECT id, scope, key, started, until, failures, ended FROM lockouts"
        args: tuple[Any, ...] = ()
        if active_at_s is not None:
            sql, args = sql + " WHERE ended IS NULL AND until>?", (active_at_s,)
        rows = self._conn().execute(sql + " ORDER BY id DESC LIMIT ?", (*args, limit))
        return [Lockout(*r) for r in rows]

    def unlock(self, key: str, scope: LockScope = "user", now_s: float | None = None) -> int:
        """Lift the active lockouts of a user name (or client address); return how many.

        Its earlier failures no longer count towards a new lockout.
        """
        now = time.time() if now_s is None else now_s
        with self._tx() as conn:
            conn.execute("DELETE FROM login_failures WHERE scope=? AND key=?", (scope, key))
            return conn.execute(
                "UPDATE lockouts SET ended=? WHERE scope=? AND key=? AND ended IS NULL AND until>?",
                (now, scope, key, now),
            ).rowcount

    # -- sessions -------------------------------------------------------------------------
    def secret(self) -> bytes:
        """This store's random secret (made with the file; keys for hashes and MACs)."""
        row = self._one("SELECT value FROM meta WHERE key='secret'")
        return (row[0] if row else "").encode()

    def _token_hash(self, token: str) -> str:
        return hmac.new(self.secret(), token.encode(), hashlib.sha256).hexdigest()

    def create_session(self, user: str, ttl_s: float = 8 * 3600) -> tuple[str, SessionInfo]:
        """Open a session; return the (secret) token for the cookie and the session."""
        token, csrf = secrets.token_urlsafe(32), secrets.token_urlsafe(32)
        expires = time.time() + ttl_s
        with self._tx() as conn:
            conn.execute("DELETE FROM sessions WHERE expires<?", (time.time(),))
            conn.execute(
                "INSERT INTO sessions VALUES (?, ?, ?, ?)",
                (self._token_hash(token), user, csrf, expires),
            )
        return token, SessionInfo(user, csrf, expires)

    def session(self, token: str) -> SessionInfo | None:
        """Return the live session of a cookie token (None if unknown, expired or disabled)."""
        row = self._one(
            "SELECT s.user, s.csrf, s.expires FROM sessions s JOIN users u ON u.name=s.user "
            "WHERE s.token_hash=? AND u.disabled=0",
            (self._token_hash(token),),
        )
        if row is None or row[2] < time.time():
            return None
        return SessionInfo(row[0], row[1], row[2])

    def delete_session(self, token: str) -> None:
        """Log a session out."""
        with self._tx() as conn:
            conn.execute("DELETE FROM sessions WHERE token_hash=?", (self._token_hash(token),))
