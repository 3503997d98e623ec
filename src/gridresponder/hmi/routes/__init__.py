"""One router per resource (pages and their JSON API side by side)."""

from __future__ import annotations

from fastapi import APIRouter

from gridresponder.hmi.routes import (
    alerts,
    assessment,
    auth,
    cyber,
    docs,
    events,
    grid,
    overview,
    plans,
    rid,
    timeline,
)

ROUTERS: tuple[APIRouter, ...] = (
    auth.router,
    overview.router,
    grid.router,
    cyber.router,
    alerts.router,
    assessment.router,
    rid.router,
    plans.router,
    timeline.router,
    events.router,
    docs.router,
)
