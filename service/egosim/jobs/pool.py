"""The in-process worker pool of the embedded default (no broker): threads that take queued jobs from the table.

The `jobs` table is the queue: a thread picks the oldest queued job and `run_job` claims it atomically, so
several threads (or several `egosim serve` processes on one database) never run a job twice.
"""

from __future__ import annotations

import logging
import threading

from sqlalchemy import select

from egosim.db.models import Job
from egosim.jobs.context import JobContext
from egosim.jobs.recovery import recover_stale
from egosim.jobs.runner import TRANSIENT, run_job

log = logging.getLogger("egosim.jobs")


class InProcessPool:
    def __init__(self, ctx: JobContext, threads: int = 1, poll_s: float = 1.0) -> None:
        self.ctx = ctx
        self.poll_s = poll_s
        self._stop = threading.Event()
        self._wake = threading.Event()
        self._threads = [threading.Thread(target=self._loop, name=f"egosim-job-{i}", daemon=True) for i in range(threads)]
        self._reaper = threading.Thread(target=self._reap, name="egosim-recovery", daemon=True)

    def start(self) -> None:
        recover_stale(self.ctx)
        for thread in (*self._threads, self._reaper):
            thread.start()

    def submit(self, job_id: str) -> None:
        """A new job is queued: wake an idle thread (the job itself is already in the table)."""
        self._wake.set()

    def stop(self, timeout: float = 10.0) -> None:
        """Stop taking jobs; running ones see the shutdown at their next progress call and go back to the queue."""
        self._stop.set()
        self._wake.set()
        for thread in self._threads:
            thread.join(timeout=timeout)

    def _next_job(self) -> str | None:
        with self.ctx.db.session() as db:
            return db.scalar(select(Job.id).where(Job.status == "queued", Job.attempts < Job.max_attempts).order_by(Job.created_at, Job.id).limit(1))

    def _loop(self) -> None:
        while not self._stop.is_set():
            try:
                job_id = self._next_job()
                if job_id is None:
                    self._wake.wait(self.poll_s)
                    self._wake.clear()
                    continue
                run_job(self.ctx, job_id, shutdown=self._stop)
            except TRANSIENT:
                log.warning("transient fault in the job pool; retrying shortly", exc_info=True)
                self._stop.wait(self.poll_s)
            except Exception:  # a pool thread must survive anything a job does
                log.exception("unexpected error in the job pool")
                self._stop.wait(self.poll_s)

    def _reap(self) -> None:
        while not self._stop.wait(self.ctx.settings.stale_after_s / 2):
            try:
                recover_stale(self.ctx)
            except Exception:
                log.warning("job recovery pass failed", exc_info=True)
