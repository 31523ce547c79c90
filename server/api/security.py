"""What makes the server safe to expose on a network: API token, CORS and request body limits.

Installed by :func:`install_security` (from :func:`server.main.create_app`), as pure ASGI
middleware so that the same checks hold for HTTP and for the WebSocket ``/api/events``:

- **API token** (``COBOT_API_TOKEN``): when set, every request under ``/api`` except
  ``/api/health`` must carry it as ``Authorization: Bearer <token>``. Browsers cannot set
  headers on a WebSocket or an ``<img src>`` (camera stream, frames, heat maps), so the query
  parameter ``?access_token=<token>`` is accepted too (and blanked in uvicorn's log). Without
  it: HTTP 401 with ``{"detail": ...}`` and ``WWW-Authenticate: Bearer``; a WebSocket is
  accepted and closed at once with code 4401 (which a browser's ``CloseEvent`` shows, unlike a
  refused handshake). The
  page itself (``/``, its static files), ``/docs`` and ``/openapi.json`` stay open, so the UI can
  load and ask for the token.
- **CORS** (``COBOT_CORS_ORIGINS``): no other site's page may call the API unless its origin is
  listed.
- **Body limits** (``COBOT_MAX_BODY_BYTES``): a larger request body is refused with 413, by its
  ``Content-Length`` before the route runs, or while it streams when it has none. Routes that
  take files (the archive import) have larger limits of their own.
"""

from __future__ import annotations

import logging
import re
import secrets
from collections.abc import Mapping
from typing import Any
from urllib.parse import parse_qsl

from fastapi import FastAPI
from starlette.datastructures import Headers
from starlette.middleware.cors import CORSMiddleware
from starlette.responses import JSONResponse
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from server.api.openapi import extend_openapi
from server.api.routes import archive as archive_routes
from server.core.config import Settings

log = logging.getLogger(__name__)

API_PREFIX = "/api"
OPEN_PATHS = frozenset({"/api/health"})
"""Paths under ``/api`` that answer without the token."""
TOKEN_QUERY_PARAMETER = "access_token"
WEBSOCKET_UNAUTHORIZED = 4401
"""Close code of a WebSocket without the token (4000-4999: the application's own; 401 as in HTTP)."""

_NO_TOKEN = ("this server requires its API token (COBOT_API_TOKEN): send the header "
             f"'Authorization: Bearer <token>', or add ?{TOKEN_QUERY_PARAMETER}=<token> to the URL "
             "where a browser cannot set headers (WebSocket, images)")
_WRONG_TOKEN = ("the API token is wrong: send the server's COBOT_API_TOKEN, as "
                f"'Authorization: Bearer <token>' or ?{TOKEN_QUERY_PARAMETER}=<token>")
_WRONG_SCHEME = "the Authorization header must be 'Bearer <token>', with the server's COBOT_API_TOKEN"
# A WebSocket close reason is at most 123 bytes: the same two cases, shorter.
_WEBSOCKET_NO_TOKEN = ("this server requires its API token (COBOT_API_TOKEN): "
                       f"add ?{TOKEN_QUERY_PARAMETER}=<token>")
_WEBSOCKET_WRONG_TOKEN = ("the API token is wrong: "
                          f"add ?{TOKEN_QUERY_PARAMETER}=<the server's COBOT_API_TOKEN>")


def large_body_limits() -> dict[str, int]:
    """Paths whose bodies may exceed ``COBOT_MAX_BODY_BYTES``, with their own limits."""
    return {f"{API_PREFIX}/demonstrations/import": archive_routes.MAX_UPLOAD_BYTES}


def _route_path(scope: Scope) -> str:
    """The path the application routes on: behind a proxy with a root path, without it."""
    path, root = scope["path"], scope.get("root_path", "")
    return path[len(root):] if root and path.startswith(root) else path


# -- API token ---------------------------------------------------------------------------------


class TokenAuthMiddleware:
    """Refuses requests under ``/api`` (but :data:`OPEN_PATHS`) without the API token."""

    def __init__(self, app: ASGIApp, token: str) -> None:
        self.app = app
        self._token = token.encode()

    def _refusal(self, scope: Scope) -> tuple[str, str | None] | None:
        """Why the request may not pass: a message saying what to send and the RFC 6750 error
        code (``None`` when no token was sent at all); ``None`` when it may."""
        header = Headers(scope=scope).get("authorization")
        if header is not None:
            scheme, _, credentials = header.partition(" ")
            if scheme.lower() != "bearer" or not credentials.strip():
                return _WRONG_SCHEME, "invalid_request"
            given = credentials.strip().encode("latin-1")  # the header's bytes as sent
        else:
            query = parse_qsl(scope.get("query_string", b"").decode("latin-1"), keep_blank_values=True)
            tokens = [value for name, value in query if name == TOKEN_QUERY_PARAMETER]
            if not tokens:
                return _NO_TOKEN, None
            given = tokens[0].encode()
        if not secrets.compare_digest(given, self._token):
            return _WRONG_TOKEN, "invalid_token"
        return None

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        path = _route_path(scope) if scope["type"] in ("http", "websocket") else ""
        protected = (path == API_PREFIX or path.startswith(API_PREFIX + "/")) and path not in OPEN_PATHS
        refusal = self._refusal(scope) if protected else None
        if refusal is None:
            await self.app(scope, receive, send)
            return
        detail, error = refusal
        if scope["type"] == "http":
            challenge = 'Bearer realm="cobot"' + (f', error="{error}"' if error else "")
            await JSONResponse({"detail": detail}, status_code=401,
                               headers={"WWW-Authenticate": challenge})(scope, receive, send)
            return
        # A WebSocket: accept, then close. A browser sees the close code and reason; of a refused
        # handshake it would only see that the connection "closed abnormally" (1006).
        if (await receive())["type"] != "websocket.connect":
            return
        await send({"type": "websocket.accept"})
        reason = _WEBSOCKET_NO_TOKEN if detail == _NO_TOKEN else _WEBSOCKET_WRONG_TOKEN
        await send({"type": "websocket.close", "code": WEBSOCKET_UNAUTHORIZED, "reason": reason})


class _RedactAccessTokens(logging.Filter):
    """Blanks ``access_token=...`` in uvicorn's log lines (it logs paths with their query)."""

    _TOKEN = re.compile(rf"({TOKEN_QUERY_PARAMETER}=)[^&\s]*")

    def filter(self, record: logging.LogRecord) -> bool:
        if isinstance(record.args, tuple):
            record.args = tuple(self._TOKEN.sub(r"\1***", arg) if isinstance(arg, str) else arg
                                for arg in record.args)
        return True


_REDACT_ACCESS_TOKENS = _RedactAccessTokens()  # one instance: adding it again is a no-op


# -- body limits -------------------------------------------------------------------------------


class BodyLimitMiddleware:
    """Refuses HTTP request bodies larger than ``limit`` (or ``limits[path]``) with 413."""

    def __init__(self, app: ASGIApp, limit: int, limits: Mapping[str, int] | None = None) -> None:
        self.app = app
        self.limit = limit
        self.limits = dict(limits or {})

    def _too_large(self, path: str, limit: int, declared: int | None) -> JSONResponse:
        size = f"is {declared} bytes" if declared is not None else f"is more than {limit} bytes"
        notes = [f"{limit / 2**20:.1f} MiB"] if limit >= 2**20 else []
        if path not in self.limits:
            notes.append("the server's COBOT_MAX_BODY_BYTES")
        limit_text = f"{limit} bytes" + (f" ({', '.join(notes)})" if notes else "")
        return JSONResponse(status_code=413, content={
            "detail": f"the request body {size}; {path} accepts at most {limit_text}"})

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        path = _route_path(scope)
        limit = self.limits.get(path, self.limit)
        declared = Headers(scope=scope).get("content-length", "")
        if declared.isdigit() and int(declared) > limit:
            await self._too_large(path, limit, int(declared))(scope, receive, send)
            return

        received = 0
        refused = responded = False

        async def limited_receive() -> Message:
            nonlocal received, refused
            if refused:
                return {"type": "http.disconnect"}
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > limit:  # a chunked body, or one longer than it declared
                    refused = True
                    if not responded:
                        await self._too_large(path, limit, None)(scope, receive, send)
                    # The route stops reading as if the client had gone, and its answer is dropped.
                    return {"type": "http.disconnect"}
            return message

        async def guarded_send(message: Message) -> None:
            nonlocal responded
            if refused:
                return
            responded = responded or message["type"] == "http.response.start"
            await send(message)

        try:
            await self.app(scope, limited_receive, guarded_send)
        except Exception:
            if not refused:
                raise
            log.debug("%s stopped at a request body over its limit", path, exc_info=True)


# -- installing --------------------------------------------------------------------------------


def _document_token(schema: dict[str, Any]) -> None:
    """How to send the token, in the OpenAPI schema (so that ``/docs`` can authorize)."""
    schema.setdefault("components", {})["securitySchemes"] = {
        "bearer": {"type": "http", "scheme": "bearer", "description": "COBOT_API_TOKEN"},
        TOKEN_QUERY_PARAMETER: {"type": "apiKey", "in": "query", "name": TOKEN_QUERY_PARAMETER,
                                "description": "COBOT_API_TOKEN, where headers cannot be set"},
    }
    schema["security"] = [{"bearer": []}, {TOKEN_QUERY_PARAMETER: []}]
    for path in OPEN_PATHS:
        for operation in schema["paths"].get(path, {}).values():
            operation["security"] = []


def install_security(app: FastAPI, settings: Settings) -> None:
    """Body limits, the API token (if set) and CORS (if configured), CORS outermost: a browser
    must be able to read a 401 or 413 to say what went wrong, and preflights carry no token."""
    app.add_middleware(BodyLimitMiddleware, limit=settings.max_body_bytes, limits=large_body_limits())
    if settings.api_token is not None:
        app.add_middleware(TokenAuthMiddleware, token=settings.api_token)
        extend_openapi(app, _document_token)
        for logger in ("uvicorn.access", "uvicorn.error"):  # HTTP requests; WebSocket handshakes
            logging.getLogger(logger).addFilter(_REDACT_ACCESS_TOKENS)
    if settings.cors_origins:
        app.add_middleware(CORSMiddleware, allow_origins=settings.cors_origins,
                           allow_methods=["GET", "POST", "PUT", "PATCH", "DELETE"],
                           allow_headers=["Authorization", "Content-Type"], expose_headers=["Location"])
