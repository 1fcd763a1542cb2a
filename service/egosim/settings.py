"""Service settings (CONTRACT §1): environment only, prefix ``EGOSIM_``.

Defaults give the embedded setup: everything under ``EGOSIM_DATA_DIR`` (``./egosim-data``), a SQLite database
file there, no broker (jobs run in an in-process worker pool). Set ``EGOSIM_DATABASE_URL`` for PostgreSQL and
``EGOSIM_BROKER_URL`` (Redis) for Celery workers. API server and workers read the same settings.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="EGOSIM_", env_ignore_empty=True, extra="ignore")

    data_dir: Path = Field(Path("./egosim-data"), description="artifacts, uploads and the default SQLite file")
    database_url: str | None = Field(None, description="SQLAlchemy URL; default sqlite:///<data_dir>/egosim.sqlite3")
    broker_url: str | None = Field(None, description="Celery broker (redis://...); unset = in-process worker pool")
    #: upgrade the database schema on start; when false an old schema makes the service refuse to start
    auto_migrate: bool = True
    max_upload_bytes: int = Field(512 * 1024 * 1024, gt=0, description="largest accepted session upload")
    #: threads of the in-process pool (embedded default only)
    workers: int = Field(1, ge=1, le=64)
    #: queue names are "<queue_prefix>" (housekeeping) and "<queue_prefix>.heavy" (simulation jobs)
    queue_prefix: str = "egosim"
    job_soft_time_limit_s: int = Field(3600, gt=0)
    job_time_limit_s: int = Field(3900, gt=0)
    #: how many times a job is started before a lost worker marks it failed
    job_max_attempts: int = Field(3, ge=1)
    heartbeat_s: float = Field(2.0, gt=0)
    #: a running job whose heartbeat is older than this is considered lost (its worker died)
    stale_after_s: float = Field(30.0, gt=0)

    @property
    def resolved_database_url(self) -> str:
        if self.database_url:
            return self.database_url
        return f"sqlite:///{(self.data_dir / 'egosim.sqlite3').resolve()}"

    @property
    def artifacts_dir(self) -> Path:
        return self.data_dir / "storage"

    @property
    def heavy_queue(self) -> str:
        return f"{self.queue_prefix}.heavy"


@lru_cache(maxsize=1)
def get_settings() -> Settings:
    """The process-wide settings (cached; tests build their own `Settings` instead)."""
    return Settings()
