"""Plans, their recommendations, operator decisions and feedback (a mixin of the event store).

An hour's recommendations form one :class:`~.events.Plan` (at most one command per device).
:meth:`PlansMixin.add_plan` stores it and supersedes every earlier plan of the run that is
still undecided or approved but unsent; :meth:`PlansMixin.decide_plan` records the operator's
decision on the *current* plan (an approval may drop commands; a rejection or a drop needs a
reason and stores one feedback row per refused command, the training data of
:mod:`gridresponder.agents.feedback`); :meth:`PlansMixin.plan_checked` records the engine's
re-check before it sends. The store writes each ``plan``, ``recommendation`` and ``approval``
event in the transaction of the row it announces.
"""

from __future__ import annotations

import json
import math
import sqlite3
import time
from collections.abc import Collection, Sequence
from dataclasses import asdict
from typing import Any

from gridresponder.errors import InputError
from gridresponder.respond.events import (
    DecisionConflictError,
    FeedbackRow,
    NotFoundError,
    Plan,
    PlanItem,
    PredictedEffect,
    Recommendation,
    Why,
)
from gridresponder.respond.store_base import StoreBase

_REC_COLS = (
    "id, run_id, hour, device, value, description, effect, why, plan_id, status, operator, "
    "decided_at, reason, created"
)
_PLAN_COLS = (
    'id, run_id, hour, status, effect, "check", operator, decided_at, reason, dropped, created'
)
#: Plan states that a newer plan supersedes (decided-and-sent plans keep theirs).
_OPEN_PLAN = ("pending", "approved")


def dumps(obj: Any) -> str:
    """Compact JSON; NaN or inf, or a non-JSON value, is an :class:`InputError`."""
    try:
        return json.dumps(obj, allow_nan=False, separators=(",", ":"))
    except (TypeError, ValueError) as exc:
        raise InputError(f"payload is not finite JSON: {exc}") from None


def _effect(text: str) -> PredictedEffect:
    eff = json.loads(text)
    for k in ("vm_before", "vm_after"):
        eff[k] = tuple(float("nan") if v is None else float(v) for v in eff.get(k, ()))
    for k in ("losses_before_mw", "losses_after_mw"):
        eff[k] = float("nan") if eff[k] is None else float(eff[k])
    eff["bus_numbers"] = tuple(eff.get("bus_numbers", ()))
    return PredictedEffect(**eff)


def _effect_json(effect: PredictedEffect) -> str:
    # the NaN voltages and losses of a diverged prediction are stored as null
    d = asdict(effect)
    for k in ("vm_before", "vm_after"):
        d[k] = [v if math.isfinite(v) else None for v in d[k]]
    for k in ("losses_before_mw", "losses_after_mw"):
        d[k] = d[k] if math.isfinite(d[k]) else None
    return dumps(d)


class PlansMixin(StoreBase):
    """Plans and decisions; needs the store's ``_conn``, ``_tx``, ``_one``, ``_insert_event``."""

    # -- reading --------------------------------------------------------------------------
    @staticmethod
    def _rec(row: sqlite3.Row) -> Recommendation:
        vals = [row[k] for k in _REC_COLS.split(", ")]
        vals[6], vals[7] = _effect(vals[6]), Why(**json.loads(vals[7]))
        return Recommendation(*vals)

    @staticmethod
    def _plan(row: sqlite3.Row) -> Plan:
        vals = [row[k.strip('"')] for k in _PLAN_COLS.split(", ")]
        vals[4], vals[9] = _effect(vals[4]), tuple(json.loads(vals[9]))
        return Plan(*vals)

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

    def plan(self, plan_id: int) -> Plan:
        """Return one plan."""
        row = self._one(f"SELECT {_PLAN_COLS} FROM plans WHERE id=?", (plan_id,))
        if row is None:
            raise NotFoundError(f"no plan {plan_id}")
        return self._plan(row)

    def plans(self, run_id: int) -> list[Plan]:
        """Return a run's plans, oldest first."""
        rows = self._conn().execute(
            f"SELECT {_PLAN_COLS} FROM plans WHERE run_id=? ORDER BY hour", (run_id,)
        )
        return [self._plan(r) for r in rows]

    def plan_of_hour(self, run_id: int, hour: int) -> Plan | None:
        """The plan made in ``hour`` (None if that hour had nothing to do)."""
        row = self._one(
            f"SELECT {_PLAN_COLS} FROM plans WHERE run_id=? AND hour=?", (run_id, int(hour))
        )
        return None if row is None else self._plan(row)

    def current_plan(self, run_id: int) -> Plan | None:
        """The plan waiting for a decision (None if there is none)."""
        row = self._one(
            f"SELECT {_PLAN_COLS} FROM plans WHERE run_id=? AND status='pending' "
            "ORDER BY hour DESC LIMIT 1",
            (run_id,),
        )
        return None if row is None else self._plan(row)

    def plan_recommendations(self, plan_id: int) -> list[Recommendation]:
        """The commands of one plan, in the order the engine proposed them."""
        rows = self._conn().execute(
            f"SELECT {_REC_COLS} FROM recommendations WHERE plan_id=? ORDER BY id", (plan_id,)
        )
        return [self._rec(r) for r in rows]

    def pending(self, run_id: int) -> list[Recommendation]:
        """The commands of the plan waiting for a decision."""
        return self.recommendations(run_id, "pending")

    # -- the engine's side ----------------------------------------------------------------
    def add_plan(
        self,
        run_id: int,
        hour: int,
        items: Sequence[PlanItem],
        effect: PredictedEffect,
        *,
        offered: bool,
        check: str,
    ) -> Plan | None:
        """Store an hour's plan and supersede the run's earlier open plans.

        Idempotent per run and hour (a resumed engine gets the plan it stored before). An
        hour with nothing to do (``items`` empty) only supersedes, and returns None.

        Args:
            run_id: the run.
            hour: the hour it is made in.
            items: the commands (at most one per device).
            effect: the predicted effect of the whole plan.
            offered: False when the whole-plan check failed: stored ``held``, never offered.
            check: the check's verdict, one line.

        Raises:
            InputError: two commands for one device, or a non-finite value.
            NotFoundError: no such run.
        """
        devices = [i.device for i in items]
        if len(set(devices)) != len(devices):
            raise InputError(f"a plan commands each device at most once, got {devices}")
        existing = self.plan_of_hour(run_id, hour)
        if existing is not None:
            return existing
        now = time.time()
        try:
            with self._tx() as conn:
                self._supersede(conn, run_id, hour)
                if not items:
                    return None
                status = "pending" if offered else "held"
                cur = conn.execute(
                    f"INSERT INTO plans({_PLAN_COLS.split(', ', 1)[1]}) "
                    "VALUES (?,?,?,?,?,?,?,?,?,?)",
                    (run_id, hour, status, _effect_json(effect), check, None, None, "", "[]", now),
                )
                plan_id = int(cur.lastrowid or 0)
                payload = dict(plan_id=plan_id, status=status, devices=devices, msg=check)
                self._insert_event(conn, run_id, hour, "plan", payload)
                for it in items:
                    self._insert_rec(conn, run_id, hour, plan_id, it, status, now)
        except sqlite3.IntegrityError:
            raise NotFoundError(f"no run {run_id}") from None
        return self.plan(plan_id)

    def _insert_rec(
        self,
        conn: sqlite3.Connection,
        run_id: int,
        hour: int,
        plan_id: int,
        it: PlanItem,
        status: str,
        now: float,
    ) -> None:
        if not it.device or not math.isfinite(it.value):
            raise InputError(f"a command needs a device and a finite value, got {it.value!r}")
        why = {"rid_role": it.why.rid_role, "sensitivity": it.why.sensitivity}
        cur = conn.execute(
            f"INSERT INTO recommendations({_REC_COLS.split(', ', 1)[1]}) "
            "VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?)",
            (run_id, hour, it.device, float(it.value), it.description, _effect_json(it.effect))
            + (dumps(why), plan_id, status, None, None, "", now),
        )
        payload = dict(
            rec_id=int(cur.lastrowid or 0),
            plan_id=plan_id,
            device=it.device,
            value=float(it.value),
            status=status,
        )
        self._insert_event(conn, run_id, hour, "recommendation", payload)

    def _supersede(self, conn: sqlite3.Connection, run_id: int, hour: int) -> None:
        self._close_plans(conn, run_id, f"superseded by hour {hour}'s plan (never sent)", hour)

    def _close_plans(
        self, conn: sqlite3.Connection, run_id: int, msg: str, before_hour: int | None = None
    ) -> None:
        """Supersede the run's open plans (of hours before ``before_hour``, or all)."""
        open_ = conn.execute(
            "SELECT id, hour FROM plans WHERE run_id=? AND hour<? AND status IN (?, ?)",
            (run_id, 10**9 if before_hour is None else before_hour, *_OPEN_PLAN),
        ).fetchall()
        for plan_id, old_hour in open_:
            conn.execute("UPDATE plans SET status='superseded' WHERE id=?", (plan_id,))
            conn.execute(
                "UPDATE recommendations SET status='superseded' WHERE plan_id=? "
                "AND status IN ('pending', 'approved')",
                (plan_id,),
            )
            payload = dict(plan_id=plan_id, status="superseded", msg=msg)
            self._insert_event(conn, run_id, old_hour, "plan", payload)

    def plan_checked(self, plan_id: int, ok: bool, check: str) -> Plan:
        """Record the engine's re-check of an approved plan before sending it.

        A failed re-check makes the plan ``check_failed`` and its commands ``held`` (nothing
        is sent) and is a ``plan`` event the operator sees.

        Raises:
            DecisionConflictError: the plan is not approved.
        """
        with self._tx() as conn:
            row = conn.execute(
                "SELECT run_id, hour, status FROM plans WHERE id=?", (plan_id,)
            ).fetchone()
            if row is None:
                raise NotFoundError(f"no plan {plan_id}")
            if row["status"] != "approved":
                if row["status"] == "check_failed" and not ok:
                    return self.plan(plan_id)
                raise DecisionConflictError(f"plan {plan_id} is {row['status']}, not approved")
            conn.execute('UPDATE plans SET "check"=? WHERE id=?', (check, plan_id))
            if not ok:
                conn.execute("UPDATE plans SET status='check_failed' WHERE id=?", (plan_id,))
                conn.execute(
                    "UPDATE recommendations SET status='held' WHERE plan_id=? "
                    "AND status='approved'",
                    (plan_id,),
                )
                payload = dict(plan_id=plan_id, status="check_failed", msg=check)
                self._insert_event(conn, row["run_id"], row["hour"], "plan", payload)
        return self.plan(plan_id)

    # -- the operator's side --------------------------------------------------------------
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

    def decide_plan(
        self,
        plan_id: int,
        approve: bool,
        operator: str,
        reason: str = "",
        *,
        drop: Collection[int] = (),
        state: dict[str, Any] | None = None,
    ) -> Plan:
        """Record an operator's decision on the current plan.

        Idempotent: repeating the identical decision returns the plan unchanged. The engine
        re-checks an approval (less ``drop``) on its current state before it sends anything.

        Args:
            plan_id: the plan.
            approve: True to approve (less ``drop``), False to reject it whole.
            operator: who decides.
            reason: why (required to reject or to drop).
            drop: ids of the plan's recommendations to leave out of an approval.
            state: the state vector for the feedback rows (default: the run's latest
                measurements and assessment up to the plan's hour).

        Raises:
            NotFoundError: no such plan.
            DecisionConflictError: the plan was superseded (a stale decision), held, or
                already decided differently.
            InputError: no operator; a rejection or a drop without a reason; a drop of a
                command not in the plan, or of every command.
        """
        reason, dropped = reason.strip(), tuple(sorted({int(d) for d in drop}))
        if not operator:
            raise InputError("a decision needs an operator")
        if (not approve or dropped) and not reason:
            raise InputError("a rejection or a drop needs a reason")
        if not approve and dropped:
            raise InputError("drop commands from an approval; a rejection refuses them all")
        want = "approved" if approve else "rejected"
        with self._tx() as conn:
            row = conn.execute(f"SELECT {_PLAN_COLS} FROM plans WHERE id=?", (plan_id,))
            row = row.fetchone()
            if row is None:
                raise NotFoundError(f"no plan {plan_id}")
            plan = self._plan(row)
            if plan.status != "pending":
                self._refuse(conn, plan, want, operator, reason, dropped)
                return plan
            run = conn.execute("SELECT status FROM runs WHERE id=?", (plan.run_id,)).fetchone()
            if run["status"] != "running":
                msg = f"run {plan.run_id} is {run['status']}: its plans are no longer sent"
                raise DecisionConflictError(msg)
            recs = conn.execute(
                "SELECT id, device, value, description FROM recommendations WHERE plan_id=?",
                (plan_id,),
            ).fetchall()
            ids = {int(r["id"]) for r in recs}
            if not set(dropped) <= ids:
                raise InputError(f"plan {plan_id} has no command {sorted(set(dropped) - ids)}")
            if approve and set(dropped) == ids:
                raise InputError("dropping every command refuses the plan: reject it instead")
            now = time.time()
            conn.execute(
                "UPDATE plans SET status=?, operator=?, decided_at=?, reason=?, dropped=? "
                "WHERE id=?",
                (want, operator, now, reason, dumps(list(dropped)), plan_id),
            )
            refused = ids if not approve else set(dropped)
            for r in recs:
                status = ("dropped" if approve else "rejected") if r["id"] in refused else want
                conn.execute(
                    "UPDATE recommendations SET status=?, operator=?, decided_at=?, reason=? "
                    "WHERE id=?",
                    (status, operator, now, reason if r["id"] in refused else "", r["id"]),
                )
                if r["id"] in refused:
                    fb_state = (
                        self._state_for(conn, plan.run_id, plan.hour) if state is None else state
                    )
                    action = {k: r[k] for k in ("device", "value", "description")}
                    conn.execute(
                        "INSERT INTO feedback(rec_id, run_id, hour, state, action, reason, "
                        "operator, ts) VALUES (?,?,?,?,?,?,?,?)",
                        (r["id"], plan.run_id, plan.hour, dumps(fb_state), dumps(action))
                        + (reason, operator, now),
                    )
            payload = dict(
                plan_id=plan_id,
                approved=approve,
                operator=operator,
                reason=reason,
                dropped=list(dropped),
            )
            self._insert_event(conn, plan.run_id, plan.hour, "approval", payload)
        return self.plan(plan_id)

    @staticmethod
    def _refuse(
        conn: sqlite3.Connection,
        plan: Plan,
        want: str,
        operator: str,
        reason: str,
        dropped: tuple[int, ...],
    ) -> None:
        """Raise unless a decided plan was decided exactly like this (then it is a no-op)."""
        done = "approved" if plan.status in ("applied", "check_failed") else plan.status
        same = (done, plan.operator, plan.reason, plan.dropped) == (
            want,
            operator,
            reason,
            dropped,
        )
        if same:
            return
        if plan.status == "superseded":
            newer = conn.execute(
                "SELECT hour FROM plans WHERE run_id=? AND hour>? ORDER BY hour LIMIT 1",
                (plan.run_id, plan.hour),
            ).fetchone()
            after = f" by hour {newer[0]}'s plan" if newer else ""
            msg = (
                f"plan {plan.id} of hour {plan.hour} was superseded{after}: decide the current plan"
            )
            raise DecisionConflictError(msg)
        if plan.status == "held":
            raise DecisionConflictError(f"plan {plan.id} is held: {plan.check}")
        raise DecisionConflictError(f"plan {plan.id} is already {plan.status}")

    def feedback_rows(self) -> list[FeedbackRow]:
        """Return every refused command with its state and action (training data)."""
        rows = self._conn().execute(
            "SELECT id, rec_id, run_id, hour, state, action, reason, operator, ts FROM feedback "
            "ORDER BY id"
        )
        return [
            FeedbackRow(r[0], r[1], r[2], r[3], json.loads(r[4]), json.loads(r[5]), *r[6:])
            for r in rows
        ]


__all__ = ["PlansMixin", "dumps"]
