"""The SQLite event store: runs, events, recommendations, commands, feedback, operators.

One writer (the engine) and concurrent readers (HMI workers) share one file in WAL mode.
An :class:`EventStore` keeps one connection per thread, so it can be shared by a thread
pool. Every write is one ``BEGIN IMMEDIATE`` transaction with ``synchronous=FULL``: a
process killed mid-write (SIGKILL) loses at most the write in progress, never a committed
approval, command or feedback row.
"""

from __future__ import annotations

import json
import logging
import math
import secrets
import sqlite3
import threading
import time
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from gridresponder.errors import InputError
from gridresponder.respond.events import (
    EVENT_KINDS,
    RUN_STATUSES,
    CommandRecord,
    DecisionConflictError,
    Event,
    FeedbackRow,
    NotFoundError,
    PredictedEffect,
    Recommendation,
    RunInfo,
    StoreError,
    Why,
)
from gridresponder.respond.store_auth import OperatorsMixin

logger = logging.getLogger(__name__)

SCHEMA_VERSION = 1
DEFAULT_PATH = "gridresponder.sqlite"

_SCHEMA = """
CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE runs (id INTEGER PRIMARY KEY, "case" TEXT NOT NULL, scenario TEXT NOT NULL,
  started REAL NOT NULL, status TEXT NOT NULL, current_hour INTEGER NOT NULL DEFAULT -1);
CREATE TABLE events (id INTEGER PRIMARY KEY AUTOINCREMENT,
  run_id INTEGER NOT NULL REFERENCES runs(id), hour INTEGER NOT NULL, kind TEXT NOT NULL,
  payload TEXT NOT NULL, ts REAL NOT NULL);
CREATE INDEX events_run_kind ON events(run_id, kind, id);
CREATE TABLE recommendations (id INTEGER PRIMARY KEY AUTOINCREMENT,
  run_id INTEGER NOT NULL REFERENCES runs(id), hour INTEGER NOT NULL, device TEXT NOT NULL,
  value REAL NOT NULL, description TEXT NOT NULL, effect TEXT NOT NULL, why TEXT NOT NULL,
  held_back INTEGER NOT NULL, held_reason TEXT NOT NULL, status TEXT NOT NULL,
  operator TEXT, decided_at REAL, reason TEXT NOT NULL DEFAULT '', created REAL NOT NULL);
CREATE INDEX recs_run ON recommendations(run_id, status);
CREATE TABLE commands (id INTEGER PRIMARY KEY AUTOINCREMENT,
  rec_id INTEGER NOT NULL REFERENCES recommendations(id), device TEXT NOT NULL,
  value REAL NOT NULL, delivered INTEGER NOT NULL, rtt_ms REAL, ts REAL NOT NULL);
CREATE TABLE feedback (id INTEGER PRIMARY KEY AUTOINCREMENT,
  rec_id INTEGER NOT NULL UNIQUE REFERENCES recommendations(id), run_id INTEGER NOT NULL,
  hour INTEGER NOT NULL, state TEXT NOT NULL, action TEXT NOT NULL, reason TEXT NOT NULL,
  operator TEXT NOT NULL, ts REAL NOT NULL);
CREATE TABLE users (name TEXT PRIMARY KEY, salt BLOB NOT NULL, pw_hash BLOB NOT NULL,
  created REAL NOT NULL);
CREATE TABLE sessions (token_hash TEXT PRIMARY KEY, user TEXT NOT NULL REFERENCES users(name),
  csrf TEXT NOT NULL, expires REAL NOT NULL);
"""

_REC_COLS = (
    "id, run_id, hour, device, value, description, effect, why, held_back, held_reason, "
    "status, operator, decided_at, reason, created"
)


def _dumps(obj: Any) -> str:
    try:
        return json.dumps(obj, allow_nan=False, separators=(",", ":"))
    except (TypeError, ValueError) as exc:
        raise InputError(f"payload is not finite JSON: {exc}") from None


class EventStore(OperatorsMixin):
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
                    for stmt in _SCHEMA.split(";"):
                        if stmt.strip():
                            conn.execute(stmt)
                    conn.execute(f"PRAGMA user_version={SCHEMA_VERSION}")
                    conn.execute("INSERT INTO meta VALUES ('secret', ?)", (secrets.token_hex(32),))
                elif version > SCHEMA_VERSION:
                    msg = f"{self.path} has schema v{version}, this build knows v{SCHEMA_VERSION}"
                    raise StoreError(msg)
        except sqlite3.DatabaseError as exc:
            raise StoreError(f"cannot open event store {self.path}: {exc}") from None

    def integrity_ok(self) -> bool:
        """Run SQLite's ``integrity_check``; True if the file is sound."""
        row = self._one("PRAGMA integrity_check")
        return row is not None and row[0] == "ok"

    # -- runs and events ----------------------------------------------------------------
    def start_run(self, case: str, scenario: str) -> int:
        """Record the start of a run and return its id."""
        with self._tx() as conn:
            cur = conn.execute(
                'INSERT INTO runs("case", scenario, started, status) VALUES (?, ?, ?, ?)',
                (case, scenario, time.time(), "running"),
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

    def run(self, run_id: int) -> RunInfo:
        """Return one run."""
        row = self._one(
            'SELECT id, "case", scenario, started, status, current_hour FROM runs WHERE id=?',
            (run_id,),
        )
        if row is None:
            raise NotFoundError(f"no run {run_id}")
        return RunInfo(*row)

    def runs(self) -> list[RunInfo]:
        """Return every run, newest first."""
        rows = self._conn().execute(
            'SELECT id, "case", scenario, started, status, current_hour FROM runs ORDER BY id DESC'
        )
        return [RunInfo(*r) for r in rows]

    def latest_run(self) -> RunInfo | None:
        """Return the newest run (None if there is none)."""
        runs = self._conn().execute("SELECT max(id) FROM runs").fetchone()[0]
        return None if runs is None else self.run(int(runs))

    def _insert_event(
        self, conn: sqlite3.Connection, run_id: int, hour: int, kind: str, payload: Any
    ) -> int:
        if kind not in EVENT_KINDS:
            raise InputError(f"unknown event kind {kind!r}; expected one of {EVENT_KINDS}")
        if not isinstance(payload, dict):
            raise InputError(f"{kind} payload must be a JSON object, got {type(payload).__name__}")
        cur = conn.execute(
            "INSERT INTO events(run_id, hour, kind, payload, ts) VALUES (?, ?, ?, ?, ?)",
            (run_id, int(hour), kind, _dumps(payload), time.time()),
        )
        return int(cur.lastrowid or 0)

    def append_event(self, run_id: int, hour: int, kind: str, payload: Mapping[str, Any]) -> int:
        """Persist one event and return its id (see :mod:`.events` for the payloads)."""
        try:
            with self._tx() as conn:
                return self._insert_event(conn, run_id, hour, kind, payload)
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

    # -- recommendations, decisions, commands, feedback -----------------------------------
    def add_recommendation(
        self,
        run_id: int,
        hour: int,
        device: str,
        value: float,
        description: str,
        effect: PredictedEffect,
        why: Why,
        *,
        held_back: bool = False,
        held_reason: str = "",
    ) -> int:
        """Persist a recommended command (status ``pending``, or ``held``) and return its id."""
        if not device or not math.isfinite(value):
            raise InputError(f"recommendation needs a device and a finite value, got {value!r}")
        status = "held" if held_back else "pending"
        eff = {k: getattr(effect, k) for k in PredictedEffect.__slots__}  # type: ignore[attr-defined]
        why_d = {"rid_role": why.rid_role, "sensitivity": why.sensitivity}
        try:
            with self._tx() as conn:
                row: tuple[Any, ...] = (run_id, hour, device, float(value), description)
                row += (_dumps(eff), _dumps(why_d), int(held_back), held_reason, status)
                row += (None, None, "")
                cur = conn.execute(
                    f"INSERT INTO recommendations({_REC_COLS.split(', ', 1)[1]}) "
                    "VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?,?)",
                    (*row, time.time()),
                )
                rec_id = int(cur.lastrowid or 0)
                payload = dict(rec_id=rec_id, device=device, value=float(value), status=status)
                self._insert_event(conn, run_id, hour, "recommendation", payload)
        except sqlite3.IntegrityError:
            raise NotFoundError(f"no run {run_id}") from None
        return rec_id

    @staticmethod
    def _rec(row: sqlite3.Row) -> Recommendation:
        eff = json.loads(row["effect"])
        keys = ("vm_before", "vm_after", "bus_numbers")
        eff.update({k: tuple(eff.get(k, ())) for k in keys})
        effect = PredictedEffect(**eff)
        why = Why(**json.loads(row["why"]))
        vals = [row[k] for k in _REC_COLS.split(", ")]
        vals[6], vals[7], vals[8] = effect, why, bool(vals[8])
        return Recommendation(*vals)

    def recommendation(self, rec_id: int) -> Recommendation:
        """Return one recommendation."""
        row = self._one(f"SELECT {_REC_COLS} FROM recommendations WHERE id=?", (rec_id,))
        if row is None:
            raise NotFoundError(f"no recommendation {rec_id}")
        return self._rec(row)

    def recommendations(self, run_id: int, status: str | None = None) -> list[Recommendation]:
        """Return a run's recommendations (optionally of one status), oldest first."""
        sql, args = f"SELECT {_REC_COLS} FROM recommendations WHERE run_id=?", (run_id,)
        if status is not None:
            sql, args = sql + " AND status=?", (run_id, status)  # type: ignore[assignment]
        return [self._rec(r) for r in self._conn().execute(sql + " ORDER BY id", args)]

    def pending(self, run_id: int) -> list[Recommendation]:
        """Return the recommendations waiting for an operator."""
        return self.recommendations(run_id, "pending")

    def approved_unapplied(self, run_id: int) -> list[Recommendation]:
        """Return the approved recommendations not yet delivered to their device."""
        return self.recommendations(run_id, "approved")

    def _state_for(self, conn: sqlite3.Connection, run_id: int, hour: int) -> dict[str, Any]:
        state: dict[str, Any] = {"hour": hour}
        for kind in ("measurements", "assessment"):
            row = conn.execute(
                "SELECT payload FROM events WHERE run_id=? AND kind=? AND hour<=? "
                "ORDER BY id DESC LIMIT 1",
                (run_id, kind, hour),
            ).fetchone()
            state[kind] = None if row is None else json.loads(row[0])
        return state

    def decide(
        self,
        rec_id: int,
        approve: bool,
        operator: str,
        reason: str = "",
        state: dict[str, Any] | None = None,
    ) -> Recommendation:
        """Record an operator's decision; a rejection also stores a feedback row.

        Idempotent: repeating the identical decision returns the recommendation unchanged.

        Args:
            rec_id: the recommendation.
            approve: True to approve, False to reject.
            operator: who decides.
            reason: why (required to reject).
            state: the state vector for the feedback row (default: the run's latest
                measurements and assessment up to the recommendation's hour).

        Raises:
            NotFoundError: no such recommendation.
            DecisionConflictError: already decided differently, or held back.
            InputError: a rejection without a reason, or no operator.
        """
        reason = reason.strip()
        if not operator:
            raise InputError("a decision needs an operator")
        if not approve and not reason:
            raise InputError("a rejection needs a reason")
        want = "approved" if approve else "rejected"
        with self._tx() as conn:
            row = conn.execute(f"SELECT {_REC_COLS} FROM recommendations WHERE id=?", (rec_id,))
            row = row.fetchone()
            if row is None:
                raise NotFoundError(f"no recommendation {rec_id}")
            rec = self._rec(row)
            if rec.status != "pending":
                done = "approved" if rec.status == "applied" else rec.status
                if done == want and rec.operator == operator and rec.reason == reason:
                    return rec
                msg = f"recommendation {rec_id} is already {rec.status}"
                raise DecisionConflictError(
                    msg + (f" ({rec.held_reason})" if rec.held_back else "")
                )
            now = time.time()
            conn.execute(
                "UPDATE recommendations SET status=?, operator=?, decided_at=?, reason=? "
                "WHERE id=?",
                (want, operator, now, reason, rec_id),
            )
            if not approve:
                action = {"device": rec.device, "value": rec.value, "description": rec.description}
                state = self._state_for(conn, rec.run_id, rec.hour) if state is None else state
                fb = (rec_id, rec.run_id, rec.hour, _dumps(state), _dumps(action), reason)
                conn.execute(
                    "INSERT INTO feedback(rec_id, run_id, hour, state, action, reason, operator, "
                    "ts) VALUES (?,?,?,?,?,?,?,?)",
                    (*fb, operator, now),
                )
            payload = dict(rec_id=rec_id, approved=approve, operator=operator, reason=reason)
            self._insert_event(conn, rec.run_id, rec.hour, "approval", payload)
        return self.recommendation(rec_id)

    def mark_applied(self, rec_id: int, delivered: bool, rtt_ms: float | None) -> int:
        """Record the command sent for an approved recommendation; return the command id.

        A delivered command makes the recommendation ``applied``; an undelivered one leaves
        it ``approved`` (still in :meth:`approved_unapplied`, to retry).

        Raises:
            DecisionConflictError: the recommendation is not approved.
        """
        with self._tx() as conn:
            row = conn.execute(
                "SELECT run_id, hour, device, value, status FROM recommendations WHERE id=?",
                (rec_id,),
            ).fetchone()
            if row is None:
                raise NotFoundError(f"no recommendation {rec_id}")
            if row["status"] != "approved":
                raise DecisionConflictError(f"recommendation {rec_id} is {row['status']}")
            cur = conn.execute(
                "INSERT INTO commands(rec_id, device, value, delivered, rtt_ms, ts) "
                "VALUES (?,?,?,?,?,?)",
                (rec_id, row["device"], row["value"], int(delivered), rtt_ms, time.time()),
            )
            cmd_id = int(cur.lastrowid or 0)
            if delivered:
                conn.execute("UPDATE recommendations SET status='applied' WHERE id=?", (rec_id,))
            payload = dict(rec_id=rec_id, command_id=cmd_id, device=row["device"])
            payload.update(value=row["value"], delivered=delivered, rtt_ms=rtt_ms)
            self._insert_event(conn, row["run_id"], row["hour"], "delivery", payload)
        return cmd_id

    def commands(self, rec_id: int | None = None) -> list[CommandRecord]:
        """Return the commands sent (for one recommendation, or all), oldest first."""
        sql = "SELECT id, rec_id, device, value, delivered, rtt_ms, ts FROM commands"
        rows = self._conn().execute(
            sql + (" WHERE rec_id=? ORDER BY id" if rec_id is not None else " ORDER BY id"),
            (rec_id,) if rec_id is not None else (),
        )
        return [CommandRecord(r[0], r[1], r[2], r[3], bool(r[4]), r[5], r[6]) for r in rows]

    def feedback_rows(self) -> list[FeedbackRow]:
        """Return every rejection with its state and action (training data)."""
        rows = self._conn().execute(
            "SELECT id, rec_id, run_id, hour, state, action, reason, operator, ts FROM feedback "
            "ORDER BY id"
        )
        return [
            FeedbackRow(r[0], r[1], r[2], r[3], json.loads(r[4]), json.loads(r[5]), *r[6:])
            for r in rows
        ]
