"""The job function: one retargeting job, run the same way by the in-process pool and by Celery tasks.

Safe to run twice for the same job (acks_late redelivery, a re-queued lost job): a run first *claims* the job with
one conditional UPDATE, which also bumps `attempts`; that number is the run's fencing token, so only the latest
claim can record progress or a result. Artifacts are written to a private workspace and renamed into place in the
same transaction that marks the job succeeded.
"""

from __future__ import annotations

import errno
import logging
import math
import threading
import time
import traceback
from datetime import timedelta
from typing import Any

from sqlalchemy import and_, or_, select, update
from sqlalchemy.exc import DBAPIError, OperationalError

from egosim.db.models import Job, SessionRecord, utcnow
from egosim.errors import EgosimError, InputError
from egosim.jobs.context import JobContext
from egosim.jobs.results import coding_of, describe_files, record_artifacts, record_results

log = logging.getLogger("egosim.jobs")


class JobStopped(Exception):
    """The run must stop: the job was cancelled, or another run took it over."""


class JobInterrupted(Exception):
    """The worker is shutting down; the job goes back to the queue."""


class JobTimeout(Exception):
    """The job ran past its soft time limit."""


class TransientError(EgosimError):
    """A fault worth retrying (database or broker briefly unreachable)."""


TRANSIENT = (OperationalError, TransientError, ConnectionError, TimeoutError)

#: a write that failed for want of space: disk full, quota, or a file-size limit (RLIMIT_FSIZE)
NO_SPACE = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EFBIG})


def no_space(exc: BaseException) -> OSError | None:
    """The out-of-space OSError behind `exc` (itself, or what it was raised from or while handling), if any."""
    seen: set[int] = set()
    current: BaseException | None = exc
    while current is not None and id(current) not in seen:
        seen.add(id(current))
        if isinstance(current, OSError) and current.errno in NO_SPACE:
            return current
        current = current.__cause__ or current.__context__
    return None


def claim(ctx: JobContext, job_id: str) -> int | None:
    """Mark the job running for this worker; returns the attempt number, or None if it is not ours to run."""
    now = utcnow()
    stale = now - timedelta(seconds=ctx.settings.stale_after_s)
    runnable = or_(Job.status == "queued", and_(Job.status == "running", or_(Job.heartbeat_at.is_(None), Job.heartbeat_at < stale)))
    with ctx.db.session() as db:
        result = db.execute(
            update(Job)
            .where(Job.id == job_id, runnable, Job.attempts < Job.max_attempts)
            .values(status="running", attempts=Job.attempts + 1, worker=ctx.worker, heartbeat_at=now, started_at=now,
                    progress=0.0, message="starting", error=None)
        )
        if result.rowcount != 1:
            return None
        return db.scalar(select(Job.attempts).where(Job.id == job_id))


def _owned(job_id: str, attempt: int):  # an SQL expression
    return and_(Job.id == job_id, Job.attempts == attempt, Job.status == "running")


class _Run:
    """Progress, heartbeat, cancellation and deadline of one attempt."""

    def __init__(self, ctx: JobContext, job_id: str, attempt: int, shutdown: threading.Event | None) -> None:
        self.ctx, self.job_id, self.attempt = ctx, job_id, attempt
        self.shutdown = shutdown or threading.Event()
        self.deadline = time.monotonic() + ctx.settings.job_soft_time_limit_s
        self.lost = threading.Event()
        self._done = threading.Event()
        self._last_write = 0.0
        self._beat = threading.Thread(target=self._heartbeat, name=f"egosim-heartbeat-{job_id[:8]}", daemon=True)

    def __enter__(self) -> _Run:
        self._beat.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._done.set()
        self._beat.join(timeout=5)

    def _heartbeat(self) -> None:
        while not self._done.wait(self.ctx.settings.heartbeat_s):
            try:
                with self.ctx.db.session() as db:
                    if db.execute(update(Job).where(_owned(self.job_id, self.attempt)).values(heartbeat_at=utcnow())).rowcount != 1:
                        self.lost.set()
                        return
            except DBAPIError:
                log.warning("job %s: heartbeat failed; retrying", self.job_id, exc_info=True)

    def check(self) -> None:
        if self.lost.is_set():
            raise JobStopped("cancelled or taken over")
        if self.shutdown.is_set():
            raise JobInterrupted("worker shutting down")
        if time.monotonic() > self.deadline:
            raise JobTimeout(f"ran past the soft time limit of {self.ctx.settings.job_soft_time_limit_s} s")

    def progress(self, fraction: float, message: str = "") -> None:
        self.check()
        now = time.monotonic()
        if now - self._last_write < 0.5:  # a few writes a second at most
            return
        self._last_write = now
        value = min(max(float(fraction), 0.0), 0.99)
        with self.ctx.db.session() as db:
            done = db.execute(update(Job).where(_owned(self.job_id, self.attempt)).values(progress=value, message=str(message)[:500]))
            if done.rowcount != 1:
                self.lost.set()
        self.check()


def _finish(ctx: JobContext, job_id: str, attempt: int, **values: Any) -> bool:
    with ctx.db.session() as db:
        values.setdefault("finished_at", utcnow())
        return db.execute(update(Job).where(_owned(job_id, attempt)).values(**values)).rowcount == 1


def _duration(job_started: float) -> float:
    return round(time.monotonic() - job_started, 3)


def run_job(ctx: JobContext, job_id: str, shutdown: threading.Event | None = None) -> str:
    """Run job `job_id` if it is runnable. Returns the status it ended in, or "skipped" when it was not ours.

    Raises a `TRANSIENT` error (after putting the job back in the queue) for faults worth retrying.
    """
    attempt = claim(ctx, job_id)
    if attempt is None:
        return "skipped"
    started = time.monotonic()
    workspace = None
    try:
        ctx.storage.discard_workspaces(job_id)  # left by earlier attempts that died: the claim fenced them off
        workspace = ctx.storage.job_workspace(job_id)
        with _Run(ctx, job_id, attempt, shutdown) as run:
            report = _execute(ctx, job_id, workspace, run)
            run.check()
            return _commit(ctx, job_id, attempt, workspace, report, _duration(started))
    except JobStopped:
        return "cancelled"
    except JobInterrupted:
        _release(ctx, job_id, attempt, "interrupted by worker shutdown; queued again", keep_attempt=False)
        return "queued"
    except JobTimeout as exc:
        _finish(ctx, job_id, attempt, status="failed", error=f"time limit: {exc}", duration_s=_duration(started))
        return "failed"
    except TRANSIENT as exc:
        _release(ctx, job_id, attempt, f"transient fault, will retry: {type(exc).__name__}: {exc}"[:500])
        raise
    except EgosimError as exc:  # bad input, a plugin that cannot load or run: the message says what to fix
        _finish(ctx, job_id, attempt, status="failed", error=str(exc)[:4000], duration_s=_duration(started))
        return "failed"
    except Exception as exc:  # the job records every failure; it must never stay "running"
        if type(exc).__name__ == "SoftTimeLimitExceeded":
            error = f"time limit: ran past the soft time limit of {ctx.settings.job_soft_time_limit_s} s"
        elif (full := no_space(exc)) is not None:
            # The workspace (half-written files) is discarded below and nothing was published. The reason says
            # what happened without the server's paths (those go to the log).
            log.error("job %s: out of space while writing artifacts: %s", job_id, full)
            code = errno.errorcode.get(full.errno or 0, "ENOSPC")
            error = (f"no space left while writing artifacts ({code}: {full.strerror or 'no space left on device'}); "
                     "nothing was published: free space on the artifact storage, then submit the job again")
        else:
            log.error("job %s failed:\n%s", job_id, traceback.format_exc())
            error = f"internal error: {type(exc).__name__}: {exc}"
        _finish(ctx, job_id, attempt, status="failed", error=error[:4000], duration_s=_duration(started))
        return "failed"
    finally:
        if workspace is not None:
            ctx.storage.discard(workspace)  # a no-op after a successful commit (the folder was renamed)


def _release(ctx: JobContext, job_id: str, attempt: int, message: str, keep_attempt: bool = True) -> None:
    """Put a job this run holds back into the queue (or fail it when no attempts are left)."""
    try:
        with ctx.db.session() as db:
            job = db.get(Job, job_id)
            if job is None or job.attempts != attempt or job.status != "running":
                return
            if keep_attempt and job.attempts >= job.max_attempts:
                job.status, job.error, job.finished_at = "failed", f"gave up after {job.attempts} attempts: {message}", utcnow()
            else:
                # enqueued_at: the Celery task sends its retry message right after this (egosim_workers.tasks)
                job.status, job.message, job.heartbeat_at, job.enqueued_at = "queued", message, None, utcnow()
                if not keep_attempt:
                    job.attempts -= 1
    except DBAPIError:
        log.warning("job %s: could not release it (database unreachable); recovery will re-queue it", job_id)


def _execute(ctx: JobContext, job_id: str, workspace, run: _Run) -> dict[str, Any]:
    from egosim import registry
    from egosim.pipeline import run_retarget
    from egosim.session import load_session

    with ctx.db.session() as db:
        kind = db.scalar(select(Job.kind).where(Job.id == job_id))
    if kind == "analysis":  # an analysis over other jobs' results (egosim.jobs.analysis)
        from egosim.jobs.analysis import execute_analysis

        return execute_analysis(ctx, job_id, workspace, run.progress)
    if kind == "pose":  # uploaded videos -> the session's 3D keypoints (egosim.jobs.pose)
        from egosim.jobs.pose import execute_pose

        return execute_pose(ctx, job_id, workspace, run.progress)
    with ctx.db.session() as db:
        job = db.get(Job, job_id)
        record = db.get(SessionRecord, job.session_id) if job else None
        if job is None or record is None:
            raise InputError("the job's session was deleted")
        embodiment, modalities, options = job.embodiment, job.modalities, dict(job.options or {})
        frames = (job.frame_start, job.frame_stop) if job.frame_start is not None or job.frame_stop is not None else None
        age_months = record.age_months
        session_key = record.storage_key
        # The coding pinned at creation, read from its stored events (exactly what was accepted at upload);
        # None when the job has none or it was deleted since: the job then runs without a comparison.
        coding = coding_of(db, job.coding_id) if job.coding_id else None
    registry.get(embodiment)  # InputError naming the available ones if it vanished since the job was created
    run.progress(0.0, "loading session")
    started = time.perf_counter()
    with ctx.storage.local_session(session_key) as session_path:  # object storage: a copy in local scratch
        session = load_session(session_path)
    import_seconds = time.perf_counter() - started
    if age_months is None:
        age_months = session.subject.age_months
    return run_retarget(
        session, embodiment, workspace, modalities=modalities, frames=frames, options=options,
        age_months=age_months, progress=run.progress, import_seconds=import_seconds, coding=coding,
    )


def json_safe(value: Any) -> Any:
    """The report with NaN/inf as null: PostgreSQL's JSON refuses them, and so do strict clients."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    if hasattr(value, "item") and callable(value.item):  # numpy scalars
        return json_safe(value.item())
    return value


def _commit(ctx: JobContext, job_id: str, attempt: int, workspace, report: dict[str, Any], duration: float) -> str:
    files = describe_files(workspace)
    report = json_safe(report)
    # Object storage uploads the files here, outside the transaction (unpublished until commit_job below).
    ctx.storage.stage_job(job_id, workspace)
    with ctx.db.session() as db:
        job = db.get(Job, job_id)
        done = db.execute(
            update(Job).where(_owned(job_id, attempt)).values(
                status="succeeded", progress=1.0, message="done", finished_at=utcnow(), duration_s=duration, report=report
            )
        )
        if done.rowcount != 1:
            return "cancelled"
        if job.kind == "analysis":  # no report rows: its result is the job's report and its files
            record_artifacts(db, job_id, files)
        elif job.kind == "pose":  # and its session becomes ready, in the same transaction
            from egosim.jobs.pose import record_pose_result

            record_artifacts(db, job_id, files)
            record_pose_result(db, job_id, report)
        else:
            record_results(db, job_id, job.lab_id, report, files, workspace)
        # The publish (a rename; the manifest object for object storage) happens while the job row is locked by
        # the UPDATE above: if it fails, nothing is recorded.
        ctx.storage.commit_job(job_id, workspace)
        kind = job.kind
    if kind == "pose":
        from egosim.jobs.pose import discard_inputs

        discard_inputs(ctx, job_id)
    return "succeeded"
