"""Request and response bodies of the REST API (pydantic v2). Field names follow CONTRACT §5."""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Annotated, Any, Literal

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, field_serializer, field_validator

from egosim.plugin import MODALITIES

#: the largest frame index a request may name (PostgreSQL INTEGER holds up to 2**31 - 1)
MAX_FRAME_INDEX = 10**9
Modality = Literal["proprioception", "touch", "vision", "vestibular"]
JobStatus = Literal["queued", "running", "succeeded", "failed", "cancelled"]
assert set(Modality.__args__) == set(MODALITIES)  # type: ignore[attr-defined]


def _scrubbed(value: str) -> str:
    from egosim.api.errors import scrub_detail  # errors.py builds on this module

    return scrub_detail(value)


#: a job's stored message or error: it may quote a server path (the server log keeps it); the wire shows file
#: names only
WireText = Annotated[str, AfterValidator(_scrubbed)]


class Problem(BaseModel):
    """Every error answer: `detail` says what is wrong (a string, or a list for request-validation errors)."""

    detail: str | list[Any]


class _Out(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    @field_serializer("*", when_used="json-unless-none", check_fields=False)
    def _utc(self, value: Any) -> Any:
        # Times are stored as naive UTC; say so on the wire.
        if isinstance(value, datetime) and value.tzinfo is None:
            return value.replace(tzinfo=UTC).isoformat().replace("+00:00", "Z")
        return value


class SessionOut(_Out):
    id: str
    name: str
    frames: int
    keypoints: int = Field(description="keypoints present in at least one frame")
    fps: float
    format: str = Field(description="the detected or given input format")
    age_months: float | None = None
    content_sha256: str
    size_bytes: int
    created_at: datetime
    notes: list[WireText] = Field(default_factory=list, description="what the importer guessed or derived: units, "
                                  "axes, midpoints, a defaulted age (docs/formats.md)")

    @field_validator("notes", mode="before")
    @classmethod
    def _no_notes(cls, value: Any) -> Any:
        return [] if value is None else value  # sessions uploaded before notes were stored

    status: Literal["ready", "processing", "failed"] = Field(
        "ready", description="processing: uploaded as videos, its pose job (job_id) is turning them into 3D keypoints; "
                             "failed: that job failed or was cancelled (error says why); only ready sessions take jobs")
    error: WireText | None = Field(None, description="why the session's pose job failed")
    job_id: str | None = Field(None, description="the pose job of a session uploaded as videos")


class SessionCreated(SessionOut):
    duplicate: bool = Field(False, description="true when the same file (and import options) was uploaded before")


class SessionList(BaseModel):
    data: list[SessionOut]
    count: int


class FrameRange(BaseModel):
    model_config = ConfigDict(extra="forbid")

    # bounded well inside a 32-bit SQL INTEGER (the jobs table's frame_start/frame_stop); sessions hold
    # at most egosim.session.MAX_FRAMES frames anyway
    start: int | None = Field(None, ge=0, le=MAX_FRAME_INDEX)
    stop: int | None = Field(None, ge=1, le=MAX_FRAME_INDEX)


class JobCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    session_id: str = Field(max_length=64)
    embodiment: str = Field(max_length=100)
    modalities: list[Modality] | None = Field(None, description="default: what the embodiment offers (CONTRACT §1)")
    options: dict[str, Any] = Field(
        default_factory=dict, description="embodiment options: the schema of each embodiment's is in GET /plugins "
                                          "(options_schema) and in this document as components/schemas/<Name>Options "
                                          "(e.g. MimoOptions)")
    frames: FrameRange | None = Field(None, description="retarget only frames [start, stop)")
    coding_id: str | None = Field(
        None, max_length=64,
        description="a manual/reviewed coding of the session to compare with (default: the session's newest one)",
    )


class JobCreated(BaseModel):
    id: str
    status: JobStatus


class JobOut(_Out):
    id: str
    status: JobStatus
    progress: float = Field(ge=0, le=1)
    message: WireText = ""
    error: WireText | None = None
    report: dict[str, Any] | None = None
    session_id: str
    embodiment: str
    modalities: list[str] | None = None
    options: dict[str, Any] = Field(default_factory=dict)
    attempts: int
    created_at: datetime
    started_at: datetime | None = None
    finished_at: datetime | None = None
    duration_s: float | None = None
    coding_id: str | None = Field(None, description="the coding the job was compared with, if any")
    kind: Literal["retarget", "analysis", "pose"] = Field(
        "retarget", description="analysis: an analysis job (GET /analyses/{id}); its session is its first input's. "
                                "pose: uploaded videos -> its session's 3D keypoints (docs/video.md)"
    )


class JobList(BaseModel):
    data: list[JobOut]
    count: int


class ArtifactOut(_Out):
    name: str
    size: int
    media_type: str


class ArtifactLink(BaseModel):
    """A direct, short-lived download link to an artifact in the object store."""

    url: str
    expires_in_s: int
    name: str
    size: int
    sha256: str


class AnnotationOut(_Out):
    kind: str
    label: str
    start_s: float | None = None
    end_s: float | None = None
    value: float | None = None
    data: dict[str, Any] = Field(default_factory=dict)


class ReportOut(_Out):
    job_id: str
    embodiment: str
    plugin_version: str
    frames: int
    mae_position_mm: float | None = None
    mae_orientation_deg: float | None = None
    mae_velocity_deg_per_step: float | None = None
    position_scale: float | None = None
    retarget_seconds: float | None = None
    frames_per_second: float | None = None
    flagged_frames: int | None = None
    created_at: datetime


class ReportList(BaseModel):
    data: list[ReportOut]
    count: int


class PluginOut(BaseModel):
    name: str
    version: str
    status: Literal["ok", "error", "disabled"]
    error: str | None = None
    modalities: list[str]
    display_name: str | None = None
    description: str | None = None
    resizable: bool | None = None
    distribution: str | None = None
    default_options: dict[str, Any] | None = None
    options_schema: dict[str, Any] | None = Field(
        None, description="JSON Schema (2020-12) of a job's `options` for this plugin: each option's type, default, "
                          "range or choices, description and unit (`x-unit`); deprecated names marked `deprecated`")


class Check(BaseModel):
    ok: bool
    detail: str


class Readiness(BaseModel):
    status: Literal["ready", "unavailable"]
    checks: dict[str, Check]


class Health(BaseModel):
    status: Literal["ok"]
    version: str


# -- behaviour annotation (CONTRACT §8) ------------------------------------------------------------------
AnnotationKind = Literal["self_touch", "hand_regard"]
AnnotationSource = Literal["detected", "manual", "reviewed"]
Limb = Literal["LH", "RH", "LF", "RF"]
Region = Literal["head", "torso", "left_arm", "right_arm", "left_leg", "right_leg"]


class HandRegardCounts(BaseModel):
    episodes: int
    seconds: float


class CodingOut(_Out):
    """An annotation set: a job's detected episodes or an uploaded coding, with its per-hand summary."""

    id: str
    session_id: str
    job_id: str | None = Field(None, description="the job that detected it (source detected)")
    source: AnnotationSource
    format: str
    fps: float | None = None
    duration_s: float | None = None
    files: list[str] = Field(default_factory=list, description="the uploaded files, as stored")
    meta: dict[str, Any] = Field(default_factory=dict)
    episodes: dict[str, int] = Field(description="touch episodes per limb (LH RH LF RF)")
    distribution: dict[str, dict[str, float]] = Field(
        description="per hand: fraction of its touch episodes whose first location lies in each region"
    )
    hand_regard: HandRegardCounts
    event_count: int = Field(description="events (touch and hand-regard episodes) stored")
    created_at: datetime
    duplicate: bool = Field(False, description="true when the same files (and options) were uploaded before")


class AnnotationEventOut(_Out):
    id: int
    set_id: str
    session_id: str
    job_id: str | None = None
    source: AnnotationSource
    kind: AnnotationKind
    limb: str
    location: str | None = Field(None, description="the first location touched (null for hand regard)")
    region: str | None = None
    locations: list[str] = Field(default_factory=list, description="every location, in the order reached")
    onset_s: float
    offset_s: float
    duration_s: float
    data: dict[str, Any] = Field(default_factory=dict)


class CodingDetail(CodingOut):
    events: list[AnnotationEventOut]


class CodingList(BaseModel):
    data: list[CodingOut]
    count: int


class AnnotationEventList(BaseModel):
    data: list[AnnotationEventOut]
    count: int


class ComparisonOut(BaseModel):
    job_id: str
    coding_id: str | None = Field(None, description="the coding compared with (null if deleted since)")
    detected_id: str | None = Field(None, description="the job's detected annotation set")
    comparison: dict[str, Any] = Field(description="report.json → annotations.comparison")


# -- batches and analyses (CONTRACT §9) -------------------------------------------------------------------
class BatchCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    session_ids: list[Annotated[str, Field(max_length=64)]] = Field(min_length=1, max_length=500)
    embodiments: list[Annotated[str, Field(max_length=100)]] = Field(min_length=1, max_length=20)
    modalities: list[Modality] | None = Field(None, description="default: what each embodiment offers; given, every "
                                                                "embodiment must offer them")
    options: dict[str, Any] = Field(default_factory=dict, description="options for every embodiment of the batch")


class BatchJobOut(_Out):
    id: str
    session_id: str
    embodiment: str
    status: JobStatus
    progress: float = Field(ge=0, le=1)
    message: WireText = ""
    error: WireText | None = None
    attempts: int


class BatchOut(_Out):
    id: str
    status: JobStatus = Field(description="queued/running while a job is; then succeeded (all), cancelled (the batch "
                                          "was cancelled and none failed) or failed (some did not succeed)")
    progress: float = Field(ge=0, le=1, description="mean over the jobs (finished ones count 1)")
    counts: dict[str, int] = Field(description="jobs per status")
    jobs_total: int
    session_ids: list[str]
    embodiments: list[str]
    modalities: list[str] | None = None
    options: dict[str, Any] = Field(default_factory=dict)
    created_at: datetime
    cancelled_at: datetime | None = None
    jobs: list[BatchJobOut]
    resumed: bool = Field(False, description="POST: the same batch existed and was resumed")
    requeued: int = Field(0, description="POST, retry: failed/cancelled jobs queued again (succeeded ones never are)")


class BatchList(BaseModel):
    data: list[BatchOut]
    count: int


class BatchSummary(BaseModel):
    batch_id: str
    columns: list[str]
    rows: list[dict[str, Any]] = Field(description="one per job: the columns above (the report's top-level numbers, "
                                                   "null until the job succeeded)")


AnalysisKind = Literal["invariance"]


class AnalysisCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    kind: AnalysisKind
    job_ids: list[Annotated[str, Field(max_length=64)]] | None = Field(
        None, max_length=500, description="succeeded retarget jobs of ≥ 2 embodiments (or batch_id)")
    batch_id: str | None = Field(None, max_length=64, description="every succeeded job of a finished batch")
    session_id: str | None = Field(None, max_length=64, description="with batch_id: the batch's jobs of this session "
                                                                    "(needed when the batch has several sessions)")
    options: dict[str, Any] = Field(default_factory=dict, description="the analysis's options (docs/analysis.md)")


class AnalysisOut(_Out):
    id: str
    kind: AnalysisKind
    status: JobStatus
    progress: float = Field(ge=0, le=1)
    message: WireText = ""
    error: WireText | None = None
    result: dict[str, Any] | None = Field(None, description="the analysis's numbers (analysis.json is an artifact)")
    job_ids: list[str]
    batch_id: str | None = None
    embodiments: list[str]
    options: dict[str, Any] = Field(default_factory=dict)
    attempts: int
    created_at: datetime
    started_at: datetime | None = None
    finished_at: datetime | None = None
    duration_s: float | None = None


class AnalysisList(BaseModel):
    data: list[AnalysisOut]
    count: int
