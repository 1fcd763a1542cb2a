"""Alembic migrations: upgrade on an empty database, models and migrations agree, an old schema is refused."""

from __future__ import annotations

import pytest
from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from egosim.db.engine import Database
from egosim.db.migrate import SchemaError, current_revision, ensure_schema, head_revision, script_location, upgrade
from egosim.db.models import Base
from sqlalchemy import inspect


def _check(db: Database) -> None:
    assert ensure_schema(db.engine, auto_migrate=True) == head_revision(db.engine)
    with db.engine.connect() as conn:
        diff = compare_metadata(MigrationContext.configure(conn, opts={"compare_type": True}), Base.metadata)
    assert diff == [], f"models and migrations differ: {diff}"
    assert {"labs", "api_keys", "sessions", "jobs", "reports", "annotations", "artifacts"} <= set(inspect(db.engine).get_table_names())


def test_sqlite_upgrade_matches_models_and_pragmas(tmp_path):
    db = Database(f"sqlite:///{tmp_path / 'e.sqlite3'}")
    _check(db)
    with db.engine.connect() as conn:
        assert conn.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"
        assert conn.exec_driver_sql("PRAGMA foreign_keys").scalar() == 1
    db.dispose()


def test_postgres_upgrade_matches_models(postgres_schema_url):
    db = Database(postgres_schema_url)
    _check(db)
    ensure_schema(db.engine, auto_migrate=True)  # a second start is a no-op
    db.dispose()


def test_old_schema_is_refused_with_a_clear_message(tmp_path):
    db = Database(f"sqlite:///{tmp_path / 'old.sqlite3'}")
    with pytest.raises(SchemaError, match="egosim migrate"):
        ensure_schema(db.engine, auto_migrate=False)
    upgrade(db.engine)
    assert current_revision(db.engine) == head_revision(db.engine)
    assert ensure_schema(db.engine, auto_migrate=False) == head_revision(db.engine)
    db.dispose()


def test_scripts_are_found_from_the_package():
    from pathlib import Path

    assert (Path(script_location()) / "env.py").is_file()
