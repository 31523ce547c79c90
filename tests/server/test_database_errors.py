"""An unavailable database (PostgreSQL stopped or restarting) is a 503 that says so and when to
try again, never a bare 500; any other database error is still a 500 (a bug). The real restart
is tests/workers/test_service_restarts.py."""

from __future__ import annotations

import warnings

import psycopg
import pytest
from fastapi import FastAPI
from sqlalchemy.exc import IntegrityError, OperationalError

from server.api.errors import install_exception_handlers
from server.db.engine import database_unavailable

with warnings.catch_warnings():
    warnings.filterwarnings("ignore", message="Using `httpx` with `starlette.testclient`")
    from fastapi.testclient import TestClient


def _lost_connection() -> OperationalError:
    return OperationalError("SELECT 1", {}, psycopg.OperationalError(
        "consuming input failed: terminating connection due to administrator command"),
        connection_invalidated=True)


def _duplicate() -> IntegrityError:
    return IntegrityError("INSERT", {}, psycopg.errors.UniqueViolation("duplicate key value"))


@pytest.fixture(scope="module")
def client():
    app = FastAPI()
    install_exception_handlers(app)

    @app.get("/down")
    def down():
        raise _lost_connection()

    @app.get("/bug")
    def bug():
        raise _duplicate()

    with TestClient(app, raise_server_exceptions=False) as test_client:
        yield test_client


def test_an_unavailable_database_is_a_503_that_says_so_and_when_to_retry(client):
    response = client.get("/down")
    assert response.status_code == 503
    assert response.headers["retry-after"] == "5"
    detail = response.json()["detail"]
    assert detail.startswith("the database is unavailable") and "try again in 5 seconds" in detail
    assert "administrator command" not in detail  # the driver's words stay in the log


def test_any_other_database_error_is_still_a_500(client):
    assert client.get("/bug").status_code == 500


def test_which_errors_mean_the_database_is_unavailable():
    assert database_unavailable(_lost_connection())
    assert not database_unavailable(_duplicate())
    assert not database_unavailable(ValueError("not a database error"))
