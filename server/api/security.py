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
- **Cross-site requests** (:class:`CrossSiteMiddleware`), token or not: a request whose ``Host``
  is not one of the server's names (``COBOT_ALLOWED_HOSTS``; DNS rebinding) is refused with 400
  (a WebSocket closed with 4400). A state-changing request under ``/api`` (POST, PUT, PATCH,
  DELETE) from a browser (it sends ``Origin``) must come from the page's own origin or one in
  ``COBOT_CORS_ORIGINS`` (403 otherwise; the events WebSocket is closed with 4403), and must
  say its body is JSON (or, for the archive import, the archive's types); a body of any other
  type is refused with 415 from anyone. A browser sends a cross-site POST of ``text/plain`` or a
  form without asking (no CORS preflight), so without these any web page the operator opens could
  drive the robot. Scripts (no ``Origin``) may still POST without a body.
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
from urllib.parse import parse_qsl, unquote_plus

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
_WEBSOCKET_NO_TOKEN = (f"this server requires its API token (COBOT_API_TOKEN): "
                       f"add ?{TOKEN_QUERY_PARAMETER}=<token>")
_WEBSOCKET_WRONG_TOKEN = (f"the API token is wrong: "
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
    """Blanks the token in uvicorn's log lines: ``access_token=...`` in the paths it logs with
    their query, however the name is percent-encoded (``access%5Ftoken`` is accepted too), and,
    at debug level, the ``Authorization`` header of WebSocket handshakes (which the websockets
    library logs one header a line)."""

    _PARAMETER = re.compile(r"(^|[?&\s])([^=&\s?]+)=([^&\s\"]*)")
    _BEARER = re.compile(r"(?i)\b(bearer\s+)\S+")
    _HEADER_LINES = frozenset({"< %s: %s", "> %s: %s"})
    _SECRET_HEADERS = frozenset({"authorization", "cookie", "proxy-authorization"})

    @classmethod
    def redact(cls, text: str) -> str:
        def blank(match: re.Match) -> str:
            lead, name, value = match.groups()
            if unquote_plus(name) != TOKEN_QUERY_PARAMETER:
                return match.group(0)
            return f"{lead}{name}=***"
        return cls._BEARER.sub(r"\1***", cls._PARAMETER.sub(blank, text))

    def filter(self, record: logging.LogRecord) -> bool:
        if not isinstance(record.args, tuple):
            return True
        args = list(record.args)
        if (record.msg in self._HEADER_LINES and len(args) == 2 and isinstance(args[0], str)
                and args[0].lower() in self._SECRET_HEADERS):
            args[1] = "***"
        record.args = tuple(self.redact(arg) if isinstance(arg, str) else arg for arg in args)
        return True


_REDACT_ACCESS_TOKENS = _RedactAccessTokens()  # one instance: adding it again is a no-op


# -- cross-site requests ------------------------------------------------------------------------

STATE_CHANGING = frozenset({"POST", "PUT", "PATCH", "DELETE"})
JSON_TYPES = frozenset({"application/json"})
WEBSOCKET_BAD_HOST = 4400
WEBSOCKET_FORBIDDEN_ORIGIN = 4403
"""Close codes of a WebSocket with a Host not the server's, or from another site's page."""


def body_types() -> dict[str, frozenset[str]]:
    """Paths whose bodies are not JSON, with the content types they take."""
    return {f"{API_PREFIX}/demonstrations/import":
            frozenset({"application/zip", "application/octet-stream", "multipart/form-data"})}


def host_name(netloc: str) -> str:
    """The host of ``host[:port]`` (``[v6]:port`` too), in lower case."""
    netloc = netloc.strip().lower()
    if netloc.startswith("["):
        return netloc[1:].partition("]")[0]
    return netloc.rpartition(":")[0] if netloc.count(":") == 1 else netloc


def host_allowed(name: str, allowed: list[str]) -> bool:
    """Whether ``name`` is one of ``allowed`` (``*``: any; ``*.example``: its subdomains)."""
    for entry in allowed:
        if entry == "*" or entry == name or (entry.startswith("*.") and name.endswith(entry[1:])):
            return True
    return False


def origin_allowed(origin: str, host: str, cors_origins: list[str]) -> bool:
    """Whether a browser's ``Origin`` is the page's own (the request's ``Host``) or configured."""
    origin = origin.strip().lower().rstrip("/")
    if origin in {o.lower() for o in cors_origins} or "*" in cors_origins:
        return origin != "null"
    scheme, sep, netloc = origin.partition("://")
    if not sep or scheme not in ("http", "https"):
        return False
    default = {"http": ":80", "https": ":443"}[scheme]
    return netloc.removesuffix(default) == host.strip().lower().removesuffix(default)


def websocket_admission(allowed_hosts: list[str], cors_origins: list[str]):
    """``admit(origin, host) -> why refused, or None`` for WebSockets served outside the app (the
    3D view's port): the same Host and Origin rules as for ``/api/events``."""
    allowed = [h.lower() for h in allowed_hosts]

    def admit(origin: str | None, host: str | None) -> str | None:
        if host is not None and not host_allowed(host_name(host), allowed):
            return f"the Host {host!r} is not one of this server's names (COBOT_ALLOWED_HOSTS)"
        if origin is not None and not origin_allowed(origin, host or "", cors_origins):
            return f"the page of {origin} may not connect here (COBOT_CORS_ORIGINS)"
        return None

    return admit


class CrossSiteMiddleware:
    """Refuses what another web site's page could send through the operator's browser: requests
    for a ``Host`` not the server's, and state-changing ones from other origins or of types a
    browser sends without a CORS preflight (see the module's docstring)."""

    def __init__(self, app: ASGIApp, allowed_hosts: list[str], cors_origins: list[str]) -> None:
        self.app = app
        self.allowed_hosts = [h.lower() for h in allowed_hosts]
        self.cors_origins = list(cors_origins)
        self.body_types = body_types()

    def _refusal(self, scope: Scope) -> tuple[int, str] | None:
        headers = Headers(scope=scope)
        host = headers.get("host")
        if host is not None and not host_allowed(host_name(host), self.allowed_hosts):
            return 400, (f"the Host {host!r} is not one of this server's names; a proxy or a name of "
                         "its own must be listed in the server's COBOT_ALLOWED_HOSTS")
        path = _route_path(scope)
        if not (path == API_PREFIX or path.startswith(API_PREFIX + "/")):
            return None
        origin = headers.get("origin")
        websocket = scope["type"] == "websocket"
        if not websocket and scope.get("method") not in STATE_CHANGING:
            return None
        from_browser = origin is not None or "sec-fetch-site" in headers
        if from_browser and (origin is None or not origin_allowed(origin, host or "", self.cors_origins)):
            if origin is None and headers.get("sec-fetch-site") in ("same-origin", "none"):
                pass  # a browser that sent no Origin, for a request of the page itself
            else:
                return 403, (f"requests from the page of {origin or 'another site'} may not change "
                             "anything here: only the server's own page, or origins listed in the "
                             "server's COBOT_CORS_ORIGINS")
        if websocket:
            return None
        content_type = headers.get("content-type", "").partition(";")[0].strip().lower()
        has_body = headers.get("content-length", "0") not in ("", "0") or "transfer-encoding" in headers
        if not (has_body or from_browser):
            return None  # a script's POST without a body
        accepted = self.body_types.get(path, JSON_TYPES)
        if content_type not in accepted and not (accepted is JSON_TYPES and content_type.endswith("+json")):
            sent = f"'{content_type}'" if content_type else "no Content-Type"
            return 415, (f"{scope['method']} {path} takes {' or '.join(sorted(accepted))} (sent: {sent}); "
                         "send 'Content-Type: application/json' even without a body")
        return None

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        refusal = self._refusal(scope) if scope["type"] in ("http", "websocket") else None
        if refusal is None:
            await self.app(scope, receive, send)
            return
        status, detail = refusal
        log.warning("refused %s %s: %s", scope.get("method", "WebSocket"), scope["path"], detail)
        if scope["type"] == "http":
            await JSONResponse({"detail": detail}, status_code=status)(scope, receive, send)
            return
        if (await receive())["type"] != "websocket.connect":
            return
        await send({"type": "websocket.accept"})
        code = WEBSOCKET_BAD_HOST if status == 400 else WEBSOCKET_FORBIDDEN_ORIGIN
        reason = ("the Host is not one of this server's names (COBOT_ALLOWED_HOSTS)" if status == 400
                  else "other sites' pages may not connect here (COBOT_CORS_ORIGINS)")
        await send({"type": "websocket.close", "code": code, "reason": reason})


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
    """Body limits, the API token (if set), the cross-site checks and CORS (if configured), CORS
    outermost: a browser must be able to read a 401, 403 or 413 to say what went wrong, and
    preflights carry no token."""
    app.add_middleware(BodyLimitMiddleware, limit=settings.max_body_bytes, limits=large_body_limits())
    if settings.api_token is not None:
        app.add_middleware(TokenAuthMiddleware, token=settings.api_token)
        extend_openapi(app, _document_token)
        for logger in ("uvicorn.access", "uvicorn.error"):  # HTTP requests; WebSocket handshakes
            logging.getLogger(logger).addFilter(_REDACT_ACCESS_TOKENS)
    app.add_middleware(CrossSiteMiddleware, allowed_hosts=settings.host_names,
                       cors_origins=settings.cors_origins)
    if settings.cors_origins:
        app.add_middleware(CORSMiddleware, allow_origins=settings.cors_origins,
                           allow_methods=["GET", "POST", "PUT", "PATCH", "DELETE"],
                           allow_headers=["Authorization", "Content-Type"], expose_headers=["Location"])
