"""Cross-cutting pieces of the server: settings (and, later, the database session)."""
