"""Alerts (IDS and state)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query, Request
from fastapi.responses import HTMLResponse

from gridresponder.hmi.deps import ApiUser, PageUser, RunQuery, StoreDep, resolve_run
from gridresponder.hmi.models import AlertsView
from gridresponder.hmi.pages import render_page
from gridresponder.hmi.views import alerts_view

router = APIRouter(tags=["alerts"])


@router.get("/api/alerts", response_model=AlertsView)
def api_alerts(
    store: StoreDep,
    _: ApiUser,
    run: RunQuery = None,
    limit: Annotated[int, Query(ge=1, le=5000)] = 500,
) -> AlertsView:
    """The run's alerts, newest first."""
    return alerts_view(store, resolve_run(store, run), limit)


@router.get("/alerts", response_class=HTMLResponse)
def alerts_page(
    request: Request, store: StoreDep, session: PageUser, run: RunQuery = None
) -> HTMLResponse:
    """The alerts page."""
    info = resolve_run(store, run)
    return render_page(request, "alerts.html", session, info, {"view": alerts_view(store, info)})
