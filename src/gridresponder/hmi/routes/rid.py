"""RID: device roles, control-support groups and the report's details, as tables."""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import HTMLResponse

from gridresponder.hmi.deps import ApiUser, PageUser, RunQuery, StoreDep, resolve_run
from gridresponder.hmi.models import RidView
from gridresponder.hmi.pages import render_page
from gridresponder.hmi.rid_heatmap import sensitivity_svg
from gridresponder.hmi.rid_views import rid_matrix_svg, rid_tables
from gridresponder.hmi.views import rid_view

router = APIRouter(tags=["rid"])


@router.get("/api/rid", response_model=RidView)
def api_rid(store: StoreDep, _: ApiUser, run: RunQuery = None) -> RidView:
    """The latest RID result."""
    return rid_view(store, resolve_run(store, run))


@router.get("/rid", response_class=HTMLResponse)
def rid_page(
    request: Request, store: StoreDep, session: PageUser, run: RunQuery = None
) -> HTMLResponse:
    """The RID page."""
    info = resolve_run(store, run)
    ev = None if info is None else store.latest(info.id, "rid")
    payload = ev.payload if ev is not None else {}
    tables = rid_tables(payload)
    ctx = {
        "view": rid_view(store, info),
        "t": tables,
        "matrix": rid_matrix_svg(tables),
        "sensitivity": sensitivity_svg(payload),
    }
    return render_page(request, "rid.html", session, info, ctx)
