"""The service's tables (SQLAlchemy 2). The `jobs` table is the source of truth for every job's state.

Times are naive UTC (`utcnow`) so SQLite and PostgreSQL compare them the same way. Ids are 32-char hex
strings made here, never taken from clients. Reports and annotations are rows, so they can be queried.
"""

from __future__ import annotations

import uuid
from datetime import UTC, datetime
from typing import Any

from sqlalchemy import JSON, BigInteger, DateTime, Float, ForeignKey, Index, Integer, String, Text, UniqueConstraint
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship

JOB_STATUSES = ("queued", "running", "succeeded", "failed", "cancelled")
FINISHED_STATUSES = ("succeeded", "failed", "cancelled")


def utcnow() -> datetime:
    return datetime.now(UTC).replace(tzinfo=None)


def new_id() -> str:
    return uuid.uuid4().hex


class Base(DeclarativeBase):
    type_annotation_map = {dict[str, Any]: JSON, list[Any]: JSON}


class Lab(Base):
    __tablename__ = "labs"

    id: Mapped[str] = mapped_column(String(32), primary_key=True, default=new_id)
    name: Mapped[str] = mapped_column(String(200), unique=True)
    created_at: Mapped[datetime] = mapped_column(DateTime, default=utcnow)


class ApiKey(Base):
    __tablename__ = "api_keys"

    id: Mapped[str] = mapped_column(String(32), primary_key=True, default=new_id)
    lab_id: Mapped[str] = mapped_column(ForeignKey("labs.id", ondelete="CASCADE"), index=True)
    #: the first characters of the key, shown in listings so people can tell keys apart
    prefix: Mapped[str] = mapped_column(String(32))
    #: sha256 of the whole key; keys are 256-bit random, so a fast hash is enough (no password stretching)
    key_hash: Mapped[str] = mapped_column(String(64), unique=True)
    name: Mapped[str] = mapped_column(String(200), default="")
    created_at: Mapped[datetime] = mapped_column(DateTime, default=utcnow)
    revoked_at: Mapped[datetime | None] = mapped_column(DateTime, nullable=True)
    last_used_at: Mapped[datetime | None] = mapped_column(DateTime, nullable=True)

    lab: Mapped[Lab] = relationship()


class SessionRecord(Base):
    """An uploaded keypoint session, imported and stored in the canonical format."""

    __tablename__ = "sessions"
    __table_args__ = (UniqueConstraint("lab_id", "upload_key", name="uq_sessions_lab_upload"),)

    id: Mapped[str] = mapped_column(String(32), primary_key=True, default=new_id)
    lab_id: Mapped[str] = mapped_column(ForeignKey("labs.id", ondelete="CASCADE"), index=True)
    name: Mapped[str] = mapped_column(String(300), default="")
    #: sha256 of the uploaded bytes
    content_sha256: Mapped[str] = mapped_column(String(64))
    #: sha256 of content + import parameters: the same upload twice gives the same session
    upload_key: Mapped[str] = mapped_column(String(64))
    format: Mapped[str] = mapped_column(String(64))
    frames: Mapped[int] = mapped_column(Integer)
    keypoints: Mapped[int] = mapped_column(Integer)
    fps: Mapped[float] = mapped_column(Float)
    age_months: Mapped[float | None] = mapped_column(Float, nullable=True)
    size_bytes: Mapped[int] = mapped_column(BigInteger)
    storage_key: Mapped[str] = mapped_column(String(200))
    created_at: Mapped[datetime] = mapped_column(DateTime, default=utcnow)
    #: the importer's notes (units guessed, axes, derived midpoints, a defaulted age); NULL before migration 0005
    notes: Mapped[list[Any] | None] = mapped_column(JSON, nullable=True)
    #: "ready" (its canonical 3D file is stored) or "processing" (uploaded as videos: its pose job writes the file
    #: and sets "ready"; while that job is queued, running, failed or cancelled the API reports the job's state,
    #: egosim.jobs.pose.session_states). Migration 0006.
    status: Mapped[str] = mapped_column(String(16), default="ready", server_default="ready")


class Job(Base):
    __tablename__ = "jobs"
    __table_args__ = (Index("ix_jobs_lab_status", "lab_id", "status"), Index("ix_jobs_status_heartbeat", "status", "heartbeat_at"))

    id: Mapped[str] = mapped_column(String(32), primary_key=True, default=new_id)
    lab_id: Mapped[str] = mapped_column(ForeignKey("labs.id", ondelete="CASCADE"), index=True)
    session_id: Mapped[str] = mapped_column(ForeignKey("sessions.id", ondelete="CASCADE"), index=True)
    embodiment: Mapped[str] = mapped_column(String(100))
    modalities: Mapped[list[Any] | None] = mapped_column(JSON, nullable=True)
    options: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    frame_start: Mapped[int | None] = mapped_column(Integer, nullable=True)
    frame_stop: Mapped[int | None] = mapped_column(Integer, nullable=True)
    status: Mapped[str] = mapped_column(String(16), default="queued")
    progress: Mapped[float] = mapped_column(Float, default=0.0)
    message: Mapped[str] = mapped_column(Text, default="")
    error: Mapped[str | None] = mapped_column(Text, nullable=True)
    #: starts so far; also the fencing token: only the run holding the current attempt may finish the job
    attempts: Mapped[int] = mapped_column(Integer, default=0)
    max_attempts: Mapped[int] = mapped_column(Integer, default=3)
    worker: Mapped[str | None] = mapped_column(String(200), nullable=True)
    heartbeat_at: Mapped[datetime | None] = mapped_column(DateTime, nullable=True)
    #: when the job's message was last handed to the broker (NULL: at created_at); a queued job whose message is
    #: older than requeue_after_s is sent again by the reconciler (egosim.jobs.recovery.requeue_lost)
    enqueued_at: Mapped[datetime | None] = mapped_column(DateTime, nullable=True)
    created_at: Mapped[datetime] = mapped_column(DateTime, default=utcnow)
    started_at: Mapped[datetime | None] = mapped_column(DateTime, nullable=True)
    finished_at: Mapped[datetime | None] = mapped_column(DateTime, nullable=True)
    #: wall time of the last attempt, seconds
    duration_s: Mapped[float | None] = mapped_column(Float, nullable=True)
    report: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True)
    #: the manual/reviewed coding handed to the pipeline (pinned when the job is created, so a retry compares
    #: against the same one). No ON DELETE rule: SQLite does not reflect one on a column added later, so deleting
    #: a coding clears this first (api.routes.annotations). use_alter: annotation_sets.job_id points back here.
    coding_id: Mapped[str | None] = mapped_column(ForeignKey("annotation_sets.id", use_alter=True), nullable=True)
    #: "retarget" (one session on one embodiment), "analysis" (an analysis over other jobs: the `analyses` row
    #: says which) or "pose" (uploaded videos -> the session's 3D file: egosim.jobs.pose); all run through the same claim / heartbeat / attempt machinery (egosim.jobs.runner)
    kind: Mapped[str] = mapped_column(String(16), default="retarget", server_default="retarget")


class Report(Base):
    """The top-level numbers of a job's report.json, one row per succeeded job (query across jobs)."""

    __tablename__ = "reports"

    job_id: Mapped[str] = mapped_column(ForeignKey("jobs.id", ondelete="CASCADE"), primary_key=True)
    lab_id: Mapped[str] = mapped_column(ForeignKey("labs.id", ondelete="CASCADE"), index=True)
    embodiment: Mapped[str] = mapped_column(String(100), index=True)
    plugin_version: Mapped[str] = mapped_column(String(50), default="")
    frames: Mapped[int] = mapped_column(Integer, default=0)
    mae_position_mm: Mapped[float | None] = mapped_column(Float, nullable=True)
    mae_orientation_deg: Mapped[float | None] = mapped_column(Float, nullable=True)
    mae_velocity_deg_per_step: Mapped[float | None] = mapped_column(Float, nullable=True)
    position_scale: Mapped[float | None] = mapped_column(Float, nullable=True)
    retarget_seconds: Mapped[float | None] = mapped_column(Float, nullable=True)
    frames_per_second: Mapped[float | None] = mapped_column(Float, nullable=True)
    flagged_frames: Mapped[int | None] = mapped_column(Integer, nullable=True)
    created_at: Mapped[datetime] = mapped_column(DateTime, default=utcnow)


class KeypointError(Base):
    """Per-keypoint position error of a job (report.json's per_keypoint_mae_mm as rows)."""

    __tablename__ = "keypoint_errors"

    job_id: Mapped[str] = mapped_column(ForeignKey("jobs.id", ondelete="CASCADE"), primary_key=True)
    keypoint: Mapped[str] = mapped_column(String(64), primary_key=True)
    mae_mm: Mapped[float | None] = mapped_column(Float, nullable=True)


class Annotation(Base):
    """An annotation result of a job (e.g. a flagged frame range, a touch event), as reported by the pipeline."""

    __tablename__ = "annotations"

    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    job_id: Mapped[str] = mapped_column(ForeignKey("jobs.id", ondelete="CASCADE"), index=True)
    lab_id: Mapped[str] = mapped_column(ForeignKey("labs.id", ondelete="CASCADE"), index=True)
    kind: Mapped[str] = mapped_column(String(64))
    label: Mapped[str] = mapped_column(String(200), default="")
    start_s: Mapped[float | None] = mapped_column(Float, nullable=True)
    end_s: Mapped[float | None] = mapped_column(Float, nullable=True)
    value: Mapped[float | None] = mapped_column(Float, nullable=True)
    data: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)


class Artifact(Base):
    """A file a succeeded job produced; written only after the job's files were renamed into place."""

    __tablename__ = "artifacts"

    job_id: Mapped[str] = mapped_column(ForeignKey("jobs.id", ondelete="CASCADE"), primary_key=True)
    name: Mapped[str] = mapped_column(String(200), primary_key=True)
    size: Mapped[int] = mapped_column(BigInteger)
    media_type: Mapped[str] = mapped_column(String(100))
    sha256: Mapped[str] = mapped_column(String(64))


ANNOTATION_SOURCES = ("detected", "manual", "reviewed")


class AnnotationSet(Base):
    """One set of behaviour episodes of a session (CONTRACT §8): detected by a job (`job_id` set), or an expert's
    coding uploaded as files (manual) or corrected after review (reviewed). Immutable once written."""

    __tablename__ = "annotation_sets"
    __table_args__ = (
        Index("ix_annotation_sets_session_created", "session_id", "created_at"),
        # the same files with the same options uploaded twice give the same set (NULL for detected sets)
        UniqueConstraint("session_id", "upload_key", name="uq_annotation_sets_session_upload"),
    )

    id: Mapped[str] = mapped_column(String(32), primary_key=True, default=new_id)
    lab_id: Mapped[str] = mapped_column(ForeignKey("labs.id", ondelete="CASCADE"), index=True)
    session_id: Mapped[str] = mapped_column(ForeignKey("sessions.id", ondelete="CASCADE"))
    job_id: Mapped[str | None] = mapped_column(ForeignKey("jobs.id", ondelete="CASCADE"), nullable=True, index=True)
    source: Mapped[str] = mapped_column(String(16))  # one of ANNOTATION_SOURCES
    format: Mapped[str] = mapped_column(String(64), default="")
    fps: Mapped[float | None] = mapped_column(Float, nullable=True)
    duration_s: Mapped[float | None] = mapped_column(Float, nullable=True)
    meta: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    #: the uploaded files' names (as stored), empty for detected sets
    files: Mapped[list[Any]] = mapped_column(JSON, default=list)
    #: episode counts and per-hand distributions, computed once (sets never change) so listings need no events
    summary: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    upload_key: Mapped[str | None] = mapped_column(String(64), nullable=True)
    storage_key: Mapped[str | None] = mapped_column(String(200), nullable=True)
    created_at: Mapped[datetime] = mapped_column(DateTime, default=utcnow)


class AnnotationEvent(Base):
    """One episode of a set as a row: a touch (with the locations reached) or a hand regard, in session seconds."""

    __tablename__ = "annotation_events"
    __table_args__ = (
        Index("ix_annotation_events_set_onset", "set_id", "onset_s"),
        Index("ix_annotation_events_set_limb", "set_id", "limb", "onset_s"),
        Index("ix_annotation_events_set_region", "set_id", "region", "onset_s"),
        Index("ix_annotation_events_lab_limb", "lab_id", "limb"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    set_id: Mapped[str] = mapped_column(ForeignKey("annotation_sets.id", ondelete="CASCADE"))
    lab_id: Mapped[str] = mapped_column(ForeignKey("labs.id", ondelete="CASCADE"))
    kind: Mapped[str] = mapped_column(String(16))  # self_touch | hand_regard
    limb: Mapped[str] = mapped_column(String(4))  # LH RH LF RF
    #: the first location touched (what distributions count) and its region; NULL for hand regard
    location: Mapped[str | None] = mapped_column(String(8), nullable=True)
    region: Mapped[str | None] = mapped_column(String(16), nullable=True)
    #: every location in the order the limb reached it
    path: Mapped[list[Any]] = mapped_column(JSON, default=list)
    onset_s: Mapped[float] = mapped_column(Float)
    offset_s: Mapped[float] = mapped_column(Float)
    duration_s: Mapped[float] = mapped_column(Float)
    data: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)


JOB_KINDS = ("retarget", "analysis", "pose")


class Batch(Base):
    """A study: one retarget job per session × embodiment (`batch_jobs`). Its status is its jobs' statuses.

    `batch_key` (sha256 of the sessions, embodiments, modalities and options) makes re-submitting the same batch
    resume it instead of starting a copy."""

    __tablename__ = "batches"
    __table_args__ = (UniqueConstraint("lab_id", "batch_key", name="uq_batches_lab_key"),)

    id: Mapped[str] = mapped_column(String(32), primary_key=True, default=new_id)
    lab_id: Mapped[str] = mapped_column(ForeignKey("labs.id", ondelete="CASCADE"), index=True)
    batch_key: Mapped[str] = mapped_column(String(64))
    session_ids: Mapped[list[Any]] = mapped_column(JSON, default=list)
    embodiments: Mapped[list[Any]] = mapped_column(JSON, default=list)
    modalities: Mapped[list[Any] | None] = mapped_column(JSON, nullable=True)
    options: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    created_at: Mapped[datetime] = mapped_column(DateTime, default=utcnow)
    #: set by POST /batches/{id}/cancel, cleared by a retry
    cancelled_at: Mapped[datetime | None] = mapped_column(DateTime, nullable=True)


class BatchJob(Base):
    """A batch's member job (gone with the job, e.g. when its session is deleted)."""

    __tablename__ = "batch_jobs"

    batch_id: Mapped[str] = mapped_column(ForeignKey("batches.id", ondelete="CASCADE"), primary_key=True)
    job_id: Mapped[str] = mapped_column(ForeignKey("jobs.id", ondelete="CASCADE"), primary_key=True, index=True)


class Analysis(Base):
    """What an analysis job (jobs.kind = "analysis") computes: its kind, the jobs it reads, its options."""

    __tablename__ = "analyses"

    job_id: Mapped[str] = mapped_column(ForeignKey("jobs.id", ondelete="CASCADE"), primary_key=True)
    lab_id: Mapped[str] = mapped_column(ForeignKey("labs.id", ondelete="CASCADE"), index=True)
    kind: Mapped[str] = mapped_column(String(32))
    #: the batch the inputs were taken from, if named that way
    batch_id: Mapped[str | None] = mapped_column(ForeignKey("batches.id", ondelete="SET NULL"), nullable=True)
    #: the ids of the succeeded retarget jobs it reads, in order
    inputs: Mapped[list[Any]] = mapped_column(JSON, default=list)
    options: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    created_at: Mapped[datetime] = mapped_column(DateTime, default=utcnow)
