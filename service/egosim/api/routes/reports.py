"""Reports as rows: query the top-level numbers of succeeded jobs across a lab."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query
from sqlalchemy import select

from egosim.api.deps import DbDep, EmbodimentQuery, LabDep, LimitQuery, OffsetQuery, page
from egosim.api.schemas import Problem, ReportList, ReportOut
from egosim.db.models import Report

router = APIRouter(prefix="/reports", tags=["reports"])


@router.get("", response_model=ReportList, responses={401: {"model": Problem}})
def list_reports(
    lab: LabDep,
    db: DbDep,
    embodiment: EmbodimentQuery = None,
    max_mae_position_mm: Annotated[float | None, Query(ge=0, le=1e9)] = None,
    limit: LimitQuery = 50,
    offset: OffsetQuery = 0,
) -> ReportList:
    base = select(Report).where(Report.lab_id == lab.id)
    if embodiment:
        base = base.where(Report.embodiment == embodiment)
    if max_mae_position_mm is not None:
        base = base.where(Report.mae_position_mm <= max_mae_position_mm)
    count, rows = page(db, base, (Report.created_at.desc(), Report.job_id), limit, offset)
    return ReportList(data=[ReportOut.model_validate(r) for r in rows], count=count)
