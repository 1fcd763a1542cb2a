"""`POST /api/v1/sessions` with videos: the door of the pose jobs (`egosim.jobs.pose`).

The request's videos (and a calibration file) are streamed to disk part by part (Starlette spools each part,
this copies it in 1 MiB chunks, hashing as it goes, and stops at `EGOSIM_MAX_VIDEO_UPLOAD_BYTES` over all parts).
What can be checked cheaply is checked here, before anything is stored or queued, and refused with a 4xx naming
the problem and the fix: a file that is not a readable video or whose codec no decoder knows (415: PyAV opens the
container and decodes the first frame, `egosim.video.decode.probe`), two or more videos without a calibration,
a calibration that does not parse, has fewer cameras than videos or whose cameras do not match their names or
picture sizes (422), an unknown estimator (422). What only the job can find (nobody in the picture) fails the job,
and so the session, with that reason.
"""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path
from typing import Any

from fastapi import HTTPException, UploadFile
from sqlalchemy import select
from sqlalchemy.exc import IntegrityError

from egosim.api.schemas import SessionCreated
from egosim.db.models import Job, SessionRecord, new_id
from egosim.errors import InputError

_STEM = re.compile(r"[^A-Za-z0-9._-]+")


def _safe_stem(filename: str | None, index: int) -> str:
    """The client's file name without its extension, made safe for storage (the camera's name: the
    calibration's cameras are matched to the videos by it); `cam<N>` when nothing is left."""
    from egosim.api.routes.sessions import client_name

    stem = _STEM.sub("_", Path(client_name(filename)).stem).strip("._-")[:80]
    return stem or f"cam{index + 1}"


class _Spool:
    """Copies parts into one folder, hashing each and counting all against the video upload limit."""

    def __init__(self, folder: Path, limit: int) -> None:
        self.folder, self.limit, self.size = folder, limit, 0
        self.digests: list[str] = []
        folder.mkdir(parents=True)

    def add(self, upload: UploadFile, name: str) -> Path:
        target = self.folder / name
        digest = hashlib.sha256()
        with open(target, "wb") as out:
            for chunk in iter(lambda: upload.file.read(1 << 20), b""):
                self.size += len(chunk)
                if self.size > self.limit:
                    raise InputError(f"the videos are larger than the server's limit of {self.limit} bytes "
                                     "(EGOSIM_MAX_VIDEO_UPLOAD_BYTES); cut or re-encode them, or raise the limit",
                                     http_status=413)  # fmt: skip
                digest.update(chunk)
                out.write(chunk)
        if target.stat().st_size == 0:
            raise InputError(f"{name}: the uploaded file is empty", http_status=400)
        self.digests.append(f"{name}:{digest.hexdigest()}")
        return target


def _check_door(videos: list[Path], calibration: Path | None, client: dict[Path, str], camera: str | None,
                estimator: str, age_months: float | None) -> list[dict[str, Any]]:  # fmt: skip
    """The cheap checks (see the module docstring); returns each video's facts."""
    from egosim import anthropometry as anthro
    from egosim.api.routes.sessions import _guarded
    from egosim.video import registry
    from egosim.video.decode import probe
    from egosim.video.multiview import check_sizes

    registry.refresh()
    if estimator not in registry.available():
        known = ", ".join(registry.available()) or "none (install one: docs/video.md)"
        raise InputError(f"estimator={estimator!r} is not an installed pose estimator; available: {known}")
    if len(videos) == 1 and age_months is not None and not anthro.MIN_AGE <= age_months <= anthro.MAX_AGE:
        raise InputError(f"one video is lifted by fitting an infant's body ({anthro.MIN_AGE:g}-{anthro.MAX_AGE:g} months); "
                         f"age_months={age_months:g} is outside: leave it out or send calibrated videos of 2+ cameras")
    infos = []
    for path in videos:
        try:
            infos.append(_guarded(lambda p=path: probe(p), path, client[path]).to_dict())
        except InputError as exc:
            raise InputError(str(exc), http_status=415) from None
    names = [p.stem for p in videos]
    if len(videos) >= 2 and calibration is None:
        raise InputError(f"{len(videos)} videos need a calibration of their cameras to be triangulated: send it as "
                         "calibration= (a Pose2Sim/Anipose TOML or egosim JSON file), or send one video to lift it")
    if calibration is None:
        if camera is not None:
            raise InputError("camera= names a camera of the calibration; send calibration= too, or leave camera out")
        return infos
    cal_name = client[calibration]
    if len(videos) == 1:
        from egosim.lifting.camera import calibrated_camera

        lifted = _guarded(lambda: calibrated_camera(str(calibration), camera, names[0]), calibration, cal_name)
        _guarded(lambda: check_sizes(names, infos, [lifted.camera]), calibration, cal_name)
        return infos
    from egosim.triangulation.camera_files import load_calibration
    from egosim.triangulation.views import match_cameras

    cameras = _guarded(lambda: load_calibration(calibration), calibration, cal_name)
    order, _ = _guarded(lambda: match_cameras(tuple(names), cameras.names), calibration, cal_name)
    _guarded(lambda: check_sizes(names, infos, cameras.subset(order).cameras), calibration, cal_name)
    return infos


def create_video_session(ctx, db, dispatcher, lab_id: str, folder: Path, videos: list[UploadFile],
                         calibration: UploadFile | None, *, estimator: str | None, camera: str | None,
                         fps: float | None, age_months: float | None, name: str | None) -> SessionCreated:  # fmt: skip
    """Spool, check, store the inputs, and create the session ("processing") with its pose job (queued)."""
    from egosim.api.routes.jobs import submit_new_job
    from egosim.api.routes.sessions import _safe_suffix, client_name
    from egosim.video.decode import VIDEO_EXTENSIONS

    estimator = estimator or "mediapipe"
    if fps is not None:
        raise InputError("fps= is not taken for videos: each frame's time comes from the container")
    spool = _Spool(folder / "inputs", ctx.settings.max_video_upload_bytes)
    paths: list[Path] = []
    client: dict[Path, str] = {}
    for i, upload in enumerate(videos):
        stem, suffix = _safe_stem(upload.filename, i), _safe_suffix(upload.filename)
        file_name = f"{stem}{suffix if suffix in VIDEO_EXTENSIONS else '.video'}"
        if (spool.folder / file_name).exists():
            raise InputError(f"two videos are named {stem!r}; name each after its camera (cam01.mp4, cam02.mp4, …)")
        paths.append(spool.add(upload, file_name))
        client[paths[-1]] = client_name(upload.filename)
    cal_path = None
    if calibration is not None:
        suffix = _safe_suffix(calibration.filename)
        cal_path = spool.add(calibration, f"calibration{suffix if suffix in ('.toml', '.json') else '.toml'}")
        client[cal_path] = client_name(calibration.filename)
    if not paths:
        raise InputError("calibration= came without videos: send the videos as videos= (one per camera)")
    infos = _check_door(paths, cal_path, client, camera, estimator, age_months)
    params = json.dumps({"estimator": estimator, "camera": camera, "age_months": age_months}, sort_keys=True)
    upload_key = hashlib.sha256("\n".join([*spool.digests, params]).encode()).hexdigest()

    def existing() -> SessionCreated | None:
        from egosim.jobs.pose import session_states

        row = db.scalar(select(SessionRecord).where(SessionRecord.lab_id == lab_id, SessionRecord.upload_key == upload_key))
        if row is None:
            return None
        state = session_states(db, [row]).get(row.id, {})
        return SessionCreated.model_validate(row).model_copy(update=state | {"duplicate": True})

    if (found := existing()) is not None:
        return found
    session_id = new_id()
    content_sha = hashlib.sha256("\n".join(spool.digests).encode()).hexdigest()
    inputs_key = ctx.storage.put_inputs(session_id, spool.folder)
    record = SessionRecord(
        id=session_id, lab_id=lab_id, name=(name or "").replace("\x00", "")[:300], content_sha256=content_sha,
        upload_key=upload_key, format=f"video:{estimator}"[:64], frames=0, keypoints=0,
        fps=float(infos[0].get("fps") or 0.0), age_months=age_months, size_bytes=spool.size,
        storage_key=f"sessions/{session_id}.npz", notes=[], status="processing",
    )  # fmt: skip
    job = Job(lab_id=lab_id, session_id=session_id, kind="pose", embodiment=estimator[:100],
              options={"inputs": inputs_key, "videos": [p.name for p in paths], "estimator": estimator,
                       "calibration": cal_path.name if cal_path else None, "camera": camera},
              max_attempts=ctx.settings.job_max_attempts, message="queued")  # fmt: skip
    try:
        db.add(record)
        db.flush()  # the session's row first: the job's refers to it
        db.add(job)
        db.commit()
    except IntegrityError:  # the same videos uploaded twice at once: the other request won
        db.rollback()
        ctx.storage.delete_codings(session_id)
        if (found := existing()) is None:
            raise
        return found
    try:
        submit_new_job(db, dispatcher, job)
    except HTTPException:  # the queue is down: no job, so no session either (the same upload can be sent again)
        db.execute(SessionRecord.__table__.delete().where(SessionRecord.id == session_id))
        db.commit()
        ctx.storage.delete_codings(session_id)
        raise
    return SessionCreated.model_validate(record).model_copy(update={"status": "processing", "job_id": job.id})
