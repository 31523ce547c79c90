"""The REST API: routers under ``routes/``, shared dependencies in ``deps``."""
