"""Batches (studies, CONTRACT §9): one retarget job per session × embodiment, made and queued exactly as POST /jobs
makes them (api.routes.jobs.build_job), so N workers share them; aggregate status and progress, cancel, resume
(re-submitting the same batch, or POST /batches/{id}/retry, queues again only its failed and cancelled jobs), and a
summary table of every job's report numbers (JSON or CSV).

A retried job keeps its id and its attempt counter, which goes on rising: the attempt number stays a valid fencing
token (egosim.jobs.runner), so a run left over from an earlier attempt can never record anything.
"""

from __future__ import annotations

import hashlib
import json
import logging
from typing import Annotated, Any, Literal

from fastapi import APIRouter, HTTPException, Query
from fastapi.responses import Response
from sqlalchemy import select, update
from sqlalchemy.exc import IntegrityError

from egosim.api.deps import ContextDep, DbDep, DispatcherDep, LabDep, LimitQuery, OffsetQuery, page
from egosim.api.routes.jobs import build_job, commit_or_409
from egosim.api.routes.sessions import is_id, owned_session
from egosim.api.schemas import BatchCreate, BatchJobOut, BatchList, BatchOut, BatchSummary, JobCreate, Problem
from egosim.batch import REPORT_COLUMNS, summary_csv
from egosim.db.models import FINISHED_STATUSES, JOB_STATUSES, Batch, BatchJob, Job, SessionRecord, utcnow

log = logging.getLogger("egosim.api")
router = APIRouter(prefix="/batches", tags=["batches"])
_ERRORS = {401: {"model": Problem}, 404: {"model": Problem}}
_SUBMIT_ERRORS = {
    **_ERRORS,
    409: {"model": Problem, "description": "a session was deleted meanwhile"},
    422: {"model": Problem, "description": "unknown embodiment, modality or option"},
    503: {"model": Problem, "description": "the job queue is unreachable; nothing was created or queued again"},
}
#: the summary's columns (the report's top-level numbers: egosim.pipeline.top_level)
SUMMARY_COLUMNS = ("job_id", "session_id", "session", "embodiment", "status", "attempts", "error", *REPORT_COLUMNS)
RETRYABLE = ("failed", "cancelled")


def owned_batch(db: DbDep, lab_id: str, batch_id: str) -> Batch:
    batch = db.get(Batch, batch_id) if is_id(batch_id) else None
    if batch is None or batch.lab_id != lab_id:
        raise HTTPException(status_code=404, detail=f"no batch {batch_id!r}")
    return batch


def batch_jobs(db: DbDep, batch: Batch) -> list[Job]:
    """The batch's jobs in its order: session by session (as listed), embodiment by embodiment."""
    jobs = list(db.scalars(select(Job).join(BatchJob, BatchJob.job_id == Job.id).where(BatchJob.batch_id == batch.id)))
    sessions = {s: i for i, s in enumerate(batch.session_ids or [])}
    embodiments = {e: i for i, e in enumerate(batch.embodiments or [])}
    return sorted(jobs, key=lambda j: (sessions.get(j.session_id, 1 << 30), embodiments.get(j.embodiment, 1 << 30), j.id))


def _status(jobs: list[Job], cancelled: bool) -> str:
    statuses = [j.status for j in jobs]
    if any(s in ("queued", "running") for s in statuses):
        return "queued" if all(s == "queued" for s in statuses) else "running"
    if all(s == "succeeded" for s in statuses):
        return "succeeded"
    if "failed" in statuses or not cancelled:
        return "failed"
    return "cancelled"


def batch_out(db: DbDep, batch: Batch, **extra: Any) -> BatchOut:
    jobs = batch_jobs(db, batch)
    counts = dict.fromkeys(JOB_STATUSES, 0)
    for j in jobs:
        counts[j.status] = counts.get(j.status, 0) + 1
    done = sum(1.0 if j.status in FINISHED_STATUSES else float(j.progress or 0.0) for j in jobs)
    return BatchOut(
        id=batch.id, status=_status(jobs, batch.cancelled_at is not None), progress=min(done / len(jobs), 1.0) if jobs else 1.0,
        counts=counts, jobs_total=len(jobs), session_ids=list(batch.session_ids or []),
        embodiments=list(batch.embodiments or []), modalities=batch.modalities, options=dict(batch.options or {}),
        created_at=batch.created_at, cancelled_at=batch.cancelled_at,
        jobs=[BatchJobOut.model_validate(j) for j in jobs], **extra,
    )


def _key(session_ids: list[str], embodiments: list[str], modalities: list[str] | None, options: dict[str, Any]) -> str:
    """The same sessions, embodiments, modalities and options give the same key: re-submitting resumes."""
    spec = {"sessions": sorted(session_ids), "embodiments": sorted(embodiments),
            "modalities": sorted(modalities) if modalities is not None else None, "options": options}
    return hashlib.sha256(json.dumps(spec, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def _new_jobs(db: DbDep, ctx: ContextDep, lab_id: str, sessions: list[SessionRecord], embodiments: list[str],
              modalities: list[str] | None, options: dict[str, Any], have: frozenset | set = frozenset()) -> list[Job]:
    """Validated job rows (not added) for every session × embodiment pair not in `have`."""
    return [
        build_job(db, ctx, lab_id, session, JobCreate(session_id=session.id, embodiment=e, modalities=modalities, options=options))
        for session in sessions for e in embodiments if (session.id, e) not in have
    ]


def _dispatch(db: DbDep, dispatcher: DispatcherDep, job_ids: list[str], undo: dict[str, dict[str, Any]]) -> bool:
    """Send every job to the queue. When the broker refuses one, undo this request (new jobs removed, re-queued
    ones back to what they were: `undo` maps each re-queued id to its old values), all or nothing, and return
    False; if a worker already took one of them the messages did reach the broker: keep everything (the
    reconciler re-sends what is still queued) and return True."""
    failed_at = ""
    for job_id in job_ids:
        try:
            dispatcher.submit(job_id)
        except Exception as exc:  # the broker is down
            log.error("cannot dispatch job %s of a batch (%s)", job_id, exc)
            failed_at = job_id
            break
    else:
        return True
    new = [j for j in job_ids if j not in undo]
    changed = 0
    if new:
        changed += db.execute(Job.__table__.delete().where(Job.id.in_(new), Job.status == "queued", Job.attempts == 0)).rowcount
    for job_id, old in undo.items():
        changed += db.execute(update(Job).where(Job.id == job_id, Job.status == "queued", Job.attempts == old["attempts"])
                              .values(**{k: v for k, v in old.items() if k != "attempts"})).rowcount
    if changed != len(job_ids):  # some job was already taken: the broker works for it, keep the batch as it is
        db.rollback()
        log.warning("dispatch of a batch failed after job %s, but workers already took some; the rest will be re-sent",
                    failed_at)
        return True
    db.commit()
    return False


def _requeue(db: DbDep, ctx: ContextDep, jobs: list[Job]) -> dict[str, dict[str, Any]]:
    """Queue again every failed or cancelled job (never a succeeded one); their old values, by id."""
    undo: dict[str, dict[str, Any]] = {}
    now = utcnow()
    for job in jobs:
        if job.status not in RETRYABLE:
            continue
        old = {"status": job.status, "message": job.message, "error": job.error, "finished_at": job.finished_at,
               "max_attempts": job.max_attempts, "enqueued_at": job.enqueued_at, "progress": job.progress}
        done = db.execute(
            update(Job).where(Job.id == job.id, Job.status.in_(RETRYABLE), Job.attempts == job.attempts).values(
                status="queued", progress=0.0, message="queued again (batch retry)", error=None, finished_at=None,
                heartbeat_at=None, enqueued_at=now, max_attempts=job.attempts + ctx.settings.job_max_attempts,
            )
        )
        if done.rowcount == 1:
            undo[job.id] = {**old, "attempts": job.attempts}
    return undo


def _resume(db: DbDep, ctx: ContextDep, dispatcher: DispatcherDep, batch: Batch, lab_id: str, resumed: bool) -> BatchOut:
    """Queue again the batch's failed/cancelled jobs, and make the jobs it misses (a pair whose session still
    exists but whose job is gone); 503 (and nothing changed) when the broker refuses them."""
    jobs = batch_jobs(db, batch)
    have = {(j.session_id, j.embodiment) for j in jobs}
    alive = [s for s in (db.get(SessionRecord, sid) for sid in batch.session_ids or []) if s is not None and s.lab_id == lab_id]
    new = _new_jobs(db, ctx, lab_id, alive, list(batch.embodiments or []), batch.modalities, dict(batch.options or {}), have)
    undo = _requeue(db, ctx, jobs)
    for job in new:
        db.add(job)
    db.flush()
    for job in new:
        db.add(BatchJob(batch_id=batch.id, job_id=job.id))
    cancelled_at = batch.cancelled_at
    batch.cancelled_at = None
    commit_or_409(db, "a session of the batch was deleted while it was being resumed; try again")
    ids = [*undo, *(j.id for j in new)]
    if not _dispatch(db, dispatcher, ids, undo):
        db.execute(update(Batch).where(Batch.id == batch.id).values(cancelled_at=cancelled_at))
        db.commit()
        raise HTTPException(status_code=503, detail="the job queue (broker) is unreachable; nothing was queued again, "
                                                    "try again later")
    db.expire_all()
    return batch_out(db, batch, resumed=resumed, requeued=len(undo))


@router.post("", status_code=202, response_model=BatchOut, responses=_SUBMIT_ERRORS, response_model_exclude_none=True)
def create_batch(lab: LabDep, db: DbDep, ctx: ContextDep, dispatcher: DispatcherDep, body: BatchCreate) -> BatchOut:
    """One job per session × embodiment. The same batch again (same sessions, embodiments, modalities and
    options) resumes it: only its failed and cancelled jobs run again, never a succeeded one."""
    session_ids = list(dict.fromkeys(body.session_ids))
    embodiments = list(dict.fromkeys(body.embodiments))
    sessions = [owned_session(db, lab.id, sid) for sid in session_ids]
    modalities = list(body.modalities) if body.modalities is not None else None
    jobs = _new_jobs(db, ctx, lab.id, sessions, embodiments, modalities, body.options)  # validates every pair first
    key = _key(session_ids, embodiments, modalities, body.options)
    existing = db.scalar(select(Batch).where(Batch.lab_id == lab.id, Batch.batch_key == key))
    if existing is not None:  # the validated rows above are dropped: the batch's own definition is resumed
        return _resume(db, ctx, dispatcher, existing, lab.id, resumed=True)
    batch = Batch(lab_id=lab.id, batch_key=key, session_ids=session_ids, embodiments=embodiments, modalities=modalities,
                  options=body.options)
    db.add(batch)
    db.add_all(jobs)
    db.flush()
    db.add_all([BatchJob(batch_id=batch.id, job_id=j.id) for j in jobs])
    try:
        db.commit()  # every row exists before any worker can see a message
    except IntegrityError as exc:
        db.rollback()
        existing = db.scalar(select(Batch).where(Batch.lab_id == lab.id, Batch.batch_key == key))
        if existing is not None:  # the same batch submitted twice at once: one made it, the other resumes it
            return _resume(db, ctx, dispatcher, existing, lab.id, resumed=True)
        raise HTTPException(status_code=409, detail="a session was deleted while the batch was being created; "
                                                    "upload it again or leave it out") from exc
    if not _dispatch(db, dispatcher, [j.id for j in jobs], {}):
        db.execute(Batch.__table__.delete().where(Batch.id == batch.id))
        db.commit()
        raise HTTPException(status_code=503, detail="the job queue (broker) is unreachable; no batch was created, "
                                                    "try again later")
    db.expire_all()
    return batch_out(db, batch)


@router.get("", response_model=BatchList, responses=_ERRORS, response_model_exclude_none=True)
def list_batches(lab: LabDep, db: DbDep, limit: LimitQuery = 20, offset: OffsetQuery = 0) -> BatchList:
    count, rows = page(db, select(Batch).where(Batch.lab_id == lab.id), (Batch.created_at.desc(), Batch.id), limit, offset)
    return BatchList(data=[batch_out(db, b) for b in rows], count=count)


@router.get("/{batch_id}", response_model=BatchOut, responses=_ERRORS, response_model_exclude_none=True)
def get_batch(lab: LabDep, db: DbDep, batch_id: str) -> BatchOut:
    """Aggregate status and progress, and every job's status."""
    return batch_out(db, owned_batch(db, lab.id, batch_id))


@router.post("/{batch_id}/cancel", response_model=BatchOut, responses=_ERRORS, response_model_exclude_none=True)
def cancel_batch(lab: LabDep, db: DbDep, batch_id: str) -> BatchOut:
    """Cancel every queued or running job of the batch (running ones stop at their next progress step); finished
    jobs stay as they are. Cancelling twice is fine; POST /retry (or the same batch again) resumes."""
    batch = owned_batch(db, lab.id, batch_id)
    ids = select(BatchJob.job_id).where(BatchJob.batch_id == batch.id)
    db.execute(update(Job).where(Job.id.in_(ids), Job.status.in_(("queued", "running")))
               .values(status="cancelled", finished_at=utcnow(), message="cancelled (batch)"))
    batch.cancelled_at = batch.cancelled_at or utcnow()
    db.commit()
    return batch_out(db, batch)


@router.post("/{batch_id}/retry", status_code=202, response_model=BatchOut, responses=_SUBMIT_ERRORS,
             response_model_exclude_none=True)
def retry_batch(lab: LabDep, db: DbDep, ctx: ContextDep, dispatcher: DispatcherDep, batch_id: str) -> BatchOut:
    """Queue again the failed and cancelled jobs (a succeeded job never runs again); `requeued` says how many."""
    return _resume(db, ctx, dispatcher, owned_batch(db, lab.id, batch_id), lab.id, resumed=False)


def summary_rows(db: DbDep, batch: Batch) -> list[dict[str, Any]]:
    from egosim.batch import report_numbers

    names = dict(db.execute(select(SessionRecord.id, SessionRecord.name).where(
        SessionRecord.id.in_(batch.session_ids or []))).all())
    return [
        {"job_id": j.id, "session_id": j.session_id, "session": names.get(j.session_id, ""), "embodiment": j.embodiment,
         "status": j.status, "attempts": j.attempts, "error": j.error, **report_numbers(j.report)}
        for j in batch_jobs(db, batch)
    ]


@router.get(
    "/{batch_id}/summary",
    response_model=BatchSummary,
    responses={**_ERRORS, 200: {"description": "the table", "content": {"application/json": {}, "text/csv": {}}}},
)
def get_summary(lab: LabDep, db: DbDep, batch_id: str,
                format: Annotated[Literal["json", "csv"], Query(description="csv: the same table as text/csv")] = "json"):
    """Every job's report numbers (egosim.pipeline.top_level; empty until the job succeeded), one row per job."""
    from egosim.api.errors import scrub_detail

    batch = owned_batch(db, lab.id, batch_id)
    rows = summary_rows(db, batch)
    for row in rows:  # the wire shows file names only (as GET /jobs/{id})
        row["error"] = None if row["error"] is None else scrub_detail(row["error"])
    if format == "csv":
        return Response(summary_csv(rows, SUMMARY_COLUMNS), media_type="text/csv",
                        headers={"Content-Disposition": f'attachment; filename="batch-{batch.id}-summary.csv"'})
    return BatchSummary(batch_id=batch.id, columns=list(SUMMARY_COLUMNS), rows=rows)
