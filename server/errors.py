"""Errors of the service layer. Each has its HTTP status (:mod:`server.api.errors` maps them; every
error body is ``{"detail": ...}``):

| raised                                                   | status |
|----------------------------------------------------------|--------|
| request validation (pydantic)                            | 422    |
| ``MotionRefused``, ``InvalidRequest``                    | 422    |
| ``UnknownObject``, ``NotFound``                          | 404    |
| ``RobotBusy``, ``Conflict``                              | 409    |
| ``NotSupported``                                         | 501    |
| other ``RobotError``, ``TimeoutError``                   | 503    |
| a ``DBAPIError`` of an unavailable database (stopped,    | 503, ``Retry-After: 5`` |
| restarting, unreachable: ``database_unavailable``)       |        |

Any other database error is a bug: a 500, its traceback in the log.
"""

from __future__ import annotations

from typing import Any


class InvalidRequest(ValueError):
    """The request is well-formed but asks for something that cannot be done (422)."""


class NotFound(LookupError):
    """An id or name that does not exist (404)."""


MAX_ID = 2**31 - 1
"""Row ids are 32-bit integers (PostgreSQL's ``integer``): larger ones cannot exist or bind."""


def check_id(value: int, what: str) -> None:
    """:class:`NotFound` for an id that cannot exist, before it reaches the database."""
    if not 1 <= value <= MAX_ID:
        raise NotFound(f"{what} {value} does not exist")


class Conflict(Exception):
    """The request conflicts with the current state, e.g. a name already taken (409)."""


class NotSupported(Exception):
    """The connected robot backend cannot do this, e.g. scene edits on real hardware (501)."""


def describe_validation_errors(errors: list[dict[str, Any]]) -> str:
    """One line per error naming the offending field, e.g. ``body.dx: Input should be a finite
    number``."""
    lines = []
    for error in errors:
        where = ".".join(str(part) for part in error.get("loc", ()))
        lines.append(f"{where}: {error.get('msg', 'invalid')}" if where else error.get("msg", "invalid"))
    return "; ".join(lines)
