"""The HMI application factory: :func:`create_app` (no import-time settings)."""

from __future__ import annotations

import logging
import time
from collections import Counter
from collections.abc import AsyncIterator, Callable
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Any
from urllib.parse import quote

from fastapi import Depends, FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, RedirectResponse, Response
from fastapi.staticfiles import StaticFiles
from fastapi.templating import Jinja2Templates
from starlette.exceptions import HTTPException as StarletteHTTPException

from gridresponder.errors import InputError
from gridresponder.hmi.config import HmiSettings, is_loopback
from gridresponder.hmi.deps import LoginRequiredError, bounded_path_ids
from gridresponder.hmi.login_gate import LoginGate
from gridresponder.hmi.middleware import AllowedHosts, BodyLimit, SecurityHeaders
from gridresponder.hmi.routes import ROUTERS
from gridresponder.respond.events import DecisionConflictError, NotFoundError, StoreError
from gridresponder.respond.store import EventStore

logger = logging.getLogger(__name__)

_HERE = Path(__file__).parent


def _one_line(exc: RequestValidationError) -> str:
    errs = exc.errors()
    if not errs:
        return "invalid request"
    e = errs[0]
    where = ".".join(str(p) for p in e.get("loc", ()) if p != "body") or "body"
    more = f" (+{len(errs) - 1} more)" if len(errs) > 1 else ""
    return f"{where}: {e.get('msg', 'invalid')}{more}"


def _wants_json(request: Request) -> bool:
    return request.url.path.startswith("/api/") or request.url.path == "/healthz"


def _error(request: Request, status: int, detail: str, headers: Any = None) -> Response:
    detail = " ".join(str(detail).split())
    if _wants_json(request):
        return JSONResponse({"detail": detail}, status_code=status, headers=headers)
    templates: Jinja2Templates = request.app.state.templates
    ctx = {"status_code": status, "detail": detail}
    return templates.TemplateResponse(request, "error.html", ctx, status_code=status)


def _install_handlers(app: FastAPI) -> None:
    @app.exception_handler(LoginRequiredError)
    async def _login(request: Request, exc: LoginRequiredError) -> Response:
        return RedirectResponse(f"/login?next={quote(exc.next_path, safe='/')}", 303)

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException) -> Response:
        return _error(request, exc.status_code, str(exc.detail), getattr(exc, "headers", None))

    @app.exception_handler(RequestValidationError)
    async def _invalid(request: Request, exc: RequestValidationError) -> Response:
        return _error(request, 422, _one_line(exc))

    @app.exception_handler(NotFoundError)
    async def _missing(request: Request, exc: NotFoundError) -> Response:
        return _error(request, 404, str(exc))

    @app.exception_handler(DecisionConflictError)
    async def _conflict(request: Request, exc: DecisionConflictError) -> Response:
        return _error(request, 409, str(exc))

    @app.exception_handler(InputError)
    async def _bad(request: Request, exc: InputError) -> Response:
        return _error(request, 422, str(exc))

    @app.exception_handler(StoreError)
    async def _store(request: Request, exc: StoreError) -> Response:
        logger.error("event store error: %s", exc)
        return _error(request, 503, f"event store unavailable: {exc}")

    @app.exception_handler(OverflowError)
    async def _overflow(request: Request, exc: OverflowError) -> Response:
        # the last net: an integer too large for SQLite is bad input, never a 500
        logger.warning("integer out of range in %s: %s", request.url.path, exc)
        return _error(request, 422, "a number in the request is out of range")


def plain_http_warning(settings: HmiSettings) -> str | None:
    """The warning for serving plain HTTP beyond loopback (None on loopback)."""
    if is_loopback(settings.bind_host):
        return None
    cookies = "Secure cookies are only sent over HTTPS" if settings.cookie_secure else (
        "session cookies are not Secure and travel in clear text")  # fmt: skip
    return (
        f"HMI serves plain HTTP on {settings.bind_host} beyond loopback ({cookies}): "
        "put a TLS-terminating proxy in front of it"
    )


def create_app(
    db_path: str | Path,
    *,
    secret: str | None = None,
    clock: Callable[[], float] = time.time,
    **overrides: Any,
) -> FastAPI:
    """Build the HMI over the event store at ``db_path``.

    Args:
        db_path: the SQLite event store (created if missing).
        secret: key that signs session cookies (default: the store's own random secret,
            so every worker on the same file agrees; rotating it logs everyone out).
        clock: the time for login throttling, UNIX s (injectable for tests).
        **overrides: :class:`~gridresponder.hmi.config.HmiSettings` fields, e.g.
            ``allowed_hosts=("hmi.example",)``, ``bind_host``, ``cookie_secure``,
            ``max_body_bytes``.

    Returns:
        The FastAPI app (serve it with uvicorn, or test it with ``TestClient``).

    Raises:
        InputError: a setting out of range or an invalid allowed host.
        StoreError: the event store cannot be opened.
    """
    settings = HmiSettings(db_path=Path(db_path), **overrides)
    store = EventStore.open(settings.db_path)
    warning = plain_http_warning(settings)
    if warning is not None:
        logger.warning("%s", warning)

    @asynccontextmanager
    async def lifespan(_: FastAPI) -> AsyncIterator[None]:
        yield
        store.close()

    # the docs are served by routes/docs.py, behind login
    app = FastAPI(title="GridResponder HMI", version="1", lifespan=lifespan, docs_url=None,
                  redoc_url=None, openapi_url=None,
                  dependencies=[Depends(bounded_path_ids)])  # fmt: skip
    app.state.settings = settings
    app.state.store = store
    app.state.secret = secret.encode() if secret else store.secret()
    app.state.templates = Jinja2Templates(directory=str(_HERE / "templates"))
    app.state.clock = clock
    app.state.login_gate = LoginGate(settings.login_concurrency, settings.login_queue)
    app.state.streams = 0
    app.state.streams_by_user = Counter()
    _install_handlers(app)
    for router in ROUTERS:
        app.include_router(router)
    app.mount("/static", StaticFiles(directory=str(_HERE / "static")), name="static")
    # outermost last: headers on every answer, then the Host check, then the body limit
    app.add_middleware(BodyLimit, max_bytes=settings.max_body_bytes)
    app.add_middleware(AllowedHosts, names=settings.host_names())
    app.add_middleware(SecurityHeaders)
    return app
