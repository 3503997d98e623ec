"""Pure ASGI middleware of the HMI (safe with streaming responses).

* :class:`SecurityHeaders`: CSP (no ``unsafe-eval``, no inline script or style) and friends
  on every response.
* :class:`AllowedHosts`: a request whose ``Host`` is not one of the HMI's names gets 400
  (stops DNS rebinding: a foreign page resolving its own name to this server).
* :class:`BodyLimit`: a request body of any content type over the limit gets 413, checked on
  ``Content-Length`` before the app runs and counted while the body streams in (chunked).
"""

from __future__ import annotations

import json
import logging

from starlette.datastructures import Headers
from starlette.exceptions import HTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

logger = logging.getLogger(__name__)

CSP = (
    "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data:; "
    "connect-src 'self'; font-src 'self'; object-src 'none'; base-uri 'none'; "
    "frame-ancestors 'none'; form-action 'self'"
)
_HEADERS = [
    (b"content-security-policy", CSP.encode()),
    (b"x-content-type-options", b"nosniff"),
    (b"x-frame-options", b"DENY"),
    (b"referrer-policy", b"same-origin"),
    (b"cross-origin-opener-policy", b"same-origin"),
]


async def _refuse(send: Send, status: int, detail: str) -> None:
    body = json.dumps({"detail": detail}).encode()
    headers = [
        (b"content-type", b"application/json"),
        (b"content-length", str(len(body)).encode()),
        (b"connection", b"close"),
    ]
    await send({"type": "http.response.start", "status": status, "headers": headers})
    await send({"type": "http.response.body", "body": body})


class SecurityHeaders:
    """Add CSP, ``nosniff``, ``DENY`` framing and a same-origin referrer to every response."""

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


def request_host(header: str) -> str:
    """The host part of a ``Host`` header (lower case, no port, IPv6 kept in brackets)."""
    value = header.strip().lower()
    if value.startswith("["):
        end = value.find("]")
        return value if end < 0 else value[: end + 1]
    name, sep, port = value.rpartition(":")
    host = name if sep and port.isdigit() else value
    return host.rstrip(".")


class AllowedHosts:
    """Refuse (400) an HTTP or WebSocket request whose ``Host`` is not an allowed name.

    Args:
        app: the wrapped app.
        names: allowed host names as :func:`~gridresponder.hmi.config.host_key` spells them
            (``"*"``: any).
    """

    def __init__(self, app: ASGIApp, names: frozenset[str]) -> None:
        self.app = app
        self.names = names

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        """Check the Host header, then pass the request on."""
        if scope["type"] not in ("http", "websocket") or "*" in self.names:
            await self.app(scope, receive, send)
            return
        host = request_host(Headers(scope=scope).get("host", ""))
        if host in self.names:
            await self.app(scope, receive, send)
            return
        logger.info("refused a request for host %r", host)
        if scope["type"] == "websocket":
            await send({"type": "websocket.close", "code": 1008})
            return
        await _refuse(send, 400, "host not allowed")


class BodyTooLargeError(HTTPException):
    """A request body ran over the limit while it streamed in (answered with 413)."""

    def __init__(self, max_bytes: int) -> None:
        super().__init__(status_code=413, detail=f"request body over {max_bytes} bytes")


class BodyLimit:
    """Refuse (413) a request body over ``max_bytes``, whatever its content type.

    A ``Content-Length`` over the limit is refused before the app runs (nothing is read; an
    invalid one gets 400). A body without one (chunked) is counted as it is received; the
    chunk that crosses the limit raises :class:`BodyTooLargeError` in whoever reads it, which
    the app's handlers turn into 413.
    """

    def __init__(self, app: ASGIApp, max_bytes: int) -> None:
        self.app = app
        self.max_bytes = max_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        """Check the declared length, then count the body as the app reads it."""
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        declared = Headers(scope=scope).get("content-length")
        if declared is not None:
            if not declared.strip().isdigit():
                await _refuse(send, 400, "invalid Content-Length")
                return
            if int(declared) > self.max_bytes:
                await _refuse(send, 413, f"request body over {self.max_bytes} bytes")
                return
        seen_bytes = 0

        async def counted_receive() -> Message:
            nonlocal seen_bytes
            message = await receive()
            if message["type"] == "http.request":
                seen_bytes += len(message.get("body", b""))
                if seen_bytes > self.max_bytes:
                    raise BodyTooLargeError(self.max_bytes)
            return message

        await self.app(scope, counted_receive, send)
