"""Build the plan views from the event store (shared by the pages and the JSON API).

An hour's recommendations form one plan (:class:`~gridresponder.respond.events.Plan`); the
operator decides the plan as a whole. A view reads a run's plans, their recommendations, the
outbox and the ``plan`` events in one query each, never one per plan.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from gridresponder.band import VM_TOL_PU, VoltageBand
from gridresponder.hmi.plan_models import (
    CommandOut,
    EffectOut,
    PlanOut,
    PlansView,
    RecommendationOut,
    RecommendationsView,
)
from gridresponder.hmi.plan_words import effect_words, role_words
from gridresponder.hmi.views import run_out
from gridresponder.respond.events import (
    CommandRecord,
    DecisionConflictError,
    Event,
    Plan,
    PredictedEffect,
    Recommendation,
    RunInfo,
)
from gridresponder.respond.store import EventStore

logger = logging.getLogger(__name__)
#: The band plain words are judged against when a caller names none (the HMI's default).
DEFAULT_BAND = VoltageBand(0.95, 1.05, VM_TOL_PU)


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def effect_out(e: PredictedEffect) -> EffectOut:
    """API model of a predicted effect (NaN voltages or losses become None)."""
    buses = list(e.bus_numbers) or list(range(1, len(e.vm_before) + 1))
    return EffectOut(
        bus_numbers=buses,
        vm_before=[_finite(v) for v in e.vm_before],
        vm_after=[_finite(v) for v in e.vm_after],
        losses_before_mw=_finite(e.losses_before_mw),
        losses_after_mw=_finite(e.losses_after_mw),
        violations_before=e.violations_before,
        violations_after=e.violations_after,
    )


def command_out(c: CommandRecord) -> CommandOut:
    """API model of an outbox command."""
    return CommandOut(
        id=c.id, rec_id=c.rec_id, device=c.device, value=c.value, state=c.state,
        delivered=c.delivered, attempts=c.attempts, resent=c.attempts > 1, rtt_ms=c.rtt_ms,
        ts=c.ts,
    )  # fmt: skip


def recommendation_out(
    rec: Recommendation,
    cmd: CommandRecord | None,
    band: VoltageBand = DEFAULT_BAND,
    rid_ran: bool = False,
) -> RecommendationOut:
    """API model of one command of a plan, with the command sent for it (if any).

    Args:
        rec: the recommendation.
        cmd: the command sent for it.
        band: the band its plain-words effect is judged against.
        rid_ran: a RID result existed when it was made (for its role in words).
    """
    effect = effect_out(rec.effect)
    return RecommendationOut(
        id=rec.id, run_id=rec.run_id, plan_id=rec.plan_id, hour=rec.hour, device=rec.device,
        value=rec.value, description=rec.description, effect=effect,
        rid_role=rec.why.rid_role, rid_words=role_words(rec.why.rid_role, rid_ran),
        sensitivity=rec.why.sensitivity, fixes=effect_words(effect, band), status=rec.status,
        operator=rec.operator, decided_at=rec.decided_at, reason=rec.reason, created=rec.created,
        command=None if cmd is None else command_out(cmd),
    )  # fmt: skip


def plan_notes(events: Iterable[Event]) -> dict[int, str]:
    """The latest ``plan`` event message of each plan id (events oldest first)."""
    notes: dict[int, str] = {}
    for ev in events:
        plan_id = ev.payload.get("plan_id")
        if isinstance(plan_id, int):
            notes[plan_id] = str(ev.payload.get("msg", ""))
    return notes


def plan_out(
    plan: Plan,
    recs: Iterable[Recommendation],
    commands: Mapping[int, CommandRecord],
    note: str = "",
    band: VoltageBand = DEFAULT_BAND,
    rid_ran: bool = False,
) -> PlanOut:
    """API model of a plan with its commands (``commands``: the outbox by recommendation id).

    ``band`` and ``rid_ran`` are for the commands' plain words (:func:`recommendation_out`).
    """
    return PlanOut(
        id=plan.id, run_id=plan.run_id, hour=plan.hour, status=plan.status,
        current=plan.status == "pending", effect=effect_out(plan.effect), check=plan.check,
        note=note, operator=plan.operator, decided_at=plan.decided_at, reason=plan.reason,
        dropped=list(plan.dropped), created=plan.created,
        commands=[recommendation_out(r, commands.get(r.id), band, rid_ran) for r in recs],
    )  # fmt: skip


def _first_rid_hour(store: EventStore, run_id: int) -> int | None:
    """The hour of the run's first RID result (None if RID never ran)."""
    first = store.events(run_id, "rid")[:1]
    return first[0].hour if first else None


def one_plan(store: EventStore, plan_id: int, band: VoltageBand = DEFAULT_BAND) -> PlanOut:
    """API model of one plan (raises ``NotFoundError`` when there is none)."""
    plan = store.plan(plan_id)
    recs = store.plan_recommendations(plan.id)
    cmds = {c.rec_id: c for r in recs for c in store.commands(rec_id=r.id)}
    note = plan_notes(store.events(plan.run_id, "plan")).get(plan.id, "")
    rid = _first_rid_hour(store, plan.run_id)
    return plan_out(plan, recs, cmds, note, band, rid is not None and rid <= plan.hour)


def plans_view(
    store: EventStore, run: RunInfo | None, band: VoltageBand = DEFAULT_BAND
) -> PlansView:
    """A run's plans: the current (pending) one first, then the others newest first.

    ``check_failed`` lists the approved plans whose re-check failed (nothing sent) made after
    the newest applied plan, the ones the operator must know were not carried out.
    """
    view = PlansView(run=run_out(run))
    if run is None:
        return view
    by_plan: dict[int, list[Recommendation]] = {}
    for rec in store.recommendations(run.id):
        by_plan.setdefault(rec.plan_id, []).append(rec)
    cmds = {c.rec_id: c for c in store.commands(run_id=run.id)}
    notes = plan_notes(store.events(run.id, "plan"))
    rid = _first_rid_hour(store, run.id)
    plans = [
        plan_out(
            p,
            by_plan.get(p.id, []),
            cmds,
            notes.get(p.id, ""),
            band,
            rid is not None and rid <= p.hour,
        )  # fmt: skip
        for p in reversed(store.plans(run.id))  # newest first
    ]
    view.plans = sorted(plans, key=lambda p: not p.current)  # stable: the rest stay newest first
    view.current_id = view.plans[0].id if plans and view.plans[0].current else None
    last_applied = max((p.hour for p in plans if p.status == "applied"), default=-1)
    view.check_failed = [
        p.id for p in plans if p.status == "check_failed" and p.hour > last_applied
    ]
    return view


def recommendations_view(store: EventStore, run: RunInfo | None) -> RecommendationsView:
    """A run's recommendations: pending first (in the engine's order), then newest first."""
    view = RecommendationsView(run=run_out(run))
    if run is None:
        return view
    cmds = {c.rec_id: c for c in store.commands(run_id=run.id)}
    recs = sorted(
        store.recommendations(run.id),
        key=lambda r: (r.status != "pending", r.id if r.status == "pending" else -r.id),
    )
    view.items = [recommendation_out(r, cmds.get(r.id)) for r in recs]
    return view


def conflict_detail(store: EventStore, plan_id: int, exc: DecisionConflictError) -> str:
    """The 409 message of a refused decision, naming the plan to decide instead (if any)."""
    msg = str(exc)
    try:
        run_id = store.plan(plan_id).run_id
    except LookupError:
        return msg
    current = store.current_plan(run_id)
    if current is not None and current.id != plan_id:
        msg += f" (the current plan is #{current.id}, hour {current.hour})"
    logger.info("decision on plan %d refused: %s", plan_id, msg)
    return msg


@dataclass(frozen=True, slots=True)
class HistoryGroup:
    """Earlier plans as the history list shows them: a run of superseded plans is one line.

    Attributes:
        status: the plans' status (every plan of a group of several is ``superseded``).
        plans: the plans, newest first.
    """

    status: str
    plans: tuple[PlanOut, ...]


def history_groups(view: PlansView) -> list[HistoryGroup]:
    """The view's plans other than the current one, consecutive superseded ones grouped."""
    runs: list[tuple[str, list[PlanOut]]] = []
    for p in view.plans:
        if p.current:
            continue
        if runs and p.status == "superseded" and runs[-1][0] == "superseded":
            runs[-1][1].append(p)
        else:
            runs.append((p.status, [p]))
    return [HistoryGroup(status, tuple(plans)) for status, plans in runs]
