"""The HTTP mapping of errors (every error body is ``{"detail": ...}``): the exceptions of
:mod:`server.errors` and of the robot layer, request validation and an unavailable database,
as the table in :mod:`server.errors` says. Any other database error is a bug: a 500, its
traceback in the log. :func:`install_exception_handlers` wires them into the app."""

from __future__ import annotations

import logging
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from sqlalchemy.exc import DBAPIError

from server.api.openapi import extend_openapi
from server.db.engine import database_unavailable
from server.errors import Conflict, InvalidRequest, NotFound, NotSupported, describe_validation_errors
from sim_backend.robot import MotionRefused, RobotBusy, RobotError, UnknownObject

log = logging.getLogger(__name__)

DATABASE_RETRY_AFTER_S = 5
"""What a 503 for an unavailable database tells the client to wait (a PostgreSQL restart takes
a few seconds; the connection pool reconnects by itself)."""
DATABASE_UNAVAILABLE = ("the database is unavailable (stopped, restarting or unreachable): try "
                        f"again in {DATABASE_RETRY_AFTER_S} seconds; the robot and its camera "
                        "work meanwhile")


def _detail(status: int, message: str, headers: dict[str, str] | None = None) -> JSONResponse:
    return JSONResponse(status_code=status, content={"detail": message}, headers=headers)


def _json_safe_errors(errors: list[dict[str, Any]]) -> list[dict[str, Any]]:
    # The offending input may be NaN or infinity, which JSON cannot carry; drop it.
    return [
        {"loc": list(e.get("loc", ())), "msg": e.get("msg", ""), "type": e.get("type", "")}
        for e in errors
    ]


def _document_validation_errors(schema: dict[str, Any]) -> None:
    """The 422 body in the OpenAPI schema is this server's (a message, and for a request that
    fails validation the errors one by one), not FastAPI's default (the errors as ``detail``)."""
    schemas = schema.get("components", {}).get("schemas", {})
    if "HTTPValidationError" in schemas:
        schemas["HTTPValidationError"] = {
            "title": "HTTPValidationError", "type": "object", "required": ["detail"],
            "properties": {
                "detail": {"type": "string", "title": "Detail",
                           "description": "what is wrong; for invalid fields one per field, by name"},
                "errors": {"type": "array", "title": "Errors",
                           "items": {"$ref": "#/components/schemas/ValidationError"}},
            },
        }


def install_exception_handlers(app: FastAPI) -> None:
    extend_openapi(app, _document_validation_errors)

    @app.exception_handler(RequestValidationError)
    async def _validation(_: Request, exc: RequestValidationError) -> JSONResponse:
        errors = list(exc.errors())
        return JSONResponse(
            status_code=422,
            content={"detail": describe_validation_errors(errors), "errors": _json_safe_errors(errors)},
        )

    @app.exception_handler(MotionRefused)
    @app.exception_handler(InvalidRequest)
    async def _invalid(_: Request, exc: Exception) -> JSONResponse:
        return _detail(422, str(exc))

    @app.exception_handler(UnknownObject)
    @app.exception_handler(NotFound)
    async def _unknown(_: Request, exc: Exception) -> JSONResponse:
        return _detail(404, str(exc.args[0]) if exc.args else "not found")

    @app.exception_handler(RobotBusy)
    @app.exception_handler(Conflict)
    async def _conflict(_: Request, exc: Exception) -> JSONResponse:
        return _detail(409, str(exc))

    @app.exception_handler(NotSupported)
    async def _not_supported(_: Request, exc: NotSupported) -> JSONResponse:
        return _detail(501, str(exc))

    @app.exception_handler(RobotError)
    async def _robot_unavailable(_: Request, exc: RobotError) -> JSONResponse:
        log.warning("robot error: %s", exc)
        return _detail(503, f"robot unavailable: {exc}")

    @app.exception_handler(DBAPIError)
    async def _database_unavailable(request: Request, exc: DBAPIError) -> JSONResponse:
        if not database_unavailable(exc):
            raise exc  # a bug: a 500, with its traceback in the log
        reason = (str(exc.orig).strip().splitlines() or [type(exc.orig).__name__])[0]
        log.warning("%s %s: database unavailable: %s", request.method, request.url.path, reason)
        return _detail(503, DATABASE_UNAVAILABLE, {"Retry-After": str(DATABASE_RETRY_AFTER_S)})

    @app.exception_handler(TimeoutError)
    async def _timeout(_: Request, exc: TimeoutError) -> JSONResponse:
        log.warning("robot did not answer in time: %r", exc)
        return _detail(503, "the robot did not answer in time")
