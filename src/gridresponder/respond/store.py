"""The SQLite event store: runs, events, plans, the command outbox, feedback, operators.

One writer (the engine) and concurrent readers (HMI workers) share one file in WAL mode.
An :class:`EventStore` keeps one connection per thread, so it can be shared by a thread
pool. Every write is one ``BEGIN IMMEDIATE`` transaction with ``synchronous=FULL``: a
process killed mid-write (SIGKILL) loses at most the write in progress, never a committed
approval, command or feedback row. The file is created with mode 0600 (it holds password
hashes and the session secret).

Exactly once, across crashes: an event the engine writes carries a key (``hour:seq``) and is
written at most once per run; a plan is unique per run and hour, a recommendation per plan and
device, a command per ``run:hour:device`` key, and a command is written as an *intent* before
its frame is sent and gets its outcome after (:mod:`.store_outbox`). The engine's own
per-hour records (the telemetry it read, the state it carries to the next hour) are kept in a
journal, first write wins (:meth:`EventStore.journal_put`).

Concepts are split by file: runs, events and the journal here; plans, recommendations,
decisions and feedback in :mod:`.store_plans`; the outbox in :mod:`.store_outbox`; operators
and sessions in :mod:`.store_auth`.
"""

from __future__ import annotations

import json
import logging
import secrets
import sqlite3
import threading
import time
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import asdict
from pathlib import Path
from typing import Any

from gridresponder.errors import InputError
from gridresponder.respond.events import (
    EVENT_KINDS,
    RUN_STATUSES,
    Event,
    NotFoundError,
    RunIdentity,
    RunInfo,
    StoreError,
)
from gridresponder.respond.store_auth import AUTH_SCHEMA, OperatorsMixin, create_private
from gridresponder.respond.store_outbox import OutboxMixin
from gridresponder.respond.store_plans import PlansMixin, dumps

logger = logging.getLogger(__name__)

SCHEMA_VERSION = 2
DEFAULT_PATH = "gridresponder.sqlite"

_SCHEMA = """
CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE runs (id INTEGER PRIMARY KEY, "case" TEXT NOT NULL, scenario TEXT NOT NULL,
  started REAL NOT NULL, status TEXT NOT NULL, current_hour INTEGER NOT NULL DEFAULT -1,
  identity TEXT);
CREATE TABLE events (id INTEGER PRIMARY KEY AUTOINCREMENT,
  run_id INTEGER NOT NULL REFERENCES runs(id), hour INTEGER NOT NULL, kind TEXT NOT NULL,
  payload TEXT NOT NULL, ts REAL NOT NULL, key TEXT);
CREATE INDEX events_run_kind ON events(run_id, kind, id);
CREATE UNIQUE INDEX events_key ON events(run_id, key) WHERE key IS NOT NULL;
CREATE TABLE plans (id INTEGER PRIMARY KEY AUTOINCREMENT,
  run_id INTEGER NOT NULL REFERENCES runs(id), hour INTEGER NOT NULL, status TEXT NOT NULL,
  effect TEXT NOT NULL, "check" TEXT NOT NULL, operator TEXT, decided_at REAL,
  reason TEXT NOT NULL DEFAULT '', dropped TEXT NOT NULL DEFAULT '[]', created REAL NOT NULL,
  UNIQUE(run_id, hour));
CREATE TABLE recommendations (id INTEGER PRIMARY KEY AUTOINCREMENT,
  run_id INTEGER NOT NULL REFERENCES runs(id), hour INTEGER NOT NULL,
  plan_id INTEGER NOT NULL REFERENCES plans(id), device TEXT NOT NULL,
  value REAL NOT NULL, description TEXT NOT NULL, effect TEXT NOT NULL, why TEXT NOT NULL,
  status TEXT NOT NULL, operator TEXT, decided_at REAL, reason TEXT NOT NULL DEFAULT '',
  created REAL NOT NULL, UNIQUE(plan_id, device));
CREATE INDEX recs_run ON recommendations(run_id, status);
CREATE TABLE commands (id INTEGER PRIMARY KEY AUTOINCREMENT,
  rec_id INTEGER NOT NULL UNIQUE REFERENCES recommendations(id),
  plan_id INTEGER NOT NULL REFERENCES plans(id), run_id INTEGER NOT NULL REFERENCES runs(id),
  hour INTEGER NOT NULL, device TEXT NOT NULL, value REAL NOT NULL, key TEXT NOT NULL UNIQUE,
  state TEXT NOT NULL, rtt_ms REAL, attempts INTEGER NOT NULL DEFAULT 1, ts REAL NOT NULL,
  outcome_ts REAL);
CREATE INDEX commands_run ON commands(run_id, state);
CREATE TABLE feedback (id INTEGER PRIMARY KEY AUTOINCREMENT,
  rec_id INTEGER NOT NULL UNIQUE REFERENCES recommendations(id), run_id INTEGER NOT NULL,
  hour INTEGER NOT NULL, state TEXT NOT NULL, action TEXT NOT NULL, reason TEXT NOT NULL,
  operator TEXT NOT NULL, ts REAL NOT NULL);
CREATE TABLE journal (run_id INTEGER NOT NULL REFERENCES runs(id), hour INTEGER NOT NULL,
  kind TEXT NOT NULL, payload TEXT NOT NULL, PRIMARY KEY(run_id, hour, kind));
"""

_RUN_COLS = 'id, "case", scenario, started, status, current_hour, identity'


class EventStore(PlansMixin, OutboxMixin, OperatorsMixin):
    """Persistent store of the engine's runs and the operators' decisions.

    Use :meth:`open`; share one instance between threads (each gets its own connection).
    """

    def __init__(self, path: str | Path, *, timeout_s: float = 10.0) -> None:
        self.path = Path(path)
        self._timeout_s = timeout_s
        self._local = threading.local()
        self._lock = threading.Lock()
        self._conns: list[sqlite3.Connection] = []

    @classmethod
    def open(cls, path: str | Path = DEFAULT_PATH, *, timeout_s: float = 10.0) -> EventStore:
        """Open (creating or migrating) the store at ``path``.

        Raises:
            StoreError: the file is not a GridResponder store or has a newer schema.
        """
        store = cls(path, timeout_s=timeout_s)
        store._init_schema()
        return store

    # -- connections and transactions ---------------------------------------------------
    def _conn(self) -> sqlite3.Connection:
        conn: sqlite3.Connection | None = getattr(self._local, "conn", None)
        if conn is None:
            try:
                create_private(self.path)
                conn = sqlite3.connect(
                    self.path,
                    timeout=self._timeout_s,
                    isolation_level=None,
                    check_same_thread=False,
                )
                conn.execute("PRAGMA journal_mode=WAL")
                conn.execute("PRAGMA synchronous=FULL")
                conn.execute("PRAGMA foreign_keys=ON")
                conn.execute(f"PRAGMA busy_timeout={int(self._timeout_s * 1000)}")
            except sqlite3.DatabaseError as exc:
                raise StoreError(f"cannot open event store {self.path}: {exc}") from None
            conn.row_factory = sqlite3.Row
            self._local.conn = conn
            with self._lock:
                self._conns.append(conn)
        return conn

    @contextmanager
    def _tx(self) -> Iterator[sqlite3.Connection]:
        conn = self._conn()
        conn.execute("BEGIN IMMEDIATE")
        try:
            yield conn
        except BaseException:
            conn.execute("ROLLBACK")
            raise
        conn.execute("COMMIT")

    def _one(self, sql: str, args: tuple[Any, ...] = ()) -> sqlite3.Row | None:
        row: sqlite3.Row | None = self._conn().execute(sql, args).fetchone()
        return row

    def close(self) -> None:
        """Close every connection this store opened (call once, when no thread uses it)."""
        with self._lock:
            for conn in self._conns:
                conn.close()
            self._conns.clear()
        self._local = threading.local()

    def _init_schema(self) -> None:
        try:
            with self._tx() as conn:
                version = conn.execute("PRAGMA user_version").fetchone()[0]
                if version == 0:
                    if conn.execute("SELECT count(*) FROM sqlite_master").fetchone()[0]:
                        raise StoreError(f"{self.path} is not a GridResponder event store")
                    for stmt in (_SCHEMA + AUTH_SCHEMA).split(";"):
                        if stmt.strip():
                            conn.execute(stmt)
                    conn.execute(f"PRAGMA user_version={SCHEMA_VERSION}")
                    conn.execute("INSERT INTO meta VALUES ('secret', ?)", (secrets.token_hex(32),))
                elif version != SCHEMA_VERSION:
                    msg = (
                        f"{self.path} has schema v{version}, this build knows v{SCHEMA_VERSION}"
                        + (
                            ": it was written by an older build; use a new --db file"
                            if version < SCHEMA_VERSION
                            else ""
                        )
                    )
                    raise StoreError(msg)
        except sqlite3.DatabaseError as exc:
            raise StoreError(f"cannot open event store {self.path}: {exc}") from None

    def integrity_ok(self) -> bool:
        """Run SQLite's ``integrity_check``; True if the file is sound."""
        row = self._one("PRAGMA integrity_check")
        return row is not None and row[0] == "ok"

    # -- runs and events ----------------------------------------------------------------
    def start_run(self, case: str, scenario: str, identity: RunIdentity | None = None) -> int:
        """Record the start of a run (and what it is, to resume it) and return its id."""
        ident = None if identity is None else dumps(asdict(identity))
        with self._tx() as conn:
            cur = conn.execute(
                'INSERT INTO runs("case", scenario, started, status, identity) '
                "VALUES (?, ?, ?, ?, ?)",
                (case, scenario, time.time(), "running", ident),
            )
        return int(cur.lastrowid or 0)

    def update_run(
        self, run_id: int, *, status: str | None = None, hour: int | None = None
    ) -> None:
        """Set a run's status and/or current hour."""
        if status is not None and status not in RUN_STATUSES:
            raise InputError(f"unknown run status {status!r}; expected one of {RUN_STATUSES}")
        with self._tx() as conn:
            cur = conn.execute(
                "UPDATE runs SET status=coalesce(?, status), current_hour=coalesce(?, "
                "current_hour) WHERE id=?",
                (status, hour, run_id),
            )
            if cur.rowcount == 0:
                raise NotFoundError(f"no run {run_id}")
            if status is not None and status != "running":
                self._close_plans(conn, run_id, f"the run was {status} before it was sent")

    @staticmethod
    def _run_info(row: sqlite3.Row) -> RunInfo:
        ident = None if row[6] is None else RunIdentity(**json.loads(row[6]))
        return RunInfo(row[0], row[1], row[2], row[3], row[4], row[5], ident)

    def run(self, run_id: int) -> RunInfo:
        """Return one run."""
        row = self._one(f"SELECT {_RUN_COLS} FROM runs WHERE id=?", (run_id,))
        if row is None:
            raise NotFoundError(f"no run {run_id}")
        return self._run_info(row)

    def runs(self) -> list[RunInfo]:
        """Return every run, newest first."""
        rows = self._conn().execute(f"SELECT {_RUN_COLS} FROM runs ORDER BY id DESC")
        return [self._run_info(r) for r in rows]

    def latest_run(self) -> RunInfo | None:
        """Return the newest run (None if there is none)."""
        runs = self._conn().execute("SELECT max(id) FROM runs").fetchone()[0]
        return None if runs is None else self.run(int(runs))

    def unfinished_runs(self) -> list[RunInfo]:
        """The runs still ``running`` (a process that died mid-run leaves one), oldest first."""
        rows = self._conn().execute(
            f"SELECT {_RUN_COLS} FROM runs WHERE status='running' ORDER BY id"
        )
        return [self._run_info(r) for r in rows]

    def _insert_event(
        self,
        conn: sqlite3.Connection,
        run_id: int,
        hour: int,
        kind: str,
        payload: Any,
        key: str | None = None,
    ) -> int:
        """Insert an event (or, when ``key`` was written before, return that event's id)."""
        if kind not in EVENT_KINDS:
            raise InputError(f"unknown event kind {kind!r}; expected one of {EVENT_KINDS}")
        if not isinstance(payload, dict):
            raise InputError(f"{kind} payload must be a JSON object, got {type(payload).__name__}")
        if key is not None:
            row = conn.execute(
                "SELECT id FROM events WHERE run_id=? AND key=?", (run_id, key)
            ).fetchone()
            if row is not None:
                return int(row[0])
        cur = conn.execute(
            "INSERT INTO events(run_id, hour, kind, payload, ts, key) VALUES (?, ?, ?, ?, ?, ?)",
            (run_id, int(hour), kind, dumps(payload), time.time(), key),
        )
        return int(cur.lastrowid or 0)

    def append_event(
        self,
        run_id: int,
        hour: int,
        kind: str,
        payload: Mapping[str, Any],
        *,
        key: str | None = None,
    ) -> int:
        """Persist one event and return its id (see :mod:`.events` for the payloads).

        Args:
            run_id: the run.
            hour: the hour it refers to.
            kind: one of :data:`~.events.EVENT_KINDS`.
            payload: the JSON object.
            key: an idempotency key: an event with the same run and key is written once
                (a second call returns the first one's id).
        """
        try:
            with self._tx() as conn:
                return self._insert_event(conn, run_id, hour, kind, payload, key)
        except sqlite3.IntegrityError:
            raise NotFoundError(f"no run {run_id}") from None

    @staticmethod
    def _event(row: sqlite3.Row) -> Event:
        return Event(row[0], row[1], row[2], row[3], json.loads(row[4]), row[5])

    def latest(self, run_id: int, kind: str) -> Event | None:
        """Return the newest event of ``kind`` in a run (None if there is none)."""
        row = self._one(
            "SELECT id, run_id, hour, kind, payload, ts FROM events WHERE run_id=? AND kind=? "
            "ORDER BY id DESC LIMIT 1",
            (run_id, kind),
        )
        return None if row is None else self._event(row)

    def events(self, run_id: int, kind: str | None = None, *, limit: int = 10_000) -> list[Event]:
        """Return a run's events (of one kind, or all), oldest first."""
        sql = "SELECT id, run_id, hour, kind, payload, ts FROM events WHERE run_id=?"
        args: tuple[Any, ...] = (run_id,)
        if kind is not None:
            sql, args = sql + " AND kind=?", (run_id, kind)
        rows = self._conn().execute(sql + " ORDER BY id LIMIT ?", (*args, limit))
        return [self._event(r) for r in rows]

    def events_since(self, run_id: int | None, after_id: int, *, limit: int = 500) -> list[Event]:
        """Return the events with id > ``after_id`` (of one run, or of all if None)."""
        sql = "SELECT id, run_id, hour, kind, payload, ts FROM events WHERE id>?"
        args: tuple[Any, ...] = (after_id,)
        if run_id is not None:
            sql, args = sql + " AND run_id=?", (after_id, run_id)
        rows = self._conn().execute(sql + " ORDER BY id LIMIT ?", (*args, limit))
        return [self._event(r) for r in rows]

    def last_event_id(self) -> int:
        """Return the id of the newest event (0 if none)."""
        return int(self._conn().execute("SELECT coalesce(max(id), 0) FROM events").fetchone()[0])

    # -- the engine's journal --------------------------------------------------------------
    def journal_put(self, run_id: int, hour: int, kind: str, payload: Mapping[str, Any]) -> None:
        """Keep one of the engine's per-hour records (first write wins; see the module doc)."""
        with self._tx() as conn:
            conn.execute(
                "INSERT OR IGNORE INTO journal VALUES (?, ?, ?, ?)",
                (run_id, int(hour), kind, dumps(dict(payload))),
            )

    def journal_get(self, run_id: int, hour: int, kind: str) -> dict[str, Any] | None:
        """The engine's record of ``kind`` for an hour (None if none)."""
        row = self._one(
            "SELECT payload FROM journal WHERE run_id=? AND hour=? AND kind=?",
            (run_id, int(hour), kind),
        )
        return None if row is None else dict(json.loads(row[0]))

    def journal(self, run_id: int, kind: str) -> list[tuple[int, dict[str, Any]]]:
        """Every ``(hour, record)`` of ``kind`` in a run, by hour."""
        rows = self._conn().execute(
            "SELECT hour, payload FROM journal WHERE run_id=? AND kind=? ORDER BY hour",
            (run_id, kind),
        )
        return [(int(r[0]), dict(json.loads(r[1]))) for r in rows]

    def finish_hour(self, run_id: int, hour: int, carry: Mapping[str, Any], *, last: bool) -> None:
        """The engine's end of an hour, in one transaction: its carried state and the run's hour.

        The run becomes ``finished`` after the ``last`` hour.
        """
        with self._tx() as conn:
            conn.execute(
                "INSERT OR IGNORE INTO journal VALUES (?, ?, 'carry', ?)",
                (run_id, int(hour), dumps(dict(carry))),
            )
            status = "finished" if last else None
            conn.execute(
                "UPDATE runs SET current_hour=?, status=coalesce(?, status) WHERE id=?",
                (hour + 1, status, run_id),
            )
            if last:
                self._close_plans(conn, run_id, "the run ended before it was sent")
