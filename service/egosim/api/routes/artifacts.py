"""Artifacts of a job: list, and streamed download with media type and Content-Length."""

from __future__ import annotations

import re

from fastapi import APIRouter, HTTPException
from fastapi.responses import FileResponse
from sqlalchemy import select

from egosim.api.deps import ContextDep, DbDep, LabDep
from egosim.api.routes.jobs import owned_job
from egosim.api.schemas import ArtifactOut, Problem
from egosim.db.models import Artifact

router = APIRouter(prefix="/jobs/{job_id}/artifacts", tags=["artifacts"])
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,199}")
_ERRORS = {401: {"model": Problem}, 404: {"model": Problem}}


@router.get("", response_model=list[ArtifactOut], responses=_ERRORS)
def list_artifacts(lab: LabDep, db: DbDep, job_id: str) -> list[ArtifactOut]:
    """Files of a succeeded job (empty until the job succeeds: artifacts appear all at once)."""
    job = owned_job(db, lab.id, job_id)
    rows = db.scalars(select(Artifact).where(Artifact.job_id == job.id).order_by(Artifact.name)).all()
    return [ArtifactOut.model_validate(r) for r in rows]


@router.get(
    "/{name}",
    response_class=FileResponse,
    responses={
        **_ERRORS,
        200: {
            "description": "the file, streamed",
            "content": {"application/x-mcap": {}, "application/json": {}, "application/octet-stream": {}},
        },
    },
)
def download_artifact(lab: LabDep, db: DbDep, ctx: ContextDep, job_id: str, name: str) -> FileResponse:
    job = owned_job(db, lab.id, job_id)
    # The name is looked up among the job's recorded artifacts, never used as a path on its own.
    record = db.get(Artifact, (job.id, name)) if _NAME.fullmatch(name) else None
    if record is None:
        raise HTTPException(status_code=404, detail=f"job {job.id} has no artifact {name!r}")
    path = ctx.storage.artifact_path(job.id, record.name)
    if not path.is_file():
        raise HTTPException(status_code=404, detail=f"artifact {name!r} is missing from storage")
    return FileResponse(path, media_type=record.media_type, filename=record.name)
