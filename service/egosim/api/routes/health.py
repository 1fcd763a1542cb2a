"""Liveness (`/healthz`, no key) and readiness (`/readyz`: database, broker, storage).

Both are `async def` and outside the back-pressure bound: /healthz touches nothing and answers under any load;
/readyz runs its blocking checks in threads of its own (not the request threads) with a time limit, so a
stuck database makes it say "unavailable" within seconds instead of hanging it.
"""

from __future__ import annotations

import anyio
from anyio.lowlevel import RunVar
from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse
from sqlalchemy import text

from egosim import __version__
from egosim.api.schemas import Check, Health, Readiness

router = APIRouter(tags=["health"])


#: seconds each readiness check may take
CHECK_TIMEOUT_S = 3.0
#: threads readiness checks may use at once, per event loop (a check stuck past its timeout keeps its thread
#: until it returns; more stuck checks then time out waiting for a thread, without starting more)
_check_threads: RunVar[anyio.CapacityLimiter] = RunVar("egosim_readiness_threads")


def _limiter() -> anyio.CapacityLimiter:
    try:
        return _check_threads.get()
    except LookupError:
        limiter = anyio.CapacityLimiter(6)
        _check_threads.set(limiter)
        return limiter


@router.get("/healthz", response_model=Health)
async def healthz() -> Health:
    return Health(status="ok", version=__version__)


async def _check(fn) -> Check:
    try:
        with anyio.fail_after(CHECK_TIMEOUT_S):
            detail = await anyio.to_thread.run_sync(fn, limiter=_limiter(), abandon_on_cancel=True)
        return Check(ok=True, detail=detail or "ok")
    except TimeoutError:
        return Check(ok=False, detail=f"no answer within {CHECK_TIMEOUT_S:g} s")
    except Exception as exc:  # readiness reports failures, it does not raise them
        return Check(ok=False, detail=f"{type(exc).__name__}: {exc}"[:500])


@router.get("/readyz", response_model=Readiness, responses={503: {"model": Readiness, "description": "not ready"}})
async def readyz(request: Request) -> JSONResponse:
    ctx = request.app.state.ctx
    dispatcher = request.app.state.dispatcher

    def database() -> str:
        with ctx.db.engine.connect() as conn:
            conn.execute(text("SELECT 1"))
        return ctx.db.engine.dialect.name

    def broker() -> str:
        dispatcher.check()
        return dispatcher.kind

    def storage() -> str:
        ctx.storage.check()
        return ctx.storage.kind  # "local" or "s3"

    checks = {"database": await _check(database), "broker": await _check(broker), "storage": await _check(storage)}
    ready = all(c.ok for c in checks.values())
    body = Readiness(status="ready" if ready else "unavailable", checks=checks)
    return JSONResponse(body.model_dump(), status_code=200 if ready else 503)
