"""Operator login and logout (pages and JSON).

A login is throttled (:meth:`~gridresponder.respond.store_auth.OperatorsMixin.check_login`):
while the user name or the client address is locked out it gets 429 with ``Retry-After`` and
no password is checked; password checks run through the app's
:class:`~gridresponder.hmi.login_gate.LoginGate` (bounded; 503 when its queue is full).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Annotated

from fastapi import APIRouter, HTTPException, Query, Request, Response
from fastapi.responses import HTMLResponse, RedirectResponse
from starlette.concurrency import run_in_threadpool

from gridresponder.hmi.config import SESSION_COOKIE, HmiSettings
from gridresponder.hmi.deps import (
    ApiCsrfUser,
    ApiUser,
    OptSession,
    PageCsrfForm,
    SettingsDep,
    StoreDep,
    check_origin,
    client_key,
    read_form,
    session_token,
    sign_token,
)
from gridresponder.hmi.login_gate import LoginGate
from gridresponder.hmi.models import LoginIn, SessionOut
from gridresponder.hmi.pages import render_page
from gridresponder.respond.events import SessionInfo
from gridresponder.respond.passwords import MAX_PASSWORD_CHARS
from gridresponder.respond.store import EventStore

router = APIRouter(tags=["auth"])
_BAD_LOGIN = "invalid user name or password"


def _safe_next(nxt: str | None) -> str:
    """Only local paths (no open redirect)."""
    if not nxt or not nxt.startswith("/") or nxt.startswith("//") or "\\" in nxt:
        return "/"
    return nxt


def _locked_out(retry_after_s: float) -> HTTPException:
    wait_s = max(1, math.ceil(retry_after_s))
    when = f"{wait_s} s" if wait_s < 120 else f"{math.ceil(wait_s / 60)} minutes"
    return HTTPException(
        status_code=429,
        detail=f"too many failed logins; try again in {when}",
        headers={"Retry-After": str(wait_s)},
    )


async def _login(
    request: Request, store: EventStore, settings: HmiSettings, name: str, password: str
) -> tuple[str, SessionInfo]:
    """Check a login; return the signed cookie value and the new session.

    Raises:
        HTTPException: 401 wrong name or password, 429 locked out, 503 too many at once.
    """
    if not name or len(name) > 64 or len(password) > MAX_PASSWORD_CHARS:
        raise HTTPException(status_code=401, detail=_BAD_LOGIN)  # no such account can exist
    client = client_key(request)
    clock: Callable[[], float] = request.app.state.clock
    wait_s = await run_in_threadpool(store.login_retry_after_s, name, client, clock())
    if wait_s > 0:  # refused before any password work
        raise _locked_out(wait_s)
    gate: LoginGate = request.app.state.login_gate
    policy = settings.login_policy()
    result = await gate.run(lambda: store.check_login(name, password, client, policy, clock()))
    if result.retry_after_s > 0:
        raise _locked_out(result.retry_after_s)
    if not result.ok:
        raise HTTPException(status_code=401, detail=_BAD_LOGIN)
    token, sess = await run_in_threadpool(store.create_session, name, settings.session_ttl_s)
    return sign_token(request.app.state.secret, token), sess


def _set_cookie(response: Response, value: str, settings: HmiSettings) -> None:
    response.set_cookie(
        SESSION_COOKIE, value, max_age=int(settings.session_ttl_s), httponly=True,
        samesite="strict", secure=settings.cookie_secure, path="/",
    )  # fmt: skip


def _clear_cookie(response: Response, settings: HmiSettings) -> None:
    response.delete_cookie(
        SESSION_COOKIE, path="/", secure=settings.cookie_secure, httponly=True,
        samesite="strict",
    )  # fmt: skip


@router.get("/login", response_class=HTMLResponse, response_model=None)
def login_page(
    request: Request, session: OptSession, next: Annotated[str | None, Query()] = None
) -> Response:
    """The login form (already logged in: go on)."""
    if session is not None:
        return RedirectResponse(_safe_next(next), status_code=303)
    return render_page(request, "login.html", None, None, {"next": _safe_next(next)})


@router.post("/login", response_model=None)
async def login_form(request: Request, store: StoreDep, settings: SettingsDep) -> Response:
    """Check the form's user name and password; set the session cookie."""
    check_origin(request)
    form = await read_form(request)
    nxt = _safe_next(form.get("next"))
    try:
        got = await _login(
            request, store, settings, form.get("username", ""), form.get("password", "")
        )
    except HTTPException as exc:
        ctx = {"next": nxt, "error": exc.detail}
        page = render_page(request, "login.html", None, None, ctx, status_code=exc.status_code)
        page.headers.update(exc.headers or {})
        return page
    response = RedirectResponse(nxt, status_code=303)
    _set_cookie(response, got[0], settings)
    return response


@router.post("/logout")
def logout_form(
    request: Request, store: StoreDep, settings: SettingsDep, _: PageCsrfForm
) -> RedirectResponse:
    """End the session."""
    token = session_token(request)
    if token is not None:
        store.delete_session(token)
    response = RedirectResponse("/login", status_code=303)
    _clear_cookie(response, settings)
    return response


@router.post("/api/auth/login", response_model=SessionOut)
async def api_login(
    request: Request, response: Response, store: StoreDep, settings: SettingsDep, body: LoginIn
) -> SessionOut:
    """JSON login: sets the session cookie and returns the CSRF token (429 when locked out)."""
    check_origin(request)
    got = await _login(request, store, settings, body.username, body.password)
    _set_cookie(response, got[0], settings)
    return SessionOut(user=got[1].user, csrf_token=got[1].csrf, expires=got[1].expires)


@router.post("/api/auth/logout", status_code=204)
def api_logout(
    request: Request, store: StoreDep, settings: SettingsDep, _: ApiCsrfUser
) -> Response:
    """End the session."""
    token = session_token(request)
    if token is not None:
        store.delete_session(token)
    response = Response(status_code=204)
    _clear_cookie(response, settings)
    return response


@router.get("/api/auth/me", response_model=SessionOut)
def api_me(user: ApiUser) -> SessionOut:
    """The logged-in operator and the session's CSRF token."""
    return SessionOut(user=user.user, csrf_token=user.csrf, expires=user.expires)
