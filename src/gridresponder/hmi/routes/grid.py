"""Grid view: the one-line diagram of an hour, its devices, and the bus-voltage heatmap."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query, Request
from fastapi.responses import HTMLResponse

from gridresponder.hmi.charts import heatmap_svg
from gridresponder.hmi.deps import ApiUser, PageUser, RunQuery, SettingsDep, StoreDep, resolve_run
from gridresponder.hmi.diagram_models import DiagramView
from gridresponder.hmi.diagram_svg import diagram_svg
from gridresponder.hmi.diagram_views import diagram_view
from gridresponder.hmi.models import GridView
from gridresponder.hmi.pages import render_page
from gridresponder.hmi.views import grid_view

router = APIRouter(tags=["grid"])
#: A ``?hour=`` value: an hour of the day (default: the latest with measurements).
HourQuery = Annotated[int | None, Query(ge=0, le=23, description="hour (default: latest)")]


@router.get("/api/grid", response_model=GridView)
def api_grid(store: StoreDep, settings: SettingsDep, _: ApiUser, run: RunQuery = None) -> GridView:
    """Bus voltages of every hour so far and the latest hour's list."""
    return grid_view(store, resolve_run(store, run), settings)


@router.get("/api/diagram", response_model=DiagramView)
def api_diagram(
    store: StoreDep,
    settings: SettingsDep,
    _: ApiUser,
    run: RunQuery = None,
    hour: HourQuery = None,
) -> DiagramView:
    """The one-line diagram of an hour: buses, branches (with state), devices."""
    return diagram_view(store, resolve_run(store, run), settings, hour)


@router.get("/grid", response_class=HTMLResponse)
def grid_page(
    request: Request,
    store: StoreDep,
    settings: SettingsDep,
    session: PageUser,
    run: RunQuery = None,
    hour: HourQuery = None,
) -> HTMLResponse:
    """The grid page: one-line diagram of the hour, devices, voltages over the day."""
    info = resolve_run(store, run)
    view = grid_view(store, info, settings)
    diagram = diagram_view(store, info, settings, hour)
    ctx = {
        "view": view,
        "diagram": diagram,
        "diagram_svg": diagram_svg(diagram) if diagram.buses else None,
        "chart": heatmap_svg(view) if view.hours else None,
        "pinned_hour": hour,
    }
    return render_page(request, "grid.html", session, info, ctx)
