"""Recovery of jobs whose worker died: a `running` job with an old heartbeat is re-queued or failed with a reason.

Any number of processes may run this at once (API, every worker): each change is a conditional UPDATE, so a job
is re-queued by exactly one of them.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from datetime import timedelta

from sqlalchemy import or_, select, update

from egosim.db.models import Job, utcnow
from egosim.jobs.context import JobContext

log = logging.getLogger("egosim.jobs")


def recover_stale(ctx: JobContext, requeue: Callable[[str], None] | None = None) -> dict[str, list[str]]:
    """Re-queue (or fail, once attempts are used up) every running job with no heartbeat for `stale_after_s`.

    `requeue(job_id)` hands re-queued jobs to the broker; the in-process pool needs none (it polls the table).
    """
    cutoff = utcnow() - timedelta(seconds=ctx.settings.stale_after_s)
    requeued: list[str] = []
    failed: list[str] = []
    with ctx.db.session() as db:
        stale = db.execute(
            select(Job.id, Job.attempts, Job.max_attempts, Job.worker, Job.heartbeat_at).where(
                Job.status == "running", or_(Job.heartbeat_at.is_(None), Job.heartbeat_at < cutoff)
            )
        ).all()
    for job_id, attempts, max_attempts, worker, heartbeat in stale:
        owned = (Job.id == job_id, Job.status == "running", Job.attempts == attempts)
        reason = f"worker {worker or '?'} lost during attempt {attempts} (no heartbeat since {heartbeat} UTC)"
        with ctx.db.session() as db:
            if attempts >= max_attempts:
                values = {"status": "failed", "error": f"{reason}; gave up after {attempts} attempts", "finished_at": utcnow()}
                bucket = failed
            else:
                values = {"status": "queued", "message": f"re-queued: {reason}", "heartbeat_at": None}
                bucket = requeued
            if db.execute(update(Job).where(*owned).values(**values)).rowcount == 1:
                bucket.append(job_id)
    for job_id in requeued:
        log.warning("job %s: worker lost, re-queued", job_id)
        if requeue is not None:
            requeue(job_id)
    for job_id in failed:
        log.warning("job %s: worker lost too often, failed", job_id)
    return {"requeued": requeued, "failed": failed}
