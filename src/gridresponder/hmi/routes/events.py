"""Events: JSON list and the live server-sent event stream.

``GET /api/events/stream?after=ID`` sends every event with id > ID (or > ``Last-Event-ID``)
as ``id: N`` / ``data: {event JSON}``, a ``: ping`` comment on idle, and closes after
``max_s`` seconds (at most ``HmiSettings.sse_max_s``); browsers reconnect by themselves.
Streams are capped per worker (``sse_max_streams``, then 503) and per operator
(``sse_max_streams_per_user``, then 429), so one operator cannot lock the others out.
"""

from __future__ import annotations

import json
import time
from collections import Counter
from collections.abc import AsyncIterator, Callable
from typing import Annotated

import anyio
from fastapi import APIRouter, HTTPException, Query, Request
from fastapi.responses import StreamingResponse
from starlette.types import Receive, Scope, Send

from gridresponder.hmi.config import MAX_ID
from gridresponder.hmi.deps import ApiUser, CursorQuery, RunQuery, SettingsDep, StoreDep
from gridresponder.hmi.models import EventOut
from gridresponder.respond.events import EVENT_KINDS, Event

router = APIRouter(tags=["events"])


def event_out(ev: Event) -> EventOut:
    """API model of an event."""
    return EventOut(id=ev.id, run_id=ev.run_id, hour=ev.hour, kind=ev.kind, payload=ev.payload,
                    ts=ev.ts)  # fmt: skip


class _CountedStream(StreamingResponse):
    """A stream that releases its slot when the response ends, however it ends."""

    def __init__(self, content: AsyncIterator[str], release: Callable[[], None]) -> None:
        headers = {"cache-control": "no-cache", "x-accel-buffering": "no"}
        super().__init__(content, media_type="text/event-stream", headers=headers)
        self._release = release

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        try:
            await super().__call__(scope, receive, send)
        finally:
            self._release()


@router.get("/api/events", response_model=list[EventOut])
def api_events(
    store: StoreDep,
    _: ApiUser,
    run: RunQuery = None,
    after: CursorQuery = 0,
    limit: Annotated[int, Query(ge=1, le=1000)] = 200,
    kind: str | None = None,
) -> list[EventOut]:
    """Events with id > ``after`` (optionally of one run and one kind), oldest first."""
    if kind is not None and kind not in EVENT_KINDS:
        raise HTTPException(status_code=422, detail=f"kind: must be one of {EVENT_KINDS}")
    evs = store.events_since(run, after, limit=limit)
    return [event_out(e) for e in evs if kind is None or e.kind == kind]


@router.get("/api/events/stream")
async def api_stream(
    request: Request,
    store: StoreDep,
    settings: SettingsDep,
    user: ApiUser,
    run: RunQuery = None,
    after: CursorQuery = 0,
    max_s: Annotated[float | None, Query(gt=0)] = None,
) -> StreamingResponse:
    """Server-sent events (bounded in time and in concurrent streams, with heartbeat)."""
    last_id = request.headers.get("last-event-id", "").strip()
    cursor = int(last_id) if last_id.isdigit() and int(last_id) <= MAX_ID else after
    duration = min(max_s or settings.sse_max_s, settings.sse_max_s)
    state = request.app.state
    per_user: Counter[str] = state.streams_by_user
    if state.streams >= settings.sse_max_streams:
        raise HTTPException(status_code=503, detail="too many event streams; retry later")
    if per_user[user.user] >= settings.sse_max_streams_per_user:
        raise HTTPException(
            status_code=429,
            detail=f"at most {settings.sse_max_streams_per_user} event streams per operator",
            headers={"Retry-After": "5"},
        )
    state.streams += 1
    per_user[user.user] += 1

    def release() -> None:
        state.streams -= 1
        per_user[user.user] -= 1
        if per_user[user.user] <= 0:
            del per_user[user.user]

    async def stream() -> AsyncIterator[str]:
        nonlocal cursor
        yield "retry: 2000\n\n"
        start = beat = time.monotonic()
        while time.monotonic() - start < duration:
            evs = await anyio.to_thread.run_sync(store.events_since, run, cursor)
            for ev in evs:
                cursor = ev.id
                data = json.dumps(event_out(ev).model_dump(), separators=(",", ":"))
                yield f"id: {ev.id}\ndata: {data}\n\n"
            now = time.monotonic()
            if evs:
                beat = now
            elif now - beat >= settings.sse_heartbeat_s:
                beat = now
                yield ": ping\n\n"
            if not evs:
                if await request.is_disconnected():
                    break
                await anyio.sleep(settings.sse_poll_s)

    return _CountedStream(stream(), release)
