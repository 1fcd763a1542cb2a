"""FastAPI dependencies: the job context, a database session per request, and the caller's lab (X-API-Key)."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Annotated

from fastapi import Depends, HTTPException, Query, Request, Security
from fastapi.security import APIKeyHeader
from sqlalchemy import Select, func, select
from sqlalchemy.orm import Session

from egosim.db.keys import authenticate
from egosim.db.models import Lab
from egosim.jobs.context import JobContext
from egosim.jobs.dispatch import Dispatcher

api_key_header = APIKeyHeader(name="X-API-Key", auto_error=False, description="a lab's API key (egosim keys create)")


def get_context(request: Request) -> JobContext:
    return request.app.state.ctx


def get_dispatcher(request: Request) -> Dispatcher:
    return request.app.state.dispatcher


def get_db(ctx: Annotated[JobContext, Depends(get_context)]) -> Iterator[Session]:
    with ctx.db.session() as db:
        yield db


ContextDep = Annotated[JobContext, Depends(get_context)]
DispatcherDep = Annotated[Dispatcher, Depends(get_dispatcher)]
DbDep = Annotated[Session, Depends(get_db)]


def current_lab(db: DbDep, key: Annotated[str | None, Security(api_key_header)]) -> Lab:
    lab = authenticate(db, key)
    if lab is None:
        detail = "missing X-API-Key header" if not key else "invalid or revoked API key"
        raise HTTPException(status_code=401, detail=detail, headers={"WWW-Authenticate": "APIKey"})
    return lab


LabDep = Annotated[Lab, Depends(current_lab)]


#: query parameters of the list endpoints
LimitQuery = Annotated[int, Query(ge=1, le=500)]
OffsetQuery = Annotated[int, Query(ge=0, le=10**9)]
EmbodimentQuery = Annotated[str | None, Query(max_length=100, pattern=r"^[A-Za-z0-9_.-]+$")]


def page(db: Session, base: Select, order: tuple, limit: int, offset: int) -> tuple[int, list]:
    """(rows matching `base` in all, one page of them sorted by `order`)."""
    count = db.scalar(select(func.count()).select_from(base.subquery())) or 0
    return count, list(db.scalars(base.order_by(*order).limit(limit).offset(offset)).all())
