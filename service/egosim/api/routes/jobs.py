"""Jobs: create (validated against the plugin registry), get, list with filters and pagination, cancel."""

from __future__ import annotations

import logging
from typing import Annotated

from fastapi import APIRouter, HTTPException, Query, Request, Response
from sqlalchemy import select, update
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from egosim import registry
from egosim.api.deps import (
    ContextDep,
    DbDep,
    DispatcherDep,
    EmbodimentQuery,
    KeyHeader,
    LabDep,
    LimitQuery,
    OffsetQuery,
    as_lab,
    page,
)
from egosim.api.routes.sessions import is_id, owned_session
from egosim.api.schemas import AnnotationOut, JobCreate, JobCreated, JobList, JobOut, JobStatus, Problem
from egosim.db.models import Annotation, Job, Lab, SessionRecord, utcnow
from egosim.errors import InputError

log = logging.getLogger("egosim.api")
router = APIRouter(prefix="/jobs", tags=["jobs"])
_ERRORS = {401: {"model": Problem}, 404: {"model": Problem}}


def owned_job(db: DbDep, lab_id: str, job_id: str) -> Job:
    job = db.get(Job, job_id) if is_id(job_id) else None
    if job is None or job.lab_id != lab_id:
        raise HTTPException(status_code=404, detail=f"no job {job_id!r}")
    return job


def _validate(body: JobCreate) -> None:
    from egosim.options import check_options  # light: standard library only

    info = registry.get(body.embodiment)  # InputError (422) naming the available embodiments
    assert info.manifest is not None
    offered = set(info.manifest.modalities)
    if body.modalities is not None and not set(body.modalities) <= offered:
        extra = sorted(set(body.modalities) - offered)
        raise InputError(f"embodiment {body.embodiment!r} has no {', '.join(extra)}; it offers {sorted(offered) or 'none'}")
    # names, declared types, ranges and choices, finite bounded numbers, bounded strings and total size
    check_options(body.options, info.manifest)
    frames = body.frames
    if frames and frames.start is not None and frames.stop is not None and frames.stop <= frames.start:
        raise InputError("frames.stop must be greater than frames.start")


@router.post(
    "",
    status_code=202,
    response_model=JobCreated,
    responses={**_ERRORS, 409: {"model": Problem, "description": "the session or coding was deleted meanwhile, or "
                                                          "the session is not ready (its videos are processing)"},
               422: {"model": Problem, "description": "unknown embodiment, modality or option"},
               503: {"model": Problem, "description": "the job queue is unreachable"}},
)
def create_job(lab: LabDep, db: DbDep, ctx: ContextDep, dispatcher: DispatcherDep, body: JobCreate) -> JobCreated:
    session = owned_session(db, lab.id, body.session_id)
    job = build_job(db, ctx, lab.id, session, body)
    db.add(job)
    commit_or_409(db, "the session or its coding was deleted while the job was being created; upload it again or "
                      "name another coding")  # fmt: skip
    return submit_new_job(db, dispatcher, job)


def commit_or_409(db: DbDep, detail: str) -> None:
    """Commit new rows (before any worker can see a message); a row they refer to that another request deleted
    since it was read makes the foreign key refuse them: 409 with `detail`, not a 500."""
    try:
        db.commit()
    except IntegrityError as exc:
        db.rollback()
        raise HTTPException(status_code=409, detail=detail) from exc


def build_job(db: DbDep, ctx: ContextDep, lab_id: str, session: SessionRecord, body: JobCreate) -> Job:
    """A validated retarget job row for `body` on `session` (an owned session), not yet added: POST /jobs and
    the batches' fan-out (api.routes.batches) make jobs the same way."""
    _validate(body)
    if session.status != "ready":  # uploaded as videos, its pose job has not made the 3D keypoints (yet)
        from egosim.jobs.pose import not_ready_detail

        raise HTTPException(status_code=409, detail=not_ready_detail(db, session))
    if body.frames and body.frames.start is not None and body.frames.start >= session.frames:
        raise InputError(f"frames.start {body.frames.start} is past the session's {session.frames} frames")
    from egosim.api.routes.annotations import coding_for_job  # that module builds on this one

    return Job(
        lab_id=lab_id, session_id=session.id, embodiment=body.embodiment, modalities=body.modalities, options=body.options,
        frame_start=body.frames.start if body.frames else None, frame_stop=body.frames.stop if body.frames else None,
        max_attempts=ctx.settings.job_max_attempts, message="queued",
        coding_id=coding_for_job(db, lab_id, session, body.coding_id),
    )


def submit_new_job(db: DbDep, dispatcher: DispatcherDep, job: Job) -> JobCreated:
    """Hand a just-committed job to the queue; when the broker refuses it, remove the row and answer 503 (unless a
    worker already took it). Used by POST /jobs and POST /analyses."""
    try:
        dispatcher.submit(job.id)
    except Exception as exc:  # the broker is down: say so, and leave no job behind
        # The client gets no id, so the row goes (docs/reliability.md, "Lost jobs and faults"): a 503 means nothing
        # was created and the same request can simply be sent again, never a second copy of a job running unseen.
        # Conditional: if a worker already took the job, the message did reach the broker and the job stands.
        gone = db.execute(Job.__table__.delete().where(Job.id == job.id, Job.status == "queued", Job.attempts == 0)).rowcount
        db.commit()
        if gone == 1:
            log.error("cannot dispatch job %s (%s); not created", job.id, exc)
            raise HTTPException(status_code=503, detail="the job queue (broker) is unreachable; no job was created, "
                                                        "try again later") from exc
        log.warning("dispatch of job %s reported %s, but a worker already took it", job.id, exc)
        db.refresh(job)
        return JobCreated(id=job.id, status=job.status)
    return JobCreated(id=job.id, status="queued")


@router.get("", response_model=JobList, responses=_ERRORS, response_model_exclude_none=True)
def list_jobs(
    lab: LabDep,
    db: DbDep,
    status: JobStatus | None = None,
    embodiment: EmbodimentQuery = None,
    session_id: Annotated[str | None, Query(pattern=r"^[0-9a-f]{32}$")] = None,
    limit: LimitQuery = 50,
    offset: OffsetQuery = 0,
) -> JobList:
    base = select(Job).where(Job.lab_id == lab.id)
    if status:
        base = base.where(Job.status == status)
    if embodiment:
        base = base.where(Job.embodiment == embodiment)
    if session_id:
        base = base.where(Job.session_id == session_id)
    count, rows = page(db, base, (Job.created_at.desc(), Job.id), limit, offset)
    return JobList(data=[JobOut.model_validate(j) for j in rows], count=count)


@router.get("/{job_id}", response_model=JobOut, responses=_ERRORS, response_model_exclude_none=True)
async def get_job(request: Request, key: KeyHeader, job_id: str) -> Response:
    # The endpoint clients poll: authentication, the read and the JSON in one worker thread (deps.as_lab).
    def read(lab: Lab, db: Session) -> bytes:
        return JobOut.model_validate(owned_job(db, lab.id, job_id)).model_dump_json(exclude_none=True).encode()

    return Response(await as_lab(request, key, read), media_type="application/json")


@router.post(
    "/{job_id}/cancel",
    response_model=JobOut,
    responses={**_ERRORS, 409: {"model": Problem, "description": "the job already finished"}},
    response_model_exclude_none=True,
)
def cancel_job(lab: LabDep, db: DbDep, job_id: str) -> JobOut:
    """Cancel a queued or running job (a running one stops at its next progress step). Cancelling twice is fine."""
    job = owned_job(db, lab.id, job_id)
    done = db.execute(
        update(Job).where(Job.id == job.id, Job.status.in_(("queued", "running")))
        .values(status="cancelled", finished_at=utcnow(), message="cancelled")
    )
    db.commit()
    db.refresh(job)
    if done.rowcount != 1 and job.status != "cancelled":
        raise HTTPException(status_code=409, detail=f"job {job.id} already {job.status}")
    return JobOut.model_validate(job)


@router.get("/{job_id}/markers", response_model=list[AnnotationOut], responses=_ERRORS)
def list_markers(lab: LabDep, db: DbDep, job_id: str) -> list[AnnotationOut]:
    """Time-ranged markers: the plugin's own ``/annotations/…`` stream messages and flagged frame ranges (the
    self-touch and hand-regard events are GET /jobs/{id}/annotations)."""
    job = owned_job(db, lab.id, job_id)
    rows = db.scalars(select(Annotation).where(Annotation.job_id == job.id).order_by(Annotation.id)).all()
    return [AnnotationOut.model_validate(r) for r in rows]
