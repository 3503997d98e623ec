"""The command outbox (a mixin of the event store): every command is sent exactly once.

Before a frame leaves the master, :meth:`OutboxMixin.command_intents` writes one ``intent``
row per command, keyed ``run:hour:device`` (a second call with the same key returns the first
row: a resumed engine never writes a command twice). After the send,
:meth:`OutboxMixin.command_outcome` records what came back (``delivered`` or ``lost``). An
intent still without an outcome after a crash (:meth:`OutboxMixin.open_intents`) is
reconciled by the engine from the device's state read back over DNP3: ``reconciled`` when the
device already holds the value (nothing is re-sent), else it is sent once more and its outcome
recorded with ``resent``.
"""

from __future__ import annotations

import sqlite3
import time
from collections.abc import Sequence
from typing import Any, Literal, cast

from gridresponder.errors import InputError
from gridresponder.respond.events import CommandRecord, DecisionConflictError, NotFoundError
from gridresponder.respond.store_base import StoreBase

_CMD_COLS = "id, rec_id, plan_id, run_id, hour, device, value, key, state, rtt_ms, attempts, ts"

Outcome = Literal["delivered", "lost", "reconciled"]


def command_key(run_id: int, hour: int, device: str) -> str:
    """The idempotency key of the command to ``device`` in a run's hour."""
    return f"{run_id}:{hour}:{device}"


class OutboxMixin(StoreBase):
    """The outbox; needs the store's ``_conn``, ``_tx`` and ``_insert_event``."""

    @staticmethod
    def _cmd(row: sqlite3.Row) -> CommandRecord:
        return CommandRecord(*[row[k] for k in _CMD_COLS.split(", ")])

    def command_intents(self, plan_id: int, rec_ids: Sequence[int]) -> list[CommandRecord]:
        """Write the intent to send each recommendation's command (before sending it).

        Idempotent per key: a command already in the outbox is returned as it is (an intent,
        or with its outcome), never written twice.

        Raises:
            DecisionConflictError: a recommendation not approved in this (approved) plan.
        """
        out: list[CommandRecord] = []
        with self._tx() as conn:
            plan = conn.execute(
                "SELECT run_id, hour, status FROM plans WHERE id=?", (plan_id,)
            ).fetchone()
            if plan is None:
                raise NotFoundError(f"no plan {plan_id}")
            for rec_id in rec_ids:
                rec = conn.execute(
                    "SELECT device, value, status, plan_id FROM recommendations WHERE id=?",
                    (rec_id,),
                ).fetchone()
                if rec is None or rec["plan_id"] != plan_id:
                    raise NotFoundError(f"plan {plan_id} has no recommendation {rec_id}")
                key = command_key(plan["run_id"], plan["hour"], rec["device"])
                row = conn.execute(f"SELECT {_CMD_COLS} FROM commands WHERE key=?", (key,))
                existing = row.fetchone()
                if existing is not None:
                    out.append(self._cmd(existing))
                    continue
                if plan["status"] != "approved" or rec["status"] != "approved":
                    msg = f"recommendation {rec_id} of plan {plan_id} is {rec['status']}"
                    raise DecisionConflictError(msg + f" (plan {plan['status']})")
                conn.execute(
                    "INSERT INTO commands(rec_id, plan_id, run_id, hour, device, value, key, "
                    "state, ts) VALUES (?,?,?,?,?,?,?,'intent',?)",
                    (rec_id, plan_id, plan["run_id"], plan["hour"], rec["device"], rec["value"])
                    + (key, time.time()),
                )
                payload = dict(rec_id=rec_id, device=rec["device"], value=rec["value"], key=key)
                self._insert_event(conn, plan["run_id"], plan["hour"], "command", payload)
                row = conn.execute(f"SELECT {_CMD_COLS} FROM commands WHERE key=?", (key,))
                out.append(self._cmd(row.fetchone()))
        return out

    def command_outcome(
        self, command_id: int, outcome: Outcome, rtt_ms: float | None, *, resent: bool = False
    ) -> CommandRecord:
        """Record what came back for an intent (see the module docstring).

        The recommendation becomes ``applied`` (delivered or reconciled) or ``failed``; the
        plan becomes ``applied`` once every command of it has an outcome.

        Raises:
            DecisionConflictError: the command already has a different outcome.
        """
        if outcome not in ("delivered", "lost", "reconciled"):
            raise InputError(f"unknown command outcome {outcome!r}")
        with self._tx() as conn:
            row = conn.execute(f"SELECT {_CMD_COLS} FROM commands WHERE id=?", (command_id,))
            cmd = row.fetchone()
            if cmd is None:
                raise NotFoundError(f"no command {command_id}")
            rec = self._cmd(cmd)
            if rec.state != "intent":
                if rec.state == outcome:
                    return rec
                raise DecisionConflictError(f"command {command_id} is already {rec.state}")
            conn.execute(
                "UPDATE commands SET state=?, rtt_ms=?, attempts=attempts+?, outcome_ts=? "
                "WHERE id=?",
                (outcome, rtt_ms, int(resent), time.time(), command_id),
            )
            status = "failed" if outcome == "lost" else "applied"
            conn.execute("UPDATE recommendations SET status=? WHERE id=?", (status, rec.rec_id))
            left = conn.execute(
                "SELECT count(*) FROM recommendations r WHERE r.plan_id=? AND r.status='approved'",
                (rec.plan_id,),
            ).fetchone()[0]
            if left == 0:
                conn.execute(
                    "UPDATE plans SET status='applied' WHERE id=? AND status='approved'",
                    (rec.plan_id,),
                )
            payload = dict(
                rec_id=rec.rec_id,
                command_id=command_id,
                device=rec.device,
                value=rec.value,
                delivered=outcome != "lost",
                state=outcome,
                rtt_ms=rtt_ms,
            )
            self._insert_event(conn, rec.run_id, rec.hour, "delivery", payload)
            row = conn.execute(f"SELECT {_CMD_COLS} FROM commands WHERE id=?", (command_id,))
            return self._cmd(row.fetchone())

    def open_intents(self, run_id: int) -> list[CommandRecord]:
        """The run's commands written as intents whose outcome is unknown (after a crash)."""
        rows = self._conn().execute(
            f"SELECT {_CMD_COLS} FROM commands WHERE run_id=? AND state='intent' ORDER BY id",
            (run_id,),
        )
        return [self._cmd(r) for r in rows]

    def commands(
        self, *, run_id: int | None = None, rec_id: int | None = None
    ) -> list[CommandRecord]:
        """The commands in the outbox (of one run, or for one recommendation), oldest first."""
        sql, args = f"SELECT {_CMD_COLS} FROM commands WHERE 1=1", cast(tuple[Any, ...], ())
        if run_id is not None:
            sql, args = sql + " AND run_id=?", (*args, run_id)
        if rec_id is not None:
            sql, args = sql + " AND rec_id=?", (*args, rec_id)
        return [self._cmd(r) for r in self._conn().execute(sql + " ORDER BY id", args)]


__all__ = ["OutboxMixin", "command_key"]
