"""Edits of the generated OpenAPI schema, for what FastAPI cannot infer from the routes
(the server's own error bodies, authentication)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from fastapi import FastAPI


def extend_openapi(app: FastAPI, edit: Callable[[dict[str, Any]], None]) -> None:
    """Have ``edit`` change the app's OpenAPI schema in place when it is first built (after
    any edits installed before it)."""
    build = app.openapi

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            edit(build())  # build() caches the schema in app.openapi_schema
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]
