"""FastAPI dependencies: the job context, a database session per request, and the caller's lab (X-API-Key)."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Annotated, TypeVar

from fastapi import Depends, HTTPException, Query, Request, Security
from fastapi.security import APIKeyHeader
from sqlalchemy import Select, func, select
from sqlalchemy.orm import Session
from starlette.concurrency import run_in_threadpool

from egosim.api.guard import FailedKeyLimiter, client_address
from egosim.db.keys import authenticate
from egosim.db.models import Lab
from egosim.jobs.context import JobContext
from egosim.jobs.dispatch import Dispatcher

T = TypeVar("T")
api_key_header = APIKeyHeader(name="X-API-Key", auto_error=False, description="a lab's API key (egosim keys create)")


# async: FastAPI runs a sync dependency in a worker thread, a hop that costs more than reading app.state
async def get_context(request: Request) -> JobContext:
    return request.app.state.ctx


async def get_dispatcher(request: Request) -> Dispatcher:
    return request.app.state.dispatcher


def get_db(ctx: Annotated[JobContext, Depends(get_context)]) -> Iterator[Session]:
    """The route's session. It connects at its first query (authentication does not use it), and its exit runs
    in a thread of its own (FastAPI's exit limiter), so a request never holds a connection while waiting for a
    thread token: the back-pressure bound keeps tokens free for every admitted request."""
    with ctx.db.session() as db:
        yield db


ContextDep = Annotated[JobContext, Depends(get_context)]
DispatcherDep = Annotated[Dispatcher, Depends(get_dispatcher)]
DbDep = Annotated[Session, Depends(get_db)]


def current_lab(request: Request, ctx: ContextDep, key: Annotated[str | None, Security(api_key_header)]) -> Lab:
    """The caller's lab: a short read of the key in its own session (no write held in the request's
    transaction; revocation is seen at once), failures and successes reported to the failed-key limiter."""
    lab = authenticate(ctx.db, key)
    limiter: FailedKeyLimiter | None = getattr(request.app.state, "auth_limiter", None)
    if lab is None:
        if limiter is not None:
            limiter.failed(client_address(request.scope), key)
        detail = "missing X-API-Key header" if not key else "invalid or revoked API key"
        raise HTTPException(status_code=401, detail=detail, headers={"WWW-Authenticate": "APIKey"})
    if limiter is not None and key:
        limiter.succeeded(key)
    return lab


LabDep = Annotated[Lab, Depends(current_lab)]
KeyHeader = Annotated[str | None, Security(api_key_header)]


async def as_lab(request: Request, key: str | None, work: Callable[[Lab, Session], T]) -> T:
    """`work(lab, db)` after authentication, both in one worker thread, for the endpoints clients poll.

    The dependency route (a sync `current_lab`, a sync `get_db` entered and left in threads of their own, a sync
    endpoint) costs four hand-overs between the event loop and worker threads per request; under load each one
    queues for the GIL and a thread wake-up, and together they were the largest part of a job poll's CPU
    (py-spy, docs/reliability.md). Errors are the same: 401/429 from `current_lab`, HTTPExceptions from `work`.
    """
    ctx: JobContext = request.app.state.ctx

    def run() -> T:
        lab = current_lab(request, ctx, key)
        with ctx.db.session() as db:
            return work(lab, db)

    return await run_in_threadpool(run)


#: query parameters of the list endpoints
LimitQuery = Annotated[int, Query(ge=1, le=500)]
OffsetQuery = Annotated[int, Query(ge=0, le=10**9)]
EmbodimentQuery = Annotated[str | None, Query(max_length=100, pattern=r"^[A-Za-z0-9_.-]+$")]


def page(db: Session, base: Select, order: tuple, limit: int, offset: int) -> tuple[int, list]:
    """(rows matching `base` in all, one page of them sorted by `order`)."""
    count = db.scalar(select(func.count()).select_from(base.subquery())) or 0
    return count, list(db.scalars(base.order_by(*order).limit(limit).offset(offset)).all())
