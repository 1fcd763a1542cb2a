"""Behaviour annotation (CONTRACT §8) over the API: expert codings uploaded to a session, a job's detected
self-touch / hand-regard events, and the job's comparison of the two.

Sets are immutable: an upload stores its files, parses them once and keeps the episodes as event rows, so jobs
(`jobs.coding_id`, pinned at creation) and queries read the rows, never the files again.
"""

from __future__ import annotations

import hashlib
import json
import logging
import re
import shutil
import uuid
from pathlib import Path
from typing import Annotated, Any, Literal

from fastapi import APIRouter, File, Form, HTTPException, Query, Response, UploadFile
from sqlalchemy import Select, func, or_, select, update
from sqlalchemy.exc import IntegrityError

from egosim.annotation.episodes import Coding
from egosim.api.deps import ContextDep, DbDep, LabDep, LimitQuery, OffsetQuery
from egosim.api.routes.jobs import owned_job
from egosim.api.routes.sessions import is_id, owned_session
from egosim.api.schemas import (
    AnnotationEventList,
    AnnotationEventOut,
    AnnotationKind,
    AnnotationSource,
    CodingDetail,
    CodingList,
    CodingOut,
    ComparisonOut,
    Limb,
    Problem,
    Region,
)
from egosim.db.models import AnnotationEvent, AnnotationSet, Job, SessionRecord, new_id
from egosim.errors import InputError
from egosim.jobs.results import store_annotation_set
from egosim.jobs.storage import StorageUnavailable

log = logging.getLogger("egosim.api")
router = APIRouter(tags=["annotations"])

#: files per upload (TinyTouch's per-limb CSVs are four; a few recordings' worth at most)
MAX_FILES = 32
_UNSAFE = re.compile(r"[^A-Za-z0-9._-]+")
_DOTS = re.compile(r"\.{2,}")
_ERRORS = {401: {"model": Problem}, 404: {"model": Problem}}
_UPLOAD_ERRORS = {
    400: {"model": Problem, "description": "an empty file"},
    401: {"model": Problem},
    404: {"model": Problem},
    413: {"model": Problem, "description": "larger than EGOSIM_MAX_UPLOAD_BYTES"},
    415: {"model": Problem, "description": "not a coding format egosim reads"},
    422: {"model": Problem, "description": "the files cannot be read as a coding, or it runs past the session"},
    409: {"model": Problem, "description": "the session is not ready (uploaded as videos, its pose job has not ended)"},
}

SourceForm = Annotated[Literal["manual", "reviewed"], Form(description="manual (an expert's coding) or reviewed")]
StartQuery = Annotated[float | None, Query(ge=0, le=1e9, description="events ending after this (session seconds)")]
EndQuery = Annotated[float | None, Query(ge=0, le=1e9, description="events starting before this (session seconds)")]
LocationQuery = Annotated[str | None, Query(max_length=8, pattern=r"^[0-9]{1,2}B?[LR]$", description="first location, e.g. 5L")]
IdQuery = Annotated[str | None, Query(pattern=r"^[0-9a-f]{32}$")]


def _safe_name(filename: str | None, taken: set[str]) -> str:
    """A storable name keeping what the importers read from it (extension, limb tokens such as _LH)."""
    base = Path((filename or "").replace("\\", "/")).name
    base = _UNSAFE.sub("_", _DOTS.sub(".", base))
    stem, dot, suffix = base.rpartition(".")
    if not dot or len(suffix) > 10:  # no extension
        stem, suffix = base, ""
    stem = stem.lstrip("._-")[:90] or "coding"  # names start with a letter or digit
    name = f"{stem}.{suffix}" if suffix else stem
    if name.lower() in taken:  # renaming one could change what an importer reads from its name
        raise InputError(f"two files named {name!r} in one upload; upload one recording's files, each once")
    taken.add(name.lower())
    return name


def _spool(files: list[UploadFile], folder: Path) -> list[tuple[Path, str]]:
    """Copy the uploads into `folder` (chunks, hashing as it goes): [(path, sha256)]."""
    folder.mkdir(parents=True)
    taken: set[str] = set()
    out = []
    for upload in files:
        target = folder / _safe_name(upload.filename, taken)
        digest, size = hashlib.sha256(), 0
        with open(target, "wb") as fh:
            for chunk in iter(lambda: upload.file.read(1 << 20), b""):  # noqa: B023 - consumed in this iteration
                digest.update(chunk)
                size += len(chunk)
                fh.write(chunk)
        if size == 0:
            raise InputError(f"the uploaded file {target.name!r} is empty", http_status=400)
        out.append((target, digest.hexdigest()))
    return out


def _read_checked(paths: list[Path], fmt: str | None, fps: float | None, source: str, session: SessionRecord) -> Coding:
    """The files as one coding (the same importers as `egosim coding import`), checked against the session."""
    from egosim.coding import check_duration, read_coding

    try:
        coding = read_coding(paths, fps=fps, format=fmt, source=source)
    except InputError:
        raise
    except Exception as exc:  # a file that trips an importer is still the client's bad file
        log.warning("coding importer failed on an upload", exc_info=True)
        raise InputError(f"cannot read these files as a coding ({type(exc).__name__}: {exc}); check them or pass format=",
                         http_status=422) from exc
    check_duration(coding, session.frames / session.fps)
    return coding


def coding_out(record: AnnotationSet, duplicate: bool = False) -> CodingOut:
    summary = record.summary or {}
    return CodingOut(
        id=record.id, session_id=record.session_id, job_id=record.job_id, source=record.source, format=record.format,
        fps=record.fps, duration_s=record.duration_s, files=list(record.files or []), meta=dict(record.meta or {}),
        episodes=summary.get("episodes", {}), distribution=summary.get("distribution", {}),
        hand_regard=summary.get("hand_regard", {"episodes": 0, "seconds": 0.0}), event_count=summary.get("events", 0),
        created_at=record.created_at, duplicate=duplicate,
    )


def _event_out(event: AnnotationEvent, record: AnnotationSet | Any) -> AnnotationEventOut:
    return AnnotationEventOut(
        id=event.id, set_id=event.set_id, session_id=record.session_id, job_id=record.job_id, source=record.source,
        kind=event.kind, limb=event.limb, location=event.location, region=event.region, locations=list(event.path or []),
        onset_s=event.onset_s, offset_s=event.offset_s, duration_s=event.duration_s, data=dict(event.data or {}),
    )


def owned_coding(db: DbDep, lab_id: str, coding_id: str) -> AnnotationSet:
    record = db.get(AnnotationSet, coding_id) if is_id(coding_id) else None
    if record is None or record.lab_id != lab_id:
        raise HTTPException(status_code=404, detail=f"no coding {coding_id!r}")
    return record


def coding_for_job(db: DbDep, lab_id: str, session: SessionRecord, coding_id: str | None) -> str | None:
    """The coding a new job compares with: the one named (it must be a manual/reviewed set of that session), or
    the session's newest manual/reviewed set, or None."""
    if coding_id is not None:
        record = owned_coding(db, lab_id, coding_id)
        if record.session_id != session.id:
            raise InputError(f"coding {coding_id} belongs to another session, not {session.id}")
        if record.source == "detected":
            raise InputError(f"{coding_id} is a job's detected annotation, not a coding; name a manual or reviewed one")
        return record.id
    return db.scalar(
        select(AnnotationSet.id)
        .where(AnnotationSet.session_id == session.id, AnnotationSet.source.in_(("manual", "reviewed")))
        .order_by(AnnotationSet.created_at.desc(), AnnotationSet.id.desc())
        .limit(1)
    )


@router.post(
    "/sessions/{session_id}/codings",
    status_code=201,
    response_model=CodingOut,
    responses=_UPLOAD_ERRORS,
    summary="Upload a manual coding of a session (TinyTouch, per-limb CSV, Datavyu, plain CSV)",
)
def upload_coding(
    lab: LabDep,
    ctx: ContextDep,
    db: DbDep,
    session_id: str,
    files: Annotated[list[UploadFile] | None, File(description="one or more files of one recording's coding")] = None,
    format: Annotated[str | None, Form(max_length=64, description="override format detection")] = None,
    fps: Annotated[float | None, Form(gt=0, le=10000, description="frame rate the coding counts frames at")] = None,
    source: SourceForm = "manual",
    min_duration_ms: Annotated[float, Form(ge=0, le=600_000, description="drop shorter touches (0: as coded)")] = 0,
) -> CodingOut:
    session = owned_session(db, lab.id, session_id)  # before the files: another lab's session is a 404, not a 422
    if session.status != "ready":  # uploaded as videos: its length is not known before its pose job ends
        from egosim.jobs.pose import not_ready_detail

        raise HTTPException(status_code=409, detail=not_ready_detail(db, session))
    if not files:
        raise InputError("upload the coding as one or more multipart fields named `files`")
    if len(files) > MAX_FILES:
        raise InputError(f"{len(files)} files in one upload; at most {MAX_FILES} (one recording's coding)")
    folder = ctx.storage.upload_dir / uuid.uuid4().hex
    try:
        spooled = _spool(files, folder)
        params = json.dumps({"format": format, "fps": fps, "source": source, "min_ms": min_duration_ms}, sort_keys=True)
        listing = "\n".join(sorted(f"{p.name}\t{sha}" for p, sha in spooled))
        upload_key = hashlib.sha256(f"{listing}\n{params}".encode()).hexdigest()
        existing = db.scalar(select(AnnotationSet).where(AnnotationSet.session_id == session.id, AnnotationSet.upload_key == upload_key))
        if existing is not None:
            return coding_out(existing, duplicate=True)
        coding = _read_checked([p for p, _ in spooled], format, fps, source, session)
        if min_duration_ms:
            coding = coding.longer_than(min_duration_ms / 1000.0)
        coding.files = tuple(p.name for p, _ in spooled)  # as stored (an importer may keep the spool paths)
        coding.source = source
        set_id, key = new_id(), None
        # Rows and files go in together: on any failure both are undone, and the session and its earlier
        # codings were never touched.
        try:
            record = store_annotation_set(db, lab_id=lab.id, session_id=session.id, coding=coding, set_id=set_id,
                                          upload_key=upload_key)
            key = record.storage_key = ctx.storage.put_coding(session.id, set_id, folder)
            db.commit()
        except IntegrityError:  # the same files uploaded twice at once: the other request won
            db.rollback()
            if key:
                ctx.storage.delete_coding(key)
            existing = db.scalar(select(AnnotationSet).where(AnnotationSet.session_id == session.id, AnnotationSet.upload_key == upload_key))
            if existing is None:
                raise
            return coding_out(existing, duplicate=True)
        except BaseException:
            db.rollback()
            if key:
                ctx.storage.delete_coding(key)
            raise
        return coding_out(record)
    except StorageUnavailable as exc:  # rows and files were undone above: the upload can be sent again
        raise HTTPException(status_code=503, detail=f"coding storage unavailable, try again later: {exc}",
                            headers={"Retry-After": "5"}) from exc
    finally:
        shutil.rmtree(folder, ignore_errors=True)


@router.get("/sessions/{session_id}/codings", response_model=CodingList, responses=_ERRORS)
def list_codings(
    lab: LabDep,
    db: DbDep,
    session_id: str,
    source: AnnotationSource | None = None,
    limit: LimitQuery = 50,
    offset: OffsetQuery = 0,
) -> CodingList:
    """The session's annotation sets, newest first: uploaded codings and the sets its jobs detected."""
    session = owned_session(db, lab.id, session_id)
    base = select(AnnotationSet).where(AnnotationSet.session_id == session.id)
    if source:
        base = base.where(AnnotationSet.source == source)
    count = db.scalar(select(func.count()).select_from(base.subquery())) or 0
    rows = db.scalars(base.order_by(AnnotationSet.created_at.desc(), AnnotationSet.id).limit(limit).offset(offset)).all()
    return CodingList(data=[coding_out(r) for r in rows], count=count)


@router.get("/codings/{coding_id}", response_model=CodingDetail, responses=_ERRORS)
def get_coding(lab: LabDep, db: DbDep, coding_id: str) -> CodingDetail:
    """One set with all its events (for a filtered, paginated view use GET /annotations?coding_id=…)."""
    record = owned_coding(db, lab.id, coding_id)
    events = db.scalars(
        select(AnnotationEvent).where(AnnotationEvent.set_id == record.id).order_by(AnnotationEvent.onset_s, AnnotationEvent.id)
    ).all()
    return CodingDetail(**coding_out(record).model_dump(), events=[_event_out(e, record) for e in events])


@router.delete(
    "/codings/{coding_id}",
    status_code=204,
    response_class=Response,
    responses={**_ERRORS, 409: {"model": Problem, "description": "a job's detected set (it goes with the job)"}},
)
def delete_coding(lab: LabDep, db: DbDep, ctx: ContextDep, coding_id: str) -> Response:
    """Delete an uploaded coding and its files. Finished jobs keep their comparison; queued ones run without."""
    record = owned_coding(db, lab.id, coding_id)
    if record.source == "detected":
        raise HTTPException(status_code=409, detail=f"{record.id} was detected by job {record.job_id}; it is kept with the job")
    db.execute(update(Job).where(Job.coding_id == record.id).values(coding_id=None))
    key = record.storage_key
    db.delete(record)
    db.commit()
    if key:
        ctx.storage.delete_coding(key)
    return Response(status_code=204)


def _filtered(
    base: Select, kind: str | None, limb: str | None, region: str | None, location: str | None,
    start: float | None, end: float | None,
) -> Select:
    if start is not None and end is not None and end <= start:
        raise InputError(f"end ({end}) must be after start ({start})")
    if kind:
        base = base.where(AnnotationEvent.kind == kind)
    if limb:
        base = base.where(AnnotationEvent.limb == limb)
    if region:
        base = base.where(AnnotationEvent.region == region)
    if location:
        base = base.where(AnnotationEvent.location == location)
    # Overlap with [start, end): offsets are exclusive, so an event ending at `start` is out, but a
    # zero-length one at `start` is in.
    if start is not None:
        base = base.where(or_(AnnotationEvent.offset_s > start, AnnotationEvent.onset_s >= start))
    if end is not None:
        base = base.where(AnnotationEvent.onset_s < end)
    return base


def _events_query() -> Select:
    """Events with the columns of their set that an answer repeats (one join, no set objects loaded)."""
    return select(AnnotationEvent, AnnotationSet.session_id, AnnotationSet.job_id, AnnotationSet.source).join(
        AnnotationSet, AnnotationSet.id == AnnotationEvent.set_id
    )


def _events_page(db: DbDep, base: Select, limit: int, offset: int) -> AnnotationEventList:
    count = db.scalar(select(func.count()).select_from(base.with_only_columns(AnnotationEvent.id).subquery())) or 0
    rows = db.execute(base.order_by(AnnotationEvent.onset_s, AnnotationEvent.id).limit(limit).offset(offset)).all()
    return AnnotationEventList(data=[_event_out(row[0], row) for row in rows], count=count)


@router.get("/jobs/{job_id}/annotations", response_model=AnnotationEventList, responses=_ERRORS)
def job_annotations(
    lab: LabDep,
    db: DbDep,
    job_id: str,
    kind: AnnotationKind | None = None,
    limb: Limb | None = None,
    region: Region | None = None,
    location: LocationQuery = None,
    start: StartQuery = None,
    end: EndQuery = None,
    limit: LimitQuery = 50,
    offset: OffsetQuery = 0,
) -> AnnotationEventList:
    """The self-touch and hand-regard events the job detected, by onset (empty until it succeeded, and for
    embodiments without touch)."""
    job = owned_job(db, lab.id, job_id)
    base = _events_query().where(AnnotationSet.job_id == job.id, AnnotationSet.source == "detected")
    return _events_page(db, _filtered(base, kind, limb, region, location, start, end), limit, offset)


@router.get(
    "/jobs/{job_id}/comparison",
    response_model=ComparisonOut,
    responses={**_ERRORS, 409: {"model": Problem, "description": "the job has not succeeded"}},
)
def job_comparison(lab: LabDep, db: DbDep, job_id: str) -> ComparisonOut:
    """Detected vs coded (report.json → annotations.comparison). 404 when the job ran without a coding or its
    embodiment detected nothing to compare; 409 while it has not succeeded."""
    job = owned_job(db, lab.id, job_id)
    if job.status != "succeeded":
        raise HTTPException(status_code=409, detail=f"job {job.id} is {job.status}; its comparison exists once it succeeded")
    annotations = (job.report or {}).get("annotations")
    comparison = annotations.get("comparison") if isinstance(annotations, dict) else None
    detected = db.scalar(select(AnnotationSet).where(AnnotationSet.job_id == job.id, AnnotationSet.source == "detected"))
    if not isinstance(comparison, dict):
        if not isinstance(annotations, dict):
            detail = f"job {job.id} has no behaviour annotation (embodiment {job.embodiment!r} reports none): nothing to compare"
        else:
            detail = (f"job {job.id} ran without a coding: upload one (POST /api/v1/sessions/{job.session_id}/codings) "
                      "and start a new job")
        raise HTTPException(status_code=404, detail=detail)
    compared_with = (detected.meta or {}).get("compared_with") if detected is not None else job.coding_id
    still_there = compared_with is not None and db.get(AnnotationSet, compared_with) is not None
    return ComparisonOut(job_id=job.id, coding_id=compared_with if still_there else None,
                         detected_id=detected.id if detected is not None else None, comparison=comparison)


@router.get("/annotations", response_model=AnnotationEventList, responses={401: {"model": Problem}})
def query_annotations(
    lab: LabDep,
    db: DbDep,
    session_id: IdQuery = None,
    job_id: IdQuery = None,
    coding_id: IdQuery = None,
    source: AnnotationSource | None = None,
    kind: AnnotationKind | None = None,
    limb: Limb | None = None,
    region: Region | None = None,
    location: LocationQuery = None,
    start: StartQuery = None,
    end: EndQuery = None,
    limit: LimitQuery = 50,
    offset: OffsetQuery = 0,
) -> AnnotationEventList:
    """Events across the lab's annotation sets, by session, job, set, source, limb, region, location and time."""
    base = _events_query().where(AnnotationEvent.lab_id == lab.id)
    for column, value in ((AnnotationSet.session_id, session_id), (AnnotationSet.job_id, job_id),
                          (AnnotationSet.id, coding_id), (AnnotationSet.source, source)):
        if value:
            base = base.where(column == value)
    return _events_page(db, _filtered(base, kind, limb, region, location, start, end), limit, offset)

