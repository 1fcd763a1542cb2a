"""Sessions: streamed upload through the same importers as the CLI, idempotent by content hash; list, get, delete."""

from __future__ import annotations

import hashlib
import json
import logging
import re
import shutil
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any

from fastapi import APIRouter, File, Form, HTTPException, Response, UploadFile
from sqlalchemy import select, update
from sqlalchemy.exc import IntegrityError

from egosim.api.deps import ContextDep, DbDep, DispatcherDep, LabDep, LimitQuery, OffsetQuery, page
from egosim.api.schemas import Problem, SessionCreated, SessionList, SessionOut
from egosim.db.models import Job, SessionRecord, new_id
from egosim.errors import InputError
from egosim.jobs.context import JobContext
from egosim.jobs.storage import StorageUnavailable

log = logging.getLogger("egosim.api")
router = APIRouter(prefix="/sessions", tags=["sessions"])

_SUFFIX = re.compile(r"^\.[A-Za-z0-9]{1,10}$")
_ID = re.compile(r"[0-9a-f]{32}")
_ERRORS = {401: {"model": Problem}, 404: {"model": Problem}}
_UPLOAD_ERRORS = {
    202: {"model": SessionCreated, "description": "videos accepted: the session is processing (its pose job, job_id)"},
    400: {"model": Problem, "description": "the file cannot be read"},
    401: {"model": Problem},
    413: {"model": Problem, "description": "larger than EGOSIM_MAX_UPLOAD_BYTES (videos: EGOSIM_MAX_VIDEO_UPLOAD_BYTES)"},
    415: {"model": Problem, "description": "unsupported input format, or a video that cannot be decoded"},
    422: {"model": Problem, "description": "the file holds no usable session, or bad form fields"},
}


def _safe_suffix(filename: str | None) -> str:
    """Only the extension of the client's file name is used (format detection); never the name itself."""
    name = (filename or "").lower()
    for double in (".tar.gz", ".json.gz"):
        if name.endswith(double):
            return double
    suffix = Path(name).suffix
    return suffix if _SUFFIX.match(suffix) else ""


def client_name(filename: str | None) -> str:
    """The client's own name for its file, for error messages only (never a path here): the last part, printable,
    at most 100 characters."""
    base = re.split(r"[/\\]", filename or "")[-1]
    base = "".join(ch for ch in base if ch.isprintable()).strip()[:100]
    return base or "the uploaded file"


def _guarded(read: Callable[[], Any], path: Path, name: str = "") -> Any:
    """Run an importer on the spooled upload; every error names the client's file, never the server path it was
    spooled to."""
    from egosim.api.errors import scrub_detail

    name = name or "the uploaded file"
    known = {str(path): name, str(path.resolve()): name, str(path.parent.resolve()): "", str(path.parent): ""}
    # the spooled file's own name ("upload.npz"; bare "upload" only where it starts a message)
    known.update({path.name: name} if path.suffix else {f"{path.name}:": f"{name}:"})
    try:
        return read()
    except InputError as exc:
        exc.args = (scrub_detail(str(exc), known) or "the file cannot be read",)
        raise
    except Exception as exc:  # a file that trips an importer is still the client's bad file
        log.warning("importer failed on an upload", exc_info=True)
        reason = scrub_detail(f"{type(exc).__name__}: {str(exc)[:200]}", known)
        raise InputError(f"{name}: cannot read this file ({reason}); check its format or pass format=", http_status=422) from exc


def _read_input(path: Path, fmt: str | None, fps: float | None, age_months: float | None, name: str = "") -> Any:
    return _guarded(lambda: _read_any(path, fmt, fps, age_months), path, name)


def _read_any(path: Path, fmt: str | None, fps: float | None, age_months: float | None) -> Any:
    try:
        from egosim.io import read_input
    except ImportError:
        read_input = None
    if read_input is None:  # the importers are not installed yet: canonical session files only
        from egosim.session import is_canonical_file, load_session, validate_session

        if fmt not in (None, "egosim") or not is_canonical_file(path):
            from egosim.errors import UnsupportedFormatError

            raise UnsupportedFormatError("only canonical egosim session files (.npz) can be imported here") from None
        session = load_session(path)
        validate_session(session)
        return session
    return read_input(path, format=fmt, fps=fps, age_months=age_months)


def _spool(upload: UploadFile, folder: Path) -> tuple[Path, str, int]:
    """Copy the upload to `folder` in chunks, hashing as it goes."""
    folder.mkdir(parents=True)
    target = folder / f"upload{_safe_suffix(upload.filename)}"
    digest = hashlib.sha256()
    size = 0
    with open(target, "wb") as out:
        for chunk in iter(lambda: upload.file.read(1 << 20), b""):
            digest.update(chunk)
            size += len(chunk)
            out.write(chunk)
    return target, digest.hexdigest(), size


def _import(
    ctx: JobContext, source: Path, fmt: str | None, fps: float | None, age_months: float | None, name: str = "",
    sha256: str | None = None,
) -> tuple[Path, Any]:
    """The canonical file to store and what the record needs of it (`egosim.io.stream.Imported`). A canonical 3D
    session is checked and re-written chunk by chunk (bounded memory, #19/#20); other formats go through the
    importers, which hold the session's arrays (bounded by EGOSIM_MAX_ARRAY_BYTES)."""
    from egosim.io.stream import Imported, import_canonical
    from egosim.session import Session, save_session

    canonical = source.parent / "session.npz"
    if fmt in (None, "egosim"):
        streamed = _guarded(lambda: import_canonical(source, canonical, age_months=age_months, sha256=sha256), source, name)
        if streamed is not None:
            return canonical, streamed
    session = _read_input(source, fmt, fps, age_months, name)
    if not isinstance(session, Session):
        raise InputError(
            "this is a 2D keypoint session; triangulate it first (egosim triangulate) and upload the 3D session",
            http_status=422,
        )
    if age_months is not None:
        session.subject.age_months = age_months
    save_session(session, canonical)
    return canonical, Imported.of(session)


@router.post(
    "",
    status_code=201,
    response_model=SessionCreated,
    responses=_UPLOAD_ERRORS,
    summary="Upload a keypoint session (any supported format), or videos to turn into one",
)
def upload_session(
    lab: LabDep,
    ctx: ContextDep,
    db: DbDep,
    dispatcher: DispatcherDep,
    response: Response,
    file: Annotated[UploadFile | None, File(description="the session file (format auto-detected), or one video")] = None,
    format: Annotated[str | None, Form(max_length=64, description="override format detection")] = None,
    fps: Annotated[float | None, Form(gt=0, le=10000)] = None,
    age_months: Annotated[float | None, Form(ge=0, le=240)] = None,
    name: Annotated[str | None, Form(max_length=300)] = None,
    videos: Annotated[list[UploadFile] | None, File(description="videos, one per camera (named after the "
                                                                "calibration's cameras): answered 202, processing")] = None,
    calibration: Annotated[UploadFile | None, File(description="the cameras' calibration (Pose2Sim/Anipose TOML or "
                                                               "egosim JSON): needed for 2+ videos")] = None,
    estimator: Annotated[str | None, Form(max_length=100, description="videos: pose estimator (default mediapipe)")] = None,
    camera: Annotated[str | None, Form(max_length=100, description="one video: its camera in the calibration")] = None,
) -> SessionCreated:
    folder = ctx.storage.upload_dir / uuid.uuid4().hex
    try:
        from egosim.video.decode import is_video_path

        if videos or calibration is not None or (file is not None and is_video_path(file.filename or "")):
            from egosim.api.video_uploads import create_video_session

            response.status_code = 202  # a session made by a pose job (egosim.jobs.pose), docs/video.md
            return create_video_session(ctx, db, dispatcher, lab.id, folder, [*([file] if file else []), *(videos or [])],
                                        calibration, estimator=estimator, camera=camera, fps=fps, age_months=age_months,
                                        name=name)  # fmt: skip
        if file is None:
            raise InputError("send the session as file= (a keypoint file or one video), or videos as videos=")
        if estimator is not None or camera is not None:
            raise InputError("estimator= and camera= are for videos; this is a keypoint file")
        source, content_sha, size = _spool(file, folder)
        if size == 0:
            raise InputError("the uploaded file is empty", http_status=400)
        if size > ctx.settings.max_upload_bytes:  # the body limit of this route is the videos' (limits.BodySizeLimit)
            raise InputError(f"the file is larger than the server's limit of {ctx.settings.max_upload_bytes} bytes for "
                             "keypoint sessions (EGOSIM_MAX_UPLOAD_BYTES)", http_status=413)  # fmt: skip
        params = json.dumps({"format": format, "fps": fps, "age_months": age_months}, sort_keys=True)
        upload_key = hashlib.sha256(f"{content_sha}\n{params}".encode()).hexdigest()
        existing = db.scalar(select(SessionRecord).where(SessionRecord.lab_id == lab.id, SessionRecord.upload_key == upload_key))
        if existing is not None:
            return SessionCreated.model_validate(existing).model_copy(update={"duplicate": True})
        canonical, session = _import(ctx, source, format, fps, age_months, client_name(file.filename), content_sha)
        summary = session.summary()
        session_id = new_id()
        record = SessionRecord(
            id=session_id, lab_id=lab.id, name=(name or "").replace("\x00", "")[:300], content_sha256=content_sha, upload_key=upload_key,
            format=str(summary["format"])[:64], frames=int(summary["frames"]), keypoints=int(summary["keypoints"]),
            fps=float(summary["fps"]), age_months=session.age_months, size_bytes=size,
            storage_key=ctx.storage.put_session(session_id, canonical), notes=[str(n)[:1000] for n in session.notes[:50]],
        )
        db.add(record)
        try:
            db.commit()
        except IntegrityError:  # the same file uploaded twice at once: the other request won
            db.rollback()
            ctx.storage.delete_session(record.storage_key)
            existing = db.scalar(select(SessionRecord).where(SessionRecord.lab_id == lab.id, SessionRecord.upload_key == upload_key))
            if existing is None:
                raise
            return SessionCreated.model_validate(existing).model_copy(update={"duplicate": True})
        return SessionCreated.model_validate(record)
    except StorageUnavailable as exc:  # nothing was recorded: the same upload can simply be sent again
        raise HTTPException(status_code=503, detail=f"session storage unavailable, try again later: {exc}",
                            headers={"Retry-After": "5"}) from exc
    finally:
        shutil.rmtree(folder, ignore_errors=True)


@router.get("", response_model=SessionList, responses=_ERRORS)
def list_sessions(
    lab: LabDep,
    db: DbDep,
    limit: LimitQuery = 50,
    offset: OffsetQuery = 0,
) -> SessionList:
    base = select(SessionRecord).where(SessionRecord.lab_id == lab.id)
    count, rows = page(db, base, (SessionRecord.created_at.desc(), SessionRecord.id), limit, offset)
    from egosim.jobs.pose import session_states

    states = session_states(db, rows)
    return SessionList(data=[SessionOut.model_validate(r).model_copy(update=states.get(r.id, {})) for r in rows],
                       count=count)


def is_id(value: str) -> bool:
    """Ids are made by the server (32 hex digits); anything else cannot exist, so it is not even looked up."""
    return _ID.fullmatch(value) is not None


def owned_session(db: DbDep, lab_id: str, session_id: str) -> SessionRecord:
    record = db.get(SessionRecord, session_id) if is_id(session_id) else None
    if record is None or record.lab_id != lab_id:
        raise HTTPException(status_code=404, detail=f"no session {session_id!r}")
    return record


@router.get("/{session_id}", response_model=SessionOut, responses=_ERRORS)
def get_session(lab: LabDep, db: DbDep, session_id: str) -> SessionOut:
    from egosim.jobs.pose import session_states

    record = owned_session(db, lab.id, session_id)
    return SessionOut.model_validate(record).model_copy(update=session_states(db, [record]).get(record.id, {}))


@router.delete("/{session_id}", status_code=204, responses=_ERRORS, response_class=Response)
def delete_session(lab: LabDep, db: DbDep, ctx: ContextDep, session_id: str) -> Response:
    """Delete a session with its jobs and their artifacts, and its codings (running jobs are cancelled first)."""
    record = owned_session(db, lab.id, session_id)
    job_ids = list(db.scalars(select(Job.id).where(Job.session_id == record.id)))
    db.execute(update(Job).where(Job.session_id == record.id, Job.status.in_(("queued", "running"))).values(status="cancelled"))
    db.delete(record)
    db.commit()
    try:
        for job_id in job_ids:
            ctx.storage.delete_job(job_id)
        ctx.storage.delete_codings(record.id)  # the uploaded coding files (their rows went with the session)
        ctx.storage.delete_session(record.storage_key)
    except StorageUnavailable:
        # The rows are gone (nothing refers to the files any more); an operator removes the rest by these ids.
        log.error("session %s deleted, but storage did not answer: remove sessions/%s.npz, codings/%s/ and "
                  "jobs/{%s}/ from the store", record.id, record.id, record.id, ",".join(job_ids), exc_info=True)
    return Response(status_code=204)
