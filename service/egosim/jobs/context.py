"""What a job run needs from its surroundings: settings, the database, storage and a worker name."""

from __future__ import annotations

import os
import socket
from dataclasses import dataclass, field

from egosim.db.engine import Database
from egosim.jobs.storage import Storage, open_storage
from egosim.settings import Settings


def default_worker_name() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


@dataclass
class JobContext:
    settings: Settings
    db: Database
    storage: Storage
    worker: str = field(default_factory=default_worker_name)

    @classmethod
    def from_settings(cls, settings: Settings, worker: str | None = None, pool_capacity: int | None = None) -> JobContext:
        """`pool_capacity`: the API's, sized from its in-flight bound (docs/reliability.md); else the default."""
        db = Database(settings.resolved_database_url, pool_capacity)
        storage = open_storage(settings)  # EGOSIM_STORAGE_URL: local files or an S3-compatible store
        return cls(settings, db, storage, worker or default_worker_name())
