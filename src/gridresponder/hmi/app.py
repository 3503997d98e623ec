"""The HMI application factory: :func:`create_app` (no import-time settings)."""

from __future__ import annotations

import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from importlib import resources
from pathlib import Path
from typing import Any
from urllib.parse import quote

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, JSONResponse, RedirectResponse, Response
from fastapi.staticfiles import StaticFiles
from fastapi.templating import Jinja2Templates
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from gridresponder.errors import InputError
from gridresponder.hmi.config import HmiSettings
from gridresponder.hmi.deps import LoginRequiredError
from gridresponder.hmi.routes import ROUTERS
from gridresponder.respond.events import DecisionConflictError, NotFoundError, StoreError
from gridresponder.respond.store import EventStore

logger = logging.getLogger(__name__)

_HERE = Path(__file__).parent
_CSP = (
    "default-src 'self'; script-src 'self' 'unsafe-eval'; style-src 'self' 'unsafe-inline'; "
    "img-src 'self' data:; connect-src 'self'; frame-ancestors 'none'; form-action 'self'"
)
_HEADERS = [
    (b"content-security-policy", _CSP.encode()),
    (b"x-content-type-options", b"nosniff"),
    (b"x-frame-options", b"DENY"),
    (b"referrer-policy", b"same-origin"),
]


class SecurityHeaders:
    """Pure ASGI middleware adding CSP and friends (safe with streaming responses)."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        """Add the headers to every HTTP response."""
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return

        async def send_with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                message["headers"] = [*message.get("headers", []), *_HEADERS]
            await send(message)

        await self.app(scope, receive, send_with_headers)


def plotly_js_path() -> Path:
    """The plotly.min.js bundled with the plotly Python package (served locally, no CDN)."""
    return Path(str(resources.files("plotly") / "package_data" / "plotly.min.js"))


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


def create_app(db_path: str | Path, *, secret: str | None = None, **overrides: Any) -> FastAPI:
    """Build the HMI over the event store at ``db_path``.

    Args:
        db_path: the SQLite event store (created if missing).
        secret: key that signs session cookies (default: the store's own random secret,
            so every worker on the same file agrees; rotating it logs everyone out).
        **overrides: :class:`~gridresponder.hmi.config.HmiSettings` fields.

    Returns:
        The FastAPI app (serve it with uvicorn, or test it with ``TestClient``).
    """
    settings = HmiSettings(db_path=Path(db_path), **overrides)
    store = EventStore.open(settings.db_path)

    @asynccontextmanager
    async def lifespan(_: FastAPI) -> AsyncIterator[None]:
        yield
        store.close()

    app = FastAPI(title="GridResponder HMI", version="1", lifespan=lifespan, docs_url="/api/docs",
                  redoc_url=None, openapi_url="/api/openapi.json")  # fmt: skip
    app.state.settings = settings
    app.state.store = store
    app.state.secret = secret.encode() if secret else store.secret()
    app.state.templates = Jinja2Templates(directory=str(_HERE / "templates"))
    app.state.streams = 0
    _install_handlers(app)
    for router in ROUTERS:
        app.include_router(router)

    plotly_js = plotly_js_path()

    @app.get("/static/plotly.min.js", include_in_schema=False)
    def _plotly() -> FileResponse:
        return FileResponse(plotly_js, media_type="text/javascript",
                            headers={"cache-control": "public, max-age=86400"})  # fmt: skip

    app.mount("/static", StaticFiles(directory=str(_HERE / "static")), name="static")
    app.add_middleware(SecurityHeaders)
    return app
