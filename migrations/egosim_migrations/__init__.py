"""Alembic migrations of the egosim service database (script_location ``egosim_migrations:``)."""
