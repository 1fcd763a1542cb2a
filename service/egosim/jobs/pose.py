"""Pose jobs (``jobs.kind = "pose"``): a session uploaded as videos becomes a 3D keypoint session on the job queue.

`POST /api/v1/sessions` with videos (`egosim.api.video_uploads`) checks what is cheap at the door, stores the
videos and the calibration as the session's source files (`Storage.put_inputs`), and creates the session in the
state "processing" with one pose job. The job runs like any other (claim, heartbeat, attempts, fencing, progress,
cancel: `egosim.jobs.runner`; the in-process pool or the same Celery task): pose estimation on every video
(`egosim.video.pose`), then

- one video: monocular lifting (`egosim.lifting`), with the calibration's camera, or without one the documented
  default intrinsics (focal length from a 60° horizontal field of view, the video's own picture size);
- several videos: synchronisation, swap repair and triangulation (`egosim.video.multiview`) with the calibration.

The 3D session is stored as the session's canonical file (`Storage.put_session`); the job's artifacts are
`pose.json` (what was done, per camera) and each camera's 2D keypoints (`<camera>.2d.npz`). The job's commit
marks the session "ready" with its frames, keypoints, rate and import notes (`record_pose_result`, in the same
transaction as the job's success). A session whose pose job failed or was cancelled reports "failed" with the
job's reason (`session_states`): no second copy of the state to keep in step.
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from sqlalchemy import select, update
from sqlalchemy.orm import Session

from egosim.db.models import Job, SessionRecord
from egosim.errors import InputError
from egosim.jobs.context import JobContext

log = logging.getLogger("egosim.jobs")

Progress = Callable[..., None]

#: share of the progress bar taken by pose estimation (the rest: lifting or triangulation, storing)
ESTIMATION_SHARE = 0.85


def session_states(db: Session, records: Iterable[SessionRecord]) -> dict[str, dict[str, Any]]:
    """{session id: {"status", "error", "job_id"}} for sessions uploaded as videos (one query for all of them):
    "ready" once stored; while its newest pose job is queued or running "processing"; "failed" with the job's
    reason when it failed or was cancelled."""
    records = list(records)
    waiting = [r.id for r in records if r.status != "ready"]
    jobs: dict[str, Job] = {}
    ids = [r.id for r in records]
    for i in range(0, len(ids), 500):
        for job in db.scalars(select(Job).where(Job.session_id.in_(ids[i:i + 500]), Job.kind == "pose")
                              .order_by(Job.created_at)):  # fmt: skip
            jobs[job.session_id] = job  # the newest one wins
    states: dict[str, dict[str, Any]] = {}
    for record in records:
        job = jobs.get(record.id)
        if job is None and record.id not in waiting:
            continue
        state: dict[str, Any] = {"status": "ready" if record.status == "ready" else "processing",
                                 "job_id": job.id if job else None}  # fmt: skip
        if record.status != "ready":
            if job is None:
                state |= {"status": "failed", "error": "its pose job was deleted; upload the videos again"}
            elif job.status == "failed":
                state |= {"status": "failed", "error": job.error or "the pose job failed"}
            elif job.status == "cancelled":
                state |= {"status": "failed", "error": "the pose job was cancelled; upload the videos again"}
        states[record.id] = state
    return states


def not_ready_detail(db: Session, record: SessionRecord) -> str:
    """The 409 detail for a job on a session that is not ready, naming the fix."""
    state = session_states(db, [record]).get(record.id, {})
    if state.get("status") == "failed":
        return (f"session {record.id} has no 3D keypoints: {state.get('error')} (DELETE /api/v1/sessions/{record.id}, "
                "then upload the videos again)")  # fmt: skip
    return (f"session {record.id} is still processing its videos (pose job {state.get('job_id')}: GET /api/v1/jobs/"
            f"{state.get('job_id')}); submit jobs once GET /api/v1/sessions/{record.id} says status ready")


def _scrub(value: Any, known: dict[str, str]) -> Any:
    """Server paths (of the job's local copies) replaced by the client's file names, everywhere in `value`."""
    if isinstance(value, str):
        for path, name in known.items():
            value = value.replace(path, name)
        return value
    if isinstance(value, dict):
        return {k: _scrub(v, known) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return type(value)(_scrub(v, known) for v in value)
    return value


def execute_pose(ctx: JobContext, job_id: str, workspace: Path, progress: Progress) -> dict[str, Any]:
    """Run pose job `job_id`: its session's videos -> the session's canonical 3D file (stored) and the job's
    artifacts in `workspace`; returns the job's report (`record_pose_result` reads its "session")."""
    with ctx.db.session() as db:
        job = db.get(Job, job_id)
        record = db.get(SessionRecord, job.session_id) if job else None
        if job is None or record is None:
            raise InputError("the pose job's session was deleted")
        options, session_id, age_months = dict(job.options or {}), record.id, record.age_months
    videos = list(options.get("videos") or [])
    calibration = options.get("calibration")
    estimator = str(options.get("estimator") or "mediapipe")
    progress(0.0, "fetching the videos")
    with ctx.storage.local_inputs(str(options["inputs"])) as paths:
        by_name = {p.name: p for p in paths}
        missing = [n for n in [*videos, *([calibration] if calibration else [])] if n not in by_name]
        if missing:
            raise InputError(f"the session's uploaded files are gone ({', '.join(missing)}); upload the videos again")
        local = [by_name[n] for n in videos]
        cal_path = by_name[calibration] if calibration else None
        known = {str(p): p.name for p in paths} | {str(p.parent) + "/": "" for p in paths}
        report, made = _run(local, cal_path, estimator, options, age_months, workspace, progress)
    session = getattr(made, "session", made)  # a Lifted holds the session and its depth uncertainty
    report = _scrub(report, known)
    session.provenance = _scrub(session.provenance, known)
    session.notes = _scrub(list(session.notes), known)
    progress(0.97, "storing the 3D session")
    from egosim.lifting import save_lifted
    from egosim.session import save_session

    canonical = workspace / ".session.npz"  # a dotfile: not one of the job's artifacts
    if made is session:
        save_session(session, canonical)
    else:  # the canonical file with depth_sd and depth_uncertainty beside it (load_session ignores them)
        save_lifted(made, canonical)
    summary = session.summary()
    storage_key = ctx.storage.put_session(session_id, canonical)
    report["session"] = {"id": session_id, "storage_key": storage_key, "frames": int(summary["frames"]),
                         "keypoints": int(summary["keypoints"]), "fps": float(summary["fps"]),
                         "format": str(summary["format"]), "notes": [str(n)[:1000] for n in session.notes[:50]]}  # fmt: skip
    (workspace / "pose.json").write_text(json.dumps(report, indent=1, default=_jsonable, allow_nan=False) + "\n",
                                         encoding="utf-8")  # fmt: skip
    return report


def _run(videos: list[Path], calibration: Path | None, estimator: str, options: dict[str, Any],
         age_months: float | None, workspace: Path, progress: Progress):  # fmt: skip
    """Estimation, then lifting or triangulation -> (the report, the 3D Session; for one video the `Lifted`)."""
    from egosim.io.canonical import save_session2d
    from egosim.video.multiview import estimate_all

    def estimating(fraction: float, message: str = "") -> None:
        progress(ESTIMATION_SHARE * max(0.0, min(1.0, float(fraction))), message or "pose estimation")

    w0, c0 = time.perf_counter(), time.process_time()
    sessions2d = estimate_all([str(v) for v in videos], estimator, options.get("estimator_options"), None, estimating)
    timings = {"pose_s": time.perf_counter() - w0, "pose_cpu_s": time.process_time() - c0}
    for s in sessions2d:
        save_session2d(s, workspace / f"{s.camera_names[0]}.2d.npz")
    cameras = {s.camera_names[0]: {**s.provenance.get("video_info", {}), "frames_decoded": s.n_frames,
                                   "detected_frames": s.provenance.get("detected_frames")} for s in sessions2d}  # fmt: skip
    base = {"kind": "pose", "estimator": estimator, "cameras": cameras, "timings": timings}
    w1, c1 = time.perf_counter(), time.process_time()

    def spent(step: str) -> None:
        timings[f"{step}_s"], timings[f"{step}_cpu_s"] = time.perf_counter() - w1, time.process_time() - c1
        for key, value in timings.items():
            timings[key] = round(value, 3)

    def finishing(fraction: float, message: str = "") -> None:
        progress(ESTIMATION_SHARE + (0.96 - ESTIMATION_SHARE) * max(0.0, min(1.0, float(fraction))), message)

    if len(videos) == 1:
        from egosim.lifting import LiftOptions, lift

        info = sessions2d[0].provenance.get("video_info", {})
        size = (int(info["width"]), int(info["height"])) if calibration is None and info.get("width") else None
        lifted = lift(sessions2d[0], str(calibration) if calibration else None, options.get("camera"),
                      LiftOptions(image_size=size, age_months=age_months), finishing)  # fmt: skip
        spent("lift")
        return base | {"method": "lifting", "lift": lifted.summary()}, lifted
    from egosim.video.cli import VIDEO_MAX_REPROJECTION_PX
    from egosim.video.multiview import triangulate_videos, video_summary

    finishing(0.0, "triangulating")
    session, tri_report, details = triangulate_videos(
        calibration, [str(v) for v in videos], estimator=estimator, max_reprojection_px=VIDEO_MAX_REPROJECTION_PX,
        sessions2d=sessions2d,
    )  # fmt: skip
    spent("triangulate")
    details.pop("videos", None)  # `cameras` above
    details["timings"] |= {"pose_s": timings["pose_s"], "pose_cpu_s": timings["pose_cpu_s"]}  # estimated here
    return base | {"method": "triangulation", "triangulation": video_summary(tri_report, details | {
        "videos": {n: {"frames_decoded": c["frames_decoded"]} for n, c in cameras.items()}}), "sync": details.get("sync"),
        "warnings": list(tri_report.warnings)}, session  # fmt: skip


def _jsonable(value: Any) -> Any:
    import numpy as np

    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


def record_pose_result(db: Session, job_id: str, report: dict[str, Any]) -> None:
    """In the transaction that marks pose job `job_id` succeeded: its session becomes ready, with what the 3D
    file holds."""
    job = db.get(Job, job_id)
    made = report.get("session") or {}
    db.execute(update(SessionRecord).where(SessionRecord.id == job.session_id).values(
        status="ready", storage_key=made["storage_key"], frames=made["frames"], keypoints=made["keypoints"],
        fps=made["fps"], format=str(made["format"])[:64], notes=made.get("notes") or []))  # fmt: skip


def discard_inputs(ctx: JobContext, job_id: str) -> None:
    """After the pose job succeeded: its videos are no longer needed (best effort; the session's deletion removes
    whatever is left)."""
    try:
        with ctx.db.session() as db:
            options = db.scalar(select(Job.options).where(Job.id == job_id)) or {}
        if options.get("inputs"):
            ctx.storage.delete_inputs(str(options["inputs"]))
    except Exception:
        log.warning("pose job %s: could not remove its uploaded videos; they go with the session", job_id,
                    exc_info=True)  # fmt: skip
