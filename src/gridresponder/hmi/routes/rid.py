"""RID tables: device roles and control-support groups."""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import HTMLResponse

from gridresponder.hmi.deps import ApiUser, PageUser, RunQuery, StoreDep, resolve_run
from gridresponder.hmi.models import RidView
from gridresponder.hmi.pages import render_page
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
    return render_page(request, "rid.html", session, info, {"view": rid_view(store, info)})
