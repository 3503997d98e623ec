"""Overview page, run status banner, runs list and health check."""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import HTMLResponse

from gridresponder.hmi.deps import ApiUser, PageUser, RunQuery, SettingsDep, StoreDep, resolve_run
from gridresponder.hmi.models import RunOut, StatusOut
from gridresponder.hmi.pages import render_page
from gridresponder.hmi.plan_views import plans_view
from gridresponder.hmi.views import (
    alerts_view,
    assessment_view,
    run_out,
    status_view,
)

router = APIRouter(tags=["overview"])


@router.get("/healthz")
async def healthz() -> dict[str, bool]:
    """Liveness (no login needed, no data; on the event loop, so busy threads cannot delay it)."""
    return {"ok": True}


@router.get("/api/status", response_model=StatusOut)
def api_status(
    store: StoreDep, settings: SettingsDep, _: ApiUser, run: RunQuery = None
) -> StatusOut:
    """Where the run is and how the grid is."""
    return status_view(store, resolve_run(store, run), settings)


@router.get("/api/runs", response_model=list[RunOut])
def api_runs(store: StoreDep, _: ApiUser) -> list[RunOut]:
    """Every run, newest first."""
    return [r for r in (run_out(x) for x in store.runs()) if r is not None]


@router.get("/", response_class=HTMLResponse)
def overview_page(
    request: Request, store: StoreDep, session: PageUser, run: RunQuery = None
) -> HTMLResponse:
    """The operator's overview: assessment, latest alerts, the plan waiting for a decision."""
    info = resolve_run(store, run)
    ctx = {
        "alerts": alerts_view(store, info, limit=5).alerts,
        "assessment": assessment_view(store, info),
        "plans": plans_view(store, info),
        "runs": store.runs()[:20],
    }
    return render_page(request, "overview.html", session, info, ctx)
