"""Read-only views of one succeeded job for the dashboard (and any client that wants plots, not files):
an overview, decimated time series, pages of skeleton frames, and single eye images — all computed from the
job's own streams.mcap and report (egosim.dashboard.views), lab-isolated like every job route."""

from __future__ import annotations

import os
import re
import tempfile
import time
from pathlib import Path
from typing import Annotated, Any

from fastapi import APIRouter, HTTPException, Query
from fastapi import Path as PathParam
from fastapi.responses import Response
from pydantic import BaseModel, Field
from sqlalchemy import select

from egosim.api.deps import ContextDep, DbDep, LabDep
from egosim.api.routes.jobs import owned_job
from egosim.api.schemas import Problem
from egosim.dashboard.mcap_messages import StreamsUnreadable
from egosim.dashboard.views import CACHE, JobView, decimate, eye_image, jsonable, runs, series_meta, skeleton
from egosim.db.models import Artifact, Job, SessionRecord
from egosim.jobs.storage import StorageUnavailable

router = APIRouter(prefix="/jobs/{job_id}/view", tags=["views"])
STREAMS = "streams.mcap"
MAX_POINTS = 5000
MAX_SKELETON_FRAMES = 600
#: how long a series request waits for the background decoding of a job's streams (s)
SERIES_WAIT_S = 120.0
_ERRORS: dict[int | str, dict[str, Any]] = {
    401: {"model": Problem}, 404: {"model": Problem},
    409: {"model": Problem, "description": "the job has not succeeded (yet): its streams are not there"},
    422: {"model": Problem, "description": "a frame or column outside the job's, or streams this server cannot read"},
    503: {"model": Problem, "description": "the object store does not answer; try again later"},
}


class SeriesInfo(BaseModel):
    name: str
    label: str
    unit: str = Field(description="unit of the values (\"1\": dimensionless)")
    kind: str = Field(description="line, raster (cells drawn where a value is) or state (0/1)")
    columns: list[str]


class Flagged(BaseModel):
    frames: int = Field(description="frames flagged by report.quality's rule")
    ranges: list[list[int]] = Field(description="[first, stop) frame ranges of flagged frames")
    error_threshold_mm: float | None = None
    limit_error_threshold_mm: float | None = None


class SessionInfo(BaseModel):
    id: str
    name: str
    age_months: float | None = None
    fps: float
    format: str
    notes: list[str] = Field(default_factory=list, description="what the importer guessed or derived")


class JobViewOut(BaseModel):
    job_id: str
    embodiment: str
    frames: int
    duration_s: float
    fps: float | None
    t0_s: float = Field(description="session time of frame 0 (s)")
    keypoints: list[str]
    series: list[SeriesInfo]
    flagged: Flagged
    episodes: list[dict[str, Any]] = Field(description="detected self-touch and hand-regard episodes (times in s)")
    eyes: list[str] = Field(description="eye images GET …/frames/{frame}/eyes/{side} serves: left, right, anaglyph")
    has_bodies: bool = Field(description="the embodiment's body frames (/tf) come with the skeleton pages")
    topics: dict[str, int]
    session: SessionInfo | None = None


class SeriesOut(SeriesInfo):
    start: int = Field(description="first frame of the window")
    stop: int = Field(description="frame after the window's last")
    total_frames: int
    bucket: int = Field(description="frames per point (1: not decimated); lines keep each bucket's min and max")
    t: list[float | None] = Field(description="session time of each point, s")
    values: list[list[float | None]] = Field(description="one list per column, aligned with t; null: not recorded")


class SkeletonOut(BaseModel):
    frames: list[int]
    t: list[float | None] = Field(description="s")
    unit: str = "m"
    names: list[str]
    bones: list[list[int]] = Field(description="pairs of indices into names")
    input: list[list[list[float | None] | None]] = Field(description="per frame, per keypoint [x, y, z] (m), z up")
    embodiment: list[list[list[float | None] | None]]
    bodies: list[str] | None = None
    body_parents: list[str] | None = None
    body_points: list[list[list[float | None]]] | None = None


def _cache_dir(ctx: ContextDep) -> Path:
    """Where built views (and streams fetched from an object store) are kept: <data_dir>/cache/views."""
    return Path(ctx.settings.data_dir) / "cache" / "views"


def _streams_path(ctx: ContextDep, job: Job, record: Artifact) -> Path:
    """A local file of the job's streams: the artifact itself, or a copy fetched once from the object store."""
    local = ctx.storage.local_artifact(job.id, record.name)
    if local is not None:
        return local
    folder = _cache_dir(ctx)
    folder.mkdir(parents=True, exist_ok=True)
    target = folder / f"{job.id}-{record.sha256[:16]}.mcap"
    if not target.is_file():
        fd, tmp = tempfile.mkstemp(dir=folder, suffix=".part")
        try:
            with os.fdopen(fd, "wb") as fh:
                for chunk in ctx.storage.read_artifact(job.id, record.name):
                    fh.write(chunk)
            os.replace(tmp, target)
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
    return target


_PRUNE_EVERY_S = 600.0
_KEPT = re.compile(r"[0-9a-f]{32}-[0-9a-f]{16}\.(view\.npz|mcap)")
_pruned = {"at": -_PRUNE_EVERY_S}


def prune_cache(db: DbDep, folder: Path) -> int:
    """Remove kept views and fetched streams of jobs that no longer exist (a deleted session takes its jobs with
    it: what was drawn from them must go too). Returns how many files went."""
    kept = [p for p in folder.glob("*-*") if _KEPT.fullmatch(p.name) and p.is_file()] if folder.is_dir() else []
    if not kept:
        return 0
    ids = {p.name[:32] for p in kept}
    alive = set(db.scalars(select(Job.id).where(Job.id.in_(sorted(ids)))).all())
    gone = [p for p in kept if p.name[:32] not in alive]
    for path in gone:
        path.unlink(missing_ok=True)
    return len(gone)


def job_view(db: DbDep, ctx: ContextDep, lab_id: str, job_id: str) -> tuple[Job, JobView]:
    job = owned_job(db, lab_id, job_id)
    if job.status != "succeeded":
        raise HTTPException(status_code=409, detail=f"job {job.id} is {job.status}: its view appears when it has "
                            "succeeded (GET /api/v1/jobs/{id} shows its progress)")
    record = db.get(Artifact, (job.id, STREAMS))
    if record is None:
        raise HTTPException(status_code=404, detail=f"job {job.id} wrote no {STREAMS}: there is nothing to plot")
    now = time.monotonic()
    if now - _pruned["at"] > _PRUNE_EVERY_S:  # at most every 10 minutes per process
        _pruned["at"] = now
        prune_cache(db, _cache_dir(ctx))
    try:
        path = _streams_path(ctx, job, record)
        return job, CACHE.get((job.id, record.sha256), path, job.report, _cache_dir(ctx))
    except StorageUnavailable as exc:
        raise HTTPException(status_code=503, detail=f"artifact storage unavailable: {exc}",
                            headers={"Retry-After": "5"}) from exc
    except FileNotFoundError as exc:
        raise HTTPException(status_code=404, detail=f"{STREAMS} of job {job.id} is missing from storage") from exc
    except StreamsUnreadable as exc:
        raise HTTPException(status_code=422, detail=f"{STREAMS} of job {job.id} cannot be shown: {exc}") from exc


def _window(view: JobView, start: int, stop: int | None) -> tuple[int, int]:
    stop = view.frames if stop is None else stop
    if start >= view.frames:
        raise HTTPException(status_code=422, detail=f"start {start} is past the job's {view.frames} frames "
                            f"(frames 0…{view.frames - 1})")
    if stop <= start:
        raise HTTPException(status_code=422, detail=f"stop ({stop}) must be greater than start ({start})")
    return start, min(stop, view.frames)


JobId = Annotated[str, PathParam(max_length=64)]
StartQuery = Annotated[int, Query(ge=0, le=10**9, description="first frame")]
StopQuery = Annotated[int | None, Query(ge=1, le=10**9, description="frame after the last (default: the end)")]


@router.get("", response_model=JobViewOut, responses=_ERRORS)
def view_overview(lab: LabDep, db: DbDep, ctx: ContextDep, job_id: JobId) -> JobViewOut:
    """What the job view can draw: frames, the series (names, units, columns), flagged frame ranges, episodes,
    eye sides, and the session's name, age and import notes. Built from streams.mcap once per job."""
    job, view = job_view(db, ctx, lab.id, job_id)
    session = db.get(SessionRecord, job.session_id)
    report = job.report or {}
    eyes = list(view.image_topics)
    if {"left", "right"} <= set(eyes) or "/vision/anaglyph" in view.topics:
        eyes.append("anaglyph")
    duration = float(view.times_s[-1] - view.times_s[0]) if view.frames > 1 else 0.0
    return JobViewOut(
        job_id=job.id, embodiment=job.embodiment, frames=view.frames, duration_s=round(duration, 6),
        fps=report.get("fps"), t0_s=float(view.times_s[0]), keypoints=view.names,
        series=[SeriesInfo(**m) for m in series_meta(view)],
        flagged=Flagged(frames=int(view.flagged.sum()), ranges=runs(view.flagged),
                        error_threshold_mm=view.thresholds.get("error_mm"),
                        limit_error_threshold_mm=view.thresholds.get("limit_error_mm")),
        episodes=view.episodes, eyes=eyes, has_bodies="/tf" in view.topics, topics=view.topics,
        session=SessionInfo(id=session.id, name=session.name, age_months=session.age_months, fps=session.fps,
                            format=session.format, notes=[str(n) for n in (session.notes or [])])
        if session is not None else None,
    )


@router.get("/series/{name}", response_model=SeriesOut, responses=_ERRORS)
def view_series(
    lab: LabDep, db: DbDep, ctx: ContextDep, job_id: JobId,
    name: Annotated[str, PathParam(max_length=64, pattern=r"^[a-z_]+$")],
    start: StartQuery = 0, stop: StopQuery = None,
    max_points: Annotated[int, Query(ge=10, le=MAX_POINTS, description="at most this many points per column")] = 1500,
    columns: Annotated[str | None, Query(max_length=4000, description="comma-separated column names (default all)")] = None,
) -> SeriesOut:
    """One series over a window of frames [start, stop), decimated to at most `max_points` points per column:
    lines keep each bucket's smallest and largest value (spikes survive), rasters and states its largest."""
    _, view = job_view(db, ctx, lab.id, job_id)
    series = view.series.get(name)
    if series is None and not view.complete.is_set():  # decoded in the background right after the first paint's
        view.complete.wait(SERIES_WAIT_S)
        series = view.series.get(name)
    if view.error and series is None:
        raise HTTPException(status_code=422, detail=f"streams.mcap of job {job_id} cannot be shown: {view.error}")
    if series is None and not view.complete.is_set():
        raise HTTPException(status_code=503, detail=f"series {name!r} of job {job_id} is still being read; try again",
                            headers={"Retry-After": "2"})
    if series is None:
        raise HTTPException(status_code=404, detail=f"job {job_id} has no series {name!r}; it has "
                            f"{', '.join(view.series) or 'none'}")
    first, last = _window(view, start, stop)
    picked = list(range(len(series.columns)))
    wanted = [c for c in (c.strip() for c in (columns or "").split(",")) if c]
    if wanted:
        unknown = [c for c in wanted if c not in series.columns]
        if unknown:
            raise HTTPException(status_code=422, detail=f"series {name!r} has no column {unknown[0]!r}; it has "
                                f"{', '.join(series.columns)}")
        picked = [series.columns.index(c) for c in wanted]
    t, values, bucket = decimate(view.times_s[first:last], series.values[first:last][:, picked], max_points, series.kind)
    return SeriesOut(**{**series.meta(), "columns": [series.columns[i] for i in picked]}, start=first, stop=last,
                     total_frames=view.frames, bucket=bucket, t=jsonable(t, 4), values=jsonable(values.T, 4))


@router.get("/skeleton", response_model=SkeletonOut, responses=_ERRORS)
def view_skeleton(
    lab: LabDep, db: DbDep, ctx: ContextDep, job_id: JobId, start: StartQuery = 0, stop: StopQuery = None,
    step: Annotated[int, Query(ge=1, le=1000, description="every n-th frame")] = 1,
    bodies: Annotated[bool, Query(description="include the embodiment's body frames (/tf)")] = True,
) -> SkeletonOut:
    """Input and embodiment keypoints (and body frames) for a page of frames: at most 600 frames per answer
    (`stop` is capped; ask for the next page from the last frame + step)."""
    _, view = job_view(db, ctx, lab.id, job_id)
    first, last = _window(view, start, stop)
    last = min(last, first + MAX_SKELETON_FRAMES * step)
    return SkeletonOut(**skeleton(view, first, last, step, bodies))


@router.get("/frames/{frame}/eyes/{side}", response_class=Response, responses={
    **_ERRORS, 200: {"description": "the image (PNG, or the stored JPEG)", "content": {"image/png": {}, "image/jpeg": {}}}})
def view_eye(
    lab: LabDep, db: DbDep, ctx: ContextDep, job_id: JobId, frame: Annotated[int, PathParam(ge=0, le=10**9)],
    side: Annotated[str, PathParam(pattern=r"^(left|right|anaglyph)$")],
) -> Response:
    """The eye image at a frame (the latest at or before it when the eyes render every n-th frame); `anaglyph`:
    red from the left eye, cyan from the right. The frame the image belongs to is in `X-Egosim-Frame`."""
    _, view = job_view(db, ctx, lab.id, job_id)
    if frame >= view.frames:
        raise HTTPException(status_code=422, detail=f"frame {frame} is past the job's {view.frames} frames "
                            f"(frames 0…{view.frames - 1})")
    if side != "anaglyph" and side not in view.image_topics:
        raise HTTPException(status_code=404, detail=f"job {job_id} has no {side} eye images (run it with the "
                            "vision modality)")
    if side == "anaglyph" and not ({"left", "right"} <= set(view.image_topics) or "/vision/anaglyph" in view.topics):
        raise HTTPException(status_code=404, detail=f"job {job_id} has no pair of eye images for an anaglyph")
    try:
        data, media_type, shown = eye_image(view, frame, side)
    except LookupError as exc:
        raise HTTPException(status_code=404, detail=str(exc)) from exc
    except StreamsUnreadable as exc:
        raise HTTPException(status_code=422, detail=f"the {side} eye image cannot be shown: {exc}") from exc
    return Response(data, media_type=media_type, headers={"X-Egosim-Frame": str(shown),
                                                          "Cache-Control": "private, max-age=3600"})
