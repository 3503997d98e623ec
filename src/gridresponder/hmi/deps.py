"""Typed FastAPI dependencies: the store, the operator session, CSRF checks, forms.

An unauthenticated API request gets 401; an unauthenticated page request a redirect to
``/login`` (:class:`LoginRequiredError`). A state-changing request must carry the session's
CSRF token (form field ``csrf_token`` or header ``X-CSRF-Token``), compared in constant time
with the one stored server-side for the session, and must not come from another origin
(``Origin``/``Referer``/``Sec-Fetch-Site``): both checks, or 403.
"""

from __future__ import annotations

import hashlib
import hmac
import ipaddress
from typing import Annotated
from urllib.parse import parse_qs, urlsplit

from fastapi import Depends, HTTPException, Query, Request

from gridresponder.hmi.config import (
    CSRF_FIELD,
    CSRF_HEADER,
    MAX_ID,
    SESSION_COOKIE,
    HmiSettings,
)
from gridresponder.respond.events import RunInfo, SessionInfo
from gridresponder.respond.store import EventStore


class LoginRequiredError(Exception):
    """A page needs a logged-in operator (handled as a redirect to ``/login``)."""

    def __init__(self, next_path: str = "/") -> None:
        super().__init__(next_path)
        self.next_path = next_path


def get_store(request: Request) -> EventStore:
    """The app's event store (one connection per worker thread)."""
    store: EventStore = request.app.state.store
    return store


def get_settings(request: Request) -> HmiSettings:
    """The app's settings."""
    settings: HmiSettings = request.app.state.settings
    return settings


StoreDep = Annotated[EventStore, Depends(get_store)]
SettingsDep = Annotated[HmiSettings, Depends(get_settings)]


def sign_token(secret: bytes, token: str) -> str:
    """Cookie value for a session token: ``token.mac`` (HMAC-SHA256 with the app secret)."""
    mac = hmac.new(secret, token.encode(), hashlib.sha256).hexdigest()[:32]
    return f"{token}.{mac}"


def unsign_token(secret: bytes, value: str) -> str | None:
    """The session token of a cookie value, or None if the MAC does not match."""
    token, _, mac = value.rpartition(".")
    if not token or not hmac.compare_digest(sign_token(secret, token), value):
        return None
    return token


def session_token(request: Request) -> str | None:
    """The verified session token of the request's cookie (None if absent or forged)."""
    value = request.cookies.get(SESSION_COOKIE)
    return None if not value else unsign_token(request.app.state.secret, value)


def optional_session(request: Request, store: StoreDep) -> SessionInfo | None:
    """The request's live session, if any."""
    token = session_token(request)
    return None if token is None else store.session(token)


OptSession = Annotated[SessionInfo | None, Depends(optional_session)]


def api_user(session: OptSession) -> SessionInfo:
    """The logged-in operator of an API request (401 otherwise)."""
    if session is None:
        raise HTTPException(status_code=401, detail="login required")
    return session


def page_user(request: Request, session: OptSession) -> SessionInfo:
    """The logged-in operator of a page request (redirect to /login otherwise)."""
    if session is None:
        nxt = request.url.path if request.method == "GET" else "/"
        if request.method == "GET" and request.url.query:
            nxt += "?" + request.url.query
        raise LoginRequiredError(nxt)
    return session


ApiUser = Annotated[SessionInfo, Depends(api_user)]
PageUser = Annotated[SessionInfo, Depends(page_user)]


def check_origin(request: Request) -> None:
    """403 if a state-changing request comes from another site."""
    if request.headers.get("sec-fetch-site", "same-origin") not in ("same-origin", "none"):
        raise HTTPException(status_code=403, detail="cross-site request refused")
    origin = request.headers.get("origin") or request.headers.get("referer")
    if origin is not None and urlsplit(origin).netloc != request.headers.get("host"):
        raise HTTPException(status_code=403, detail="cross-origin request refused")


def check_csrf(request: Request, session: SessionInfo, token: str | None) -> None:
    """403 unless ``token`` is the session's CSRF token and the request is same-origin."""
    if not token or not hmac.compare_digest(token.encode(), session.csrf.encode()):
        raise HTTPException(status_code=403, detail="missing or wrong CSRF token")
    check_origin(request)


async def read_form(request: Request) -> dict[str, str]:
    """Parse an ``application/x-www-form-urlencoded`` body (first value of each field).

    Raises:
        HTTPException: 415 for another content type, 413 for a body over the limit,
            400 for an undecodable body.
    """
    ctype = request.headers.get("content-type", "").split(";")[0].strip().lower()
    if ctype != "application/x-www-form-urlencoded":
        raise HTTPException(status_code=415, detail="expected an urlencoded form")
    limit = get_settings(request).max_body_bytes
    body = b""
    async for chunk in request.stream():
        body += chunk
        if len(body) > limit:
            raise HTTPException(status_code=413, detail=f"form over {limit} bytes")
    try:
        fields = parse_qs(body.decode("utf-8"), keep_blank_values=True, max_num_fields=50)
    except (UnicodeDecodeError, ValueError) as exc:
        raise HTTPException(status_code=400, detail=f"malformed form: {exc}") from None
    return {k: v[0] for k, v in fields.items()}


FormDep = Annotated[dict[str, str], Depends(read_form)]


def api_csrf_user(request: Request, user: ApiUser) -> SessionInfo:
    """A logged-in operator whose API request carries the ``X-CSRF-Token`` header."""
    check_csrf(request, user, request.headers.get(CSRF_HEADER))
    return user


async def page_csrf_form(request: Request, user: PageUser) -> tuple[SessionInfo, dict[str, str]]:
    """A logged-in operator's form post with a valid CSRF token; returns (session, form)."""
    form = await read_form(request)
    check_csrf(request, user, form.get(CSRF_FIELD) or request.headers.get(CSRF_HEADER))
    return user, form


ApiCsrfUser = Annotated[SessionInfo, Depends(api_csrf_user)]
PageCsrfForm = Annotated[tuple[SessionInfo, dict[str, str]], Depends(page_csrf_form)]


#: A ``?run=`` query value: a run id in 1..2^63-1 (422 outside), or absent for the newest.
RunQuery = Annotated[int | None, Query(ge=1, le=MAX_ID, description="run id (default: newest)")]
#: A ``?after=`` event cursor: 0..2^63-1 (422 outside).
CursorQuery = Annotated[int, Query(ge=0, le=MAX_ID, description="only events with a larger id")]


def bounded_path_ids(request: Request) -> None:
    """404 for an integer path value (an id) outside 1..2^63-1, before it reaches SQLite.

    An app-wide dependency: every route's integer path parameters are ids.
    """
    for name, raw in request.path_params.items():
        text = str(raw)
        if text.lstrip("+-").isdigit() and not 1 <= int(text) <= MAX_ID:
            raise HTTPException(status_code=404, detail=f"no such {name}: {text}")


def client_key(request: Request) -> str:
    """The client address a login is throttled by (an IPv6 client by its /64 network)."""
    host = request.client.host if request.client else ""
    try:
        addr = ipaddress.ip_address(host)
    except ValueError:
        return host or "unknown"
    if isinstance(addr, ipaddress.IPv6Address):
        if addr.ipv4_mapped is not None:
            return str(addr.ipv4_mapped)
        return str(ipaddress.ip_network(f"{addr}/64", strict=False))
    return str(addr)


def resolve_run(store: EventStore, run: int | None) -> RunInfo | None:
    """The requested run, or the newest one when ``run`` is None (404 if unknown)."""
    if run is None:
        return store.latest_run()
    if not 1 <= run <= MAX_ID:
        raise HTTPException(status_code=404, detail=f"no run {run}")
    try:
        return store.run(run)
    except LookupError:
        raise HTTPException(status_code=404, detail=f"no run {run}") from None
