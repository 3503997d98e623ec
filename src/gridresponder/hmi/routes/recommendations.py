"""Recommended commands: predicted effect, why, and the operator's Approve / Reject."""

from __future__ import annotations

from fastapi import APIRouter, HTTPException, Request
from fastapi.responses import HTMLResponse, RedirectResponse
from starlette.concurrency import run_in_threadpool

from gridresponder.hmi.deps import (
    ApiCsrfUser,
    ApiUser,
    PageCsrfForm,
    PageUser,
    StoreDep,
    resolve_run,
)
from gridresponder.hmi.models import DecisionIn, RecommendationOut, RecommendationsView
from gridresponder.hmi.pages import render_page
from gridresponder.hmi.views import recommendation_out, recommendations_view

router = APIRouter(tags=["recommendations"])
MAX_REASON = 2000


@router.get("/api/recommendations", response_model=RecommendationsView)
def api_recommendations(store: StoreDep, _: ApiUser, run: int | None = None) -> RecommendationsView:
    """The run's recommendations, pending first."""
    return recommendations_view(store, resolve_run(store, run))


@router.get("/api/recommendations/{rec_id}", response_model=RecommendationOut)
def api_recommendation(store: StoreDep, _: ApiUser, rec_id: int) -> RecommendationOut:
    """One recommendation."""
    return recommendation_out(store, store.recommendation(rec_id))


@router.post("/api/recommendations/{rec_id}/decision", response_model=RecommendationOut)
def api_decide(
    store: StoreDep, user: ApiCsrfUser, rec_id: int, body: DecisionIn
) -> RecommendationOut:
    """Approve or reject (409 if already decided differently; a rejection needs a reason)."""
    rec = store.decide(rec_id, body.approve, user.user, body.reason)
    return recommendation_out(store, rec)


@router.get("/recommendations", response_class=HTMLResponse)
def recommendations_page(
    request: Request, store: StoreDep, session: PageUser, run: int | None = None
) -> HTMLResponse:
    """The recommendations page."""
    info = resolve_run(store, run)
    ctx = {"view": recommendations_view(store, info)}
    return render_page(request, "recommendations.html", session, info, ctx)


@router.post("/recommendations/{rec_id}/decision")
async def decide_form(store: StoreDep, auth: PageCsrfForm, rec_id: int) -> RedirectResponse:
    """The Approve / Reject form (fields ``action`` = approve|reject, ``reason``)."""
    user, form = auth
    action = form.get("action", "")
    if action not in ("approve", "reject"):
        raise HTTPException(status_code=422, detail="action: must be approve or reject")
    reason = form.get("reason", "")
    if len(reason) > MAX_REASON:
        raise HTTPException(status_code=422, detail=f"reason: over {MAX_REASON} characters")
    rec = await run_in_threadpool(store.decide, rec_id, action == "approve", user.user, reason)
    return RedirectResponse(f"/recommendations?run={rec.run_id}#rec-{rec.id}", status_code=303)
