"""The current state assessment."""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import HTMLResponse

from gridresponder.hmi.deps import ApiUser, PageUser, RunQuery, StoreDep, resolve_run
from gridresponder.hmi.models import AssessmentView
from gridresponder.hmi.pages import render_page
from gridresponder.hmi.views import assessment_view

router = APIRouter(tags=["assessment"])


@router.get("/api/assessment", response_model=AssessmentView)
def api_assessment(store: StoreDep, _: ApiUser, run: RunQuery = None) -> AssessmentView:
    """The latest state-evaluation verdict."""
    return assessment_view(store, resolve_run(store, run))


@router.get("/assessment", response_class=HTMLResponse)
def assessment_page(
    request: Request, store: StoreDep, session: PageUser, run: RunQuery = None
) -> HTMLResponse:
    """The assessment page."""
    info = resolve_run(store, run)
    ctx = {"view": assessment_view(store, info)}
    return render_page(request, "assessment.html", session, info, ctx)
