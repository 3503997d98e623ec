"""Plans: the hour's recommended commands as a whole, and the operator's one decision on it.

The engine's recommendations for an hour form one *plan*. The operator approves it (possibly
dropping commands, with a reason) or rejects it whole (with a reason); the engine re-checks an
approval on its current state before sending anything (a failed re-check makes the plan
``check_failed``: nothing is sent, and the page says why).

JSON API:

* ``GET /api/plans?run=`` — the run's plans, the current (pending) one first, each with its
  commands and what became of them (outbox state, attempts, RTT).
* ``GET /api/plans/{plan_id}`` — one plan.
* ``POST /api/plans/{plan_id}/decision`` with ``{"approve": bool, "reason": str, "drop": [rec
  ids]}`` and the ``X-CSRF-Token`` header — 200 with the plan (repeating the same decision is
  a no-op); 409 for a superseded plan (a stale decision), a held one, or one already decided
  differently (by anyone); 422 for a rejection or a drop without a reason, or a bad drop; 404
  for no such plan.
* ``GET /api/recommendations?run=``, ``GET /api/recommendations/{rec_id}`` — read only.
  ``POST /api/recommendations/{rec_id}/decision`` (the old per-command decision) answers 410
  Gone, naming the plan to decide instead.

Pages: ``GET /recommendations`` (current plan, its form, history) and the form post
``POST /plans/{plan_id}/decision`` (fields ``csrf_token``, ``action`` = approve|reject,
``reason``, ``drop_<rec id>`` per dropped command) for browsers without JavaScript.
"""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Body, HTTPException, Request
from fastapi.responses import HTMLResponse, RedirectResponse
from starlette.concurrency import run_in_threadpool

from gridresponder.hmi.config import MAX_ID
from gridresponder.hmi.deps import (
    ApiCsrfUser,
    ApiUser,
    PageCsrfForm,
    PageUser,
    RunQuery,
    SettingsDep,
    StoreDep,
    resolve_run,
)
from gridresponder.hmi.pages import render_page
from gridresponder.hmi.plan_models import (
    MAX_DROP,
    MAX_REASON,
    PlanDecisionIn,
    PlanOut,
    PlansView,
    RecommendationOut,
    RecommendationsView,
)
from gridresponder.hmi.plan_views import (
    conflict_detail,
    history_groups,
    one_plan,
    plans_view,
    recommendation_out,
    recommendations_view,
)
from gridresponder.hmi.views import band_of
from gridresponder.respond.events import DecisionConflictError, Plan
from gridresponder.respond.store import EventStore

router = APIRouter(tags=["plans"])
_DROP_PREFIX = "drop_"


def _decide(
    store: EventStore, plan_id: int, approve: bool, operator: str, reason: str, drop: list[int]
) -> Plan:
    """``store.decide_plan``; a conflict becomes a 409 naming the plan to decide instead."""
    try:
        return store.decide_plan(plan_id, approve, operator, reason, drop=drop)
    except DecisionConflictError as exc:
        raise HTTPException(status_code=409, detail=conflict_detail(store, plan_id, exc)) from None


@router.get("/api/plans", response_model=PlansView)
def api_plans(
    store: StoreDep, settings: SettingsDep, _: ApiUser, run: RunQuery = None
) -> PlansView:
    """The run's plans: the current (pending) one first, then the others newest first."""
    return plans_view(store, resolve_run(store, run), band_of(settings))


@router.get("/api/plans/{plan_id}", response_model=PlanOut)
def api_plan(store: StoreDep, settings: SettingsDep, _: ApiUser, plan_id: int) -> PlanOut:
    """One plan with its commands."""
    return one_plan(store, plan_id, band_of(settings))


@router.post("/api/plans/{plan_id}/decision", response_model=PlanOut)
def api_decide_plan(
    store: StoreDep, user: ApiCsrfUser, plan_id: int, body: PlanDecisionIn
) -> PlanOut:
    """Approve (less ``drop``) or reject a whole plan.

    409 if superseded, held or already decided differently; 422 if a rejection or a drop has
    no reason or a drop is not one of the plan's commands (or is all of them).
    """
    plan = _decide(store, plan_id, body.approve, user.user, body.reason, list(body.drop))
    return one_plan(store, plan.id)


@router.get("/api/recommendations", response_model=RecommendationsView)
def api_recommendations(store: StoreDep, _: ApiUser, run: RunQuery = None) -> RecommendationsView:
    """The run's recommendations, pending first (read only: decide plans)."""
    return recommendations_view(store, resolve_run(store, run))


@router.get("/api/recommendations/{rec_id}", response_model=RecommendationOut)
def api_recommendation(store: StoreDep, _: ApiUser, rec_id: int) -> RecommendationOut:
    """One recommendation (read only), with its plan id and the command sent for it."""
    rec = store.recommendation(rec_id)
    cmds = store.commands(rec_id=rec.id)
    return recommendation_out(rec, cmds[0] if cmds else None)


def _gone(store: EventStore, rec_id: int) -> HTTPException:
    rec = store.recommendation(rec_id)  # 404 for no such recommendation
    return HTTPException(
        status_code=410,
        detail=(
            f"decisions are per plan: recommendation {rec_id} is part of plan {rec.plan_id}; "
            f"POST /api/plans/{rec.plan_id}/decision"
        ),
    )


@router.post("/api/recommendations/{rec_id}/decision", status_code=410)
def api_decide_gone(
    store: StoreDep,
    _: ApiUser,
    rec_id: int,
    body: Annotated[dict[str, Any] | None, Body()] = None,
) -> None:
    """Gone: decisions are per plan (``POST /api/plans/{plan_id}/decision``).

    The body is read (bounded like any other) and ignored.
    """
    raise _gone(store, rec_id)


@router.get("/recommendations", response_class=HTMLResponse)
def recommendations_page(
    request: Request,
    store: StoreDep,
    settings: SettingsDep,
    session: PageUser,
    run: RunQuery = None,
) -> HTMLResponse:
    """The plans page: the current plan and its decision form, then the history."""
    info = resolve_run(store, run)
    view = plans_view(store, info, band_of(settings))
    ctx = {"view": view, "groups": history_groups(view), "max_reason": MAX_REASON}
    return render_page(request, "recommendations.html", session, info, ctx)


def form_drops(form: dict[str, str]) -> list[int]:
    """The recommendation ids of the form's ``drop_<id>`` fields (422 for a malformed one)."""
    out = []
    for key, value in form.items():
        if not key.startswith(_DROP_PREFIX) or not value:
            continue
        raw = key[len(_DROP_PREFIX) :]
        if not raw.isdigit() or not 1 <= int(raw) <= MAX_ID:
            raise HTTPException(status_code=422, detail=f"{key}: not a command id")
        out.append(int(raw))
    if len(out) > MAX_DROP:
        raise HTTPException(status_code=422, detail=f"drop: at most {MAX_DROP} commands")
    return out


@router.post("/plans/{plan_id}/decision")
async def decide_plan_form(store: StoreDep, auth: PageCsrfForm, plan_id: int) -> RedirectResponse:
    """The plan form: ``action`` = approve|reject, ``reason``, ``drop_<rec id>`` checkboxes.

    A rejection refuses every command, so the drop boxes count only for an approval.
    """
    user, form = auth
    action = form.get("action", "")
    if action not in ("approve", "reject"):
        raise HTTPException(status_code=422, detail="action: must be approve or reject")
    reason = form.get("reason", "")
    if len(reason) > MAX_REASON:
        raise HTTPException(status_code=422, detail=f"reason: over {MAX_REASON} characters")
    approve = action == "approve"
    drop = form_drops(form) if approve else []
    plan = await run_in_threadpool(_decide, store, plan_id, approve, user.user, reason, drop)
    return RedirectResponse(f"/recommendations?run={plan.run_id}#plan-{plan.id}", status_code=303)


@router.post("/recommendations/{rec_id}/decision", status_code=410)
async def decide_form_gone(store: StoreDep, _: PageUser, rec_id: int) -> None:
    """Gone: decisions are per plan (the form on ``/recommendations`` posts to the plan)."""
    raise await run_in_threadpool(_gone, store, rec_id)
