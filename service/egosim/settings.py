"""Service settings (CONTRACT §1): environment only, prefix ``EGOSIM_``.

Defaults give the embedded setup: everything under ``EGOSIM_DATA_DIR`` (``./egosim-data``), a SQLite database
file there, no broker (jobs run in an in-process worker pool). Set ``EGOSIM_DATABASE_URL`` for PostgreSQL and
``EGOSIM_BROKER_URL`` (Redis) for Celery workers. API server and workers read the same settings.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path
from typing import Literal

from pydantic import Field, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="EGOSIM_", env_ignore_empty=True, extra="ignore")

    data_dir: Path = Field(Path("./egosim-data"), description="artifacts, uploads and the default SQLite file")
    database_url: str | None = Field(None, description="SQLAlchemy URL; default sqlite:///<data_dir>/egosim.sqlite3")
    broker_url: str | None = Field(None, description="Celery broker (redis://...); unset = in-process worker pool")
    # -- storage (CONTRACT §12, docs/service.md "Object storage") --------------------------------------------
    #: file:///PATH (default: <data_dir>/storage) or s3://BUCKET[/PREFIX] for any S3-compatible object store
    storage_url: str | None = Field(None, description="file:///PATH or s3://BUCKET[/PREFIX]; default <data_dir>/storage")
    #: the S3 endpoint of a non-AWS store (SeaweedFS, MinIO, Ceph RGW...); credentials: AWS_* variables
    s3_endpoint_url: str | None = Field(None, description="S3 endpoint URL for a non-AWS store")
    #: upgrade the database schema on start; when false an old schema makes the service refuse to start
    auto_migrate: bool = True
    max_upload_bytes: int = Field(512 * 1024 * 1024, gt=0, description="largest accepted session upload")
    #: largest upload of videos (all videos and the calibration of one POST /sessions together): 4 GiB holds a
    #: 10-minute 1080p clip at up to ~55 Mbit/s (phones record 1080p30 at ~17 Mbit/s, 1080p60 at ~25-30)
    max_video_upload_bytes: int = Field(4 * 1024**3, gt=0, description="largest accepted video upload (all files)")
    #: API processes of `egosim serve` (uvicorn workers sharing the port)
    api_processes: int = Field(1, ge=1, le=64)
    #: delete a finished job's artifacts this many days after it finished (unset: keep them; egosim.jobs.housekeeping)
    artifact_retention_days: float | None = Field(None, gt=0)
    #: a stored object with no row is removed once it is this old (an upload in flight has no row yet)
    orphan_grace_s: float = Field(3600.0, ge=0)
    #: how often each API process runs housekeeping
    housekeeping_every_s: float = Field(3600.0, gt=0)
    #: threads of the in-process pool (embedded default only)
    workers: int = Field(1, ge=1, le=64)
    #: where the in-process pool runs a job: "process" (a child process per pool thread, at lower priority, so a job's
    #: CPU never holds the API's GIL and a crashing simulator cannot take the API down) or "thread" (in the API
    #: process itself: for tests that patch the job code)
    job_isolation: Literal["process", "thread"] = "process"
    #: niceness added to processes that run jobs (pool children, Celery workers): the API answers first under load
    job_niceness: int = Field(10, ge=0, le=19)
    #: queue names are "<queue_prefix>" (housekeeping) and "<queue_prefix>.heavy" (simulation jobs)
    queue_prefix: str = "egosim"
    job_soft_time_limit_s: int = Field(3600, gt=0)
    job_time_limit_s: int = Field(3900, gt=0)
    #: how many times a job is started before a lost worker marks it failed
    job_max_attempts: int = Field(3, ge=1)
    heartbeat_s: float = Field(2.0, gt=0)
    #: a running job whose heartbeat is older than this is considered lost (its worker died)
    stale_after_s: float = Field(30.0, gt=0)
    # -- lost jobs (docs/reliability.md, "Lost jobs and faults") --------------------------------------------
    #: a queued job whose last message to the broker is older than this is sent again: the message may have been
    #: lost (a Redis restart without persistence). Duplicates are harmless (the claim runs a job once).
    requeue_after_s: float = Field(120.0, gt=0)
    #: how often every API process (with a broker) and every worker looks for lost and stale jobs; unset =
    #: half the smaller of stale_after_s and requeue_after_s, at least 1 s
    reconcile_every_s: float | None = Field(None, gt=0)
    # -- request path (docs/reliability.md, "Request path and back-pressure") --------------------------------
    #: API requests (/api/...) handled at once; more wait up to api_queue_timeout_s, then get 503 + Retry-After.
    #: The DB pool and the request thread pool are sized from it, so an admitted request never waits for either.
    api_max_in_flight: int = Field(16, ge=1, le=1000)
    #: how long a request beyond api_max_in_flight waits (asynchronously, holding nothing) for a slot
    api_queue_timeout_s: float = Field(5.0, ge=0)
    #: requests waiting for a slot at most; beyond that the answer is 503 at once
    api_max_queued: int = Field(1000, ge=0)
    #: DB connections per process (pool size + overflow); unset = api_max_in_flight + 2 x workers + 4
    db_pool_capacity: int | None = Field(None, ge=1, le=2000)
    #: threads for sync routes and dependencies (anyio's limiter); unset = max(40, api_max_in_flight + 8)
    api_threads: int | None = Field(None, ge=1, le=2000)
    #: failed API keys per client address within auth_fail_window_s before answering 429 (in memory, per process)
    auth_fail_limit: int = Field(30, ge=1)
    auth_fail_window_s: float = Field(60.0, gt=0)

    @property
    def resolved_database_url(self) -> str:
        if self.database_url:
            return self.database_url
        return f"sqlite:///{(self.data_dir / 'egosim.sqlite3').resolve()}"

    @property
    def resolved_db_pool_capacity(self) -> int:
        """Connections per process: every admitted request (one connection at a time each), the in-process
        workers (a job's session and its heartbeat) and a reserve for readiness checks and job recovery."""
        needed = self.api_max_in_flight + 2 * self.workers + 4
        return self.db_pool_capacity or needed

    @property
    def resolved_api_threads(self) -> int:
        """Thread tokens for sync routes: every admitted request (one thread at a time each) and a reserve for
        the rest (the failed-key guard's lookups, static files, readiness)."""
        return self.api_threads or max(40, self.api_max_in_flight + 8)

    @model_validator(mode="after")
    def _request_path_fits(self) -> Settings:
        if self.db_pool_capacity is not None and self.db_pool_capacity < self.api_max_in_flight + 1:
            raise ValueError(f"EGOSIM_DB_POOL_CAPACITY ({self.db_pool_capacity}) must exceed EGOSIM_API_MAX_IN_FLIGHT "
                             f"({self.api_max_in_flight}), or admitted requests could wait for a connection")
        if self.api_threads is not None and self.api_threads < self.api_max_in_flight + 1:
            raise ValueError(f"EGOSIM_API_THREADS ({self.api_threads}) must exceed EGOSIM_API_MAX_IN_FLIGHT "
                             f"({self.api_max_in_flight}), or admitted requests could wait for a thread")
        if self.storage_url is not None:
            scheme = self.storage_url.split("://", 1)[0] if "://" in self.storage_url else ""
            if scheme not in ("file", "s3") or not self.storage_url.split("://", 1)[1].strip("/"):
                raise ValueError(f"EGOSIM_STORAGE_URL ({self.storage_url!r}) must be file:///PATH or s3://BUCKET[/PREFIX]")
        return self

    @property
    def artifacts_dir(self) -> Path:
        """The local storage root: the path of a file:// storage URL, else <data_dir>/storage."""
        if self.storage_url and self.storage_url.startswith("file://"):
            from urllib.parse import unquote, urlparse

            return Path(unquote(urlparse(self.storage_url).path))
        return self.data_dir / "storage"

    @property
    def storage_path(self) -> Path:
        return self.artifacts_dir

    @property
    def resolved_storage_url(self) -> str:
        return self.storage_url or self.artifacts_dir.resolve().as_uri()

    @property
    def heavy_queue(self) -> str:
        return f"{self.queue_prefix}.heavy"

    @property
    def resolved_reconcile_every_s(self) -> float:
        """Seconds between two passes of the job reconciler (stale running jobs, lost queued messages)."""
        return self.reconcile_every_s or max(min(self.stale_after_s, self.requeue_after_s) / 2, 1.0)


@lru_cache(maxsize=1)
def get_settings() -> Settings:
    """The process-wide settings (cached; tests build their own `Settings` instead)."""
    return Settings()
