"""Grid view: bus-voltage heatmap (buses × hours) and the one-line list of the latest hour."""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import HTMLResponse

from gridresponder.hmi.charts import heatmap_svg
from gridresponder.hmi.deps import ApiUser, PageUser, RunQuery, SettingsDep, StoreDep, resolve_run
from gridresponder.hmi.models import GridView
from gridresponder.hmi.pages import render_page
from gridresponder.hmi.views import grid_view

router = APIRouter(tags=["grid"])


@router.get("/api/grid", response_model=GridView)
def api_grid(store: StoreDep, settings: SettingsDep, _: ApiUser, run: RunQuery = None) -> GridView:
    """Bus voltages of every hour so far and the latest hour's list."""
    return grid_view(store, resolve_run(store, run), settings)


@router.get("/grid", response_class=HTMLResponse)
def grid_page(
    request: Request,
    store: StoreDep,
    settings: SettingsDep,
    session: PageUser,
    run: RunQuery = None,
) -> HTMLResponse:
    """The grid page."""
    info = resolve_run(store, run)
    view = grid_view(store, info, settings)
    ctx = {"view": view, "chart": heatmap_svg(view) if view.hours else None}
    return render_page(request, "grid.html", session, info, ctx)
