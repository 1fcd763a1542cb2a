"""Schema migrations with Alembic, configured in code so an installed egosim finds its scripts.

The scripts live in the ``egosim_migrations`` package (``migrations/egosim_migrations`` in the repository).
`ensure_schema` upgrades to head when allowed, otherwise refuses an old schema with a message that says what to do.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

from alembic import command
from alembic.config import Config
from alembic.runtime.migration import MigrationContext
from alembic.script import ScriptDirectory
from sqlalchemy import Engine, text

from egosim.errors import EgosimError

#: any constant; serialises concurrent upgrades (API and workers starting together) on PostgreSQL
_PG_LOCK_ID = 0x65676F73


class SchemaError(EgosimError):
    """The database schema is not the one this egosim needs."""


def script_location() -> str:
    spec = importlib.util.find_spec("egosim_migrations")
    if spec is not None and spec.submodule_search_locations:
        return str(Path(next(iter(spec.submodule_search_locations))))
    # Running from a source checkout that has not been (re)installed since the migrations package appeared.
    repo = Path(__file__).resolve().parents[3] / "migrations" / "egosim_migrations"
    if repo.is_dir():
        return str(repo)
    raise SchemaError("cannot find the egosim_migrations package; reinstall egosim (pip install egosim)")


def alembic_config(engine: Engine) -> Config:
    cfg = Config()
    cfg.set_main_option("script_location", script_location())
    cfg.set_main_option("sqlalchemy.url", engine.url.render_as_string(hide_password=False).replace("%", "%%"))
    return cfg


def head_revision(engine: Engine) -> str | None:
    return ScriptDirectory.from_config(alembic_config(engine)).get_current_head()


def current_revision(engine: Engine) -> str | None:
    with engine.connect() as conn:
        return MigrationContext.configure(conn).get_current_revision()


def upgrade(engine: Engine, revision: str = "head") -> None:
    cfg = alembic_config(engine)
    with engine.begin() as conn:
        if conn.dialect.name == "postgresql":
            conn.execute(text("SELECT pg_advisory_xact_lock(:k)"), {"k": _PG_LOCK_ID})
        cfg.attributes["connection"] = conn
        command.upgrade(cfg, revision)


def ensure_schema(engine: Engine, *, auto_migrate: bool) -> str | None:
    """Bring the schema to head (auto_migrate) or raise SchemaError if it is not at head. Returns the revision."""
    head = head_revision(engine)
    current = current_revision(engine)
    if current == head:
        return current
    if auto_migrate:
        upgrade(engine)
        return head_revision(engine)
    raise SchemaError(
        f"database schema is at revision {current or 'none (empty database)'} but this egosim needs {head}; "
        "run `egosim migrate` or set EGOSIM_AUTO_MIGRATE=true"
    )
