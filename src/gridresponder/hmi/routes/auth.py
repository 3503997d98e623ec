"""Operator login and logout (pages and JSON)."""

from __future__ import annotations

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
    read_form,
    session_token,
    sign_token,
)
from gridresponder.hmi.models import LoginIn, SessionOut
from gridresponder.hmi.pages import render_page
from gridresponder.respond.events import SessionInfo
from gridresponder.respond.store import EventStore

router = APIRouter(tags=["auth"])
_BAD_LOGIN = "invalid user name or password"


def _safe_next(nxt: str | None) -> str:
    """Only local paths (no open redirect)."""
    if not nxt or not nxt.startswith("/") or nxt.startswith("//") or "\\" in nxt:
        return "/"
    return nxt


async def _login(
    request: Request, store: EventStore, settings: HmiSettings, name: str, password: str
) -> tuple[str, SessionInfo] | None:
    ok = await run_in_threadpool(store.verify_user, name, password)
    if not ok:
        return None
    token, sess = await run_in_threadpool(store.create_session, name, settings.session_ttl_s)
    return sign_token(request.app.state.secret, token), sess


def _set_cookie(response: Response, value: str, settings: HmiSettings) -> None:
    response.set_cookie(
        SESSION_COOKIE, value, max_age=int(settings.session_ttl_s), httponly=True,
        samesite="strict", secure=settings.cookie_secure, path="/",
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
    got = await _login(request, store, settings, form.get("username", ""), form.get("password", ""))
    if got is None:
        ctx = {"next": nxt, "error": _BAD_LOGIN}
        return render_page(request, "login.html", None, None, ctx, status_code=401)
    response = RedirectResponse(nxt, status_code=303)
    _set_cookie(response, got[0], settings)
    return response


@router.post("/logout")
def logout_form(request: Request, store: StoreDep, _: PageCsrfForm) -> RedirectResponse:
    """End the session."""
    token = session_token(request)
    if token is not None:
        store.delete_session(token)
    response = RedirectResponse("/login", status_code=303)
    response.delete_cookie(SESSION_COOKIE, path="/")
    return response


@router.post("/api/auth/login", response_model=SessionOut)
async def api_login(
    request: Request, response: Response, store: StoreDep, settings: SettingsDep, body: LoginIn
) -> SessionOut:
    """JSON login: sets the session cookie and returns the CSRF token."""
    check_origin(request)
    got = await _login(request, store, settings, body.username, body.password)
    if got is None:
        raise HTTPException(status_code=401, detail=_BAD_LOGIN)
    _set_cookie(response, got[0], settings)
    return SessionOut(user=got[1].user, csrf_token=got[1].csrf, expires=got[1].expires)


@router.post("/api/auth/logout", status_code=204)
def api_logout(request: Request, store: StoreDep, _: ApiCsrfUser) -> Response:
    """End the session."""
    token = session_token(request)
    if token is not None:
        store.delete_session(token)
    response = Response(status_code=204)
    response.delete_cookie(SESSION_COOKIE, path="/")
    return response


@router.get("/api/auth/me", response_model=SessionOut)
def api_me(user: ApiUser) -> SessionOut:
    """The logged-in operator and the session's CSRF token."""
    return SessionOut(user=user.user, csrf_token=user.csrf, expires=user.expires)
