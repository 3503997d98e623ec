"""The API's own documentation, behind login: ``/api/docs``, ``/api/redoc``, ``/api/openapi.json``.

The page is rendered on the server from the OpenAPI schema (no Swagger UI bundle: it would
need a CDN and inline script, which the CSP forbids).
"""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request
from fastapi.responses import HTMLResponse, JSONResponse, RedirectResponse

from gridresponder.hmi.deps import ApiUser, PageUser
from gridresponder.hmi.pages import render_page

router = APIRouter(tags=["docs"], include_in_schema=False)
_METHODS = ("get", "post", "put", "patch", "delete")


def operations(schema: dict[str, Any]) -> list[dict[str, Any]]:
    """One row per operation of an OpenAPI schema: method, path, summary, parameters."""
    rows = []
    for path, item in schema.get("paths", {}).items():
        for method in _METHODS:
            op = item.get(method)
            if op is None:
                continue
            params = [
                {
                    "name": p.get("name", "?"),
                    "where": p.get("in", "?"),
                    "required": bool(p.get("required")),
                    "type": _type_of(p.get("schema", {})),
                }
                for p in op.get("parameters", [])
                if p.get("in") != "cookie"
            ]
            body: dict[str, Any] = op.get("requestBody", {}).get("content", {})
            first: dict[str, Any] = next(iter(body.values()), {})
            body_schema: dict[str, Any] = first.get("schema", {})
            rows.append(
                {
                    "method": method.upper(),
                    "path": path,
                    "summary": op.get("summary", ""),
                    "description": op.get("description", ""),
                    "params": params,
                    "body": _type_of(body_schema) if body else "",
                    "responses": sorted(op.get("responses", {})),
                }
            )
    return rows


def _type_of(schema: dict[str, Any]) -> str:
    if "$ref" in schema:
        return str(schema["$ref"]).rsplit("/", 1)[-1]
    if "anyOf" in schema:
        return " | ".join(_type_of(s) for s in schema["anyOf"])
    kind = str(schema.get("type", "any"))
    bounds = [f"{k} {schema[k]}" for k in ("minimum", "maximum", "exclusiveMinimum") if k in schema]
    return kind + (f" ({', '.join(bounds)})" if bounds else "")


@router.get("/api/openapi.json")
def openapi_json(request: Request, _: ApiUser) -> JSONResponse:
    """The OpenAPI schema (logged-in operators only)."""
    return JSONResponse(request.app.openapi())


@router.get("/api/docs", response_class=HTMLResponse)
def docs_page(request: Request, session: PageUser) -> HTMLResponse:
    """The API reference page (logged-in operators only)."""
    schema = request.app.openapi()
    ctx = {"info": schema.get("info", {}), "ops": operations(schema)}
    return render_page(request, "api_docs.html", session, None, ctx)


@router.get("/api/redoc")
def redoc_page(_: PageUser) -> RedirectResponse:
    """The same reference (there is one API page)."""
    return RedirectResponse("/api/docs", status_code=303)
