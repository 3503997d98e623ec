"""The day's timeline: voltages against the band, assessments, alerts, plans, commands."""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import HTMLResponse

from gridresponder.hmi.deps import ApiUser, PageUser, RunQuery, SettingsDep, StoreDep, resolve_run
from gridresponder.hmi.pages import render_page
from gridresponder.hmi.timeline import TimelineView, timeline_svg, timeline_view

router = APIRouter(tags=["timeline"])


@router.get("/api/timeline", response_model=TimelineView)
def api_timeline(
    store: StoreDep, settings: SettingsDep, _: ApiUser, run: RunQuery = None
) -> TimelineView:
    """The run's day hour by hour."""
    return timeline_view(store, resolve_run(store, run), settings)


@router.get("/timeline", response_class=HTMLResponse)
def timeline_page(
    request: Request,
    store: StoreDep,
    settings: SettingsDep,
    session: PageUser,
    run: RunQuery = None,
) -> HTMLResponse:
    """The timeline page."""
    info = resolve_run(store, run)
    view = timeline_view(store, info, settings)
    ctx = {"view": view, "chart": timeline_svg(view) if view.hours else None}
    return render_page(request, "timeline.html", session, info, ctx)
