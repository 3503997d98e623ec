"""Server-side page rendering shared by the routers."""

from __future__ import annotations

from typing import Any

from fastapi import Request
from fastapi.responses import HTMLResponse
from fastapi.templating import Jinja2Templates

from gridresponder.hmi.config import HmiSettings
from gridresponder.hmi.views import status_view
from gridresponder.respond.events import RunInfo, SessionInfo
from gridresponder.respond.store import EventStore

NAV = (
    ("/", "Overview"),
    ("/grid", "Grid"),
    ("/cyber", "Cyber"),
    ("/alerts", "Alerts"),
    ("/assessment", "Assessment"),
    ("/rid", "RID"),
    ("/recommendations", "Recommendations"),
    ("/timeline", "Timeline"),
)


def render_page(
    request: Request,
    template: str,
    session: SessionInfo | None,
    run: RunInfo | None,
    context: dict[str, Any],
    status_code: int = 200,
) -> HTMLResponse:
    """Render a page with the layout's banner (run status), navigation and CSRF token."""
    store: EventStore = request.app.state.store
    settings: HmiSettings = request.app.state.settings
    templates: Jinja2Templates = request.app.state.templates
    ctx = {
        "session": session,
        "csrf": session.csrf if session is not None else "",
        "path": request.url.path,
        "nav": NAV,
        "run": run,
        "status": status_view(store, run, settings) if session is not None else None,
        "settings": settings,
        **context,
    }
    return templates.TemplateResponse(request, template, ctx, status_code=status_code)
