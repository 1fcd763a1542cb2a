"""Analyses as jobs (CONTRACT §9): POST /analyses queues an analysis over succeeded retarget jobs of one lab.

An analysis is a row of the `jobs` table with kind "analysis" (plus its `analyses` row), so it is queued, claimed,
fenced, heartbeated, retried, cancelled and stored exactly like a retarget job (egosim.jobs.analysis); its result
is the job's report and its files (analysis.json, figures) are its artifacts. The jobs table needs a session for
every job: an analysis takes its first input's (deleting that session removes the analysis too).
"""

from __future__ import annotations

import json

from fastapi import APIRouter, HTTPException
from fastapi.responses import FileResponse
from sqlalchemy import select

from egosim.api.deps import ContextDep, DbDep, DispatcherDep, LabDep, LimitQuery, OffsetQuery, page
from egosim.api.routes import artifacts
from egosim.api.routes.batches import batch_jobs, owned_batch
from egosim.api.routes.jobs import cancel_job, commit_or_409, owned_job, submit_new_job
from egosim.api.routes.sessions import is_id
from egosim.api.schemas import (
    AnalysisCreate,
    AnalysisList,
    AnalysisOut,
    ArtifactOut,
    JobCreated,
    Problem,
)
from egosim.db.models import Analysis, Job
from egosim.errors import InputError
from egosim.options import MAX_OPTIONS_BYTES

router = APIRouter(prefix="/analyses", tags=["analyses"])
_ERRORS = {401: {"model": Problem}, 404: {"model": Problem}}


def owned_analysis(db: DbDep, lab_id: str, analysis_id: str) -> tuple[Job, Analysis]:
    job = db.get(Job, analysis_id) if is_id(analysis_id) else None
    spec = db.get(Analysis, analysis_id) if job is not None and job.kind == "analysis" else None
    if job is None or spec is None or job.lab_id != lab_id:
        raise HTTPException(status_code=404, detail=f"no analysis {analysis_id!r}")
    return job, spec


def analysis_out(db: DbDep, job: Job, spec: Analysis) -> AnalysisOut:
    inputs = list(spec.inputs or [])
    embodiments = dict(db.execute(select(Job.id, Job.embodiment).where(Job.id.in_(inputs))).all())
    return AnalysisOut(
        id=job.id, kind=spec.kind, status=job.status, progress=job.progress, message=job.message, error=job.error,
        result=job.report, job_ids=inputs, batch_id=spec.batch_id,
        embodiments=sorted({embodiments[i] for i in inputs if i in embodiments}), options=dict(spec.options or {}),
        attempts=job.attempts, created_at=job.created_at, started_at=job.started_at, finished_at=job.finished_at,
        duration_s=job.duration_s,
    )


def _inputs(db: DbDep, lab_id: str, body: AnalysisCreate) -> list[Job]:
    """The succeeded retarget jobs the analysis reads (4xx naming the problem otherwise)."""
    if (body.job_ids is None) == (body.batch_id is None):
        raise InputError("name the analysis's input either as job_ids (a list of job ids) or as batch_id, not both")
    if body.session_id is not None and body.batch_id is None:
        raise InputError("session_id picks a session of a batch: give it with batch_id (job_ids name jobs themselves)")
    if body.job_ids is not None:
        jobs = [owned_job(db, lab_id, job_id) for job_id in dict.fromkeys(body.job_ids)]
        for job in jobs:
            if job.kind != "retarget":
                raise InputError(f"job {job.id} is an analysis; an analysis reads retarget jobs")
            if job.status != "succeeded":
                raise InputError(f"job {job.id} is {job.status}; an analysis reads succeeded jobs only (wait for it, "
                                 "or leave it out)", http_status=409)
    else:
        batch = owned_batch(db, lab_id, body.batch_id)
        members = batch_jobs(db, batch)
        sessions = list(dict.fromkeys(j.session_id for j in members))
        if body.session_id is not None:
            if body.session_id not in sessions:
                raise InputError(f"batch {batch.id} has no jobs of session {body.session_id!r}; its sessions: "
                                 f"{', '.join(sessions) or 'none'}")
            members = [j for j in members if j.session_id == body.session_id]
        elif len(sessions) > 1:
            raise InputError(f"batch {batch.id} holds {len(sessions)} sessions and the analysis compares one session "
                             f"on several embodiments: add session_id (one of {', '.join(sessions)})")
        active = [j for j in members if j.status in ("queued", "running")]
        if active:
            raise InputError(f"batch {batch.id} still has {len(active)} queued or running job(s); analyse it once "
                             "it has finished", http_status=409)
        jobs = [j for j in members if j.status == "succeeded"]
    embodiments = sorted({j.embodiment for j in jobs})
    if len(embodiments) < 2:
        raise InputError(f"an invariance analysis compares ≥ 2 embodiments; the {len(jobs)} succeeded job(s) named "
                         f"are on {', '.join(embodiments) or 'none'}")
    twice = sorted({j.embodiment for j in jobs if sum(k.embodiment == j.embodiment for k in jobs) > 1})
    if twice:
        raise InputError(f"embodiment(s) {', '.join(twice)} named more than once: an invariance analysis compares one "
                         "session with one job per embodiment")
    return jobs


def _check_options(options: dict) -> None:
    from egosim.analysis.options import InvarianceOptions  # standard library only

    InvarianceOptions.from_dict(options)  # names, types and ranges (InputError naming the known ones)
    try:
        size = len(json.dumps(options, allow_nan=False))
    except (TypeError, ValueError) as exc:
        raise InputError(f"options are not plain JSON ({exc})") from exc
    if size > MAX_OPTIONS_BYTES:
        raise InputError(f"options take {size} bytes of JSON; at most {MAX_OPTIONS_BYTES}")


@router.post(
    "",
    status_code=202,
    response_model=JobCreated,
    responses={**_ERRORS, 409: {"model": Problem, "description": "an input job has not succeeded (or was deleted)"},
               422: {"model": Problem, "description": "fewer than 2 embodiments, both or neither of job_ids and "
                                                      "batch_id, an analysis as input, bad options"},
               503: {"model": Problem, "description": "the job queue is unreachable"}},
)
def create_analysis(lab: LabDep, db: DbDep, ctx: ContextDep, dispatcher: DispatcherDep, body: AnalysisCreate) -> JobCreated:
    """Queue an analysis (`invariance`: CONTRACT §9) over succeeded jobs of ≥ 2 embodiments: `job_ids`, or every
    succeeded job of a finished batch (`batch_id`). It runs on the same queue and workers as retarget jobs."""
    _check_options(body.options)
    inputs = _inputs(db, lab.id, body)
    job = Job(lab_id=lab.id, session_id=inputs[0].session_id, kind="analysis",
              embodiment="+".join(sorted({j.embodiment for j in inputs}))[:100], options=body.options,
              max_attempts=ctx.settings.job_max_attempts, message="queued")
    db.add(job)
    db.flush()
    db.add(Analysis(job_id=job.id, lab_id=lab.id, kind=body.kind, batch_id=body.batch_id,
                    inputs=[j.id for j in inputs], options=body.options))
    commit_or_409(db, "an input job or its session was deleted while the analysis was being created; name other jobs")
    return submit_new_job(db, dispatcher, job)


@router.get("", response_model=AnalysisList, responses=_ERRORS, response_model_exclude_none=True)
def list_analyses(lab: LabDep, db: DbDep, limit: LimitQuery = 50, offset: OffsetQuery = 0) -> AnalysisList:
    base = select(Job).where(Job.lab_id == lab.id, Job.kind == "analysis")
    count, rows = page(db, base, (Job.created_at.desc(), Job.id), limit, offset)
    specs = {a.job_id: a for a in db.scalars(select(Analysis).where(Analysis.job_id.in_([j.id for j in rows])))}
    return AnalysisList(data=[analysis_out(db, j, specs[j.id]) for j in rows if j.id in specs], count=count)


@router.get("/{analysis_id}", response_model=AnalysisOut, responses=_ERRORS, response_model_exclude_none=True)
def get_analysis(lab: LabDep, db: DbDep, analysis_id: str) -> AnalysisOut:
    """Status, progress, error and, once it succeeded, the result (the numbers of analysis.json)."""
    return analysis_out(db, *owned_analysis(db, lab.id, analysis_id))


@router.post(
    "/{analysis_id}/cancel",
    response_model=AnalysisOut,
    responses={**_ERRORS, 409: {"model": Problem, "description": "the analysis already finished"}},
    response_model_exclude_none=True,
)
def cancel_analysis(lab: LabDep, db: DbDep, analysis_id: str) -> AnalysisOut:
    """Cancel a queued or running analysis (a running one stops at its next progress step)."""
    job, _ = owned_analysis(db, lab.id, analysis_id)
    cancel_job(lab, db, job.id)
    return analysis_out(db, *owned_analysis(db, lab.id, analysis_id))


@router.get("/{analysis_id}/artifacts", response_model=list[ArtifactOut], responses=_ERRORS)
def list_analysis_artifacts(lab: LabDep, db: DbDep, analysis_id: str) -> list[ArtifactOut]:
    """Files of a succeeded analysis: analysis.json and the figures (empty until it succeeds)."""
    job, _ = owned_analysis(db, lab.id, analysis_id)
    return artifacts.list_artifacts(lab, db, job.id)


@router.get(
    "/{analysis_id}/artifacts/{name}",
    response_class=FileResponse,
    responses={**_ERRORS, 200: {"description": "the file, streamed",
                                "content": {"application/json": {}, "image/png": {}, "image/svg+xml": {},
                                            "application/octet-stream": {}}}},
)
def download_analysis_artifact(lab: LabDep, db: DbDep, ctx: ContextDep, analysis_id: str, name: str) -> FileResponse:
    job, _ = owned_analysis(db, lab.id, analysis_id)
    return artifacts.download_artifact(lab, db, ctx, job.id, name)
