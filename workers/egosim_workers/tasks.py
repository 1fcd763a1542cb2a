"""Thin Celery tasks: they take ids and call the job function of `egosim.jobs`."""

from __future__ import annotations

import logging
import threading

from celery import Celery, Task
from celery.signals import worker_ready, worker_shutdown
from egosim.jobs.context import JobContext
from egosim.jobs.recovery import recover_stale
from egosim.jobs.runner import TRANSIENT, run_job
from egosim.settings import Settings

from egosim_workers.celery_app import RECOVER_TASK, RETARGET_TASK, make_celery

log = logging.getLogger("egosim.worker")
_context: JobContext | None = None
_stop_recovery = threading.Event()


def context(app: Celery) -> JobContext:
    """One JobContext (engine, storage) per worker process, made on first use (after the fork)."""
    global _context
    if _context is None:
        _context = JobContext.from_settings(app.conf.egosim_settings)
    return _context


def register(app: Celery) -> Celery:
    @app.task(name=RETARGET_TASK, bind=True, acks_late=True, max_retries=5, shared=False)
    def retarget(self: Task, job_id: str) -> str:
        try:
            return run_job(context(app), job_id)
        except TRANSIENT as exc:  # only faults worth retrying; job errors are recorded by run_job
            raise self.retry(exc=exc, countdown=min(2 ** self.request.retries, 30)) from exc

    @app.task(name=RECOVER_TASK, shared=False)
    def recover() -> dict[str, list[str]]:
        return recover_stale(context(app), requeue=lambda job_id: retarget.apply_async(args=[job_id]))

    @worker_ready.connect(weak=False)
    def start_recovery(**_: object) -> None:
        # A worker that starts looks for jobs its dead predecessors left running, then keeps looking.
        ctx = JobContext.from_settings(app.conf.egosim_settings, worker="recovery")

        def loop() -> None:
            while True:
                try:
                    recover_stale(ctx, requeue=lambda job_id: retarget.apply_async(args=[job_id]))
                except Exception:  # noqa: BLE001 - recovery must keep running
                    log.warning("job recovery pass failed", exc_info=True)
                if _stop_recovery.wait(max(ctx.settings.stale_after_s / 2, 1.0)):
                    return

        threading.Thread(target=loop, name="egosim-recovery", daemon=True).start()

    @worker_shutdown.connect(weak=False)
    def stop_recovery(**_: object) -> None:
        _stop_recovery.set()

    return app


def create_app(settings: Settings | None = None) -> Celery:
    return register(make_celery(settings))
