"""Analysis jobs: an analysis over other jobs' results, run like any job (claim, heartbeat, attempts, fencing,
atomic artifacts: egosim.jobs.runner), by the in-process pool or the same Celery task as retarget jobs.

A job with ``kind = "analysis"`` has an ``analyses`` row naming the analysis (``invariance``), the succeeded
retarget jobs it reads and its options. The run hands those jobs' result folders (``report.json`` +
``streams.mcap``, as ``egosim retarget --out`` writes them) to the analysis function, which writes its JSON and
figures into the job's private workspace; the runner publishes them as the job's artifacts and stores the
returned numbers as the job's report.
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

from sqlalchemy import select

from egosim.db.models import Analysis, Artifact, Job
from egosim.errors import InputError
from egosim.jobs.context import JobContext
from egosim.jobs.storage import Storage

#: the analyses an analysis job can run (POST /api/v1/analyses → "kind")
ANALYSIS_KINDS = ("invariance",)

Progress = Callable[..., None]


def input_folder(storage: Storage, job_id: str, names: list[str], scratch: Path) -> Path:
    """A local folder holding the committed artifacts `names` of job `job_id`: the job's own folder when the
    storage keeps them together on this machine, else local copies or links under `scratch/<job_id>/`
    (object storage downloads them there)."""
    return storage.fetch_artifacts(job_id, names, scratch)


def _inputs(ctx: JobContext, job_id: str) -> tuple[str, list[dict[str, Any]], dict[str, Any]]:
    with ctx.db.session() as db:
        spec = db.get(Analysis, job_id)
        if spec is None:
            raise InputError("the analysis's description is missing (its row was deleted)")
        wanted = [str(i) for i in spec.inputs or []]
        jobs = {j.id: j for j in db.scalars(select(Job).where(Job.id.in_(wanted)))}
        gone = [i for i in wanted if i not in jobs or jobs[i].status != "succeeded" or jobs[i].kind != "retarget"]
        if gone:
            raise InputError(f"input job(s) {', '.join(gone)} were deleted or did not succeed; "
                             "submit the analysis again with succeeded jobs")
        names: dict[str, list[str]] = {i: [] for i in wanted}
        for row in db.scalars(select(Artifact).where(Artifact.job_id.in_(wanted)).order_by(Artifact.name)):
            names[row.job_id].append(row.name)
        inputs = [{"job_id": i, "session_id": jobs[i].session_id, "embodiment": jobs[i].embodiment, "artifacts": names[i]}
                  for i in wanted]
        return spec.kind, inputs, dict(spec.options or {})


def execute_analysis(ctx: JobContext, job_id: str, workspace: Path, progress: Progress) -> dict[str, Any]:
    """Run analysis job `job_id` into `workspace`; returns what the job stores as its report."""
    kind, inputs, options = _inputs(ctx, job_id)
    if kind not in ANALYSIS_KINDS:
        raise InputError(f"unknown analysis {kind!r}; known: {', '.join(ANALYSIS_KINDS)}")
    progress(0.0, "reading inputs")
    from egosim.analysis import run_invariance  # numpy, scipy, figures: loaded when an analysis runs

    def step(fraction: float, message: str = "") -> None:
        progress(0.02 + 0.96 * max(0.0, min(1.0, float(fraction))), message or "analysing")

    with tempfile.TemporaryDirectory(prefix="egosim-analysis-") as scratch:
        folders = [input_folder(ctx.storage, item["job_id"], item["artifacts"], Path(scratch)) for item in inputs]
        result = run_invariance(folders, Path(workspace), options=options or None, progress=step)
    report = dict(result) if isinstance(result, dict) else {"result": result}
    report.setdefault("analysis", kind)
    report["inputs"] = [{k: item[k] for k in ("job_id", "session_id", "embodiment")} for item in inputs]
    return report
