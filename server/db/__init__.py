"""Database: models (the dataset store), engine and sessions, migrations."""
