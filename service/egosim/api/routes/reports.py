"""Reports as rows: query the top-level numbers of succeeded jobs across a lab."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query
from sqlalchemy import func, select

from egosim.api.deps import DbDep, LabDep
from egosim.api.schemas import Problem, ReportList, ReportOut
from egosim.db.models import Report

router = APIRouter(prefix="/reports", tags=["reports"])


@router.get("", response_model=ReportList, responses={401: {"model": Problem}})
def list_reports(
    lab: LabDep,
    db: DbDep,
    embodiment: Annotated[str | None, Query(max_length=100, pattern=r"^[A-Za-z0-9_.-]+$")] = None,
    max_mae_position_mm: Annotated[float | None, Query(ge=0, le=1e9)] = None,
    limit: Annotated[int, Query(ge=1, le=500)] = 50,
    offset: Annotated[int, Query(ge=0, le=10**9)] = 0,
) -> ReportList:
    base = select(Report).where(Report.lab_id == lab.id)
    if embodiment:
        base = base.where(Report.embodiment == embodiment)
    if max_mae_position_mm is not None:
        base = base.where(Report.mae_position_mm <= max_mae_position_mm)
    count = db.scalar(select(func.count()).select_from(base.subquery())) or 0
    rows = db.scalars(base.order_by(Report.created_at.desc(), Report.job_id).limit(limit).offset(offset)).all()
    return ReportList(data=[ReportOut.model_validate(r) for r in rows], count=count)
