"""Engine and session factory. SQLite gets WAL, foreign keys and a busy timeout; PostgreSQL pre-pings."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from sqlalchemy import Engine, create_engine, event
from sqlalchemy.engine import make_url
from sqlalchemy.orm import Session, sessionmaker


def _sqlite_pragmas(dbapi_connection, _record) -> None:  # DB-API objects
    cursor = dbapi_connection.cursor()
    # WAL lets the API read while a worker writes; foreign keys make cascades real; busy_timeout waits for locks.
    cursor.execute("PRAGMA journal_mode=WAL")
    cursor.execute("PRAGMA foreign_keys=ON")
    cursor.execute("PRAGMA busy_timeout=30000")
    cursor.execute("PRAGMA synchronous=NORMAL")
    cursor.close()


#: connections kept open when idle; the rest of a pool's capacity is overflow, opened on demand and closed after
IDLE_CONNECTIONS = 5
#: the capacity of an engine made without one (CLI commands, Celery worker processes: one job at a time each)
DEFAULT_POOL_CAPACITY = 15


def make_engine(url: str, pool_capacity: int | None = None) -> Engine:
    """An engine whose pool holds at most `pool_capacity` connections (SQLite files and PostgreSQL alike).

    The API sizes it from its in-flight bound (Settings.resolved_db_pool_capacity), so a request admitted by the
    back-pressure middleware never waits for a connection; a checkout that still waits fails after 10 s rather
    than hanging the request.
    """
    capacity = pool_capacity or DEFAULT_POOL_CAPACITY
    idle = min(IDLE_CONNECTIONS, capacity)
    pool = {"pool_size": idle, "max_overflow": capacity - idle, "pool_timeout": 10}
    parsed = make_url(url)
    if parsed.get_backend_name() == "sqlite":
        memory = not parsed.database or parsed.database == ":memory:"
        if not memory:
            Path(parsed.database).parent.mkdir(parents=True, exist_ok=True)
        engine = create_engine(url, connect_args={"check_same_thread": False, "timeout": 30}, **({} if memory else pool))
        event.listen(engine, "connect", _sqlite_pragmas)
        return engine
    return create_engine(url, pool_pre_ping=True, **pool)


class Database:
    """One engine plus its session factory; `session()` commits on success and rolls back on error."""

    def __init__(self, url: str, pool_capacity: int | None = None) -> None:
        self.url = url
        self.pool_capacity = pool_capacity or DEFAULT_POOL_CAPACITY
        self.engine = make_engine(url, pool_capacity)
        self.sessionmaker = sessionmaker(self.engine, expire_on_commit=False)

    @property
    def is_sqlite(self) -> bool:
        return self.engine.dialect.name == "sqlite"

    @contextmanager
    def session(self) -> Iterator[Session]:
        with self.sessionmaker() as db:
            try:
                yield db
                db.commit()
            except BaseException:
                db.rollback()
                raise

    def dispose(self) -> None:
        self.engine.dispose()
