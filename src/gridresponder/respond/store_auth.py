"""Operators and sessions of the event store (a mixin of :class:`~.store.EventStore`).

Passwords are stored as scrypt hashes (n = 2^14, per-user 16-byte salt); a session cookie's
token is stored only as an HMAC under the store's own random secret.
"""

from __future__ import annotations

import hashlib
import hmac
import secrets
import sqlite3
import time
from contextlib import AbstractContextManager
from typing import Any

from gridresponder.errors import InputError
from gridresponder.respond.events import SessionInfo

_SCRYPT = {"n": 2**14, "r": 8, "p": 1, "maxmem": 64 * 1024 * 1024, "dklen": 32}


def _scrypt(password: str, salt: bytes) -> bytes:
    return hashlib.scrypt(password.encode(), salt=salt, **_SCRYPT)  # type: ignore[arg-type]


class OperatorsMixin:
    """Users and sessions; needs the store's ``_conn``, ``_tx`` and ``_one``."""

    def _conn(self) -> sqlite3.Connection:  # provided by EventStore
        raise NotImplementedError

    def _tx(self) -> AbstractContextManager[sqlite3.Connection]:  # provided by EventStore
        raise NotImplementedError

    def _one(self, sql: str, args: tuple[Any, ...] = ()) -> sqlite3.Row | None:
        raise NotImplementedError

    def add_user(self, name: str, password: str) -> None:
        """Create an operator (scrypt hash, per-user salt).

        Raises:
            InputError: empty or taken name, or a password shorter than 8 characters.
        """
        if not name or not name.isprintable() or len(name) > 64 or name.strip() != name:
            raise InputError(f"invalid user name {name!r}")
        if len(password) < 8:
            raise InputError("password must be at least 8 characters")
        salt = secrets.token_bytes(16)
        try:
            with self._tx() as conn:
                conn.execute(
                    "INSERT INTO users VALUES (?, ?, ?, ?)",
                    (name, salt, _scrypt(password, salt), time.time()),
                )
        except sqlite3.IntegrityError:
            raise InputError(f"user {name!r} already exists") from None

    def users(self) -> list[str]:
        """Return the operator names."""
        return [r[0] for r in self._conn().execute("SELECT name FROM users ORDER BY name")]

    def verify_user(self, name: str, password: str) -> bool:
        """Check a password (constant time, and as slow for an unknown user)."""
        row = self._one("SELECT salt, pw_hash FROM users WHERE name=?", (name,))
        salt, want = (row[0], row[1]) if row else (b"\0" * 16, b"")
        got = _scrypt(password, salt)
        return row is not None and hmac.compare_digest(got, want)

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
        """Return the live session of a cookie token (None if unknown or expired)."""
        row = self._one(
            "SELECT user, csrf, expires FROM sessions WHERE token_hash=?",
            (self._token_hash(token),),
        )
        if row is None or row[2] < time.time():
            return None
        return SessionInfo(row[0], row[1], row[2])

    def delete_session(self, token: str) -> None:
        """Log a session out."""
        with self._tx() as conn:
            conn.execute("DELETE FROM sessions WHERE token_hash=?", (self._token_hash(token),))
