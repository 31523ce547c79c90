"""The operator's page (``frontend/``: plain HTML, CSS and ES modules, no build step), served at
``/``. Mounted after the API router, so ``/api/...`` always wins."""

from __future__ import annotations

from pathlib import Path

from fastapi import FastAPI
from fastapi.staticfiles import StaticFiles

FRONTEND_DIR = Path(__file__).resolve().parents[3] / "frontend"


class _Frontend(StaticFiles):
    """Static files that the browser revalidates, so a new version of the page shows at once."""

    async def get_response(self, path, scope):
        response = await super().get_response(path, scope)
        response.headers.setdefault("Cache-Control", "no-cache")
        return response


def mount_frontend(app: FastAPI, directory: Path = FRONTEND_DIR) -> None:
    """Serve ``directory`` at ``/`` (``index.html`` for ``/``); nothing if it is absent (an
    install without the page keeps its API)."""
    if (directory / "index.html").is_file():
        app.mount("/", _Frontend(directory=directory, html=True), name="frontend")
