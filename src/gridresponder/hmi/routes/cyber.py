"""Cyber network view: the SCADA network drawn by state, outstations, RTT per outstation."""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import HTMLResponse

from gridresponder.hmi.charts import rtt_svg
from gridresponder.hmi.deps import ApiUser, PageUser, RunQuery, SettingsDep, StoreDep, resolve_run
from gridresponder.hmi.diagram_models import NetworkView
from gridresponder.hmi.models import CyberView
from gridresponder.hmi.network_svg import network_svg
from gridresponder.hmi.network_views import network_view
from gridresponder.hmi.pages import render_page
from gridresponder.hmi.routes.grid import HourQuery
from gridresponder.hmi.views import cyber_view

router = APIRouter(tags=["cyber"])


@router.get("/api/cyber", response_model=CyberView)
def api_cyber(
    store: StoreDep, settings: SettingsDep, _: ApiUser, run: RunQuery = None
) -> CyberView:
    """The SCADA network's latest state and RTT history."""
    return cyber_view(store, resolve_run(store, run), settings)


@router.get("/api/network", response_model=NetworkView)
def api_network(
    store: StoreDep,
    settings: SettingsDep,
    _: ApiUser,
    run: RunQuery = None,
    hour: HourQuery = None,
) -> NetworkView:
    """The SCADA network of an hour: nodes and links with their state, pinned IDS alerts."""
    return network_view(store, resolve_run(store, run), settings, hour)


@router.get("/cyber", response_class=HTMLResponse)
def cyber_page(
    request: Request,
    store: StoreDep,
    settings: SettingsDep,
    session: PageUser,
    run: RunQuery = None,
    hour: HourQuery = None,
) -> HTMLResponse:
    """The cyber page."""
    info = resolve_run(store, run)
    view = cyber_view(store, info, settings)
    net = network_view(store, info, settings, hour)
    ctx = {
        "view": view,
        "net": net,
        "net_svg": network_svg(net) if net.nodes and net.hour is not None else None,
        "chart": rtt_svg(view) if view.rtt_history else None,
        "pinned_hour": hour,
    }
    return render_page(request, "cyber.html", session, info, ctx)
