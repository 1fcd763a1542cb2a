"""Liveness (`/healthz`, no key) and readiness (`/readyz`: database, broker, storage)."""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse
from sqlalchemy import text

from egosim import __version__
from egosim.api.schemas import Check, Health, Readiness

router = APIRouter(tags=["health"])


@router.get("/healthz", response_model=Health)
def healthz() -> Health:
    return Health(status="ok", version=__version__)


def _check(fn) -> Check:  # noqa: ANN001
    try:
        detail = fn()
        return Check(ok=True, detail=detail or "ok")
    except Exception as exc:  # noqa: BLE001 - readiness reports failures, it does not raise them
        return Check(ok=False, detail=f"{type(exc).__name__}: {exc}"[:500])


@router.get("/readyz", response_model=Readiness, responses={503: {"model": Readiness, "description": "not ready"}})
def readyz(request: Request) -> JSONResponse:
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
        return "local"

    checks = {"database": _check(database), "broker": _check(broker), "storage": _check(storage)}
    ready = all(c.ok for c in checks.values())
    body = Readiness(status="ready" if ready else "unavailable", checks=checks)
    return JSONResponse(body.model_dump(), status_code=200 if ready else 503)
