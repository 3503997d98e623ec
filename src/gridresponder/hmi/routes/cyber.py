"""Cyber network view: outstations, link state and RTT per outstation."""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import HTMLResponse

from gridresponder.hmi.charts import rtt_svg
from gridresponder.hmi.deps import ApiUser, PageUser, RunQuery, SettingsDep, StoreDep, resolve_run
from gridresponder.hmi.models import CyberView
from gridresponder.hmi.pages import render_page
from gridresponder.hmi.views import cyber_view

router = APIRouter(tags=["cyber"])


@router.get("/api/cyber", response_model=CyberView)
def api_cyber(
    store: StoreDep, settings: SettingsDep, _: ApiUser, run: RunQuery = None
) -> CyberView:
    """The SCADA network's latest state and RTT history."""
    return cyber_view(store, resolve_run(store, run), settings)


@router.get("/cyber", response_class=HTMLResponse)
def cyber_page(
    request: Request,
    store: StoreDep,
    settings: SettingsDep,
    session: PageUser,
    run: RunQuery = None,
) -> HTMLResponse:
    """The cyber page."""
    info = resolve_run(store, run)
    view = cyber_view(store, info, settings)
    ctx = {"view": view, "chart": rtt_svg(view) if view.rtt_history else None}
    return render_page(request, "cyber.html", session, info, ctx)
